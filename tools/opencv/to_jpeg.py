"""Copies the rendered PNG frames of a frame-timing directory as webcam-like JPEG (quality 85, 4:2:0
chroma, libjpeg-turbo through OpenCV) into <dir>/jpeg/, with the camera, board and pattern files.
Usage: tools/.venv/bin/python tools/opencv/to_jpeg.py <dir>"""
import glob
import pathlib
import shutil
import sys

import cv2

d = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/frames")
out = d / "jpeg"
out.mkdir(exist_ok=True)
for name in ["camera.yaml", "board.toml", "pattern.toml"]:
    shutil.copy(d / name, out / name)
for f in sorted(glob.glob(str(d / "frame*.png"))):
    img = cv2.imread(f, cv2.IMREAD_COLOR)
    cv2.imwrite(str(out / (pathlib.Path(f).stem + ".jpg")), img,
                [cv2.IMWRITE_JPEG_QUALITY, 85, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420])

"""Writes golden intrinsics files with OpenCV's own cv2.FileStorage (YAML and XML, both key layouts, and the
Manus keys), plus a ROS camera_info YAML in the layout of ROS camera_calibration, into
crates/armcal-vision/tests/fixtures/intrinsics/. Run once: tools/.venv/bin/python tools/opencv/intrinsics_fixtures.py
"""
import json
import pathlib

import cv2
import numpy as np

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/armcal-vision/tests/fixtures/intrinsics"
# The Manus platform's public camera (640x480) with a plausible webcam distortion.
K = np.array([[657.59, 0.0, 316.50], [0.0, 660.95, 227.61], [0.0, 0.0, 1.0]])
D = np.array([[-0.412, 0.183, 0.0011, -0.00042, -0.0371]])
W, H = 640, 480


def write(name, k_key, d_key, with_size=True):
    fs = cv2.FileStorage(str(OUT / name), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "2026-12-13 10:00:00")
    if with_size:
        fs.write("image_width", W)
        fs.write("image_height", H)
    fs.write(k_key, K)
    fs.write(d_key, D)
    fs.write("avg_reprojection_error", 0.25)
    fs.release()


OUT.mkdir(parents=True, exist_ok=True)
write("opencv_snake.yml", "camera_matrix", "distortion_coefficients")
write("opencv_camel.yml", "cameraMatrix", "dist_coeffs")
write("opencv_snake.xml", "camera_matrix", "distortion_coefficients")
write("opencv_camel.xml", "cameraMatrix", "dist_coeffs")
write("manus.yml", "intrinsic", "distortion", with_size=False)
ros = (
    f"image_width: {W}\nimage_height: {H}\ncamera_name: narrow_stereo\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
    f"  data: [{', '.join(repr(float(v)) for v in K.ravel())}]\n"
    "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
    f"  data: [{', '.join(repr(float(v)) for v in D.ravel())}]\n"
    "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    "projection_matrix:\n  rows: 3\n  cols: 4\n"
    f"  data: [{K[0,0]}, 0, {K[0,2]}, 0, 0, {K[1,1]}, {K[1,2]}, 0, 0, 0, 1, 0]\n"
)
(OUT / "ros_camera_info.yaml").write_text(ros)
expected = {"width_px": W, "height_px": H, "fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2],
            "dist": D.ravel().tolist(), "opencv_version": cv2.__version__}
(OUT / "expected.json").write_text(json.dumps(expected, indent=2) + "\n")
print("wrote", sorted(p.name for p in OUT.iterdir()))

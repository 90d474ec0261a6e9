#!/usr/bin/env python3
"""OpenCV's board detection + solvePnP on the frames written by
`cargo run --release -p armcal-pipeline --example render_frames -- <dir>`, timed side by side with armcal's
whole frame processing on the same files (which also finds the sphere pattern).
Usage: tools/.venv/bin/python tools/opencv/frame_timing.py <dir> [png|jpg]"""
import glob
import json
import sys
import time
import tomllib

import cv2
import numpy as np


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else "target/frames"
    ext = sys.argv[2] if len(sys.argv) > 2 else "png"
    board_toml = tomllib.load(open(f"{d}/board.toml", "rb"))
    fs = cv2.FileStorage(f"{d}/camera.yaml", cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    dist = fs.getNode("distortion_coefficients").mat()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board_toml["dictionary"]))
    board = cv2.aruco.CharucoBoard((board_toml["squares_x"], board_toml["squares_y"]),
                                   board_toml["square_length_m"], board_toml["marker_length_m"], dictionary)
    board.setLegacyPattern(bool(board_toml.get("legacy", False)))
    detector = cv2.aruco.CharucoDetector(board)
    files = sorted(glob.glob(f"{d}/frame*.{ext}"))
    times, found = [], 0
    for p in range(5):
        for f in files:
            t0 = time.perf_counter()
            img = cv2.imread(f, cv2.IMREAD_COLOR)
            gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            corners, ids, _, _ = detector.detectBoard(gray)
            ok = False
            if ids is not None and len(ids) >= 6:
                obj, imgp = board.matchImagePoints(corners, ids)
                ok, rvec, tvec = cv2.solvePnP(obj, imgp, K, dist)
            times.append(time.perf_counter() - t0)
            if p == 0 and ok:
                found += 1
    times.sort()
    t_cv = times[len(times) // 2]
    a = json.load(open(f"{d}/armcal_timing.json"))
    print(f"{len(files)} {ext} frames 640x480")
    print(f"OpenCV {cv2.__version__} (imread + CharucoDetector.detectBoard + solvePnP): median {t_cv*1e3:.2f} ms, board found in {found}")
    print(f"armcal (decode + board + PnP/LM + spheres + pattern pose + M):               median {a['median_frame_s']*1e3:.2f} ms, accepted {a['accepted']}")
    print(f"armcal / OpenCV time ratio: {a['median_frame_s'] / t_cv:.2f}")


if __name__ == "__main__":
    main()

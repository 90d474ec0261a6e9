"""OpenCV reference for armcal-vision's board and camera calibration (run once, commit the outputs).

Writes into crates/armcal-vision/tests/fixtures/opencv/:
  - charuco_corners.json: OpenCV ChArUco corners (ids, pixels, OpenCV convention) of every shared photo;
  - charuco_calibration.json: cv2.calibrateCamera on those corners (5 coefficients, and with k3 fixed),
    the standard deviations of fx, fy, cx, cy, per-view RMS, and the undistortion of a pixel grid (cv2.undistortPoints) to compare models over the image;
  - board_7x5_4x4_50.png, board_7x6_legacy.png: cv2 CharucoBoard.generateImage at 40 px per square, no margin.
Usage: bash tools/opencv/setup.sh && tools/.venv/bin/python tools/opencv/charuco_reference.py [photos_dir]
"""
import json
import os
import pathlib
import sys

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "crates/armcal-vision/tests/fixtures/opencv"
PHOTOS = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else
                      os.environ.get("ARMCAL_CHARUCO_PHOTOS", str(ROOT / "../shared/data/charuco-photos/images")))
PX_PER_SQUARE = 40


def board(squares, square_m, marker_m, dictionary, legacy):
    b = cv2.aruco.CharucoBoard(squares, square_m, marker_m, cv2.aruco.getPredefinedDictionary(dictionary))
    b.setLegacyPattern(legacy)
    return b


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    for name, squares, dictionary, legacy in [
        ("board_7x5_4x4_50.png", (7, 5), cv2.aruco.DICT_4X4_50, False),
        ("board_7x6_legacy.png", (7, 6), cv2.aruco.DICT_4X4_50, True),
    ]:
        b = board(squares, 0.03, 0.022, dictionary, legacy)
        img = b.generateImage((squares[0] * PX_PER_SQUARE, squares[1] * PX_PER_SQUARE), marginSize=0, borderBits=1)
        cv2.imwrite(str(OUT / name), img)

    b = board((20, 20), 0.004, 0.0032, cv2.aruco.DICT_4X4_1000, False)
    detector = cv2.aruco.CharucoDetector(b)
    views, obj_all, img_all, names = [], [], [], []
    size = None
    for path in sorted(PHOTOS.glob("*.jpg")):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        size = (gray.shape[1], gray.shape[0])
        corners, ids, _, _ = detector.detectBoard(gray)
        n = 0 if ids is None else len(ids)
        entry = {"image": path.name, "ids": [], "corners_px": []}
        if n > 0:
            entry["ids"] = [int(i) for i in ids.ravel()]
            entry["corners_px"] = [[round(float(x), 4), round(float(y), 4)] for x, y in corners.reshape(-1, 2)]
        views.append(entry)
        if n >= 6:
            obj, imgp = b.matchImagePoints(corners, ids)
            obj_all.append(obj.astype(np.float32))
            img_all.append(imgp.astype(np.float32))
            names.append(path.name)
        print(f"{path.name}: {n} corners")
    (OUT / "charuco_corners.json").write_text(json.dumps(
        {"opencv_version": cv2.__version__, "image_size": size, "board": "20x20, 4 mm, 3.2 mm, DICT_4X4_1000",
         "convention": "OpenCV: centre of the top-left pixel at (0, 0)", "views": views}, separators=(",", ":")) + "\n")

    grid = np.array([[x, y] for y in np.linspace(0, size[1] - 1, 17) for x in np.linspace(0, size[0] - 1, 21)],
                    dtype=np.float64).reshape(-1, 1, 2)
    results = {}

    def calibrate(label, flags, keep):
        objs = [o for o, k in zip(obj_all, keep) if k]
        imgs = [i for i, k in zip(img_all, keep) if k]
        rms, K, D, _, _, std, _, per_view = cv2.calibrateCameraExtended(
            objs, imgs, size, None, None, flags=flags,
            criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
        und = cv2.undistortPoints(grid, K, D).reshape(-1, 2)
        results[label] = {
            "rms_px": float(rms), "fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]),
            "std_fx_fy_cx_cy": [float(v) for v in std.ravel()[:4]],
            "dist": [float(v) for v in D.ravel()[:5]], "per_view_rms_px": [float(v) for v in per_view.ravel()],
            "views": [n for n, k in zip(names, keep) if k],
            "undistorted_normalized": [[round(float(x), 10), round(float(y), 10)] for x, y in und],
        }
        print(label, "rms", rms, "K", K.ravel()[[0, 4, 2, 5]], "D", D.ravel())
        return per_view.ravel()

    everything = [True] * len(names)
    per_view = calibrate("k1k2p1p2k3", 0, everything)
    calibrate("fix_k3", cv2.CALIB_FIX_K3, everything)
    # Views OpenCV itself fits badly (its corners there are inconsistent with any one pose) left out.
    clean = [bool(r < 3.0) for r in per_view]
    calibrate("clean_k1k2p1p2k3", 0, clean)
    calibrate("clean_fix_k3", cv2.CALIB_FIX_K3, clean)
    (OUT / "charuco_calibration.json").write_text(json.dumps(
        {"opencv_version": cv2.__version__, "image_size": size, "views": names,
         "grid_px": [[float(x), float(y)] for x, y in grid.reshape(-1, 2)], "calibrations": results}, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main()

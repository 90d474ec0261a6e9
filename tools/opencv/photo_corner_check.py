"""Corner-for-corner comparison of armcal's ChArUco corners with OpenCV's CharucoDetector on real photos,
then cv2.calibrateCamera on each corner set, to tell whether the corner set or the corner positions move
the intrinsics.

Usage:
  armcal camera calibrate --board board.toml --out /tmp/cam.yaml PHOTOS/*.jpg   # writes /tmp/cam.views.json
  tools/.venv/bin/python tools/opencv/photo_corner_check.py /tmp/cam.views.json [photos_dir]

Prints, per photo: corners found by only one side (ids), and the position differences (mean offset, mean and
max distance, px) of the common ones; then fx, fy, cx, cy (± OpenCV's σ) and RMS of cv2.calibrateCamera
(k1, k2, p1, p2, k3, no flags) on (a) OpenCV's corners, (b) armcal's corners, (c) the common ids at OpenCV's
positions, (d) the common ids at armcal's positions; then, per photo, the RMS of one board pose (solvePnP, LM)
fitted to the common corners at each side's positions with the intrinsics of (c), which favour OpenCV's
corners: the side whose corners fit their pose worse is the one off. With --json OUT also writes those figures.
"""
import argparse
import json
import os
import pathlib

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
SQUARES, SQUARE_M, MARKER_M = (20, 20), 0.004, 0.0032


def opencv_corners(board, gray):
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None:
        return {}
    return {int(i): (float(x), float(y)) for i, (x, y) in zip(ids.ravel(), corners.reshape(-1, 2))}


def object_point(corner_id):
    inner = SQUARES[0] - 1
    return ((corner_id % inner + 1) * SQUARE_M, (corner_id // inner + 1) * SQUARE_M, 0.0)


def calibrate(label, sets, size):
    objs, imgs, names = [], [], []
    for name, corners in sets:
        if len(corners) < 8:
            continue
        ids = sorted(corners)
        objs.append(np.array([object_point(i) for i in ids], np.float32))
        imgs.append(np.array([corners[i] for i in ids], np.float32).reshape(-1, 1, 2))
        names.append(name)
    rms, K, D, _, _, std, _, per_view = cv2.calibrateCameraExtended(
        objs, imgs, size, None, None, flags=0,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    s = std.ravel()
    r = {"rms_px": float(rms), "fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]),
         "cy": float(K[1, 2]), "std_fx_fy_cx_cy": [float(v) for v in s[:4]], "dist": [float(v) for v in D.ravel()[:5]],
         "views": names, "corners": int(sum(len(o) for o in objs)),
         "per_view_rms_px": [round(float(v), 4) for v in per_view.ravel()]}
    print(f"{label:34s} views {len(names):2d} corners {r['corners']:5d} rms {rms:.4f}  fx {r['fx']:.2f}±{s[0]:.2f} "
          f"fy {r['fy']:.2f}±{s[1]:.2f} cx {r['cx']:.2f}±{s[2]:.2f} cy {r['cy']:.2f}±{s[3]:.2f}")
    return r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("views_json", help="<out>.views.json of `armcal camera calibrate` on the photos")
    ap.add_argument("photos", nargs="?", default=os.environ.get(
        "ARMCAL_CHARUCO_PHOTOS", str(ROOT / "../shared/data/charuco-photos/images")))
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    board = cv2.aruco.CharucoBoard(SQUARES, SQUARE_M, MARKER_M,
                                   cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_1000))
    board.setLegacyPattern(False)
    report = json.loads(pathlib.Path(a.views_json).read_text())
    ours_by_name = {pathlib.Path(v["image"]).name: v for v in report["views"]}
    size = None
    theirs_all, ours_all, common_cv, common_ours, per_photo = [], [], [], [], []
    all_d = []
    for path in sorted(pathlib.Path(a.photos).glob("*.jpg")):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        size = (gray.shape[1], gray.shape[0])
        theirs = opencv_corners(board, gray)
        v = ours_by_name.get(path.name, {})
        ours = {int(i): tuple(p) for i, p in zip(v.get("corner_ids", []), v.get("corners_px", []))}
        common = sorted(set(theirs) & set(ours))
        d = np.array([[ours[i][0] - theirs[i][0], ours[i][1] - theirs[i][1]] for i in common]).reshape(-1, 2)
        dist = np.hypot(d[:, 0], d[:, 1])
        all_d.extend(dist.tolist())
        only_cv, only_ours = sorted(set(theirs) - set(ours)), sorted(set(ours) - set(theirs))
        entry = {"image": path.name, "opencv": len(theirs), "armcal": len(ours), "common": len(common),
                 "only_opencv": only_cv, "only_armcal": only_ours}
        if len(common):
            entry.update(mean_offset_px=[float(d[:, 0].mean()), float(d[:, 1].mean())],
                         mean_px=float(dist.mean()), max_px=float(dist.max()),
                         worst_id=int(common[int(dist.argmax())]))
        per_photo.append(entry)
        print(f"{path.name}: OpenCV {len(theirs):3d} armcal {len(ours):3d} common {len(common):3d}", end="")
        if len(common):
            print(f"  offset ({entry['mean_offset_px'][0]:+.3f}, {entry['mean_offset_px'][1]:+.3f}) mean "
                  f"{entry['mean_px']:.3f} max {entry['max_px']:.3f} px (id {entry['worst_id']})", end="")
        print(f"  only OpenCV {only_cv}  only armcal {only_ours}")
        theirs_all.append((path.name, theirs))
        ours_all.append((path.name, ours))
        common_cv.append((path.name, {i: theirs[i] for i in common}))
        common_ours.append((path.name, {i: ours[i] for i in common}))
    if all_d:
        print(f"all common corners: {len(all_d)}, mean {np.mean(all_d):.3f} px, "
              f"p95 {np.percentile(all_d, 95):.3f}, max {np.max(all_d):.3f}")
    print(f"cv2 {cv2.__version__}; armcal's own calibration: rms {report['rms_px']:.4f} fx/fy/cx/cy "
          f"{[round(x, 2) for x in report['fx_fy_cx_cy']]} over {report['views_used']} views")
    cal = {
        "opencv_corners": calibrate("(a) OpenCV's corners", theirs_all, size),
        "armcal_corners": calibrate("(b) armcal's corners", ours_all, size),
        "common_at_opencv": calibrate("(c) common ids, OpenCV positions", common_cv, size),
        "common_at_armcal": calibrate("(d) common ids, armcal positions", common_ours, size),
    }
    c = cal["common_at_opencv"]
    K = np.array([[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]])
    D = np.array(c["dist"])
    print("one pose per photo, common ids, intrinsics of (c): RMS at OpenCV's / armcal's positions, px")
    for (name, theirs), (_, ours), entry in zip(common_cv, common_ours, per_photo):
        if len(theirs) < 8:
            continue
        ids = sorted(theirs)
        obj = np.array([object_point(i) for i in ids], np.float64)
        fits = []
        for corners in (theirs, ours):
            img = np.array([corners[i] for i in ids], np.float64)
            _, rvec, tvec = cv2.solvePnP(obj, img, K, D)
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, D, rvec, tvec)
            proj, _ = cv2.projectPoints(obj, rvec, tvec, K, D)
            fits.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1)))))
        entry.update(pose_fit_rms_px={"opencv": fits[0], "armcal": fits[1]})
        print(f"  {name}: {fits[0]:.3f} / {fits[1]:.3f}")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(
            {"opencv_version": cv2.__version__, "photos": per_photo, "calibrations": cal}, indent=1) + "\n")


if __name__ == "__main__":
    main()

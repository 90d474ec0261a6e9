"""Corner bias of armcal's refiners and of OpenCV's CharucoDetector against known corners, on rendered
views of the shared photos' board (20x20, 4 mm, 3.2 mm, DICT_4X4_1000) turned about 45 degrees, ~100 px
squares, mild perspective, Gaussian blur, optionally an asymmetric point-spread tail, grey JPEG q90.

Usage:
  tools/.venv/bin/python tools/opencv/synthetic_corner_bias.py render OUT_DIR [--sigma 1.0] [--tail]
  armcal camera calibrate --board board.toml --out OUT_DIR/saddle.yaml OUT_DIR/syn*.jpg
  armcal camera calibrate --board board.toml --corner-refiner subpix --out OUT_DIR/subpix.yaml OUT_DIR/syn*.jpg
  tools/.venv/bin/python tools/opencv/synthetic_corner_bias.py compare OUT_DIR saddle.views.json subpix.views.json

Prints per view and refiner the mean distance to the true corners and the mean offset (px). The views are
homographies of the board, not of one camera, so the calibration itself means nothing here.
"""
import argparse
import json
import pathlib

import cv2
import numpy as np

N, S = 20, 400  # squares per side, board-image pixels per square


def board():
    b = cv2.aruco.CharucoBoard((N, N), 0.004, 0.0032, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_1000))
    b.setLegacyPattern(False)
    return b


def render(out, sigma, tail, views=5):
    out.mkdir(parents=True, exist_ok=True)
    img = board().generateImage((N * S, N * S), marginSize=0, borderBits=1)
    rng = np.random.default_rng(1)
    truth = {}
    for v in range(views):
        ang, scale = np.radians(45 + rng.uniform(-8, 8)), 4 * 100 / S * rng.uniform(0.95, 1.1)
        a = np.eye(3)
        a[:2, :2] = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) * scale
        a[:2, 2] = [4 * 640 + rng.uniform(-600, 600), 4 * 512 + rng.uniform(-400, 400)]
        t = np.eye(3)
        t[:2, 2] = [-N * S / 2, -N * S / 2]
        p = np.eye(3)
        p[2, :2] = rng.uniform(-1, 1, 2) * 2e-5
        h = a @ p @ t  # board-image pixels -> 4x supersampled frame
        hi = cv2.warpPerspective(img, h, (5120, 4096), flags=cv2.INTER_LINEAR, borderValue=255)
        lo = cv2.resize(hi, (1280, 1024), interpolation=cv2.INTER_AREA).astype(np.float32)
        lo = cv2.GaussianBlur(lo, (0, 0), sigma)
        if tail:  # 30 % of the light spread 3 px wide and 5.7 px off the core, one direction
            k = np.zeros((25, 25), np.float32)
            k[12, 12] = 1.0
            k = cv2.warpAffine(cv2.GaussianBlur(k, (0, 0), 3.0), np.float32([[1, 0, 4], [0, 1, -4]]), (25, 25))
            lo = 0.7 * lo + 0.3 * cv2.filter2D(lo, -1, k / k.sum())
        lo = np.clip(lo * 0.7 + 40 + rng.normal(0, 1.5, lo.shape), 0, 255).astype(np.uint8)
        name = f"syn{v}.jpg"
        cv2.imwrite(str(out / name), lo, [cv2.IMWRITE_JPEG_QUALITY, 90])
        corners = {}
        for i in range((N - 1) ** 2):
            q = h @ np.array([(i % (N - 1) + 1) * S - 0.5, (i // (N - 1) + 1) * S - 0.5, 1.0])
            q = (q[:2] / q[2] - 1.5) / 4  # supersampled to frame pixels (centres at integers)
            if 5 < q[0] < 1275 and 5 < q[1] < 1019:
                corners[i] = q.tolist()
        truth[name] = corners
    (out / "truth.json").write_text(json.dumps({"sigma_px": sigma, "tail": tail, "corners": truth}) + "\n")


def compare(out, views_files):
    truth = json.loads((out / "truth.json").read_text())["corners"]
    sides = {}
    for f in views_files:
        views = json.loads((out / f).read_text())["views"]
        sides[f] = {pathlib.Path(v["image"]).name: dict(zip(v["corner_ids"], v["corners_px"])) for v in views}
    detector = cv2.aruco.CharucoDetector(board())
    total = {}
    for name in sorted(truth):
        t = {int(k): np.array(v) for k, v in truth[name].items()}
        corners, ids, _, _ = detector.detectBoard(cv2.imread(str(out / name), cv2.IMREAD_GRAYSCALE))
        found = dict(sides, OpenCV={name: {} if ids is None else dict(zip(ids.ravel().tolist(), corners.reshape(-1, 2)))})
        line = name
        for label, side in found.items():
            c = side.get(name, {})
            d = np.array([np.array(c[i]) - t[int(i)] for i in c if int(i) in t]).reshape(-1, 2)
            dist = np.hypot(d[:, 0], d[:, 1])
            total.setdefault(label, []).extend(dist.tolist())
            if len(d):
                line += f"  {label}: {len(d)} mean {dist.mean():.3f} offset ({d[:, 0].mean():+.3f}, {d[:, 1].mean():+.3f})"
        print(line)
    print("mean distance to the true corners, px:", {k: round(float(np.mean(v)), 3) for k, v in total.items() if v})


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render")
    r.add_argument("out")
    r.add_argument("--sigma", type=float, default=1.0, help="Gaussian blur, frame pixels")
    r.add_argument("--tail", action="store_true", help="add an asymmetric point-spread tail")
    c = sub.add_parser("compare")
    c.add_argument("out")
    c.add_argument("views", nargs="+", help="views JSON files of `armcal camera calibrate`, in OUT")
    a = ap.parse_args()
    if a.cmd == "render":
        render(pathlib.Path(a.out), a.sigma, a.tail)
    else:
        compare(pathlib.Path(a.out), a.views)


if __name__ == "__main__":
    main()

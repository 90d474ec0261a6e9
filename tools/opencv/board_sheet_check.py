"""Independent check of the printable board sheet: `armcal board --paper a4|letter` rasterised at 200 dpi
(cairosvg) and read by OpenCV's CharucoDetector, as a printer and a camera would see it.

For each paper: the page size in pixels, ChArUco corners and markers found of those on the board (and
whether every id sits where the board says), the scale (least-squares fit of corner pixels against the
board's millimetres) against 200 dpi, and the smallest distance of any ink, and of the red base axes, to
the page edge. Writes the checked SVGs and board_sheet.json to crates/armcal-vision/tests/fixtures/opencv/;
armcal-vision's test asserts the figures and that the library still draws those very SVGs.

Usage: bash tools/opencv/setup.sh
       cargo build -p armcal-cli && tools/.venv/bin/python tools/opencv/board_sheet_check.py [path/to/armcal]
"""

import io
import json
import pathlib
import subprocess
import sys
import tempfile
import tomllib

import cairosvg
import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "crates/armcal-vision/tests/fixtures/opencv"
ARMCAL = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "target/debug/armcal"
DPI = 200.0
PX_PER_MM = DPI / 25.4


def check(paper: str, tmp: pathlib.Path) -> dict:
    svg_path = tmp / f"board_{paper}.svg"
    subprocess.run([str(ARMCAL), "board", "--paper", paper, "--out", str(svg_path)], check=True,
                   capture_output=True)
    spec = tomllib.loads(svg_path.with_suffix(".toml").read_text())
    svg = svg_path.read_text()
    (OUT / f"board_sheet_{paper}.svg").write_text(svg)
    png = cairosvg.svg2png(bytestring=svg.encode(), dpi=DPI)
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    h_px, w_px = gray.shape

    sx, sy = spec["squares_x"], spec["squares_y"]
    square_mm = spec["square_length_m"] * 1e3
    board = cv2.aruco.CharucoBoard((sx, sy), spec["square_length_m"], spec["marker_length_m"],
                                   cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec["dictionary"])))
    board.setLegacyPattern(bool(spec.get("legacy", False)))
    detector = cv2.aruco.CharucoDetector(board)
    corners, ids, marker_corners, marker_ids = detector.detectBoard(gray)
    n_corners = 0 if ids is None else len(ids)
    n_markers = 0 if marker_ids is None else len(marker_ids)
    expected_corners = (sx - 1) * (sy - 1)
    expected_markers = len(board.getIds())

    # Scale: corner pixels against the board's millimetres, px = a·mm + b per axis.
    obj_mm = board.getChessboardCorners()[ids.ravel()][:, :2] * 1e3
    px = corners.reshape(-1, 2)
    fit = {}
    for axis, name in [(0, "x"), (1, "y")]:
        a, b = np.polyfit(obj_mm[:, axis], px[:, axis], 1)
        fit[name] = (a, b)
    resid = np.hypot(px[:, 0] - (fit["x"][0] * obj_mm[:, 0] + fit["x"][1]),
                     px[:, 1] - (fit["y"][0] * obj_mm[:, 1] + fit["y"][1]))
    # The ids sit where the board says: corner id k at its column/row of the inner grid, in order.
    order_ok = bool(np.all(np.diff(px[np.argsort(ids.ravel())][:, 0].reshape(sy - 1, sx - 1), axis=1) > 0)
                    and np.all(np.diff(px[np.argsort(ids.ravel())][:, 1].reshape(sy - 1, sx - 1), axis=0) > 0))

    ink = gray < 250
    ys, xs = np.nonzero(ink)
    red = (bgr[..., 2] > 150) & (bgr[..., 1] < 120) & (bgr[..., 0] < 120)
    ry, rx = np.nonzero(red)

    def margin_mm(xs, ys):
        return round(float(min(xs.min(), ys.min(), w_px - 1 - xs.max(), h_px - 1 - ys.max())) / PX_PER_MM, 2)

    return {
        "paper": paper,
        "page_px": [w_px, h_px],
        "page_mm": [round(w_px / PX_PER_MM, 1), round(h_px / PX_PER_MM, 1)],
        "corners_found": n_corners,
        "corners_expected": expected_corners,
        "corner_ids": sorted(int(i) for i in ids.ravel()),
        "corner_ids_in_board_order": order_ok,
        "markers_found": n_markers,
        "markers_expected": expected_markers,
        "marker_ids_right": sorted(int(i) for i in marker_ids.ravel()) == sorted(int(i) for i in board.getIds()),
        "scale_error_pct": {k: round(100.0 * (fit[k][0] / PX_PER_MM - 1.0), 4) for k in ("x", "y")},
        "square_mm_measured": {k: round(square_mm * fit[k][0] / PX_PER_MM, 4) for k in ("x", "y")},
        "fit_rms_px": round(float(np.sqrt(np.mean(resid ** 2))), 4),
        "ink_margin_mm": margin_mm(xs, ys),
        "red_axes_margin_mm": margin_mm(rx, ry),
    }


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as t:
        results = [check(p, pathlib.Path(t)) for p in ("a4", "letter")]
    report = {
        "made_with": {"cv2": cv2.__version__, "cairosvg": cairosvg.__version__, "dpi": DPI},
        "sheets": results,
    }
    (OUT / "board_sheet.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()

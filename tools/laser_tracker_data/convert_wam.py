"""Converts the Barrett WAM laser-tracker files of pauljac7700/serial_robots_datasets (MIT) to armcal's
dataset layout, as the UR5 files in data/ur5-laser-tracker were converted.

Input: the authors' CSV (step_order, x_t,y_t,z_t [mm], x_dif,y_dif,z_dif [mm], joint_1..joint_7 [deg]).
Output: q1..q7 (rad, commanded), x,y,z = target + dif (m, measured), x_nominal,y_nominal,z_nominal = target (m),
dir1..dir7 (the sign of each joint's move from the previous pose in step order, 0 for the first pose: the
approach direction when the arm moved straight from pose to pose), step_order.

Usage: python3 convert_wam.py AUTHORS_GRID.csv AUTHORS_RANDOM.csv OUT_DIR   (standard library only)
"""

import csv
import math
import sys


def convert(src, dst):
    with open(src, newline="") as f:
        rows = list(csv.DictReader(f))
    rows.sort(key=lambda r: int(r["step_order"]))
    head = [f"q{i}" for i in range(1, 8)] + ["x", "y", "z", "x_nominal", "y_nominal", "z_nominal"]
    head += [f"dir{i}" for i in range(1, 8)] + ["step_order"]
    prev = None
    with open(dst, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        for r in rows:
            q = [math.radians(float(r[f"joint_{i}"])) for i in range(1, 8)]
            target = [float(r[k]) / 1000.0 for k in ("x_t", "y_t", "z_t")]
            dif = [float(r[k]) / 1000.0 for k in ("x_dif", "y_dif", "z_dif")]
            measured = [t + d for t, d in zip(target, dif)]
            dirs = [0] * 7 if prev is None else [(a > b) - (a < b) for a, b in zip(q, prev)]
            prev = q
            w.writerow([repr(v) for v in q + measured + target] + dirs + [r["step_order"]])
    return len(rows)


if __name__ == "__main__":
    grid, random_, out = sys.argv[1:4]
    print("grid", convert(grid, f"{out}/wam_grid.csv"))
    print("random", convert(random_, f"{out}/wam_random.csv"))

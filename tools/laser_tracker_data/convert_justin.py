"""Converts DLR's Agile Justin calibration measurements (repository dlr-alr/dlr-elastic-calibration, file
dataset/measurements.csv; no licence is stated there, so the data is not committed) to armcal's dataset layout.

Input rows: index, the 19 commanded joints (rad; torso 3 — the coupled fourth torso joint is -(q2+q3) and not
listed —, right arm 7, left arm 7, head 2) and the two hand markers measured by Vicon (m, camera frame), first the
right hand's, then the left hand's.
Output: q1..q19, x,y,z (right-hand marker: the main tool), x_left,y_left,z_left (left-hand marker: branch "left").

Usage: python3 convert_justin.py measurements.csv OUT.csv   (standard library only)
"""

import csv
import sys


def numbers(text):
    return [float(t) for t in text.replace("[", " ").replace("]", " ").split()]


def main(src, dst):
    with open(src, newline="") as f:
        rows = list(csv.reader(f))
    head = [f"q{i}" for i in range(1, 20)] + ["x", "y", "z", "x_left", "y_left", "z_left"]
    n = 0
    with open(dst, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        for r in rows[1:]:
            q = numbers(r[1])
            m = numbers(r[2])
            assert len(q) == 19 and len(m) == 6, r[0]
            w.writerow([repr(v) for v in q + m])
            n += 1
    print(n, "rows")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

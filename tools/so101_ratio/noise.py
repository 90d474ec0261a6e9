"""Measurement noise of a simulated capture session against its truth.

  noise.py <armcal> <session> <eye_x,eye_y,eye_z (m)> [counts_per_turn]

Prints, in mm: the mean distance of each measured position to the truth's tool position at the joints
read back, its RMS components along and across the camera's view ray, the RMS of the same distance
that the encoder rounding alone gives (the truth at the read joints vs at the read joints moved by a
uniform ±half count), the mean camera distance and the mean reach (distance of the tool from the base
origin), the length of the mean error vector, the angle (deg) of the rigid motion that best maps the
truth onto the measurements, the mean displacement that motion gives the measured points, and the mean
distance left after it.
"""
import csv
import math
import random
import subprocess
import sys
import tempfile


def read(p):
    with open(p, newline="") as f:
        return list(csv.DictReader(f))


def main(armcal, session, eye, counts=4096):
    eye = [float(v) for v in eye.split(",")]
    rows = read(f"{session}/measurements.csv")
    qs = [k for k in rows[0] if k.startswith("q") and k[1:].isdigit()]
    half = math.pi / float(counts)
    rng = random.Random(1)
    with tempfile.TemporaryDirectory() as d:
        with open(f"{d}/q.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(qs)
            for r in rows:
                w.writerow([r[k] for k in qs])
            for r in rows:
                w.writerow([float(r[k]) + rng.uniform(-half, half) for k in qs])
        subprocess.run([armcal, "predict", "--model", f"{session}/truth.toml", "--joints", f"{d}/q.csv",
                        "--out", f"{d}/p.csv"], check=True, capture_output=True)
        pred = read(f"{d}/p.csv")
    n = len(rows)
    dist, along, across, quant, cam, reach = [], [], [], [], [], []
    for i, r in enumerate(rows):
        m = [float(r[k]) for k in "xyz"]
        t = [float(pred[i][k]) for k in "xyz"]
        tq = [float(pred[n + i][k]) for k in "xyz"]
        e = [a - b for a, b in zip(m, t)]
        ray = [a - b for a, b in zip(t, eye)]
        rl = math.hypot(*ray)
        u = [v / rl for v in ray]
        al = sum(a * b for a, b in zip(e, u))
        dist.append(math.hypot(*e))
        along.append(al)
        across.append(math.sqrt(max(sum(v * v for v in e) - al * al, 0.0)))
        quant.append(math.dist(t, tq))
        cam.append(rl)
        reach.append(math.hypot(*t))
    meas = [[float(r[k]) for k in "xyz"] for r in rows]
    true = [[float(p[k]) for k in "xyz"] for p in pred[:n]]
    angle, _, fitted = rigid_fit(true, meas)
    bias = [sum(m[i] - t[i] for m, t in zip(meas, true)) / n for i in range(3)]
    rigid = [math.dist(f, t) for f, t in zip(fitted, true)]
    after = [math.dist(f, m) for f, m in zip(fitted, meas)]
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v))
    mean = lambda v: sum(v) / len(v)
    print(f"{1e3 * mean(dist):.3f} {1e3 * rms(along):.3f} {1e3 * rms(across):.3f} {1e3 * rms(quant):.3f} "
          f"{mean(cam):.3f} {mean(reach):.3f} {1e3 * math.hypot(*bias):.3f} {math.degrees(angle):.4f} "
          f"{1e3 * mean(rigid):.3f} {1e3 * mean(after):.3f}")


def rigid_fit(src, dst):
    """Best rotation + translation mapping src onto dst (Horn's quaternion method); returns the rotation
    angle (rad), the translation and the fitted src points."""
    n = len(src)
    cs = [sum(p[i] for p in src) / n for i in range(3)]
    cd = [sum(p[i] for p in dst) / n for i in range(3)]
    s = [[0.0] * 3 for _ in range(3)]
    for a, b in zip(src, dst):
        for i in range(3):
            for j in range(3):
                s[i][j] += (a[i] - cs[i]) * (b[j] - cd[j])
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = s
    nm = [[xx + yy + zz, yz - zy, zx - xz, xy - yx],
          [yz - zy, xx - yy - zz, xy + yx, zx + xz],
          [zx - xz, xy + yx, -xx + yy - zz, yz + zy],
          [xy - yx, zx + xz, yz + zy, -xx - yy + zz]]
    shift = sum(abs(v) for row in nm for v in row) + 1.0
    v = [1.0, 0.0, 0.0, 0.0]
    for _ in range(2000):
        w = [sum((nm[i][j] + (shift if i == j else 0.0)) * v[j] for j in range(4)) for i in range(4)]
        l = math.sqrt(sum(x * x for x in w))
        v = [x / l for x in w]
    q0, q1, q2, q3 = v
    r = [[q0*q0+q1*q1-q2*q2-q3*q3, 2*(q1*q2-q0*q3), 2*(q1*q3+q0*q2)],
         [2*(q1*q2+q0*q3), q0*q0-q1*q1+q2*q2-q3*q3, 2*(q2*q3-q0*q1)],
         [2*(q1*q3-q0*q2), 2*(q2*q3+q0*q1), q0*q0-q1*q1-q2*q2+q3*q3]]
    t = [cd[i] - sum(r[i][j] * cs[j] for j in range(3)) for i in range(3)]
    fitted = [[sum(r[i][j] * p[j] for j in range(3)) + t[i] for i in range(3)] for p in src]
    return 2 * math.acos(min(1.0, abs(q0))), t, fitted


if __name__ == "__main__":
    main(*sys.argv[1:])

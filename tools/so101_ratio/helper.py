"""Helpers of run.sh (standard library only).

  helper.py joints <model.toml> <n> <seed> <out.csv>   uniform joint states within the model's limits
  helper.py strip <in.csv> <out.csv>                   keep only q1..qN (drop positions, covariances, dirs)
  helper.py dist <a.csv> <b.csv>                       mean and max distance (mm) of x,y,z row by row
"""
import csv
import math
import random
import sys
import tomllib


def limits(path):
    with open(path, "rb") as f:
        model = tomllib.load(f)
    out = []
    for row in model["rows"]:
        j = row.get("joint")
        if not j:
            continue
        if "min_deg" in j:
            lo = math.radians(j["min_deg"])
        else:
            lo = j["min_rad"]
        if "max_deg" in j:
            hi = math.radians(j["max_deg"])
        else:
            hi = j["max_rad"]
        out.append((lo, hi))
    return out


def joints(model, n, seed, out):
    lim = limits(model)
    rng = random.Random(int(seed))
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"q{i + 1}" for i in range(len(lim))])
        for _ in range(int(n)):
            w.writerow([repr(rng.uniform(lo, hi)) for lo, hi in lim])


def strip(inp, out):
    with open(inp, newline="") as f:
        rows = list(csv.DictReader(f))
    qs = [k for k in rows[0] if k.startswith("q") and k[1:].isdigit()]
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(qs)
        for r in rows:
            w.writerow([r[k] for k in qs])


def dist(a, b):
    def read(p):
        with open(p, newline="") as f:
            return [(float(r["x"]), float(r["y"]), float(r["z"])) for r in csv.DictReader(f)]

    pa, pb = read(a), read(b)
    assert len(pa) == len(pb), (len(pa), len(pb))
    d = [1000.0 * math.dist(u, v) for u, v in zip(pa, pb)]
    print(f"{sum(d) / len(d):.4f} {max(d):.4f}")


if __name__ == "__main__":
    cmd, args = sys.argv[1], sys.argv[2:]
    {"joints": joints, "strip": strip, "dist": dist}[cmd](*args)

#!/usr/bin/env python3
"""Write crates/armcal-kinematics/tests/fixtures/rtb_fk.json: forward-kinematics
oracle fixtures computed with the Robotics Toolbox for Python (RTB).

Every pose/tip comes from RTB's ``DHRobot.fkine`` (with ``robot.tool`` for the
tool point).  The script then re-computes everything with a tiny numpy FK of its
own (written from the DH definitions, not from RTB) and asserts agreement to
1e-12, so a wrong mapping onto RTB's link classes (e.g. offset semantics of
PrismaticDH) cannot slip into the fixture.

Semantics of a row (lengths m, angles rad):
  standard: A = Tz(d + q_if_prismatic) Rz(theta + q_if_revolute) Tx(a) Rx(alpha)
  modified: A = Rx(alpha) Tx(a) Rz(theta + q_if_revolute) Tz(d + q_if_prismatic)
A "fixed" row has no joint variable (emulated in RTB by a revolute link whose q
is always 0, offset = theta) and is not listed in "q".

Deterministic: fixed seed, fixed order of random draws.
Usage: tools/.venv/bin/python tools/oracle/make_fk_fixtures.py
"""

from __future__ import annotations

import json
import math
import os
from importlib.metadata import version
from pathlib import Path

import numpy as np
import roboticstoolbox as rtb
from spatialmath import SE3

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "crates/armcal-kinematics/tests/fixtures/rtb_fk.json"
UR5_JSON = Path(os.environ.get("UR5_JSON", ROOT.parent / "shared/data/ur5-laser-tracker/ur5.json"))
SEED = 20261213
TOL = 1e-12
RTB_VERSION = version("roboticstoolbox-python")


# --------------------------------------------------------------------------
# RTB side
# --------------------------------------------------------------------------
def rtb_link(row: dict, convention: str):
    a, d, alpha, theta = row["a_m"], row["d_m"], row["alpha_rad"], row["theta_rad"]
    kind = row["joint"]
    if convention == "standard":
        if kind in ("revolute", "fixed"):
            return rtb.RevoluteDH(a=a, d=d, alpha=alpha, offset=theta)
        return rtb.PrismaticDH(theta=theta, a=a, alpha=alpha, offset=d, qlim=[-1.0, 1.0])
    if convention == "modified":
        if kind in ("revolute", "fixed"):
            return rtb.RevoluteMDH(a=a, d=d, alpha=alpha, offset=theta)
        return rtb.PrismaticMDH(theta=theta, a=a, alpha=alpha, offset=d, qlim=[-1.0, 1.0])
    raise ValueError(convention)


def rtb_robot(rows, convention, tool=None):
    robot = rtb.DHRobot([rtb_link(r, convention) for r in rows], name="oracle")
    if tool is not None:
        robot.tool = SE3(*tool)
    return robot


def full_q(rows, q):
    """Joint vector for RTB: one entry per row, 0 for fixed rows."""
    it = iter(q)
    out = [0.0 if r["joint"] == "fixed" else next(it) for r in rows]
    assert next(it, None) is None
    return np.array(out, dtype=float)


def rtb_eval(rows, convention, tool, qs):
    bare = rtb_robot(rows, convention)
    tooled = rtb_robot(rows, convention, tool)
    poses, tips = [], []
    for q in qs:
        qf = full_q(rows, q)
        T = np.asarray(bare.fkine(qf).A, dtype=float)
        Tt = np.asarray(tooled.fkine(qf).A, dtype=float)
        poses.append(T)
        tips.append(Tt[:3, 3].copy())
    return poses, tips


# --------------------------------------------------------------------------
# Independent numpy FK (the check)
# --------------------------------------------------------------------------
def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], float)


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], float)


def _tx(x):
    T = np.eye(4)
    T[0, 3] = x
    return T


def _tz(z):
    T = np.eye(4)
    T[2, 3] = z
    return T


def my_fk(rows, convention, q):
    T = np.eye(4)
    it = iter(q)
    for r in rows:
        theta, d = r["theta_rad"], r["d_m"]
        if r["joint"] == "revolute":
            theta += next(it)
        elif r["joint"] == "prismatic":
            d += next(it)
        if convention == "standard":
            A = _tz(d) @ _rz(theta) @ _tx(r["a_m"]) @ _rx(r["alpha_rad"])
        else:
            A = _rx(r["alpha_rad"]) @ _tx(r["a_m"]) @ _rz(theta) @ _tz(d)
        T = T @ A
    assert next(it, None) is None
    return T


# --------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------
def row(a, d, alpha, theta, joint):
    return {"a_m": float(a), "d_m": float(d), "alpha_rad": float(alpha),
            "theta_rad": float(theta), "joint": joint}


def manus_case(rng):
    r = math.radians
    mm = 1e-3
    rows = [
        row(0 * mm, 100 * mm, r(90), 0.0, "revolute"),
        row(108 * mm, 0 * mm, r(0), 0.0, "revolute"),
        row(112 * mm, 0 * mm, r(0), 0.0, "revolute"),
        row(20 * mm, 0 * mm, r(0), 0.0, "revolute"),
        row(0 * mm, 0 * mm, r(90), r(90), "fixed"),
        row(0 * mm, 80 * mm, r(0), 0.0, "revolute"),
    ]
    lim = np.radians([[-180, 180], [0, 180], [-110, 110], [-180, 180], [-90, 90]])
    qs = [[0.0] * 5, [r(v) for v in (0, 150, -90, -70, 0)]]
    for _ in range(50):
        qs.append([float(rng.uniform(lo, hi)) for lo, hi in lim])
    return {"name": "manus", "convention": "standard", "rows": rows,
            "tool_m": [0.0, 0.0, 0.0], "qs": qs}


def ur5_case(rng):
    spec = json.loads(UR5_JSON.read_text())
    assert spec["convention"].startswith("standard DH")
    rows = [row(p["a"], p["d"], p["alpha"], p["theta_offset"], "revolute")
            for p in spec["nominal_dh"]]
    tool = [float(v) for v in spec["tool_point_in_flange_m"]]
    qs = [[float(v) for v in rng.uniform(-math.pi, math.pi, len(rows))] for _ in range(50)]
    return {"name": "ur5", "convention": "standard", "rows": rows, "tool_m": tool, "qs": qs}


def random_case(rng, convention, k):
    n = int(rng.integers(3, 8))  # 3..7 rows
    while True:
        kinds = [str(rng.choice(["revolute", "revolute", "prismatic", "fixed"])) for _ in range(n)]
        if any(kd != "fixed" for kd in kinds):
            break
    rows = []
    for kd in kinds:
        a, d = rng.uniform(-0.5, 0.5, 2)
        alpha, theta = rng.uniform(-math.pi, math.pi, 2)
        rows.append(row(a, d, alpha, theta, kd))
    tool = [float(v) for v in rng.uniform(-0.1, 0.1, 3)]
    qs = []
    for _ in range(20):
        q = []
        for kd in kinds:
            if kd == "revolute":
                q.append(float(rng.uniform(-math.pi, math.pi)))
            elif kd == "prismatic":
                q.append(float(rng.uniform(-0.3, 0.3)))
        qs.append(q)
    tag = "std" if convention == "standard" else "mdh"
    return {"name": f"random_{tag}_{k:02d}", "convention": convention, "rows": rows,
            "tool_m": tool, "qs": qs}


# --------------------------------------------------------------------------
def build():
    rng = np.random.default_rng(SEED)
    specs = [manus_case(rng), ur5_case(rng)]
    specs += [random_case(rng, "standard", k) for k in range(20)]
    specs += [random_case(rng, "modified", k) for k in range(20)]

    cases, worst = [], 0.0
    for s in specs:
        poses, tips = rtb_eval(s["rows"], s["convention"], s["tool_m"], s["qs"])
        tool_h = np.array(s["tool_m"] + [1.0])
        for q, T, tip in zip(s["qs"], poses, tips):
            M = my_fk(s["rows"], s["convention"], q)
            err = max(np.abs(M - T).max(), np.abs((M @ tool_h)[:3] - tip).max(),
                      np.abs((T @ tool_h)[:3] - tip).max())
            worst = max(worst, err)
            assert err <= TOL, f"{s['name']} q={q}: RTB vs numpy FK differ by {err:.3e}"
        cases.append({
            "name": s["name"], "convention": s["convention"], "rows": s["rows"],
            "tool_m": s["tool_m"], "q": s["qs"],
            "tip_m": [[float(v) for v in t] for t in tips],
            "pose": [[float(v) for v in T.reshape(-1)] for T in poses],
        })
    return cases, worst


def dump(cases) -> str:
    """JSON with one number array per line (readable diffs); floats via repr."""
    j = json.dumps
    out = ["{", f' "generator": {j(f"roboticstoolbox-python {RTB_VERSION}, tools/oracle/make_fk_fixtures.py")},',
           ' "cases": [']
    for ci, c in enumerate(cases):
        out.append("  {")
        out.append(f'   "name": {j(c["name"])}, "convention": {j(c["convention"])},')
        out.append('   "rows": [')
        out.append(",\n".join("    " + j(r) for r in c["rows"]))
        out.append("   ],")
        out.append(f'   "tool_m": {j(c["tool_m"])},')
        for key in ("q", "tip_m", "pose"):
            out.append(f'   "{key}": [')
            out.append(",\n".join("    " + j(v) for v in c[key]))
            out.append("   ]" + ("," if key != "pose" else ""))
        out.append("  }" + ("," if ci + 1 < len(cases) else ""))
    out.append(" ]")
    out.append("}")
    return "\n".join(out) + "\n"


def main():
    cases, worst = build()
    text = dump(cases)
    assert json.loads(text)["cases"][0]["pose"] == cases[0]["pose"]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    manus = cases[0]
    for i, label in ((0, "q = 0"), (1, "q = (0, 150, -90, -70, 0) deg")):
        tip_mm = [1e3 * v for v in manus["tip_m"][i]]
        print(f"manus {label}: tip = ({tip_mm[0]:.2f}, {tip_mm[1]:.2f}, {tip_mm[2]:.2f}) mm")
    n = sum(len(c["q"]) for c in cases)
    print(f"{len(cases)} cases, {n} poses, max |RTB - numpy FK| = {worst:.2e}, "
          f"{len(text.encode())} bytes -> {OUT.relative_to(ROOT)}")
    print(f"generator: roboticstoolbox-python {RTB_VERSION}")


if __name__ == "__main__":
    main()

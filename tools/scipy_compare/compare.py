#!/usr/bin/env python3
"""armcal vs SciPy least_squares on the same calibration problem, side by side in one run.

Reads the problem written by `cargo run --release -p armcal-calib --example scipy_problem`, re-implements
the same kinematic chain (elementary motions, value = p[param] + p[gain]*q[joint]) in numpy, solves with
scipy.optimize.least_squares from the same start, same free parameters, same loss, and prints accuracy
(mean distance to the noise-free truth on the test set) and speed of both.
"""
import json
import sys
import time

import numpy as np
from scipy.optimize import least_squares


def rot(axis, c, s):
    n = len(c)
    R = np.zeros((n, 3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = {"x": 0, "y": 1, "z": 2}[axis]
    R[:, k, k] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, j, i] = s
    R[:, i, j] = -s
    return R


def fk(params, motions, Q):
    n = Q.shape[0]
    R = np.tile(np.eye(3), (n, 1, 1))
    o = np.zeros((n, 3))
    for m in motions:
        v = np.full(n, params[m["param"]])
        if m["joint"] is not None:
            v = v + params[m["gain_param"]] * Q[:, m["joint"]]
        kind, axis = m["kind"][0], m["kind"][1]
        k = {"x": 0, "y": 1, "z": 2}[axis]
        if kind == "t":
            o = o + R[:, :, k] * v[:, None]
        else:
            R = R @ rot(axis, np.cos(v), np.sin(v))
    return o


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "problem.json"
    doc = json.load(open(path))
    motions = doc["motions"]
    p0 = np.array(doc["params_start"], dtype=float)
    free = np.array(doc["free"], dtype=int)
    sigma = doc["sigma_m"]
    Q = np.array([m["q"] for m in doc["train"]])
    P = np.array([m["p"] for m in doc["train"]])
    Qt = np.array([m["q"] for m in doc["test_truth"]])
    Pt = np.array([m["p"] for m in doc["test_truth"]])
    huber = doc["loss"] == "huber"

    def full(x):
        p = p0.copy()
        p[free] = x
        return p

    def residuals(x):
        e = (fk(full(x), motions, Q) - P) / sigma
        if huber:
            # one residual per measurement, its whitened norm, so that Huber acts on the 3-D norm as in armcal
            return np.linalg.norm(e, axis=1)
        return e.ravel()

    kwargs = dict(method="trf", x_scale="jac", ftol=1e-10, xtol=1e-10, gtol=1e-12)
    if huber:
        kwargs.update(loss="huber", f_scale=doc["huber_k_whitened"])
    else:
        kwargs.update(method="lm")
        kwargs.pop("x_scale")
        kwargs["x_scale"] = "jac"
    repeats = 3
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = least_squares(residuals, p0[free], **kwargs)
        times.append(time.perf_counter() - t0)
    t_scipy = sorted(times)[len(times) // 2]
    err_scipy = np.linalg.norm(fk(full(res.x), motions, Qt) - Pt, axis=1).mean() * 1000.0
    a = doc["armcal"]
    pa = np.array(a["params"])
    err_armcal = np.linalg.norm(fk(pa, motions, Qt) - Pt, axis=1).mean() * 1000.0
    print(f"problem: {len(Q)} measurements, {len(free)} free parameters, loss {doc['loss']}")
    print(f"{'':10} {'solve time':>14} {'test vs truth (mean)':>22} {'evaluations/iterations':>24}")
    print(f"{'armcal':10} {a['median_solve_s']*1e3:11.3f} ms {err_armcal:19.4f} mm {a['iterations']:>24}")
    print(f"{'scipy':10} {t_scipy*1e3:11.3f} ms {err_scipy:19.4f} mm {res.nfev:>24}")
    print(f"armcal is {t_scipy / a['median_solve_s']:.1f}x faster; accuracy difference {err_armcal - err_scipy:+.4f} mm "
          f"(armcal's own FK check: {a['test_vs_truth_mean_mm']:.4f} mm)")


if __name__ == "__main__":
    main()

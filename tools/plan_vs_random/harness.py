"""Planned vs random poses against the truth, with an independent simulation (numpy).

  harness.py [--armcal PATH] [--out DIR] [--seeds 1,2,3] [--poses 30,60,120] [--big 500]
             [--cov camera|none] [--plan-args "..."] [--tag NAME]

For each seed s: a Manus arm with random DH errors (the truth, this file's own forward kinematics),
the planner's poses (`armcal plan --model manus --max-poses N --no-early-stop --seed s`), N poses drawn
uniformly from the planner's own candidate pool (`--candidates-out`, same seed, same checks), and
`--big` random poses; noisy measurements of each (servo noise 0.25 deg sigma per joint, camera noise
0.6 mm sigma across and 2 mm along the ray from the Manus bench's camera); `armcal calibrate --terms
geometry` on each; the calibrated model's tool positions (`armcal predict`) against the truth's at the
evaluation states. See README.md for the definitions.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tomllib

import numpy as np

# The Manus bench's camera (crates/armcal-sim/src/bench/builtins.rs, `manus()`: eye), metres.
CAMERA_M = np.array([0.15, -0.55, 0.45])
SIGMA_Q_RAD = math.radians(0.25)
SIGMA_ACROSS_M = 0.6e-3
SIGMA_ALONG_M = 2.0e-3
# Random DH errors of the truth (sigma): lengths, angles, tool point.
ERR_LENGTH_M = 2.0e-3
ERR_ANGLE_RAD = math.radians(1.0)
ERR_TOOL_M = 3.0e-3
# Rows whose alpha is within this of 0 or 180 deg get a Hayati beta (as armcal's calibration does).
HAYATI_MAX_ANGLE_DEG = 10.0
EVAL_SEED_OFFSET = 100000
BIG_SEED_OFFSET = 200000


# ---------------------------------------------------------------- model: armcal TOML -> numpy
def _val(tab, key, unit):
    """Value of `key` in SI from `<key>_mm|_m` or `<key>_deg|_rad` (0 if absent)."""
    if unit == "len":
        if key + "_mm" in tab:
            return tab[key + "_mm"] / 1000.0
        return tab.get(key + "_m", 0.0)
    if key + "_deg" in tab:
        return math.radians(tab[key + "_deg"])
    return tab.get(key + "_rad", 0.0)


def read_model(path):
    with open(path, "rb") as f:
        m = tomllib.load(f)
    rows = []
    for r in m["rows"]:
        if r.get("type", "dh") != "dh":
            sys.exit(f"{path}: only standard DH rows are supported, got {r.get('type')}")
        j = r.get("joint")
        if j is not None and j.get("kind", "revolute") != "revolute":
            sys.exit(f"{path}: only revolute joints are supported")
        lim = None
        if j is not None:
            lo = math.radians(j["min_deg"]) if "min_deg" in j else j["min_rad"]
            hi = math.radians(j["max_deg"]) if "max_deg" in j else j["max_rad"]
            lim = (lo, hi)
        rows.append({
            "a": _val(r, "a", "len"), "d": _val(r, "d", "len"),
            "alpha": _val(r, "alpha", "ang"), "theta": _val(r, "theta", "ang"),
            "beta": _val(r, "beta", "ang"), "joint": j is not None,
            "gain": (j or {}).get("gain", 1.0), "limits": lim,
        })
    b = m.get("base", {})
    base = [_val(b, k, "len") for k in ("x", "y", "z")] + [_val(b, k, "ang") for k in ("roll", "pitch", "yaw")]
    t = m.get("tool", {})
    tool = [_val(t, k, "len") for k in ("x", "y", "z")]
    return {"rows": rows, "base": np.array(base), "tool": np.array(tool)}


# ---------------------------------------------------------------- forward kinematics (own)
def _rz(t):
    c, s = np.cos(t), np.sin(t)
    m = np.zeros(t.shape + (4, 4))
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1] = c, -s, s, c
    m[..., 2, 2] = m[..., 3, 3] = 1.0
    return m


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    m = np.zeros(t.shape + (4, 4))
    m[..., 1, 1], m[..., 1, 2], m[..., 2, 1], m[..., 2, 2] = c, -s, s, c
    m[..., 0, 0] = m[..., 3, 3] = 1.0
    return m


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    m = np.zeros(t.shape + (4, 4))
    m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2] = c, s, -s, c
    m[..., 1, 1] = m[..., 3, 3] = 1.0
    return m


def _trans(x, y, z, shape):
    m = np.broadcast_to(np.eye(4), shape + (4, 4)).copy()
    m[..., 0, 3], m[..., 1, 3], m[..., 2, 3] = x, y, z
    return m


def fk(model, q):
    """Tool positions (n x 3) for joint states q (n x J): world_from_base (Tx Ty Tz Rz(yaw) Ry(pitch)
    Rx(roll)), then per row A = Tz(d) Rz(theta + gain q) Tx(a) Rx(alpha) Ry(beta), then the tool point."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    sh = (n,)
    b = model["base"]
    one = np.ones(n)
    t = _trans(b[0], b[1], b[2], sh) @ _rz(b[5] * one) @ _ry(b[4] * one) @ _rx(b[3] * one)
    j = 0
    for r in model["rows"]:
        th = r["theta"] * one
        if r["joint"]:
            th = th + r["gain"] * q[:, j]
            j += 1
        a = _trans(0.0, 0.0, r["d"], sh) @ _rz(th) @ _trans(r["a"], 0.0, 0.0, sh) @ _rx(r["alpha"] * one)
        if r["beta"] != 0.0:
            a = a @ _ry(r["beta"] * one)
        t = t @ a
    p = t[:, :3, :3] @ model["tool"] + t[:, :3, 3]
    return p


# ---------------------------------------------------------------- parameters (for the linearised analysis)
def param_names(model):
    names = [("base", i) for i in range(6)]
    for i, r in enumerate(model["rows"]):
        for k in ("a", "d", "alpha", "theta"):
            names.append((i, k))
        if abs(math.sin(r["alpha"])) < math.sin(math.radians(HAYATI_MAX_ANGLE_DEG)):
            names.append((i, "beta"))
    names += [("tool", i) for i in range(3)]
    return names


def with_param(model, name, delta):
    m = {"rows": [dict(r) for r in model["rows"]], "base": model["base"].copy(), "tool": model["tool"].copy()}
    a, k = name
    if a == "base":
        m["base"][k] += delta
    elif a == "tool":
        m["tool"][k] += delta
    else:
        m["rows"][a][k] += delta
    return m


def param_jacobian(model, q, step=1e-6):
    """n x 3 x P position Jacobian over all geometric parameters (central differences)."""
    names = param_names(model)
    cols = []
    for nm in names:
        cols.append((fk(with_param(model, nm, step), q) - fk(with_param(model, nm, -step), q)) / (2 * step))
    return np.stack(cols, axis=-1)


def joint_jacobian(model, q, step=1e-6):
    q = np.atleast_2d(q)
    cols = []
    for j in range(q.shape[1]):
        e = np.zeros(q.shape[1])
        e[j] = step
        cols.append((fk(model, q + e) - fk(model, q - e)) / (2 * step))
    return np.stack(cols, axis=-1)


def camera_cov(p):
    u = p - CAMERA_M
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    along = u[:, :, None] * u[:, None, :]
    return along * SIGMA_ALONG_M ** 2 + (np.eye(3) - along) * SIGMA_ACROSS_M ** 2


def predicted_std_mm(model, design, evaluation, cov_mode):
    """Linearised mean position std over `evaluation` of a calibration on `design`: the estimator's
    covariance C = M+ (sum J'W S W J) M+ with M = sum J'W J (W the calibration's weights: the camera
    covariance's inverse with --cov camera, identity with none), S = camera covariance + servo noise
    J_q J_q' sigma_q^2 (the harness's noise); mean over the evaluation states of sqrt(trace(B C B'))."""
    j = param_jacobian(model, design)
    jq = joint_jacobian(model, design)
    p = fk(model, design)
    s = camera_cov(p) + SIGMA_Q_RAD ** 2 * jq @ jq.transpose(0, 2, 1)
    if cov_mode == "camera":
        w = np.linalg.inv(camera_cov(p))
    else:
        w = np.broadcast_to(np.eye(3) / 1e-6, s.shape)
    jt = j.transpose(0, 2, 1)
    m = np.einsum("npi,nij,njq->pq", jt, w, j)
    mid = np.einsum("npi,nij,njk,nkl,nlq->pq", jt, w, s, w, j)
    scale = np.sqrt(np.maximum(np.diag(m), 1e-300))
    ms = m / np.outer(scale, scale)
    mp = np.linalg.pinv(ms, rcond=1e-9, hermitian=True) / np.outer(scale, scale)
    c = mp @ mid @ mp
    b = param_jacobian(model, evaluation)
    v = np.einsum("nip,pq,niq->n", b, c, b)
    return 1000.0 * float(np.mean(np.sqrt(np.maximum(v, 0.0))))


# ---------------------------------------------------------------- simulation
def perturbed(model, rng):
    m = {"rows": [dict(r) for r in model["rows"]], "base": model["base"].copy(), "tool": model["tool"].copy()}
    for r in m["rows"]:
        r["a"] += rng.normal(0, ERR_LENGTH_M)
        r["d"] += rng.normal(0, ERR_LENGTH_M)
        r["alpha"] += rng.normal(0, ERR_ANGLE_RAD)
        r["theta"] += rng.normal(0, ERR_ANGLE_RAD)
    m["tool"] = m["tool"] + rng.normal(0, ERR_TOOL_M, 3)
    return m


def measure(truth, q, rng):
    """Measured positions at commanded q: the truth at q + servo noise, plus camera noise."""
    q_true = q + rng.normal(0, SIGMA_Q_RAD, q.shape)
    p = fk(truth, q_true)
    u = p - CAMERA_M
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    e = rng.normal(0, SIGMA_ACROSS_M, p.shape)
    e = e - np.sum(e * u, axis=1, keepdims=True) * u
    e = e + rng.normal(0, SIGMA_ALONG_M, (p.shape[0], 1)) * u
    return p + e


# ---------------------------------------------------------------- files and armcal
def read_q(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    qs = sorted((k for k in rows[0] if k.startswith("q") and k[1:].isdigit()), key=lambda k: int(k[1:]))
    return np.array([[float(r[k]) for k in qs] for r in rows])


def read_xyz(path):
    with open(path, newline="") as f:
        return np.array([[float(r[k]) for k in "xyz"] for r in csv.DictReader(f)])


def write_q(path, q):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"q{i + 1}" for i in range(q.shape[1])])
        for row in q:
            w.writerow([repr(float(v)) for v in row])


def write_train(path, q, p, cov_mode):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        head = [f"q{i + 1}" for i in range(q.shape[1])] + ["x", "y", "z"]
        covs = None
        if cov_mode == "camera":
            head += ["cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz"]
            covs = camera_cov(p)
        w.writerow(head)
        for i in range(q.shape[0]):
            row = [repr(float(v)) for v in q[i]] + [repr(float(v)) for v in p[i]]
            if covs is not None:
                c = covs[i]
                row += [repr(float(c[a, b])) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
            w.writerow(row)


def run(cmd, log):
    r = subprocess.run(cmd, capture_output=True, text=True)
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n" + r.stdout + r.stderr)
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr}")
    return r.stdout


def check_fk(armcal, nominal_toml, model, d, log):
    """This file's FK against `armcal predict` on the nominal model at a few joint states."""
    rng = np.random.default_rng(7)
    lim = [r["limits"] for r in model["rows"] if r["joint"]]
    q = np.array([[rng.uniform(lo, hi) for lo, hi in lim] for _ in range(8)])
    write_q(f"{d}/fk_q.csv", q)
    run([armcal, "predict", "--model", nominal_toml, "--joints", f"{d}/fk_q.csv", "--out", f"{d}/fk_p.csv"], log)
    err = np.max(np.abs(read_xyz(f"{d}/fk_p.csv") - fk(model, q)))
    if err > 1e-9:
        sys.exit(f"FK check failed: {err * 1000:.3g} mm from armcal predict")
    return err


def calibrate_error_mm(armcal, d, name, q, truth, q_eval, p_eval_true, rng, cov_mode, log):
    p = measure(truth, q, rng)
    write_train(f"{d}/{name}_train.csv", q, p, cov_mode)
    c = f"{d}/{name}_cal"
    run([armcal, "calibrate", "--model", "manus", "--train", f"{d}/{name}_train.csv", "--terms", "geometry",
         "--out", c], log)
    run([armcal, "predict", "--model", f"{c}/model.toml", "--joints", f"{d}/eval_q.csv", "--out",
         f"{d}/{name}_eval_p.csv"], log)
    p_cal = read_xyz(f"{d}/{name}_eval_p.csv")
    return 1000.0 * float(np.mean(np.linalg.norm(p_cal - p_eval_true, axis=1)))


def pool_file(a, seed, n_candidates, log):
    """The planner's candidate pool for `seed` (cached under <out>/pools: it does not depend on the
    selection): joint states uniform over the plannable workspace."""
    d = os.path.join(a.out, "pools")
    os.makedirs(d, exist_ok=True)
    path = os.path.join(d, f"pool_s{seed}_c{n_candidates}.csv")
    if not os.path.exists(path):
        run([a.armcal, "plan", "--model", "manus", "--max-poses", "1", "--seed", str(seed), "--candidates",
             str(n_candidates), "--candidates-out", path + ".tmp", "--out", os.path.join(d, f"plan_s{seed}")], log)
        os.replace(path + ".tmp", path)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--armcal", default="target/release/armcal")
    ap.add_argument("--out", default="target/plan_vs_random")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--poses", default="30,60,120")
    ap.add_argument("--big", type=int, default=500)
    ap.add_argument("--candidates", type=int, default=6000)
    ap.add_argument("--cov", choices=["camera", "none"], default="camera")
    ap.add_argument("--plan-args", default="")
    ap.add_argument("--tag", default="default")
    a = ap.parse_args()
    out = os.path.join(a.out, a.tag)
    os.makedirs(out, exist_ok=True)
    log = os.path.join(out, "log.txt")
    nominal_toml = os.path.join(out, "nominal.toml")
    run([a.armcal, "export", "--model", "manus", "--format", "toml", "--out", nominal_toml], log)
    nominal = read_model(nominal_toml)
    err = check_fk(a.armcal, nominal_toml, nominal, out, log)
    print(f"FK check against armcal predict: max {err * 1000:.2e} mm over 8 joint states")
    seeds = [int(s) for s in a.seeds.split(",")]
    ns = [int(n) for n in a.poses.split(",")]
    results = []
    for s in seeds:
        d = os.path.join(out, f"s{s}")
        os.makedirs(d, exist_ok=True)
        truth = perturbed(nominal, np.random.default_rng(s))
        q_eval = read_q(pool_file(a, EVAL_SEED_OFFSET + s, a.candidates, log))
        write_q(f"{d}/eval_q.csv", q_eval)
        p_eval_true = fk(truth, q_eval)
        rng_pick = np.random.default_rng(BIG_SEED_OFFSET + s)
        row = {"seed": s, "n_eval": len(q_eval)}
        pool = None
        for n in ns:
            pd = f"{d}/plan{n}"
            pool_out = [] if pool is not None else ["--candidates-out", f"{d}/pool.csv"]
            run([a.armcal, "plan", "--model", "manus", "--max-poses", str(n), "--no-early-stop", "--seed", str(s),
                 "--candidates", str(a.candidates), "--out", pd] + pool_out + a.plan_args.split(), log)
            pool = read_q(f"{d}/pool.csv")
            q_plan = read_q(f"{pd}/plan.csv")
            q_rand = pool[rng_pick.choice(len(pool), size=n, replace=False)]
            write_q(f"{d}/random{n}.csv", q_rand)
            rng_noise = np.random.default_rng(1000 * s + n)
            e_plan = calibrate_error_mm(a.armcal, d, f"plan{n}", q_plan, truth, q_eval, p_eval_true, rng_noise,
                                        a.cov, log)
            e_rand = calibrate_error_mm(a.armcal, d, f"random{n}", q_rand, truth, q_eval, p_eval_true, rng_noise,
                                        a.cov, log)
            s_plan = predicted_std_mm(nominal, q_plan, q_eval, a.cov)
            s_rand = predicted_std_mm(nominal, q_rand, q_eval, a.cov)
            row[n] = {"plan_mm": e_plan, "random_mm": e_rand, "plan_pred_mm": s_plan, "random_pred_mm": s_rand}
            print(f"seed {s} N {n}: planned {e_plan:.3f} mm (pred {s_plan:.3f}), random {e_rand:.3f} mm "
                  f"(pred {s_rand:.3f})", flush=True)
        if a.big > 0 and pool is not None:
            big_pool = read_q(pool_file(a, BIG_SEED_OFFSET + s, 2 * a.candidates * max(1, a.big // 400), log))
            q_big = big_pool[np.random.default_rng(BIG_SEED_OFFSET + s).choice(
                len(big_pool), size=min(a.big, len(big_pool)), replace=False)]
            e_big = calibrate_error_mm(a.armcal, d, f"random{a.big}", q_big, truth, q_eval, p_eval_true,
                                       np.random.default_rng(1000 * s + 999), a.cov, log)
            row["big"] = {"random_mm": e_big, "random_pred_mm": predicted_std_mm(nominal, q_big, q_eval, a.cov)}
            print(f"seed {s} random {a.big}: {e_big:.3f} mm (pred {row['big']['random_pred_mm']:.3f})", flush=True)
        results.append(row)
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump({"args": vars(a), "results": results}, f, indent=1, default=str)
    report(results, ns, a.big)


def report(results, ns, big):
    print()
    print("error against the truth: mean tool-position distance (mm) of the calibrated model to the true arm over")
    print("the evaluation states; pred = linearised mean position std of the same design; margin = random / planned")
    for n in ns:
        print(f"\n== N = {n}")
        print(f"{'seed':>4} {'planned':>8} {'random':>8} {'meas_margin':>11} {'pred_plan':>9} {'pred_rand':>9} "
              f"{'pred_margin':>11} {'beats':>5}")
        tot = np.zeros(4)
        wins = 0
        for r in results:
            x = r[n]
            mm, pm = x["random_mm"] / x["plan_mm"], x["random_pred_mm"] / x["plan_pred_mm"]
            ok = mm >= pm
            wins += ok
            tot += [x["plan_mm"], x["random_mm"], x["plan_pred_mm"], x["random_pred_mm"]]
            print(f"{r['seed']:>4} {x['plan_mm']:8.3f} {x['random_mm']:8.3f} {mm:11.2f} {x['plan_pred_mm']:9.3f} "
                  f"{x['random_pred_mm']:9.3f} {pm:11.2f} {'yes' if ok else 'no':>5}")
        tot /= len(results)
        print(f"{'mean':>4} {tot[0]:8.3f} {tot[1]:8.3f} {tot[1] / tot[0]:11.2f} {tot[2]:9.3f} {tot[3]:9.3f} "
              f"{tot[3] / tot[2]:11.2f} {wins}/{len(results)}")
    if big > 0 and all("big" in r for r in results):
        eb = np.mean([r["big"]["random_mm"] for r in results])
        pb = np.mean([r["big"]["random_pred_mm"] for r in results])
        print(f"\n{big} random: measured {eb:.3f} mm, predicted {pb:.3f} mm (mean over seeds)")
        # Planned poses that match `big` random ones: interpolate log error against log N.
        for key, ref, label in (("plan_mm", eb, "measured"), ("plan_pred_mm", pb, "predicted")):
            ys = [np.mean([r[n][key] for r in results]) for n in ns]
            print(f"planned poses matching {big} random ({label}): {n_match(ns, ys, ref)}")


def n_match(ns, ys, ref):
    """N where the planned error (log-log interpolation over `ns`) reaches `ref`."""
    lx, ly = np.log(ns), np.log(ys)
    if ys[-1] > ref:
        slope = (ly[-1] - ly[0]) / (lx[-1] - lx[0]) if len(ns) > 1 else -0.5
        if slope >= 0:
            return f"more than {ns[-1]}"
        return f"~{math.exp(lx[-1] + (math.log(ref) - ly[-1]) / slope):.0f} (extrapolated beyond {ns[-1]})"
    for i in range(len(ns)):
        if ys[i] <= ref:
            if i == 0:
                return f"{ns[0]} or fewer"
            t = (math.log(ref) - ly[i - 1]) / (ly[i] - ly[i - 1])
            return f"~{math.exp(lx[i - 1] + t * (lx[i] - lx[i - 1])):.0f}"
    return "?"


if __name__ == "__main__":
    main()

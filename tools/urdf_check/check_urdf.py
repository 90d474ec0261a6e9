#!/usr/bin/env python3
"""Independent check of armcal's URDF export.

For each JSON fixture given (written by the Rust test `urdf_fixtures_match_the_independent_parser`
with ARMCAL_WRITE_FIXTURES=1), load the URDF next to it with yourdfpy (an independent URDF parser),
compute the pose of the tip link in the root link for every joint state, compare with armcal's
forward kinematics stored in the same JSON, and write the independent poses and the largest
differences back into the JSON. A fixture that names its `source_urdf` (an export in the robot's own
terms) is also compared with that source: the chain's joint and link names and limits, and the
transform from the source's root to the tip. Exits non-zero when a difference exceeds the tolerance.

Usage: tools/.venv/bin/python tools/urdf_check/check_urdf.py crates/armcal-kinematics/tests/fixtures/exports/*_fk.json
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
import yourdfpy

POSITION_TOLERANCE_M = 1e-9   # both sides are double-precision products of the same transforms
ANGLE_TOLERANCE_RAD = 1e-9


def rotation_angle(a, b):
    """Angle of the rotation a·bᵀ (atan2 of its sine and cosine: accurate near zero, unlike acos)."""
    m = np.asarray(a) @ np.asarray(b).T
    c = (np.trace(m) - 1.0) / 2.0
    s = np.linalg.norm([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2.0
    return math.atan2(s, c)


def chain(robot, tip):
    """The joints from the root to `tip`: (name, type, parent, child, effort, velocity)."""
    by_child = {j.child: j for j in robot.robot.joints}
    out = []
    link = tip
    while link in by_child:
        j = by_child[link]
        lim = j.limit
        out.append((j.name, j.type, j.parent, j.child,
                    None if lim is None else lim.effort, None if lim is None else lim.velocity))
        link = j.parent
    return list(reversed(out))


def compare_with_source(data, robot, json_path):
    """The export against the URDF it came from: the same chain of names and limits from the
    source's root to the tip, and the same transform root → tip for every joint state."""
    source = yourdfpy.URDF.load(str(json_path.parent / data["source_urdf"]),
                                build_scene_graph=True, load_meshes=False)
    tip = data["tip_link"]
    want = chain(source, tip)
    got = chain(robot, tip)[-len(want):]
    data["names_match"] = got == want
    if got != want:
        print(f"{json_path.name}: chain {got} != source {want}")
    root = want[0][2]
    worst_p, worst_r = 0.0, 0.0
    for state in data["states"]:
        cfg = dict(zip(data["joint_names"], state["q"]))
        source.update_cfg({n: cfg.get(n, 0.0) for n in source.actuated_joint_names})
        robot.update_cfg(cfg)
        a = source.get_transform(frame_to=tip, frame_from=root)
        b = robot.get_transform(frame_to=tip, frame_from=root)
        worst_p = max(worst_p, float(np.linalg.norm(a[:3, 3] - b[:3, 3])))
        worst_r = max(worst_r, rotation_angle(a[:3, :3], b[:3, :3]))
    data["source_max_difference"] = {"position_m": worst_p, "angle_rad": worst_r}
    print(f"{json_path.name}: against the source URDF: names {'match' if got == want else 'DIFFER'}, "
          f"max difference {worst_p:.3e} m, {worst_r:.3e} rad")
    return got == want and worst_p <= POSITION_TOLERANCE_M and worst_r <= ANGLE_TOLERANCE_RAD


def check(json_path: Path) -> bool:
    data = json.loads(json_path.read_text())
    urdf_path = json_path.parent / data["urdf"]
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    names = data["joint_names"]
    if list(robot.actuated_joint_names) != names:
        raise SystemExit(f"{urdf_path}: joints {robot.actuated_joint_names} != {names}")
    worst_p, worst_r = 0.0, 0.0
    for state in data["states"]:
        robot.update_cfg(dict(zip(names, state["q"])))
        t = robot.get_transform(frame_to=data["tip_link"], frame_from=data["root_link"])
        p, r = t[:3, 3], t[:3, :3]
        state["independent"] = {"position": p.tolist(), "rotation": r.tolist()}
        worst_p = max(worst_p, float(np.linalg.norm(p - np.asarray(state["armcal"]["position"]))))
        worst_r = max(worst_r, rotation_angle(r, state["armcal"]["rotation"]))
    source_ok = compare_with_source(data, robot, json_path) if "source_urdf" in data else True
    data["independent_parser"] = f"yourdfpy {yourdfpy.__version__}"
    data["max_difference"] = {"position_m": worst_p, "angle_rad": worst_r}
    json_path.write_text(json.dumps(data, indent=1) + "\n")
    ok = worst_p <= POSITION_TOLERANCE_M and worst_r <= ANGLE_TOLERANCE_RAD and source_ok
    print(f"{json_path.name}: {len(data['states'])} states, max difference "
          f"{worst_p:.3e} m, {worst_r:.3e} rad {'ok' if ok else 'TOO LARGE'}")
    return ok


def main(argv):
    if len(argv) < 2:
        raise SystemExit(__doc__)
    results = [check(Path(a)) for a in argv[1:]]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))

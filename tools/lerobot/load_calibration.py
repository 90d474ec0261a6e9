"""Loads a LeRobot calibration JSON written by `armcal export --format lerobot` with LeRobot's own code
(the lerobot package from PyPI, see setup.sh) and records what LeRobot made of it.

    python load_calibration.py calibration.json [--json what_lerobot_loaded.json]

- The file is loaded by `Robot._load_calibration` of `lerobot/robots/robot.py` itself (called on a
  stand-in object, so no robot or serial port is needed): `draccus.load(dict[str, MotorCalibration], f)`
  under `draccus.config_type("json")`. If that module cannot be imported without LeRobot's heavy
  dependencies, the same two lines are run with LeRobot's `MotorCalibration` from
  `lerobot/motors/motors_bus.py` (the output says which: "loader").
- For each motor, `MotorsBus._normalize` of `lerobot/motors/motors_bus.py` (LeRobot's own function,
  called on a stand-in bus holding the loaded calibration and an STS3215 per motor) turns a few
  Present_Position values into degrees (MotorNormMode.DEGREES, the SO-101 follower's arm joints with
  use_degrees) and into RANGE_M100_100 values.
- LeRobot's calibration path for `--robot-id` under HF_LEROBOT_CALIBRATION=/calib, from
  `lerobot/utils/constants.py` and the SO follower class's `name`.

Exit status 1 if the file does not load or a field is not an int.
"""

import argparse
import importlib.metadata
import json
import os
import sys
import types

# LeRobot reads HF_LEROBOT_CALIBRATION when utils/constants.py is imported: set it first.
os.environ["HF_LEROBOT_CALIBRATION"] = "/calib"


def stub_torch():
    """torch is imported (not used) by lerobot/utils/device_utils.py and lerobot/lerobot_types.py on the
    way to the calibration code; setup.sh does not install it (gigabytes): a stand-in module takes its
    place when it is missing, with the few names those modules touch at import time."""
    try:
        import torch  # noqa: F401

        return False
    except ImportError:
        pass
    torch = types.ModuleType("torch")
    torch.device = type("device", (), {})
    torch.Tensor = type("Tensor", (), {})
    torch.dtype = type("dtype", (), {})
    sys.modules["torch"] = torch
    return True


TORCH_STUBBED = stub_torch()

import draccus  # noqa: E402
from lerobot.motors.motors_bus import MotorCalibration, MotorNormMode, MotorsBus  # noqa: E402

FIELDS = ["id", "drive_mode", "homing_offset", "range_min", "range_max"]
STS3215_RESOLUTION = 4096  # lerobot/motors/feetech/tables.py MODEL_RESOLUTION["sts3215"]


def load(path):
    holder = types.SimpleNamespace(calibration={}, calibration_fpath=path)
    try:
        from lerobot.robots.robot import Robot

        Robot._load_calibration(holder, path)
        return holder.calibration, "lerobot.robots.robot.Robot._load_calibration"
    except ImportError as e:
        with open(path) as f, draccus.config_type("json"):
            cal = draccus.load(dict[str, MotorCalibration], f)
        return cal, f"draccus.load(dict[str, MotorCalibration]) as Robot._load_calibration does ({e})"


def stand_in_bus(cal, mode):
    bus = types.SimpleNamespace()
    bus.calibration = cal
    bus.apply_drive_mode = True  # FeetechMotorsBus.apply_drive_mode
    bus.model_resolution_table = {"sts3215": STS3215_RESOLUTION}
    bus.motors = {name: types.SimpleNamespace(id=c.id, model="sts3215", norm_mode=mode) for name, c in cal.items()}
    names = {c.id: name for name, c in cal.items()}
    bus._id_to_name = names.__getitem__
    bus._id_to_model = lambda _id: "sts3215"
    return bus


def robot_paths(robot_id):
    out = {}
    try:
        from lerobot.utils.constants import HF_LEROBOT_CALIBRATION, ROBOTS

        out["HF_LEROBOT_CALIBRATION"] = str(HF_LEROBOT_CALIBRATION)
        try:
            from lerobot.robots.so_follower.so_follower import SOFollower

            name, how = SOFollower.name, "lerobot.robots.so_follower.so_follower.SOFollower.name"
        except ImportError as e:
            name, how = None, f"SOFollower not importable without LeRobot's dependencies: {e}"
        out["so_follower_name"] = name
        out["so_follower_name_from"] = how
        if name:
            out["calibration_fpath"] = str(HF_LEROBOT_CALIBRATION / ROBOTS / name / f"{robot_id}.json")
    except ImportError as e:
        out["error"] = str(e)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file")
    ap.add_argument("--json", help="write what LeRobot loaded and computed")
    ap.add_argument("--robot-id", default="my_arm")
    a = ap.parse_args()
    cal, loader = load(a.file)
    problems = []
    motors = {}
    for name, c in cal.items():
        if not isinstance(c, MotorCalibration):
            problems.append(f"{name}: loaded as {type(c).__name__}, not MotorCalibration")
            continue
        entry = {}
        for f in FIELDS:
            v = getattr(c, f)
            if type(v) is not int:
                problems.append(f"{name}.{f}: {v!r} is a {type(v).__name__}, not an int")
            entry[f] = v
        mid = (c.range_min + c.range_max) // 2
        present = [c.range_min, mid, c.range_max, mid + 100, mid - 333]
        deg_bus = stand_in_bus(cal, MotorNormMode.DEGREES)
        rng_bus = stand_in_bus(cal, MotorNormMode.RANGE_M100_100)
        entry["present_position"] = present
        entry["degrees"] = [MotorsBus._normalize(deg_bus, {c.id: p})[c.id] for p in present]
        entry["range_m100_100"] = [MotorsBus._normalize(rng_bus, {c.id: p})[c.id] for p in present]
        motors[name] = entry
    result = {
        "file": os.path.basename(a.file),
        "lerobot_version": importlib.metadata.version("lerobot"),
        "draccus_version": importlib.metadata.version("draccus"),
        "loader": loader,
        "torch_stubbed": TORCH_STUBBED,
        "motors": motors,
        "paths": robot_paths(a.robot_id),
        "robot_id": a.robot_id,
        "problems": problems,
        "ok": not problems,
    }
    if problems:
        print(f"{a.file}: {len(problems)} problem(s):")
        for p in problems:
            print(f"  {p}")
    else:
        print(f"{a.file}: LeRobot {result['lerobot_version']} loads {len(motors)} motors with {loader}")
    print(f"LeRobot's path for id {a.robot_id}: {result['paths']}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)
            f.write("\n")
    sys.exit(0 if not problems else 1)


if __name__ == "__main__":
    main()

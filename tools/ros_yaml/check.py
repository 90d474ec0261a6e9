"""Loads ROS camera_info YAML files with PyYAML (yaml.safe_load, as ROS's Python camera tools do) and
checks that every matrix entry is read as a float and every size as an int: PyYAML follows YAML 1.1,
which reads `2.851307159855629e3` and `0e0` as strings and `0` as an int (ROS 2's float64 arrays
refuse ints).

    python check.py camera_info.yaml [more.yaml ...] [--json what_pyyaml_read.json]

Exit status 1 names every entry that is not a float. With --json (one file), what PyYAML read is
written for armcal's Rust test (crates/armcal-vision/tests/vision_core/ros_yaml.rs).
"""

import argparse
import json
import sys

import yaml

MATRICES = {
    "camera_matrix": (3, 3),
    "distortion_coefficients": (1, None),
    "rectification_matrix": (3, 3),
    "projection_matrix": (3, 4),
}
INTS = ["image_width", "image_height"]


def type_name(v):
    # bool is a subclass of int in Python: name it apart.
    if isinstance(v, bool):
        return "bool"
    return type(v).__name__


def check(path):
    with open(path) as f:
        doc = yaml.safe_load(f)
    problems = []
    out = {"file": path, "pyyaml_version": yaml.__version__, "matrices": {}, "ints": {}}
    for key, (rows, cols) in MATRICES.items():
        m = doc.get(key)
        if not isinstance(m, dict) or not isinstance(m.get("data"), list):
            problems.append(f"{key}: missing or not a {{rows, cols, data}} map")
            continue
        data = m["data"]
        for field in ("rows", "cols"):
            if type_name(m.get(field)) != "int":
                problems.append(f"{key}.{field}: {m.get(field)!r} is a {type_name(m.get(field))}, not an int")
        want = rows * (cols if cols is not None else len(data))
        if len(data) != want or m.get("rows") != rows:
            problems.append(f"{key}: {len(data)} entries, {m.get('rows')} rows (want {want}, {rows})")
        for i, v in enumerate(data):
            if type_name(v) != "float":
                problems.append(f"{key}.data[{i}]: {v!r} is read as a {type_name(v)}, not a float")
        out["matrices"][key] = {
            "types": [type_name(v) for v in data],
            "data": [v if type_name(v) in ("float", "int") else None for v in data],
        }
    for key in INTS:
        v = doc.get(key)
        if type_name(v) != "int":
            problems.append(f"{key}: {v!r} is a {type_name(v)}, not an int")
        out["ints"][key] = {"type": type_name(v), "value": v if type_name(v) == "int" else None}
    out["problems"] = problems
    out["ok"] = not problems
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--json", help="write what PyYAML read (one input file)")
    a = ap.parse_args()
    if a.json and len(a.files) != 1:
        ap.error("--json takes one input file")
    ok = True
    for path in a.files:
        r = check(path)
        n = sum(len(m["types"]) for m in r["matrices"].values())
        if r["ok"]:
            print(f"{path}: PyYAML {r['pyyaml_version']} reads all {n} matrix entries as floats, sizes as ints")
        else:
            ok = False
            print(f"{path}: {len(r['problems'])} problem(s):")
            for p in r["problems"]:
                print(f"  {p}")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(r, f, indent=2)
                f.write("\n")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()

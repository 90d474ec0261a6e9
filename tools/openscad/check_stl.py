#!/usr/bin/env python3
"""Render armcal's pattern SCAD files with OpenSCAD and check the meshes.

For each `pattern_<mount>.scad` (with the pattern description `pattern_<mount>.toml` armcal wrote next
to it) this renders the parts "plate", "spheres" and "all" to STL (`openscad -D part="..."`), records
OpenSCAD's warnings and errors, loads each STL with trimesh and checks it is a closed solid
(watertight, consistent winding, positive volume), fits a sphere to each body of the spheres part and
compares the centres with the description's `centres_mm`, finds each post's peg in the plate part
(the seat it carries implies a sphere centre `seat_depth` above it), and renders the spheres in their
print layout (`spheres_layout="print"`: every seat on the bed, z = 0). Writes one JSON summary with the
FNV-1a 64 hash of each SCAD file, which armcal's Rust test compares with what the generator writes now.
"""

import argparse
import json
import pathlib
import re
import subprocess
import sys
import tomllib

import numpy as np
import trimesh

PARTS = ("plate", "spheres", "all")
# A sphere centre (measured, or implied by its seat) farther than this from the description, mm, is a
# misplaced sphere: the sphere's vertices lie on the true sphere and STL rounds to about 1e-5 mm here.
TOLERANCE_MM = 0.005


def fnv1a64(data: bytes) -> str:
    h = 0xCBF29CE484222325
    for b in data:
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def scad_number(text: str, name: str) -> float:
    m = re.search(rf"^{name} = ([-0-9.eE+]+);", text, re.MULTILINE)
    if not m:
        sys.exit(f"no `{name} = ...;` in the SCAD file")
    return float(m.group(1))


def render(openscad: str, scad: pathlib.Path, part: str, stl: pathlib.Path, layout="assembled") -> dict:
    cmd = [openscad, "-o", str(stl), "-D", f'part="{part}"', "-D", f'spheres_layout="{layout}"',
           str(scad)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    log = (p.stdout + p.stderr).splitlines()
    problems = [l for l in log if l.startswith(("WARNING", "ERROR")) or "DEPRECATED" in l]
    simple = [l.split(":", 1)[1].strip() for l in log if l.strip().startswith("Simple:")]
    return {
        "exit_code": p.returncode,
        "warnings_and_errors": problems,
        "cgal_simple": simple[0] if simple else None,
    }


def components(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """Vertex indices of each connected body (faces sharing a vertex), by union-find."""
    parent = np.arange(len(mesh.vertices))

    def find(i):
        root = i
        while parent[root] != root:
            root = parent[root]
        while parent[i] != root:
            parent[i], i = root, parent[i]
        return root

    for a, b, c in mesh.faces:
        ra, rb, rc = find(a), find(b), find(c)
        parent[rb] = ra
        parent[find(rc)] = ra
    roots = np.array([find(i) for i in range(len(parent))])
    used = np.unique(mesh.faces)
    return [np.intersect1d(np.flatnonzero(roots == r), used) for r in np.unique(roots[used])]


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, int]:
    """Least-squares sphere through the points on the spherical surface: an algebraic fit, then the
    points off the sphere (the seat's flat and the socket) trimmed until the set no longer changes."""
    keep = np.ones(len(points), bool)
    for _ in range(20):
        p = points[keep]
        a = np.c_[2 * p, np.ones(len(p))]
        sol, *_ = np.linalg.lstsq(a, (p * p).sum(1), rcond=None)
        centre = sol[:3]
        radius = float(np.sqrt(sol[3] + centre @ centre))
        resid = np.abs(np.linalg.norm(points - centre, axis=1) - radius)
        new = resid <= max(1e-4 * radius, 3 * np.median(resid[keep]))
        if (new == keep).all():
            break
        keep = new
    return centre, radius, int(keep.sum())


def mesh_facts(mesh: trimesh.Trimesh) -> dict:
    return {
        "watertight": bool(mesh.is_watertight),
        "winding_consistent": bool(mesh.is_winding_consistent),
        "is_volume": bool(mesh.is_volume),
        "volume_mm3": round(float(mesh.volume), 3),
        "faces": int(len(mesh.faces)),
        "bounds_mm": np.round(mesh.bounds, 4).tolist(),
    }


def check_spheres(mesh, centres, radius) -> dict:
    bodies = components(mesh)
    fits = [fit_sphere(mesh.vertices[idx]) for idx in bodies]
    measured = []
    for c in centres:
        best = min(fits, key=lambda f: np.linalg.norm(f[0] - c))
        measured.append(best)
    errors = [float(np.linalg.norm(f[0] - c)) for f, c in zip(measured, centres)]
    return {
        "bodies": len(bodies),
        "centres_mm": [np.round(f[0], 6).tolist() for f in measured],
        "radius_mm": [round(f[1], 6) for f in measured],
        "points_on_sphere": [f[2] for f in measured],
        "max_centre_error_mm": round(max(errors), 6),
        "max_radius_error_mm": round(max(abs(f[1] - radius) for f in measured), 6),
    }


def check_seats(mesh, centres, seat_depth, post_d) -> dict:
    """Each post's peg: the plate vertices within the post's radius (less 0.5 mm, so not the post's
    own rim) of the sphere's axis and above the post's shoulder less 0.5 mm. Their mean (x, y) is the
    peg's axis and their lowest z the shoulder (the seat), which implies the centre seat_depth above."""
    v = mesh.vertices
    implied = []
    for c in centres:
        near = np.linalg.norm(v[:, :2] - c[:2], axis=1) < post_d / 2 - 0.5
        peg = v[near & (v[:, 2] > c[2] - seat_depth - 0.5)]
        if len(peg) == 0:
            implied.append(None)
            continue
        xy = (peg[:, :2].max(0) + peg[:, :2].min(0)) / 2
        implied.append(np.r_[xy, peg[:, 2].min() + seat_depth])
    errors = [float(np.linalg.norm(i - c)) if i is not None else float("inf")
              for i, c in zip(implied, centres)]
    return {
        "bodies": len(components(mesh)),
        "seat_implied_centres_mm": [np.round(i, 6).tolist() if i is not None else None
                                    for i in implied],
        "max_seat_error_mm": round(max(errors), 6),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--openscad", default="openscad")
    ap.add_argument("--summary", required=True, type=pathlib.Path)
    ap.add_argument("scad", nargs="+", type=pathlib.Path)
    a = ap.parse_args()
    version = subprocess.run([a.openscad, "--version"], capture_output=True, text=True)
    summary = {
        "openscad": (version.stdout + version.stderr).strip(),
        "trimesh": trimesh.__version__,
        "numpy": np.__version__,
        "files": [],
    }
    failed = []
    for scad in a.scad:
        text = scad.read_text()
        spec = tomllib.loads(scad.with_suffix(".toml").read_text())
        centres = np.array(spec["centres_mm"], float)
        radius = spec["sphere_diameter_mm"] / 2
        seat_depth = scad_number(text, "seat_depth")
        post_d = scad_number(text, "post_d")
        mount = re.search(r'mount "(\w+)"', text).group(1)
        entry = {"mount": mount, "scad": scad.name, "scad_fnv1a64": fnv1a64(scad.read_bytes()),
                 "parts": {}}
        for part in PARTS:
            stl = scad.with_name(f"{scad.stem}_{part}.stl")
            info = render(a.openscad, scad, part, stl)
            mesh = trimesh.load(stl, force="mesh")
            info.update(mesh_facts(mesh))
            if part == "spheres":
                info.update(check_spheres(mesh, centres, radius))
            elif part == "plate":
                info.update(check_seats(mesh, centres, seat_depth, post_d))
            entry["parts"][part] = info
            off = max(info.get("max_centre_error_mm", 0), info.get("max_seat_error_mm", 0))
            bad = (info["exit_code"] != 0 or info["warnings_and_errors"] or not info["is_volume"]
                   or info["cgal_simple"] != "yes"
                   or off > TOLERANCE_MM)
            print(f"{scad.name} {part}: exit {info['exit_code']}, "
                  f"{len(info['warnings_and_errors'])} warnings/errors, watertight {info['watertight']}, "
                  f"volume {info['volume_mm3']} mm3, faces {info['faces']}"
                  + (f", bodies {info['bodies']}" if "bodies" in info else "")
                  + (f", max centre error {info['max_centre_error_mm']} mm" if part == "spheres" else "")
                  + (f", max seat error {info['max_seat_error_mm']} mm" if part == "plate" else ""))
            if bad:
                failed.append(f"{scad.name} {part}")
        # The spheres laid out for a separate print: each body's seat on the bed (z = 0).
        stl = scad.with_name(f"{scad.stem}_spheres_print.stl")
        info = render(a.openscad, scad, "spheres", stl, layout="print")
        mesh = trimesh.load(stl, force="mesh")
        info.update(mesh_facts(mesh))
        bottoms = [float(mesh.vertices[idx][:, 2].min()) for idx in components(mesh)]
        info["bodies"] = len(bottoms)
        info["body_bottoms_z_mm"] = [round(z, 6) for z in bottoms]
        entry["parts"]["spheres_print"] = info
        print(f"{scad.name} spheres (print layout): exit {info['exit_code']}, "
              f"{len(info['warnings_and_errors'])} warnings/errors, watertight {info['watertight']}, "
              f"bodies {len(bottoms)}, lowest points z {min(bottoms)}..{max(bottoms)} mm")
        if (info["exit_code"] != 0 or info["warnings_and_errors"] or not info["is_volume"]
                or max(abs(z) for z in bottoms) > TOLERANCE_MM or len(bottoms) != len(centres)):
            failed.append(f"{scad.name} spheres (print layout)")
        summary["files"].append(entry)
    a.summary.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {a.summary}")
    if failed:
        sys.exit("failed: " + ", ".join(failed))


if __name__ == "__main__":
    main()

#!/usr/bin/env bash
# Render the sphere pattern's SCAD files with OpenSCAD and check them (tools/openscad/README.md):
# installs OpenSCAD and the venv if missing (setup.sh), writes one SCAD file per mount with armcal,
# renders each part to STL, checks the meshes and the sphere centres (check_stl.py), and writes the
# summary the Rust test reads, crates/armcal-vision/tests/fixtures/openscad/check.json.
# ARMCAL overrides how armcal is run (default: cargo run -q -p armcal-cli --).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
bash "$here/setup.sh"
out="$root/target/openscad-check"
rm -rf "$out"
mkdir -p "$out"
cd "$root"
read -r -a armcal <<< "${ARMCAL:-cargo run -q -p armcal-cli --}"
for mount in flange so101 manus none; do
  "${armcal[@]}" pattern --mount "$mount" --out "$out/pattern_$mount.scad"
done
"$here/../.venv/bin/python" "$here/check_stl.py" \
  --summary "$root/crates/armcal-vision/tests/fixtures/openscad/check.json" \
  "$out"/pattern_flange.scad "$out"/pattern_so101.scad "$out"/pattern_manus.scad "$out"/pattern_none.scad

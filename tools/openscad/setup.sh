#!/usr/bin/env bash
# Install Debian's OpenSCAD if it is missing, and create (or reuse) tools/.venv with the mesh library
# check_stl.py uses. Idempotent: re-running installs only what is missing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/../.venv"
py="${PYTHON:-python3}"
if ! command -v openscad >/dev/null 2>&1; then
  as_root=()
  if [ "$(id -u)" != 0 ]; then as_root=(sudo); fi
  "${as_root[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq --no-install-recommends openscad
fi
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet -r "$here/requirements.txt"
openscad --version 2>&1 | head -1
"$venv/bin/python" -c "import trimesh, numpy; print('trimesh', trimesh.__version__, '| numpy', numpy.__version__)"

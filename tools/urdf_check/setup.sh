#!/usr/bin/env bash
# Create (or reuse) tools/.venv and install the independent URDF parser used by check_urdf.py.
# Idempotent: re-running reuses the venv and only installs what is missing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/../.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet -r "$here/requirements.txt"
"$venv/bin/python" -c "import yourdfpy, numpy; print('yourdfpy', yourdfpy.__version__, '| numpy', numpy.__version__)"

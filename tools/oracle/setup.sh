#!/usr/bin/env bash
# Create tools/.venv and install the Robotics Toolbox for Python (oracle for FK fixtures).
# Idempotent: re-running reuses the venv and only installs what is missing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/../.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -r "$here/requirements.txt"
"$venv/bin/python" -c "import roboticstoolbox as rtb, spatialmath, numpy; print('roboticstoolbox', rtb.__version__, '| spatialmath', spatialmath.__version__, '| numpy', numpy.__version__)"

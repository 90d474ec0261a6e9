#!/usr/bin/env bash
# Makes tools/lerobot/.venv (gitignored) with LeRobot's own calibration loading: the lerobot package
# from PyPI without its dependencies (torch, datasets, … are not needed to load a calibration), and
# what that code imports (deps.txt: draccus, LeRobot's loader; pyserial, deepdiff and tqdm, imported
# by motors_bus.py; huggingface_hub, imported by utils/constants.py).
# Usage: bash tools/lerobot/setup.sh   then   tools/lerobot/.venv/bin/python tools/lerobot/load_calibration.py <file.json>
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
# LeRobot 0.5 and later need Python 3.12 or newer.
py="${PYTHON:-}"
if [ -z "$py" ]; then
    for c in python3.13 python3.12 python3 "$HOME"/.pyenv/versions/3.1[2-9]*/bin/python3; do
        if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
            py="$c"; break
        fi
    done
fi
[ -n "$py" ] || { echo "LeRobot needs Python >= 3.12: set PYTHON=/path/to/python3.12" >&2; exit 1; }
if [ ! -x "$venv/bin/python" ]; then
    "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --no-deps "lerobot==0.6.1"
"$venv/bin/python" -m pip install --quiet -r "$here/deps.txt"
"$venv/bin/python" -c "import importlib.metadata as m; print('lerobot', m.version('lerobot'), '| draccus', m.version('draccus'))"

#!/usr/bin/env bash
# Makes the Python venv for the webcam decode cross-check in tools/.venv (gitignored).
# Usage: bash tools/webcam/setup.sh   then   tools/.venv/bin/python tools/webcam/make_fixtures.py
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/../.venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "opencv-contrib-python-headless<5" "Pillow" "numpy"
"$venv/bin/python" -c "import cv2, PIL, numpy; print('cv2', cv2.__version__, 'Pillow', PIL.__version__, 'numpy', numpy.__version__)"

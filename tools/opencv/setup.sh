#!/usr/bin/env bash
# Makes the Python venv for the OpenCV cross-check scripts in tools/.venv (gitignored).
# Usage: bash tools/opencv/setup.sh   then   tools/.venv/bin/python tools/opencv/charuco_reference.py
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/../.venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "opencv-contrib-python-headless<5" "numpy" "cairosvg"
"$venv/bin/python" -c "import cv2, numpy; print('cv2', cv2.__version__, 'numpy', numpy.__version__)"

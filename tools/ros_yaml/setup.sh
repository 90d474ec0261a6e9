#!/usr/bin/env bash
# Makes tools/ros_yaml/.venv (gitignored) with PyYAML, the YAML reader of ROS's Python camera tools
# (camera_calibration_parsers' Python side, camera_info_manager_py: yaml.safe_load).
# Usage: bash tools/ros_yaml/setup.sh   then   tools/ros_yaml/.venv/bin/python tools/ros_yaml/check.py <file.yaml>
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
    "${PYTHON:-python3}" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet -r "$here/requirements.txt"
"$venv/bin/python" -c "import yaml; print('PyYAML', yaml.__version__)"

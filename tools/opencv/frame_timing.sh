#!/usr/bin/env bash
# armcal's whole frame processing against OpenCV's board detection + solvePnP, on the same rendered
# 640x480 frames, in one run, both pinned to one core; prints both medians and the ratio, first on
# the PNG frames, then on JPEG copies of them (quality 85, 4:2:0, as a webcam sends; decode
# included on both sides).
# Usage: bash tools/opencv/frame_timing.sh [dir] [frames]
set -euo pipefail
cd "$(dirname "$0")/../.."
dir="${1:-target/frames}"
n="${2:-20}"
[ -x tools/.venv/bin/python ] || bash tools/opencv/setup.sh
cargo build --release -q -p armcal-pipeline --example render_frames
cargo build --release -q -p armcal-vision --example file_timing
pin=()
command -v taskset >/dev/null && pin=(taskset -c 0)
target/release/examples/render_frames "$dir" "$n"
"${pin[@]}" target/release/examples/file_timing "$dir" png
"${pin[@]}" tools/.venv/bin/python tools/opencv/frame_timing.py "$dir" png
tools/.venv/bin/python tools/opencv/to_jpeg.py "$dir"
"${pin[@]}" target/release/examples/file_timing "$dir/jpeg" jpg
"${pin[@]}" tools/.venv/bin/python tools/opencv/frame_timing.py "$dir/jpeg" jpg

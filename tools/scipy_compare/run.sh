#!/usr/bin/env bash
# armcal vs SciPy least_squares, side by side: makes tools/.venv if needed, writes the problem, compares.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ ! -x tools/.venv/bin/python ]; then python3 -m venv tools/.venv; fi
tools/.venv/bin/pip install -q "numpy>=1.26" "scipy>=1.11"
for loss in squared huber; do
  cargo run --release -q -p armcal-calib --example scipy_problem -- "target/scipy_problem_$loss.json" "$loss"
  tools/.venv/bin/python tools/scipy_compare/compare.py "target/scipy_problem_$loss.json"
done

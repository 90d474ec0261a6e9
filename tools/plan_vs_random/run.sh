#!/usr/bin/env bash
# Planned vs random poses against the truth of an independently simulated Manus arm (see README.md).
# Environment: SEEDS (default 1,2,3,4), POSES (30,60,120), BIG (500 random poses; 0 to skip),
# CANDIDATES (6000: `armcal plan --candidates`, for the plan, its random twin and the evaluation states),
# COV (camera: training rows carry the camera covariance; none: x,y,z only), PLAN_ARGS (extra flags
# for every `armcal plan`), TAG (results folder name), OUT (target/plan_vs_random), ARMCAL.
set -euo pipefail
cd "$(dirname "$0")/../.."
ARMCAL=${ARMCAL:-target/release/armcal}
[ -x "$ARMCAL" ] || { echo "build first: cargo build --release -p armcal-cli" >&2; exit 1; }
bash tools/plan_vs_random/setup.sh >/dev/null
exec tools/.venv/bin/python tools/plan_vs_random/harness.py --armcal "$ARMCAL" \
  --out "${OUT:-target/plan_vs_random}" --seeds "${SEEDS:-1,2,3,4}" --poses "${POSES:-30,60,120}" \
  --big "${BIG:-500}" --candidates "${CANDIDATES:-6000}" --cov "${COV:-camera}" --plan-args "${PLAN_ARGS:-}" --tag "${TAG:-default}"

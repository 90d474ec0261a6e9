#!/usr/bin/env bash
# The whole `armcal calibrate` process against a like-for-like Ceres Solver job on the same 500
# simulated Manus measurements, side by side in one run.
#
# Installs Debian's libceres-dev if missing (needs root and the Debian archive), builds armcal, exports
# armcal's problem (model, start values, the free parameters its identifiability keeps, solver settings)
# with the `ceres_problem` example, builds tools/ceres_compare/calib.cc against Ceres with g++, then
# alternates both processes (each pinned to the same core when taskset exists), RUNS times each, and
# prints the minimum and median wall time of each and their ratio, then checks that both found the
# same model.
# Usage: bash tools/ceres_compare/run.sh            (RUNS=15 by default)
set -euo pipefail
cd "$(dirname "$0")/../.."
runs="${RUNS:-15}"
work=target/ceres_compare
mkdir -p "$work"

if ! dpkg -s libceres-dev >/dev/null 2>&1 || ! command -v g++ >/dev/null; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends libceres-dev g++
fi

cargo build --release -q -p armcal-cli --bin armcal
cargo build --release -q -p armcal-calib --example ceres_problem
armcal=target/release/armcal
"$armcal" simulate --model manus --robots 1 --n 500 --out "$work/sim" >/dev/null
train="$work/sim/robot1/train.csv"
target/release/examples/ceres_problem export manus "$train" "$work/problem.txt"
nfree=$(awk '$1 == "free" { print $2 }' "$work/problem.txt")
g++ -std=c++17 -O3 -DNDEBUG -DNFREE="$nfree" -I/usr/include/eigen3 tools/ceres_compare/calib.cc \
  -o "$work/ceres_calib" -lceres -lglog -lgflags -lpthread

pin=()
command -v taskset >/dev/null && pin=(taskset -c 0)
run_armcal() { "${pin[@]}" "$armcal" calibrate --model manus --train "$train" --out "$work/armcal_out" >/dev/null; }
run_ceres() { "${pin[@]}" "$work/ceres_calib" "$work/problem.txt" "$train" "$work/ceres_result.txt" >/dev/null; }
# Wall time of one process, seconds.
timed() {
  local t0=$EPOCHREALTIME
  "$@"
  local t1=$EPOCHREALTIME
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.6f\n", b - a }'
}

run_armcal
run_ceres # warm the page cache for both
a_times=()
c_times=()
for _ in $(seq "$runs"); do
  a_times+=("$(timed run_armcal)")
  c_times+=("$(timed run_ceres)")
done

stats() { printf '%s\n' "$@" | sort -g | awk '{ v[NR] = $1 } END { m = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2; printf "%.2f %.2f", v[1] * 1000, m * 1000 }'; }
read -r a_min a_med <<<"$(stats "${a_times[@]}")"
read -r c_min c_med <<<"$(stats "${c_times[@]}")"
echo "whole process on $(($(wc -l <"$train") - 1)) measurements, $nfree free parameters, $runs runs each, alternating:"
printf '  %-44s min %8.2f ms   median %8.2f ms\n' "armcal calibrate (identifiability, LM, report)" "$a_min" "$a_med" \
  "Ceres 2.1 (autodiff, LM, DENSE_NORMAL_CHOLESKY)" "$c_min" "$c_med"
awk -v a="$a_min" -v c="$c_min" -v am="$a_med" -v cm="$c_med" \
  'BEGIN { printf "  armcal is %.2fx faster (minima), %.2fx (medians)\n", c / a, cm / am }'
grep -E '^round' "$work/ceres_result.txt" | sed 's/^/  ceres /'
grep -E '"iterations"|"termination"' "$work/armcal_out/report.json" | head -2 | tr -s ' ' | sed 's/^/  armcal/'
target/release/examples/ceres_problem check "$work/armcal_out" "$work/ceres_result.txt" "$train"

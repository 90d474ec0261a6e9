#!/usr/bin/env bash
# The whole `armcal calibrate` process against a like-for-like Ceres Solver job on the same 500
# simulated Manus measurements, side by side in one run.
#
# Installs Debian's libceres-dev if missing (needs root and the Debian archive), builds armcal, exports
# armcal's problem (model, start values, the free parameters its identifiability keeps, solver settings)
# with the `ceres_problem` example, builds tools/ceres_compare/calib.cc against Ceres with g++, then
# alternates both processes RUNS times each and prints the minimum and median wall time and CPU time
# (user + sys: what the process itself used, robust when other jobs share the machine) of each and
# their ratios, then checks that both found the same model.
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

# PIN=1 pins both processes to core 0 (quieter on an idle machine, slower when other jobs share it).
pin=()
[ "${PIN:-0}" = 1 ] && command -v taskset >/dev/null && pin=(taskset -c 0)
run_armcal() { "${pin[@]}" "$armcal" calibrate --model manus --train "$train" --out "$work/armcal_out" >/dev/null; }
run_ceres() { "${pin[@]}" "$work/ceres_calib" "$work/problem.txt" "$train" "$work/ceres_result.txt" >/dev/null; }
# CPU seconds (user + sys) of the shell's finished children in a saved `times` output.
children_cpu() { tail -1 "$1" | awk '{ split($1, u, /[ms]/); split($2, s, /[ms]/); printf "%.6f", u[1] * 60 + u[2] + s[1] * 60 + s[2] }'; }
# "wall cpu" seconds of one process (`times` is a builtin: it runs in this shell and starts no process).
timed() {
  local t0 t1
  times >"$work/times0"
  t0=$EPOCHREALTIME
  "$@"
  t1=$EPOCHREALTIME
  times >"$work/times1"
  awk -v a="$t0" -v b="$t1" -v c="$(children_cpu "$work/times0")" -v d="$(children_cpu "$work/times1")" \
    'BEGIN { printf "%.6f %.6f\n", b - a, d - c }'
}

run_armcal
run_ceres # warm the page cache for both
a_wall=() a_cpu=() c_wall=() c_cpu=()
for _ in $(seq "$runs"); do
  read -r w c <<<"$(timed run_armcal)"
  a_wall+=("$w") a_cpu+=("$c")
  read -r w c <<<"$(timed run_ceres)"
  c_wall+=("$w") c_cpu+=("$c")
done

# "min median" in milliseconds.
stats() { printf '%s\n' "$@" | sort -g | awk '{ v[NR] = $1 } END { m = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2; printf "%.2f %.2f", v[1] * 1000, m * 1000 }'; }
read -r aw_min aw_med <<<"$(stats "${a_wall[@]}")"
read -r cw_min cw_med <<<"$(stats "${c_wall[@]}")"
read -r ac_min ac_med <<<"$(stats "${a_cpu[@]}")"
read -r cc_min cc_med <<<"$(stats "${c_cpu[@]}")"
echo "whole process on $(($(wc -l <"$train") - 1)) measurements, $nfree free parameters, $runs runs each, alternating (load: $(cut -d' ' -f1-3 /proc/loadavg)):"
printf '  %-48s %12s %12s %12s %12s\n' "" "wall min" "wall median" "CPU min" "CPU median"
printf '  %-48s %9.2f ms %9.2f ms %9.2f ms %9.2f ms\n' \
  "armcal calibrate (identifiability, LM, report)" "$aw_min" "$aw_med" "$ac_min" "$ac_med" \
  "Ceres 2.1 (autodiff, LM, DENSE_NORMAL_CHOLESKY)" "$cw_min" "$cw_med" "$cc_min" "$cc_med"
awk -v a="$aw_min" -v c="$cw_min" -v am="$aw_med" -v cm="$cw_med" -v ac="$ac_min" -v cc="$cc_min" -v acm="$ac_med" -v ccm="$cc_med" \
  'BEGIN { printf "  armcal is faster by %.2fx (wall minima), %.2fx (wall medians), %.2fx (CPU minima), %.2fx (CPU medians)\n", c / a, cm / am, cc / ac, ccm / acm }'
grep -E '^round' "$work/ceres_result.txt" | sed 's/^/  ceres /'
grep -E '"iterations"|"termination"' "$work/armcal_out/report.json" | head -2 | tr -s ' ' | sed 's/^/  armcal/'
target/release/examples/ceres_problem check "$work/armcal_out" "$work/ceres_result.txt" "$train"

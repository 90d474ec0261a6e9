#!/usr/bin/env bash
# SO-101 vs Manus error against the truth through the real CLI chain, over several seeds:
#   armcal plan --model M --max-poses N --no-early-stop --seed S
#   armcal capture --rig sim --model M --robot-seed S          (rendered frames, joints read back)
#   armcal calibrate --model M --train measurements.csv --test <truth positions> [--terms T]
# The error against the truth is the calibrated model's mean distance to the capture's truth.toml
# at 500 joint states uniform over the joint limits (as the library test
# so101_error_vs_truth_is_within_1_5_times_the_manus_for_the_same_poses does), and at 300 states the
# camera sees ("view", from `armcal simulate`'s visible sampling).
#
# Environment: SEEDS (default "1 2 3 4 5 6"), POSES ("40 60"), TERMS ("auto"; e.g. "auto geometry"),
# OUT (target/so101_ratio), ARMCAL (target/release/armcal), PLAN_ARGS / CAPTURE_ARGS / CALIB_ARGS
# (extra flags for every run), TAG (name of the calibration folder, default the terms),
# PLAN_BENCH_DIR / CAPTURE_BENCH_DIR (plan / capture on <dir>/<model>.toml instead of the built-in bench).
# Captures are kept and reused: delete OUT (or a session folder) to capture again.
set -euo pipefail
cd "$(dirname "$0")/../.."
ARMCAL=${ARMCAL:-target/release/armcal}
OUT=${OUT:-target/so101_ratio}
SEEDS=${SEEDS:-"1 2 3 4 5 6"}
POSES=${POSES:-"40 60"}
TERMS=${TERMS:-auto}
PLAN_ARGS=${PLAN_ARGS:-}
CAPTURE_ARGS=${CAPTURE_ARGS:-}
CALIB_ARGS=${CALIB_ARGS:-}
H="python3 tools/so101_ratio/helper.py"
[ -x "$ARMCAL" ] || { echo "build first: cargo build --release -p armcal-cli" >&2; exit 1; }
mkdir -p "$OUT"
log="$OUT/log.txt"

# Test joint states per model: uniform over the limits, and where the camera sees the tool.
for m in manus so101; do
  d="$OUT/$m"
  mkdir -p "$d"
  if [ ! -f "$d/full_q.csv" ]; then
    "$ARMCAL" export --model "$m" --format toml --out "$d/nominal.toml" >>"$log"
    $H joints "$d/nominal.toml" 500 5 "$d/full_q.csv"
    "$ARMCAL" simulate --model "$m" --robots 1 --n 300 --seed 777 --out "$d/sim" >>"$log"
    $H strip "$(ls "$d"/sim/*/test.csv | head -1)" "$d/view_q.csv"
  fi
done

mean() { awk '{s+=$1; n++} END {if (n) printf "%.3f", s/n; else printf "nan"}'; }

for terms in $TERMS; do
  tag=${TAG:-$terms}
  for n in $POSES; do
    echo
    echo "== $n poses, --terms $terms ${CALIB_ARGS:+($CALIB_ARGS)} ${PLAN_ARGS:+plan: $PLAN_ARGS} ${CAPTURE_ARGS:+capture: $CAPTURE_ARGS}"
    printf "%-5s %9s %9s %10s %10s %7s %10s %10s %7s\n" seed manus_acc so101_acc manus_mm so101_mm ratio manus_view so101_view ratio_v
    ratios=""; ratios_v=""
    for s in $SEEDS; do
      declare -A acc full view
      for m in manus so101; do
        d="$OUT/$m/n$n/s$s"
        pb=""; cb=""
        [ -z "${PLAN_BENCH_DIR:-}" ] || pb="--bench $PLAN_BENCH_DIR/$m.toml"
        [ -z "${CAPTURE_BENCH_DIR:-}" ] || cb="--bench $CAPTURE_BENCH_DIR/$m.toml"
        mkdir -p "$d"
        if [ ! -f "$d/session/measurements.csv" ]; then
          rm -rf "$d/plan" "$d/session"
          # shellcheck disable=SC2086
          "$ARMCAL" plan --model "$m" --max-poses "$n" --no-early-stop --seed "$s" $pb $PLAN_ARGS --out "$d/plan" >>"$log"
          # shellcheck disable=SC2086
          "$ARMCAL" capture --rig sim --model "$m" --plan "$d/plan/plan.csv" --session "$d/session" \
            --robot-seed "$s" $cb $CAPTURE_ARGS >>"$log" 2>"$d/capture.err" \
            || { echo "capture failed: $d/capture.err" >&2; tail -20 "$d/capture.err" >&2; exit 1; }
        fi
        planned=$(($(wc -l <"$d/plan/plan.csv") - 1))
        accepted=$(($(wc -l <"$d/session/measurements.csv") - 1))
        acc[$m]="$accepted/$planned"
        "$ARMCAL" predict --model "$d/session/truth.toml" --joints "$OUT/$m/full_q.csv" --out "$d/truth_full.csv" >>"$log"
        "$ARMCAL" predict --model "$d/session/truth.toml" --joints "$OUT/$m/view_q.csv" --out "$d/truth_view.csv" >>"$log"
        c="$d/cal-$tag"
        # shellcheck disable=SC2086
        "$ARMCAL" calibrate --model "$m" --train "$d/session/measurements.csv" --test "$d/truth_full.csv" \
          --truth-model "$d/session/truth.toml" --terms "$terms" $CALIB_ARGS --out "$c" >"$c.txt" 2>&1 \
          || { echo "calibrate failed: $c.txt" >&2; cat "$c.txt" >&2; exit 1; }
        full[$m]=$(jq -r '.vs_truth.mean_mm' "$c/report.json")
        "$ARMCAL" predict --model "$c/model.toml" --joints "$OUT/$m/view_q.csv" --out "$d/cal_view-$tag.csv" >>"$log"
        view[$m]=$($H dist "$d/cal_view-$tag.csv" "$d/truth_view.csv" | cut -d' ' -f1)
      done
      r=$(awk -v a="${full[so101]}" -v b="${full[manus]}" 'BEGIN {printf "%.2f", a / b}')
      rv=$(awk -v a="${view[so101]}" -v b="${view[manus]}" 'BEGIN {printf "%.2f", a / b}')
      ratios="$ratios$r"$'\n'; ratios_v="$ratios_v$rv"$'\n'
      printf "%-5s %9s %9s %10.3f %10.3f %7s %10.3f %10.3f %7s\n" "$s" "${acc[manus]}" "${acc[so101]}" \
        "${full[manus]}" "${full[so101]}" "$r" "${view[manus]}" "${view[so101]}" "$rv"
      echo "$n $terms $s ${full[manus]} ${full[so101]} ${view[manus]} ${view[so101]}" >>"$OUT/results-$tag.txt"
    done
    echo "mean ratio (joint range): $(printf '%s' "$ratios" | mean)   mean ratio (in view): $(printf '%s' "$ratios_v" | mean)"
    awk -v n="$n" -v t="$terms" '$1 == n && $2 == t {a += $4; b += $5; c += $6; d += $7; k++}
      END {if (k) printf "ratio of the mean errors: joint range %.2f (so101 %.3f mm / manus %.3f mm), in view %.2f\n", b / a, b / k, a / k, d / c}' \
      <(tail -n "$(echo $SEEDS | wc -w)" "$OUT/results-$tag.txt")
  done
done

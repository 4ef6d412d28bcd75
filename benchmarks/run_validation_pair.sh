#!/usr/bin/env bash
# A candidate change against a release, on the validation seed only: the way a choice
# (data, labels, recipe, a detection setting) is made without touching the test seed.
# Each checkpoint's checked-detection threshold is chosen by the release rule on its tuning
# rounds (tune_checked_threshold in benchmarks/_runs.sh; a checkpoint that has one keeps it);
# then pile-pile-val and packed-packed-val (TUNE_SEED, the validation seed 11; the training
# objects) run once at 0.05 with --max-grasps 1 and are read at each checkpoint's threshold,
# so the two rows play the same rounds; tables with the paired difference A − B. Every stage
# resumes after a kill: rerun the same command.
#
#   benchmarks/run_validation_pair.sh \
#     candidate=runs/miscgrasp_skip_infonce_drop_approach_40.safetensors \
#     release=models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors
#
# Environment: RUNS (out/validation_pair), OUT (benchmarks/results/validation_pair), TUNE_SEED
# (11), ROUNDS (100 an experiment), EXPERIMENTS (pile-pile-val packed-packed-val), WORKERS
# (1 a run), PARALLEL (0; 1: the experiments side by side, one process each, logs in RUNS),
# PY, MISCGRASP_OBJECTS_ROOT.
# Cost on this 2-core machine, a checkpoint: tuning ≈ 10 core-minutes; 100 rounds at 0.05
# ≈ 17 core-minutes of pile-pile-val and ≈ 15 of packed-packed-val (the skip ablation).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benchmarks/_runs.sh
. benchmarks/_runs.sh
PY=${PY:-.venv/bin/python}
TUNE_SEED=${TUNE_SEED:-11}
RUNS=${RUNS:-out/validation_pair}
OUT=${OUT:-benchmarks/results/validation_pair}
ROUNDS=${ROUNDS:-100}
WORKERS=${WORKERS:-1}
PARALLEL=${PARALLEL:-0}
EXPERIMENTS=${EXPERIMENTS:-"pile-pile-val packed-packed-val"}
export MISCGRASP_OBJECTS_ROOT=${MISCGRASP_OBJECTS_ROOT:-../shared/objects}
[ $# -eq 2 ] || { sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 2; }
LOW=(--detection checked --threshold 0.05 --max-grasps 1 --workers "$WORKERS")

for spec in "$@"; do
  [ -f "${spec#*=}" ] || { echo "no checkpoint ${spec#*=} (argument $spec)" >&2; exit 2; }
done
for spec in "$@"; do
  tune_checked_threshold "${spec%%=*}" "${spec#*=}" "$RUNS/tune" "${LOW[@]}"
done

play() {  # $1 = experiment, $2 $3 = NAME=CHECKPOINT: both rows' rounds at 0.05
  local exp=$1 spec
  shift
  for spec in "$@"; do
    echo "== $exp / ${spec%%=*} at 0.05 (read at $(checked_threshold "${spec#*=}"))"
    "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" --checkpoint "${spec#*=}" \
      --name "${spec%%=*}+checked-low" "${LOW[@]}" --seed "$TUNE_SEED" --out "$RUNS" \
      --rounds "$ROUNDS"
  done
}

if [ "$PARALLEL" = 1 ]; then
  mkdir -p "$RUNS"
  pids=()
  for exp in $EXPERIMENTS; do
    play "$exp" "$@" > "$RUNS/$exp.log" 2>&1 &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do
    wait "$pid" || { echo "rounds failed: see $RUNS/*.log" >&2; exit 1; }
  done
else
  for exp in $EXPERIMENTS; do play "$exp" "$@"; done
fi
for spec in "$@"; do
  name=${spec%%=*}; threshold=$(checked_threshold "${spec#*=}")
  for exp in $EXPERIMENTS; do
    "$PY" -m miscgrasp_drake.cli threshold-sweep "$RUNS/$exp/$name+checked-low" \
      --thresholds "$threshold" --derive "$threshold" --derive-into "$RUNS/derived" \
      --name "$name+checked" > /dev/null
  done
done
"$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$RUNS/derived" --out "$OUT" \
  --pairs "${1%%=*}+checked:${2%%=*}+checked"

#!/usr/bin/env bash
# The release protocol, end to end, for any checkpoints: choose each
# checkpoint's checked-detection threshold on validation rounds of the *training* objects
# (TUNE_SEED, the validation seed 11: 80 procedural singles and 30 rounds of pile-pile-val,
# the paper's piles of vgn-pile-train) and record it in the
# checkpoint's header (models/tools/record_checked_threshold.py); run every benchmark once at
# threshold 0.05 with --max-grasps 1 (SEED, the test seed 23: the same scenes for every row,
# no choice made on them); read each run
# at its checkpoint's threshold (`miscgrasp threshold-sweep --derive`: a round at T is the
# first part of the same round at any lower threshold); tables with the top-down heuristic
# and the paired differences. Every stage resumes after a kill: rerun the same command.
#
#   benchmarks/run_calibrated_benchmark.sh \
#     miscgrasp-skip=models/checkpoints/miscgrasp_skip_40.safetensors \
#     vgn=models/checkpoints/vgn_40.safetensors
#
#   benchmarks/run_calibrated_benchmark.sh snapshot  # the rounds so far (tuning and test
#                                                    # runs at 0.05) into SNAPSHOT (git)
#
# Runs are named NAME+checked-low (at 0.05) and NAME+checked (derived). A study that cannot
# finish on one machine is snapshotted and committed with its checkpoints (whose headers hold
# the thresholds chosen so far); the same command on another machine copies the snapshot's
# rounds into RUNS where that lacks them, continues, and drops the snapshot once its tables
# are written. A checkpoint whose header already holds a checked-detection threshold keeps it
# and skips the tuning rounds (RECORD=again runs them and chooses anew, rewriting the header).
# Environment: PROTOCOL (paper; giga: GIGA's side view and noise, Pile and Packed only, run
# folders EXPERIMENT-giga), SEED (23), TUNE_SEED (11), RUNS (out/calibrated), OUT
# (benchmarks/results/calibrated), SNAPSHOT ($OUT/unfinished), WORKERS (2), ROUNDS_MULTI
# (100: Pile-Pile, Packed-Packed), ROUNDS_ADV (100: EGAD+Adv-Pile), TUNE_SINGLE (80),
# TUNE_PILE (30), EXPERIMENTS (all four), RUNTIME (torch; openvino: the networks compiled by
# OpenVINO, 1.1–2× faster detection, for the tuning and the test rounds alike: a study keeps
# one runtime), PY, MISCGRASP_OBJECTS_ROOT.
# Cost on this 2-core machine: ~2 core-hours a checkpoint (tuning ~10 min; Pile 28, Packed 35,
# EGAD+Adv 32, EGAD-Single 5 core-minutes of rounds for MISCGrasp-skip), the heuristic ~20.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benchmarks/_runs.sh
. benchmarks/_runs.sh
PY=${PY:-.venv/bin/python}
SEED=${SEED:-23}
TUNE_SEED=${TUNE_SEED:-11}
RUNS=${RUNS:-out/calibrated}
OUT=${OUT:-benchmarks/results/calibrated}
SNAPSHOT=${SNAPSHOT:-$OUT/unfinished}
WORKERS=${WORKERS:-2}
PROTOCOL=${PROTOCOL:-paper}
RUNTIME=${RUNTIME:-torch}
SUFFIX=; [ "$PROTOCOL" = paper ] || SUFFIX=-$PROTOCOL
if [ "$PROTOCOL" = paper ]; then
  EXPERIMENTS=${EXPERIMENTS:-"pile-pile packed-packed egad-adv-pile egad-single"}
else
  EXPERIMENTS=${EXPERIMENTS:-"pile-pile packed-packed"}
fi
export MISCGRASP_OBJECTS_ROOT=${MISCGRASP_OBJECTS_ROOT:-../shared/objects}
[ $# -ge 1 ] || { sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 2; }
if [ "$1" = snapshot ]; then
  n=$(snapshot_runs "$RUNS" "$SNAPSHOT" "$RUNS"/tune/*/* "$RUNS"/bench/*/*)
  [ "$n" -gt 0 ] || { echo "no rounds under $RUNS/tune or $RUNS/bench" >&2; exit 2; }
  echo "$n runs in $SNAPSHOT (commit it with the checkpoints: the same benchmark command continues them)"
  exit 0
fi
continue_runs "$SNAPSHOT" "$RUNS"
LOW=(--detection checked --threshold 0.05 --max-grasps 1 --workers "$WORKERS"
     --protocol "$PROTOCOL" --runtime "$RUNTIME")
miscgrasp() { "$PY" -m miscgrasp_drake.cli "$@"; }
rounds_of() {
  case $1 in
    egad-single) ;;
    egad-adv-pile) echo "--rounds ${ROUNDS_ADV:-100}" ;;
    *) echo "--rounds ${ROUNDS_MULTI:-100}" ;;
  esac
}

for exp in $EXPERIMENTS; do
  echo "== $exp / top-down"
  # shellcheck disable=SC2046
  miscgrasp evaluate --experiment "$exp" --planner top-down --name top-down --seed "$SEED" \
    --workers "$WORKERS" --protocol "$PROTOCOL" --out "$RUNS/bench" $(rounds_of "$exp")
done

pairs=()
for spec in "$@"; do
  name=${spec%%=*}; ckpt=${spec#*=}
  [ -f "$ckpt" ] || { echo "no checkpoint $ckpt (argument $spec)" >&2; exit 2; }
  # The tuning rounds only choose the threshold: a checkpoint that has one skips them.
  tune_checked_threshold "$name" "$ckpt" "$RUNS/tune" "${LOW[@]}"
  threshold=$(checked_threshold "$ckpt")
  for exp in $EXPERIMENTS; do
    echo "== $exp / $name at 0.05 (read at $threshold)"
    # shellcheck disable=SC2046
    miscgrasp evaluate --experiment "$exp" --checkpoint "$ckpt" --name "$name+checked-low" \
      "${LOW[@]}" --seed "$SEED" --out "$RUNS/bench" $(rounds_of "$exp")
  done
  for exp in $EXPERIMENTS; do
    miscgrasp threshold-sweep "$RUNS/bench/$exp$SUFFIX/$name+checked-low" --thresholds "$threshold" \
      --derive "$threshold" --derive-into "$RUNS/derived" --name "$name+checked" > /dev/null
  done
  pairs+=("$name+checked:top-down")
done
for exp in $EXPERIMENTS; do
  mkdir -p "$RUNS/derived/$exp$SUFFIX"
  rm -rf "$RUNS/derived/$exp$SUFFIX/top-down"
  cp -r "$RUNS/bench/$exp$SUFFIX/top-down" "$RUNS/derived/$exp$SUFFIX/"
done
# Every pair of checkpoints too, in the order given (first minus second). Training seeds
# (NAME@sK): seed K of one method against seed K of another (the same rounds), never two seeds
# of one method; and each seeded method as a whole (its seed mean, a t interval across seeds)
# against the heuristic and the other methods.
base_of() { local n=${1%%=*}; echo "${n%@s*}"; }
seed_of() { local n=${1%%=*}; [[ $n == *@s* ]] && echo "${n##*@s}" || echo; }
bases=()
for ((i = 1; i <= $#; i++)); do
  for ((j = i + 1; j <= $#; j++)); do
    a=${!i}; b=${!j}
    if [ "$(base_of "$a")" != "$(base_of "$b")" ] && [ "$(seed_of "$a")" = "$(seed_of "$b")" ]; then
      pairs+=("${a%%=*}+checked:${b%%=*}+checked")
    fi
  done
  if [ -n "$(seed_of "${!i}")" ] && [[ " ${bases[*]} " != *" $(base_of "${!i}") "* ]]; then
    bases+=("$(base_of "${!i}")")
  fi
done
for ((i = 0; i < ${#bases[@]}; i++)); do
  pairs+=("${bases[i]}+checked:top-down")
  for ((j = i + 1; j < ${#bases[@]}; j++)); do
    pairs+=("${bases[i]}+checked:${bases[j]}+checked")
  done
done
miscgrasp benchmark-tables --runs "$RUNS/derived" --out "$OUT" \
  --classes benchmarks/results/egad_classes.csv --pairs "$(IFS=,; echo "${pairs[*]}")"
# Every snapshotted run is complete now (in RUNS): the tables supersede the snapshot.
rm -rf "$SNAPSHOT"
# The SR-against-DR curves over every threshold: benchmarks/threshold_sweep.py --bench
# "$RUNS/bench" --tune "$RUNS/tune" --methods NAME-low,... (writes results/threshold_sweep.*).

#!/bin/sh
# The learning curve's training runs (benchmarks/learning_curve.py scores them): one network
# on nested subsets of the shipped antipodal data (the first 50 / 150 scenes of each of
# ap_pile and ap_packed, then all of them) for two step budgets, one thread each run, in turn.
# Every run resumes after a kill: rerun the same command.
#
#   NET=vgn STEPS="750 3000" models/tools/learning_curve.sh      # ~1 core-hour for VGN
#
# Needs the volumes: miscgrasp dataset rebuild datasets/ap_pile data/ap_pile (and ap_packed).
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
NET=${NET:-vgn}
STEPS=${STEPS:-750 3000}
SIZES=${SIZES:-100 300 all}
DATA=${DATA:-data}
RUNS=${RUNS:-runs/lc}
FLAGS=""
[ "$NET" = vgn ] && FLAGS="--channels-last"   # faster for VGN only (training.md)
mkdir -p "$RUNS"
for steps in $STEPS; do
  for size in $SIZES; do
    if [ "$size" = all ]; then
      train_data="$DATA/ap_pile,$DATA/ap_packed"
    else
      for t in pile packed; do
        "$PY" -m miscgrasp_drake.cli dataset head "$DATA/ap_$t" "$DATA/lc${size}_ap_$t" \
          --scenes $((size / 2)) > /dev/null
      done
      train_data="$DATA/lc${size}_ap_pile,$DATA/lc${size}_ap_packed"
    fi
    OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli train --model "$NET" --data "$train_data" \
      --out "$RUNS/${NET}_${size}_${steps}" --config models/checkpoints/train_cpu_40.yaml \
      --steps "$steps" --num-threads 1 --no-progress $FLAGS \
      >> "$RUNS/${NET}_${size}_${steps}.log" 2>&1
  done
done

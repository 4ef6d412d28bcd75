#!/usr/bin/env bash
# Runs the paper's four simulated experiments (§IV) for each given checkpoint, then writes the
# result tables (Markdown, CSV, PNG) into benchmarks/results/.
#
#   benchmarks/run_paper_experiments.sh miscgrasp=runs/misc vgn=runs/vgn [giga=runs/giga]
#
# Each argument is NAME=CHECKPOINT (a checkpoint file or a training run folder). NAME labels
# the method in the tables; miscgrasp, vgn, vgn-vgn-data and giga are shown next to the
# paper's rows. Every model sees the same scenes (same SEED). Runs resume after a kill.
#
# Environment: SEED (0), WORKERS (parallel rounds, 2), DEVICE (cpu), RUNS (out/benchmark),
# ROUNDS (empty = the paper's 147 / 100; set e.g. 10 for a quick look),
# EXPERIMENTS (all four), BACKEND (local | ray), TABLES_OUT (benchmarks/results),
# THRESHOLD (detection threshold; default: each checkpoint's calibrated one, else 0.9), GEOMETRIC_CHECK (1: drop grasps that close on
# nothing or collide, not in the paper), MISCGRASP_OBJECTS_ROOT (../shared/objects),
# PROTOCOL (paper | giga: GIGA's 5 objects, one noisy side view; giga defines pile-pile and
# packed-packed only, the default EXPERIMENTS then). Oracle and heuristic rows:
# benchmarks/run_oracle.sh with the same RUNS and SEED. Training seeds: name the runs
# NAME@s0, NAME@s1, ... (one checkpoint each) and the tables merge them into one row.
# The EGAD-Single score needs benchmarks/results/egad_classes.csv (`miscgrasp egad-classes`).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$#" -eq 0 ]; then
  sed -n '2,20p' "$0"
  exit 2
fi
PY=${PY:-.venv/bin/python}
SEED=${SEED:-0}
WORKERS=${WORKERS:-2}
DEVICE=${DEVICE:-cpu}
RUNS=${RUNS:-out/benchmark}
BACKEND=${BACKEND:-local}
PROTOCOL=${PROTOCOL:-paper}
if [ "$PROTOCOL" = giga ]; then
  EXPERIMENTS=${EXPERIMENTS:-"pile-pile packed-packed"}
else
  EXPERIMENTS=${EXPERIMENTS:-"egad-single pile-pile packed-packed egad-adv-pile"}
fi
export MISCGRASP_OBJECTS_ROOT=${MISCGRASP_OBJECTS_ROOT:-../shared/objects}
rounds_flag=()
if [ -n "${ROUNDS:-}" ]; then rounds_flag=(--rounds "$ROUNDS"); fi
if [ -n "${GEOMETRIC_CHECK:-}" ]; then rounds_flag+=(--geometric-check); fi
if [ -n "${THRESHOLD:-}" ]; then rounds_flag+=(--threshold "$THRESHOLD"); fi

for spec in "$@"; do
  name=${spec%%=*}
  ckpt=${spec#*=}
  for exp in $EXPERIMENTS; do
    echo "== $exp / $name ($ckpt)"
    nice "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" --protocol "$PROTOCOL" \
      --checkpoint "$ckpt" \
      --name "$name" --device "$DEVICE" --seed "$SEED" --workers "$WORKERS" \
      --backend "$BACKEND" --out "$RUNS" "${rounds_flag[@]}"
  done
done
"$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$RUNS" --out "${TABLES_OUT:-benchmarks/results}"

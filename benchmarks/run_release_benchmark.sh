#!/usr/bin/env bash
# The clutter-removal runs behind the README's table of the released checkpoints: each
# released network (with the network's own rotation, and with refine_yaw) and the top-down
# heuristic on the same scenes (same SEED), then the tables with intervals and paired
# differences. Resumes after a kill (rerun the same command).
#
#   benchmarks/run_release_benchmark.sh
#
# Environment: ROUNDS_MULTI (100: Pile-Pile, Packed-Packed), ROUNDS_ADV (100:
# EGAD+Adv-Pile), EXPERIMENTS, PLANNERS (vgn vgn+refine miscgrasp miscgrasp+refine
# top-down), WORKERS (2), RUNS (out/benchmark), SEED (0), MISCGRASP_OBJECTS_ROOT.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
RUNS=${RUNS:-out/benchmark}
SEED=${SEED:-0}
WORKERS=${WORKERS:-2}
EXPERIMENTS=${EXPERIMENTS:-"pile-pile packed-packed egad-adv-pile egad-single"}
PLANNERS=${PLANNERS:-"vgn+refine miscgrasp+refine top-down vgn miscgrasp"}
export MISCGRASP_OBJECTS_ROOT=${MISCGRASP_OBJECTS_ROOT:-../shared/objects}
CKPT=models/checkpoints

for exp in $EXPERIMENTS; do
  case $exp in
    egad-single) rounds=() ;;
    egad-adv-pile) rounds=(--rounds "${ROUNDS_ADV:-100}") ;;
    *) rounds=(--rounds "${ROUNDS_MULTI:-100}") ;;
  esac
  for planner in $PLANNERS; do
    case $planner in
      top-down) what=(--planner top-down --name top-down) ;;
      *+refine) m=${planner%+refine}; what=(--checkpoint "$CKPT/${m}_40.safetensors" --name "$planner" --refine-yaw) ;;
      *) what=(--checkpoint "$CKPT/${planner}_40.safetensors" --name "$planner") ;;
    esac
    echo "== $exp / $planner"
    "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" "${what[@]}" --seed "$SEED" \
      --workers "$WORKERS" --out "$RUNS" "${rounds[@]}"
  done
done
"$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$RUNS" --out benchmarks/results \
  --pairs "miscgrasp+refine:vgn+refine,vgn+refine:top-down,miscgrasp+refine:top-down,vgn+refine:vgn"

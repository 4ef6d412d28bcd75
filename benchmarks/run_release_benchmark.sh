#!/usr/bin/env bash
# The clutter-removal runs behind the README's tables of the released checkpoints: each
# released network with the paper's detection, with refine_yaw, and with the checked
# detection (--detection checked --threshold 0.4), and the top-down heuristic, on the same
# scenes (same SEED), then the tables with intervals and paired differences. Resumes after a
# kill (rerun the same command).
#
#   SEED=1 RUNS=out/benchmark_s1 OUT=benchmarks/results/seed1 \
#     PLANNERS="top-down vgn vgn+checked miscgrasp miscgrasp+checked" \
#     benchmarks/run_release_benchmark.sh      # the README's seed-1 table
#
# Environment: ROUNDS_MULTI (100: Pile-Pile, Packed-Packed), ROUNDS_ADV (100:
# EGAD+Adv-Pile), EXPERIMENTS, PLANNERS (vgn vgn+refine vgn+checked miscgrasp
# miscgrasp+refine miscgrasp+checked top-down), WORKERS (2), RUNS (out/benchmark), OUT
# (benchmarks/results), SEED (0), MISCGRASP_OBJECTS_ROOT.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
RUNS=${RUNS:-out/benchmark}
OUT=${OUT:-benchmarks/results}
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
      *+checked) m=${planner%+checked}; what=(--checkpoint "$CKPT/${m}_40.safetensors" --name "$planner" --detection checked --threshold 0.4) ;;
      *) what=(--checkpoint "$CKPT/${planner}_40.safetensors" --name "$planner") ;;
    esac
    echo "== $exp / $planner"
    "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" "${what[@]}" --seed "$SEED" \
      --workers "$WORKERS" --out "$RUNS" "${rounds[@]}"
  done
done
"$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$RUNS" --out "$OUT" \
  --classes benchmarks/results/egad_classes.csv \
  --pairs "miscgrasp+refine:vgn+refine,vgn+refine:top-down,miscgrasp+refine:top-down,vgn+refine:vgn,vgn+checked:top-down,vgn+checked:vgn,vgn:top-down,miscgrasp+checked:top-down,miscgrasp+checked:miscgrasp,miscgrasp+checked:vgn+checked"

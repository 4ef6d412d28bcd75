#!/usr/bin/env bash
# The harness's ceiling and the heuristic floor: runs the look-ahead oracle
# (`miscgrasp evaluate --planner oracle`) and the top-down heuristic on the clutter-removal
# experiments, then rewrites the result tables (benchmarks/results/benchmark_*.md), where
# both are rows beside the checkpoints' runs under the same RUNS folder.
#
#   benchmarks/run_oracle.sh                       # paper protocol, all four experiments
#   PROTOCOL=giga benchmarks/run_oracle.sh         # GIGA's protocol (pile-pile, packed-packed)
#   ROUNDS=3 EXPERIMENTS=pile-pile benchmarks/run_oracle.sh   # a quick look
#
# Environment: PROTOCOL (paper | giga | both; paper), EXPERIMENTS (paper: egad-single
# egad-adv-pile pile-pile packed-packed; giga: pile-pile packed-packed), ROUNDS (empty = the
# experiment's 147 / 100), SEED (0: the same scenes as run_paper_experiments.sh), WORKERS (2), RUNS
# (out/benchmark), ORACLE_TRIALS (K = 100 look-ahead trials per grasp), ORACLE_VIEWS (clean:
# six noise-free views; protocol: the protocol's cameras and noise), HEURISTIC (1: also the
# top-down heuristic; 0: not), TABLES_OUT (benchmarks/results), MISCGRASP_OBJECTS_ROOT
# (../shared/objects). Runs resume after a kill. Measured cost: see the oracle table's
# s/round column (≈ 5–15 s of look-ahead per grasp attempt on one core).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
SEED=${SEED:-0}
WORKERS=${WORKERS:-2}
RUNS=${RUNS:-out/benchmark}
PROTOCOL=${PROTOCOL:-paper}
ORACLE_TRIALS=${ORACLE_TRIALS:-100}
ORACLE_VIEWS=${ORACLE_VIEWS:-clean}
HEURISTIC=${HEURISTIC:-1}
export MISCGRASP_OBJECTS_ROOT=${MISCGRASP_OBJECTS_ROOT:-../shared/objects}
rounds_flag=()
if [ -n "${ROUNDS:-}" ]; then rounds_flag=(--rounds "$ROUNDS"); fi
oracle_name=oracle
if [ "$ORACLE_VIEWS" != clean ]; then oracle_name=oracle-$ORACLE_VIEWS; fi

protocols=$PROTOCOL
if [ "$PROTOCOL" = both ]; then protocols="paper giga"; fi
for protocol in $protocols; do
  if [ "$protocol" = giga ]; then default_exps="pile-pile packed-packed"
  else default_exps="egad-single egad-adv-pile pile-pile packed-packed"; fi
  for exp in ${EXPERIMENTS:-$default_exps}; do
    echo "== $exp ($protocol) / oracle (K=$ORACLE_TRIALS, $ORACLE_VIEWS views)"
    nice "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" --protocol "$protocol" \
      --planner oracle --oracle-trials "$ORACLE_TRIALS" --oracle-views "$ORACLE_VIEWS" \
      --name "$oracle_name" --seed "$SEED" --workers "$WORKERS" --out "$RUNS" \
      "${rounds_flag[@]}"
    if [ "$HEURISTIC" = 1 ]; then
      echo "== $exp ($protocol) / top-down heuristic"
      nice "$PY" -m miscgrasp_drake.cli evaluate --experiment "$exp" --protocol "$protocol" \
        --planner top-down --seed "$SEED" --workers "$WORKERS" --out "$RUNS" \
        "${rounds_flag[@]}"
    fi
  done
done
"$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$RUNS" --out "${TABLES_OUT:-benchmarks/results}"

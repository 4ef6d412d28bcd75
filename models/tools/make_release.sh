#!/bin/sh
# Rebuilds the released CPU checkpoints (models/checkpoints/MODEL_CARD.md) from nothing.
# Every stage resumes after a kill: rerun the same command.
#
#   models/tools/make_release.sh data    # pile and packed training scenes, one process each
#   models/tools/make_release.sh train   # MISCGrasp, then VGN: same data, same steps
#   models/tools/make_release.sh release # float16 safetensors into models/checkpoints/
#
# Environment: PILE (285) and PACKED (235) scene indices, STEPS (1200), THREADS (nproc),
# DATA (data), RUNS (runs), MISCGRASP_OBJECTS_ROOT (../shared/objects: needs the VGN
# pile/packed training meshes).
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
PILE=${PILE:-285}
PACKED=${PACKED:-235}
STEPS=${STEPS:-1200}
THREADS=${THREADS:-$(nproc)}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
export MISCGRASP_OBJECTS_ROOT="${MISCGRASP_OBJECTS_ROOT:-$(pwd)/../shared/objects}"

generate() {  # $1 = pile | packed, $2 = scene indices
  OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli generate-data "$DATA/train_$1" --scene-type "$1" \
    --scenes "$2" --object-sets "procedural,vgn-$1-train" --workers 1 --seed 0 --no-progress
}

train() {  # $1 = network name
  "$PY" -m miscgrasp_drake.cli train --model "$1" --data "$DATA/train_pile,$DATA/train_packed" \
    --out "$RUNS/release_$1_40" --config models/checkpoints/train_cpu_40.yaml \
    --steps "$STEPS" --num-threads "$THREADS" --no-progress
}

case "${1:-}" in
  data)
    mkdir -p "$DATA"
    generate pile "$PILE" >> "$DATA/pile.log" 2>&1 & a=$!
    generate packed "$PACKED" >> "$DATA/packed.log" 2>&1 & b=$!
    wait "$a"; wait "$b" ;;
  train)
    mkdir -p "$RUNS"
    # One after the other with all cores: on 2 cores that beats two 1-thread runs.
    train miscgrasp >> "$RUNS/release_miscgrasp_40.log" 2>&1
    train vgn >> "$RUNS/release_vgn_40.log" 2>&1 ;;
  release)
    for m in miscgrasp vgn; do
      "$PY" models/tools/release_checkpoint.py "$RUNS/release_${m}_40" \
        "models/checkpoints/${m}_40.safetensors"
    done ;;
  *)
    sed -n '2,10p' "$0"
    exit 2 ;;
esac

#!/bin/sh
# Rebuilds the released CPU checkpoints (models/checkpoints/MODEL_CARD.md) from nothing.
# Every stage resumes after a kill: rerun the same command.
#
#   models/tools/make_release.sh data    # pile and packed training scenes, one process each
#   models/tools/make_release.sh train   # MISCGrasp and VGN, same data, same steps, concurrently
#   models/tools/make_release.sh release # float16 safetensors into models/checkpoints/
#
# Environment: PILE (300) and PACKED (255) scene indices, STEPS (1500), DATA (data),
# RUNS (runs), MISCGRASP_OBJECTS_ROOT (../shared/objects: needs vgn/pile/train, vgn/packed/train).
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
PILE=${PILE:-300}
PACKED=${PACKED:-255}
STEPS=${STEPS:-1500}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
export MISCGRASP_OBJECTS_ROOT="${MISCGRASP_OBJECTS_ROOT:-$(pwd)/../shared/objects}"
export OMP_NUM_THREADS=1

generate() {  # $1 = pile | packed, $2 = scene indices
  "$PY" -m miscgrasp_drake.cli generate-data "$DATA/train_$1" --scene-type "$1" \
    --scenes "$2" --object-sets "procedural,vgn-$1-train" --workers 1 --seed 0 --no-progress
}

train() {  # $1 = network name
  "$PY" -m miscgrasp_drake.cli train --model "$1" --data "$DATA/train_pile,$DATA/train_packed" \
    --out "$RUNS/release_$1_40" --config models/checkpoints/train_cpu_40.yaml \
    --steps "$STEPS" --num-threads 1 --no-progress
}

case "${1:-}" in
  data)
    mkdir -p "$DATA"
    generate pile "$PILE" >> "$DATA/pile.log" 2>&1 & a=$!
    generate packed "$PACKED" >> "$DATA/packed.log" 2>&1 & b=$!
    wait "$a"; wait "$b" ;;
  train)
    mkdir -p "$RUNS"
    train miscgrasp >> "$RUNS/release_miscgrasp_40.log" 2>&1 & a=$!
    train vgn >> "$RUNS/release_vgn_40.log" 2>&1 & b=$!
    wait "$a"; wait "$b" ;;
  release)
    for m in miscgrasp vgn; do
      "$PY" models/tools/release_checkpoint.py "$RUNS/release_${m}_40" \
        "models/checkpoints/${m}_40.safetensors"
    done ;;
  *)
    sed -n '2,10p' "$0"
    exit 2 ;;
esac

#!/bin/sh
# Rebuilds the released CPU checkpoints (models/checkpoints/MODEL_CARD.md) from nothing.
# Every stage resumes after a kill: rerun the same command.
#
#   models/tools/make_release.sh data     # pile and packed scenes (antipodal proposals), one process each
#   models/tools/make_release.sh train    # MISCGrasp and VGN side by side, 1 thread each: same data, same wall time
#   models/tools/make_release.sh release  # float16 safetensors + calibrated threshold into models/checkpoints/
#   models/tools/make_release.sh skip     # miscgrasp_skip_40: 500 + 3,000 steps at 4e-4, ~75 min a core
#   models/tools/make_release.sh skip-infonce  # miscgrasp_skip_infonce_40: the same recipe, InfoNCE contrast
#   models/tools/make_release.sh vgn-3500 # VGN on the same data, seed and 3,500 steps (train_cpu_40.yaml), ~25 min a core
#
# Environment: SCENES (scene indices per type, 2500), MISC_STEPS / VGN_STEPS (steps that fit
# the same wall time), DATA (data), RUNS (runs), TRAIN_SEED (skip, skip-infonce, vgn-3500: 0;
# another seed trains the same recipe, on the same training split (--split-seed 0), into
# runs named *_s<seed> and releases into RUNS, not models/checkpoints: the training-seed
# spread of a released configuration), MISCGRASP_OBJECTS_ROOT (../shared/objects: needs the
# VGN pile/packed training meshes). The shipped compact datasets (datasets/) give the same
# scenes without generating: miscgrasp dataset rebuild datasets/ap_pile data/ap_pile.
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
SCENES=${SCENES:-2500}
MISC_STEPS=${MISC_STEPS:-1300}
VGN_STEPS=${VGN_STEPS:-5000}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
TRAIN_SEED=${TRAIN_SEED:-0}
SUFFIX=; CKPTS=models/checkpoints
[ "$TRAIN_SEED" = 0 ] || { SUFFIX=_s$TRAIN_SEED; CKPTS=$RUNS; }
TRAIN_DATA=${TRAIN_DATA:-$DATA/ap_pile,$DATA/ap_packed,$DATA/train_pile,$DATA/train_packed}
export MISCGRASP_OBJECTS_ROOT="${MISCGRASP_OBJECTS_ROOT:-$(pwd)/../shared/objects}"

generate() {  # $1 = pile | packed
  OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli generate-data "$DATA/ap_$1" \
    --config models/datagen/antipodal.yaml --scene-type "$1" --scenes "$SCENES" \
    --object-sets "procedural,vgn-$1-train" --workers 1 --seed 1 --no-progress
}

release_data() {  # $1 = view name, $2 = pile scenes, $3 = packed scenes
  # The scenes a release trained on: the first N of each shipped set (the sets only grow,
  # by appending scene indices). The views keep the folder names ap_pile / ap_packed, which
  # the train/validation split hashes, so the split is the release's too.
  d=$DATA/release_data/$1
  for t in pile packed; do
    [ "$t" = pile ] && n=$2 || n=$3
    [ -f "$d/ap_$t/grasps.csv" ] ||
      "$PY" -m miscgrasp_drake.cli dataset head "$DATA/ap_$t" "$d/ap_$t" --scenes "$n" --exact
  done
  RELEASE_DATA="$d/ap_pile,$d/ap_packed"
}

train() {  # $1 = network name, $2 = steps, $3... extra flags
  m=$1; s=$2; shift 2
  OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli train --model "$m" --data "$TRAIN_DATA" \
    --out "$RUNS/release_${m}_40" --config models/checkpoints/train_cpu_40.yaml \
    --steps "$s" --num-threads 1 --no-progress "$@"
}

case "${1:-}" in
  data)
    mkdir -p "$DATA"
    generate pile >> "$DATA/ap_pile.log" 2>&1 & a=$!
    generate packed >> "$DATA/ap_packed.log" 2>&1 & b=$!
    wait "$a"; wait "$b" ;;
  train)
    mkdir -p "$RUNS"
    # Side by side, one thread each, for the same wall time: on 2 cores this beats two
    # 2-thread runs in turn, and neither network gets more of the machine.
    train miscgrasp "$MISC_STEPS" >> "$RUNS/release_miscgrasp_40.log" 2>&1 & a=$!
    train vgn "$VGN_STEPS" --channels-last >> "$RUNS/release_vgn_40.log" 2>&1 & b=$!
    wait "$a"; wait "$b" ;;
  release)
    for m in miscgrasp vgn; do
      "$PY" models/tools/release_checkpoint.py "$RUNS/release_${m}_40" \
        "models/checkpoints/${m}_40.safetensors"
    done ;;
  skip|skip-infonce)
    # miscgrasp_skip_40: the paper's skip-connection ablation, no contrast, the paper's 4e-4
    # peak (models/tools/train_paper_lr_40.yaml). Step 500 of a 750-step schedule
    # (--stop-at 500), then a fresh 3,000-step one-cycle schedule from those weights;
    # threshold calibrated on held-out scenes of another generator seed (data/heldout_*,
    # datasets/README.md). skip-infonce: the same with the InfoNCE contrast term.
    # Data: the first 702 pile + 538 packed scenes (skip), 909 + 654 (skip-infonce, vgn-3500;
    # the view folder is named s11), not everything on disk: a seed run is the same
    # configuration.
    case $1 in
      skip) model=miscgrasp-skip; name=release_skip; dst=miscgrasp_skip_40
            release_data skip 702 538 ;;
      *) model=miscgrasp-skip-infonce; name=release_skip_infonce; dst=miscgrasp_skip_infonce_40
         release_data s11 909 654 ;;
    esac
    mkdir -p "$RUNS"
    skip() {  # $1 = run name, $2 = steps, $3... extra flags
      n=$1; s=$2; shift 2
      OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli train --model "$model" \
        --data "$RELEASE_DATA" --out "$RUNS/$n" \
        --config models/tools/train_paper_lr_40.yaml --steps "$s" --seed "$TRAIN_SEED" \
        --split-seed 0 --num-threads 1 --no-progress "$@" >> "$RUNS/$n.log" 2>&1
    }
    a=${name}_a$SUFFIX; b=${name}_b$SUFFIX
    skip "$a" 750 --stop-at 500
    skip "$b" 3000 --init-weights "$RUNS/$a/checkpoints/step_00000500.safetensors"
    "$PY" models/tools/release_checkpoint.py "$RUNS/$b" "$CKPTS/$dst$SUFFIX.safetensors" \
      --calibrate-on "$DATA/heldout_pile,$DATA/heldout_packed" ;;
  vgn-3500)
    # VGN at the InfoNCE release's data, seed and step budget, with VGN's own configuration.
    mkdir -p "$RUNS"
    release_data s11 909 654
    n=release_vgn_3500$SUFFIX
    OMP_NUM_THREADS=1 "$PY" -m miscgrasp_drake.cli train --model vgn \
      --data "$RELEASE_DATA" --out "$RUNS/$n" \
      --config models/checkpoints/train_cpu_40.yaml --steps 3500 --seed "$TRAIN_SEED" \
      --split-seed 0 --num-threads 1 --channels-last --no-progress >> "$RUNS/$n.log" 2>&1
    "$PY" models/tools/release_checkpoint.py "$RUNS/$n" "$CKPTS/vgn_3500_40$SUFFIX.safetensors" \
      --calibrate-on "$DATA/heldout_pile,$DATA/heldout_packed" ;;
  *)
    sed -n '2,18p' "$0"
    exit 2 ;;
esac

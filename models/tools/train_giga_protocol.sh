#!/bin/sh
# Networks for GIGA's protocol (`miscgrasp evaluate --protocol giga`: 5 objects, one side
# view with dex depth noise). GIGA trains on the volumes it is tested on: the shipped scenes'
# volumes are rebuilt from GIGA's side view with its noise (`dataset rebuild --observation
# giga`; the labels, sampled on the generator's six views, stay), and the skip ablation and
# VGN train on them with the schedule of models/tools/train_paper_cells.sh skip (all 5,000
# scenes, 6,000 steps). Every stage resumes after a kill: rerun the same command.
#
#   models/tools/train_giga_protocol.sh data     # GIGA volumes of the shipped sets and the held-out scenes
#   models/tools/train_giga_protocol.sh skip     # miscgrasp-skip-infonce, one thread
#   models/tools/train_giga_protocol.sh vgn      # VGN on the same data and schedule, one thread
#   models/tools/train_giga_protocol.sh release  # both as models/checkpoints/*_giga_40.safetensors,
#                                                # thresholds on the held-out GIGA volumes
#
# `skip` and `vgn` run side by side, one a core. Then the benchmark's tuning and test rounds
# under the protocol (benchmarks/README.md, "GIGA's protocol").
# A training this machine cannot finish is snapshotted into SNAPSHOTS and committed
# (`RUN=giga_skip_infonce_6000 models/tools/train_paper_cells.sh snapshot`); `skip` or `vgn`
# on another machine continues it from there.
# Environment: DATA (data), RUNS (runs), STEPS (6000), TRAIN_SEED (0), SNAPSHOTS
# (models/training), MISCGRASP_OBJECTS_ROOT (../shared/objects: the VGN training meshes of
# the shipped scenes).
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
SNAPSHOTS=${SNAPSHOTS:-models/training}
STEPS=${STEPS:-6000}
TRAIN_SEED=${TRAIN_SEED:-0}
SUFFIX=; [ "$TRAIN_SEED" = 0 ] || SUFFIX=_s$TRAIN_SEED
export MISCGRASP_OBJECTS_ROOT="${MISCGRASP_OBJECTS_ROOT:-$(pwd)/../shared/objects}"
export OMP_NUM_THREADS=1
# The folders keep the names ap_pile / ap_packed, which the train/validation split hashes:
# the split is the one of the rig's volumes.
GIGA=$DATA/giga
TRAIN_DATA=$GIGA/ap_pile,$GIGA/ap_packed
HELDOUT=$GIGA/heldout_pile,$GIGA/heldout_packed

cli() { "$PY" -m miscgrasp_drake.cli "$@"; }

train() {  # $1 = model, $2 = config, $3 = run name, $4... extra flags
  m=$1; c=$2; n=$3; shift 3
  mkdir -p "$RUNS"
  # A run this machine has not seen continues from its committed snapshot
  # (`RUN=NAME models/tools/train_paper_cells.sh snapshot`; exact resume).
  if [ ! -f "$RUNS/$n/checkpoints/latest.json" ] && [ -f "$SNAPSHOTS/$n/checkpoints/latest.json" ]; then
    mkdir -p "$RUNS/$n"
    cp -r "$SNAPSHOTS/$n/." "$RUNS/$n/"
  fi
  cli train --model "$m" --data "$TRAIN_DATA" --out "$RUNS/$n" --config "$c" \
    --steps "$STEPS" --seed "$TRAIN_SEED" --split-seed 0 --num-threads 1 --no-progress "$@" \
    >> "$RUNS/$n.log" 2>&1
}

case "${1:-}" in
  data)
    mkdir -p "$GIGA"
    for t in pile packed; do
      cli dataset rebuild "datasets/ap_$t" "$GIGA/ap_$t" --observation giga --no-progress &
    done
    wait
    for t in pile packed; do  # the held-out scenes of train_paper_cells.sh data
      [ -f "$DATA/heldout_$t/grasps.csv" ] || {
        echo "no $DATA/heldout_$t: run models/tools/train_paper_cells.sh data first" >&2
        exit 2; }
      [ -f "$GIGA/heldout_compact/heldout_$t/scenes.jsonl.gz" ] ||
        cli dataset export "$DATA/heldout_$t" "$GIGA/heldout_compact/heldout_$t"
      cli dataset rebuild "$GIGA/heldout_compact/heldout_$t" "$GIGA/heldout_$t" \
        --observation giga --no-progress
    done ;;
  skip)
    train miscgrasp-skip-infonce models/tools/train_paper_lr_40.yaml \
      "giga_skip_infonce_$STEPS$SUFFIX" ;;
  vgn)
    train vgn models/checkpoints/train_cpu_40.yaml "giga_vgn_$STEPS$SUFFIX" --channels-last ;;
  release)
    for pair in "giga_skip_infonce_$STEPS$SUFFIX:miscgrasp_skip_infonce_giga_40$SUFFIX" \
                "giga_vgn_$STEPS$SUFFIX:vgn_giga_40$SUFFIX"; do
      run=$RUNS/${pair%%:*}
      file=models/checkpoints/${pair#*:}.safetensors
      # A release's header holds the thresholds its benchmark chose: never written over.
      if [ -f "$file" ]; then echo "$file: already released"; continue; fi
      "$PY" models/tools/release_checkpoint.py "$run" "$file" --calibrate-on "$HELDOUT"
    done ;;
  *)
    sed -n '2,/^set -eu/p' "$0" | sed '$d'
    exit 2 ;;
esac

#!/bin/sh
# The paper's network at the paper's cell sizes (miscgrasp-paper-cells) and the measurements
# that chose it. Every stage resumes after a kill: rerun the same command.
#
#   models/tools/train_paper_cells.sh data     # volumes of the shipped sets (40³) and the held-out scenes
#   models/tools/train_paper_cells.sh train    # the release run: all 5,000 scenes, 6,000 steps, one thread
#   models/tools/train_paper_cells.sh probe    # 80³ (48³ crops) against 40³ paper cells (24³ crops):
#                                              # the same 1,000 scenes, schedule and seed, 500 steps each
#   models/tools/train_paper_cells.sh skip     # the skip ablation on the same data and schedule
#   models/tools/train_paper_cells.sh skip-release  # the finished skip run as RUNS/
#                                              # miscgrasp_skip_infonce_all_40.safetensors
#                                              # (float16, held-out threshold), for the benchmark
#   models/tools/train_paper_cells.sh skip-drop-approach  # the same skip run on the same scenes
#                                              # without the negatives whose approach touched
#                                              # something (the generator's rule fails them; the
#                                              # benchmark's closes the gripper there)
#   models/tools/train_paper_cells.sh skip-drop-approach-release  # it as RUNS/
#                                              # miscgrasp_skip_infonce_drop_approach_40.safetensors
#   models/tools/train_paper_cells.sh skip-benchmark-rule  # the same skip run on the shipped
#                                              # sets with their approach-collision negatives
#                                              # replayed under the benchmark's rule (the
#                                              # replays continue from datasets/benchmark_rule/)
#   models/tools/train_paper_cells.sh skip-benchmark-rule-release  # it as RUNS/
#                                              # miscgrasp_skip_infonce_benchmark_rule_40.safetensors
#   models/tools/train_paper_cells.sh vgn      # VGN on the same data and steps (its own recipe,
#                                              # train_cpu_40.yaml with channels-last)
#   models/tools/train_paper_cells.sh vgn-release   # the finished VGN run as RUNS/
#                                              # vgn_all_40.safetensors
#   models/tools/train_paper_cells.sh views    # the shipped and held-out scenes seen by the
#                                              # benchmark's six cameras (--observation paper)
#   models/tools/train_paper_cells.sh finetune-views  # the release fine-tuned VIEW_STEPS
#                                              # steps on both views of every scene
#   models/tools/train_paper_cells.sh views-release   # the finished fine-tune as RUNS/
#                                              # miscgrasp_paper_cells_views_40.safetensors
#   models/tools/train_paper_cells.sh finetune-whole  # the view fine-tune continued
#                                              # WHOLE_STEPS steps on whole volumes (no crops)
#   models/tools/train_paper_cells.sh whole-release   # it as RUNS/
#                                              # miscgrasp_paper_cells_whole_40.safetensors
#                                              # (shipped in models/checkpoints/)
#   models/tools/train_paper_cells.sh finetune-views-skip  # the same fine-tune of the skip
#                                              # ablation miscgrasp_skip_infonce_all_40
#   models/tools/train_paper_cells.sh views-skip-release   # it as RUNS/
#                                              # miscgrasp_skip_infonce_all_views_40.safetensors
#   models/tools/train_paper_cells.sh train-whole  # the paper's network on whole volumes of
#                                              # both views from the start (DEVICE: auto;
#                                              # ≈ 13 h on one CPU thread: a GPU's recipe)
#   models/tools/train_paper_cells.sh train-whole-release  # it as RUNS/
#                                              # miscgrasp_paper_cells_wholetrain_40.safetensors
#   models/tools/train_paper_cells.sh recipe   # the paper network's whole CPU recipe in order:
#                                              # train, release, finetune-views, views-release,
#                                              # finetune-whole, whole-release (each resumes;
#                                              # a stage already released is skipped; with
#                                              # TRAIN_SEED, a training seed's chain)
#   models/tools/train_paper_cells.sh snapshot # a run's latest checkpoint, training state and log
#                                              # into models/training/ (git), so that `train` or
#                                              # `skip` continues it on another machine (RUN: the
#                                              # run's name, default the release run's)
#   models/tools/train_paper_cells.sh snapshot-unfinished  # a snapshot of every run in RUNS
#                                              # whose schedule has not finished (before the
#                                              # machine is given up: commit models/training/ after it)
#   models/tools/train_paper_cells.sh release  # the finished run as models/checkpoints/
#                                              # miscgrasp_paper_cells_40.safetensors (float16,
#                                              # threshold calibrated on the held-out scenes;
#                                              # another TRAIN_SEED K: RUNS/…_sK.safetensors,
#                                              # which its finetune-views starts from)
#
# Environment: DATA (data), RUNS (runs), STEPS (6000: the schedule's length), PROBE_STEPS
# (500), PROBE_SCENES (500 of each type), VIEW_STEPS (1500), WHOLE_STEPS (250), TRAIN_SEED
# (0), DEVICE (train-whole: auto), SNAPSHOTS (models/training), MISCGRASP_OBJECTS_ROOT
# (../shared/objects: the VGN training meshes of the shipped scenes).
set -eu
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
STEPS=${STEPS:-6000}
PROBE_STEPS=${PROBE_STEPS:-500}
PROBE_SCENES=${PROBE_SCENES:-500}
TRAIN_SEED=${TRAIN_SEED:-0}
SUFFIX=; [ "$TRAIN_SEED" = 0 ] || SUFFIX=_s$TRAIN_SEED
export MISCGRASP_OBJECTS_ROOT="${MISCGRASP_OBJECTS_ROOT:-$(pwd)/../shared/objects}"
export OMP_NUM_THREADS=1
CONFIG=models/checkpoints/train_paper_cells_40.yaml
# The view fine-tunes' mix: every shipped scene from the generator's cameras and from the
# benchmark's.
VIEW_DATA="$DATA/ap_pile,$DATA/ap_packed,$DATA/paper_view/ap_pile,$DATA/paper_view/ap_packed"

cli() { "$PY" -m miscgrasp_drake.cli "$@"; }

SNAPSHOTS=${SNAPSHOTS:-models/training}

# Training seed 0 is the shipped release; other seeds' releases stay in RUNS (they are
# measured, not shipped), and their fine-tunes start from them.
# A stage's release in RUNS, or its copy in SNAPSHOTS where RUNS lacks it (an unfinished
# recipe continued on another machine).
in_runs() {  # $1 = file name
  if [ ! -f "$RUNS/$1" ] && [ -f "$SNAPSHOTS/$1" ]; then echo "$SNAPSHOTS/$1"; else echo "$RUNS/$1"; fi
}
paper_release_file() {
  if [ -z "$SUFFIX" ]; then echo models/checkpoints/miscgrasp_paper_cells_40.safetensors
  else in_runs "miscgrasp_paper_cells_40$SUFFIX.safetensors"; fi
}
stage_release() {  # $1 = a stage of the recipe: the file it (or its training) releases
  case "$1" in
    train|release) paper_release_file ;;
    finetune-views|views-release) released "miscgrasp_paper_cells_views_40$SUFFIX.safetensors" ;;
    finetune-whole|whole-release) released "miscgrasp_paper_cells_whole_40$SUFFIX.safetensors" ;;
  esac
}
released() {  # $1 = file name: seed 0's shipped copy where there is one, else in_runs
  if [ -z "$SUFFIX" ] && [ -f "models/checkpoints/$1" ]; then echo "models/checkpoints/$1"
  else in_runs "$1"; fi
}
skip_release_file() {
  if [ -z "$SUFFIX" ]; then echo models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors
  else echo "$RUNS/miscgrasp_skip_infonce_all_40$SUFFIX.safetensors"; fi
}

latest_step() {  # $1 = run name: the step of its latest checkpoint
  [ -f "$RUNS/$1/checkpoints/latest.json" ] || { echo "$RUNS/$1 holds no checkpoint" >&2; exit 2; }
  "$PY" -c "import json,sys; print(json.load(open(sys.argv[1]))['step'])" \
    "$RUNS/$1/checkpoints/latest.json"
}

finished_run() {  # $1 = run name: refuse a run that has not reached STEPS
  latest=$(latest_step "$1")
  [ "$latest" = "$STEPS" ] || { echo "$RUNS/$1 is at step $latest of $STEPS: not finished" >&2; exit 2; }
}

release() {  # $1 = run name, $2 = file: the finished run's weights (float16, held-out threshold)
  finished_run "$1"
  # A release already made from this run keeps the threshold recorded in its header since
  # (record_checked_threshold.py): release again only after deleting it.
  if [ -f "$2" ] && [ "$2" -nt "$RUNS/$1/checkpoints/latest.json" ]; then
    echo "$2 is already released from $RUNS/$1 (delete it to release again)"
    return 0
  fi
  "$PY" models/tools/release_checkpoint.py "$RUNS/$1" "$2" \
    --calibrate-on "$DATA/heldout_pile,$DATA/heldout_packed"
}

train() {  # $1 = model, $2 = data, $3 = run name, $4... extra flags
  m=$1; d=$2; n=$3; shift 3
  mkdir -p "$RUNS"
  # A run this machine has not seen continues from its committed snapshot (exact resume:
  # weights, optimiser, schedule, memory bank and random state).
  if [ ! -f "$RUNS/$n/checkpoints/latest.json" ] && [ -f "$SNAPSHOTS/$n/checkpoints/latest.json" ]; then
    mkdir -p "$RUNS/$n"
    cp -r "$SNAPSHOTS/$n/." "$RUNS/$n/"
  fi
  cli train --model "$m" --data "$d" --out "$RUNS/$n" --config "$CONFIG" --steps "$STEPS" \
    --seed "$TRAIN_SEED" --split-seed 0 --num-threads 1 --no-progress "$@" >> "$RUNS/$n.log" 2>&1
}

heldout() {  # $1 = pile | packed: 12 scenes of another generator seed, training objects
  [ -f "$DATA/heldout_$1/grasps.csv" ] ||
    cli generate-data "$DATA/heldout_$1" --config models/datagen/antipodal.yaml \
      --scene-type "$1" --scenes 12 --object-sets "procedural,vgn-$1-train" --seed 7 --no-progress
}

case "${1:-}" in
  data)
    mkdir -p "$DATA"
    for t in pile packed; do
      cli dataset rebuild "datasets/ap_$t" "$DATA/ap_$t" --no-progress &
    done
    wait
    heldout pile; heldout packed ;;
  train)
    train miscgrasp-paper-cells "$DATA/ap_pile,$DATA/ap_packed" "paper_cells_40$SUFFIX" ;;
  skip)
    # The skip ablation of the paper's Table II at the same cell sizes and on whole volumes
    # would cost as much as the network itself; the released skip architecture
    # (miscgrasp-skip-infonce, 40³ levels 20³/10³/5³) is the one its curve extends.
    CONFIG=models/tools/train_paper_lr_40.yaml
    train miscgrasp-skip-infonce "$DATA/ap_pile,$DATA/ap_packed" "skip_infonce_all_$STEPS$SUFFIX" ;;
  skip-drop-approach)
    for t in pile packed; do
      cli dataset drop "$DATA/ap_$t" "$DATA/drop_approach/ap_$t" --outcome collision_approach
    done
    CONFIG=models/tools/train_paper_lr_40.yaml
    train miscgrasp-skip-infonce "$DATA/drop_approach/ap_pile,$DATA/drop_approach/ap_packed" \
      "skip_infonce_drop_approach_$STEPS$SUFFIX" ;;
  skip-drop-approach-release)
    release "skip_infonce_drop_approach_$STEPS$SUFFIX" \
      "$RUNS/miscgrasp_skip_infonce_drop_approach_40$SUFFIX.safetensors" ;;
  skip-benchmark-rule)
    for t in pile packed; do
      mkdir -p "$DATA/benchmark_rule/ap_$t"
      # The committed replays first: the relabel then plays only the scenes they lack.
      tar xzf "datasets/benchmark_rule/ap_$t.relabels.tar.gz" --skip-old-files \
        -C "$DATA/benchmark_rule/ap_$t"
      cli dataset relabel "$DATA/ap_$t" "$DATA/benchmark_rule/ap_$t" --workers 2 --no-progress
    done
    CONFIG=models/tools/train_paper_lr_40.yaml
    train miscgrasp-skip-infonce "$DATA/benchmark_rule/ap_pile,$DATA/benchmark_rule/ap_packed" \
      "skip_infonce_benchmark_rule_$STEPS$SUFFIX" ;;
  skip-benchmark-rule-release)
    release "skip_infonce_benchmark_rule_$STEPS$SUFFIX" \
      "$RUNS/miscgrasp_skip_infonce_benchmark_rule_40$SUFFIX.safetensors" ;;
  views)
    # The generator fused six views at random poses; the benchmark fuses six on a circle at
    # polar π/4. The same scenes and labels, volumes from the benchmark's cameras.
    for t in pile packed; do
      cli dataset rebuild "datasets/ap_$t" "$DATA/paper_view/ap_$t" --observation paper \
        --no-progress &
    done
    wait
    for t in pile packed; do
      heldout "$t"
      [ -f "$DATA/heldout_compact/heldout_$t/scenes.jsonl.gz" ] ||
        cli dataset export "$DATA/heldout_$t" "$DATA/heldout_compact/heldout_$t"
      cli dataset rebuild "$DATA/heldout_compact/heldout_$t" "$DATA/paper_view/heldout_$t" \
        --observation paper --no-progress
    done ;;
  finetune-views)
    # Both views of every scene (the folders keep their names, so the split is the same),
    # from the released weights, a fresh one-cycle schedule of VIEW_STEPS steps.
    STEPS=${VIEW_STEPS:-1500}
    train miscgrasp-paper-cells "$VIEW_DATA" "paper_cells_40_views$SUFFIX" \
      --init-weights "$(paper_release_file)" ;;
  vgn)
    CONFIG=models/checkpoints/train_cpu_40.yaml
    train vgn "$DATA/ap_pile,$DATA/ap_packed" "vgn_all_$STEPS$SUFFIX" --channels-last ;;
  finetune-whole)
    # The view fine-tune (views-release's file) continued on whole volumes (no crops: the
    # transformers' global reads see what detection gives them), WHOLE_STEPS steps of a
    # fresh one-cycle.
    STEPS=${WHOLE_STEPS:-250}
    CONFIG=models/tools/finetune_whole_paper_cells_40.yaml
    train miscgrasp-paper-cells "$VIEW_DATA" "paper_cells_40_whole$SUFFIX" \
      --init-weights "$(in_runs "miscgrasp_paper_cells_views_40$SUFFIX.safetensors")" ;;
  whole-release)
    STEPS=${WHOLE_STEPS:-250}
    release "paper_cells_40_whole$SUFFIX" "$RUNS/miscgrasp_paper_cells_whole_40$SUFFIX.safetensors" ;;
  finetune-views-skip)
    STEPS=${VIEW_STEPS:-1500}
    CONFIG=models/tools/train_paper_lr_40.yaml
    train miscgrasp-skip-infonce "$VIEW_DATA" "skip_infonce_all_views$SUFFIX" \
      --init-weights "$(skip_release_file)" ;;
  views-skip-release)
    STEPS=${VIEW_STEPS:-1500}
    release "skip_infonce_all_views$SUFFIX" "$RUNS/miscgrasp_skip_infonce_all_views_40$SUFFIX.safetensors" ;;
  views-release)
    STEPS=${VIEW_STEPS:-1500}
    release "paper_cells_40_views$SUFFIX" "$RUNS/miscgrasp_paper_cells_views_40$SUFFIX.safetensors" ;;
  skip-release)
    release "skip_infonce_all_$STEPS$SUFFIX" "$RUNS/miscgrasp_skip_infonce_all_40$SUFFIX.safetensors" ;;
  vgn-release)
    release "vgn_all_$STEPS$SUFFIX" "$RUNS/vgn_all_40$SUFFIX.safetensors" ;;
  train-whole)
    CONFIG=models/tools/train_paper_cells_whole_40.yaml
    train miscgrasp-paper-cells "$VIEW_DATA" "paper_cells_40_wholetrain$SUFFIX" \
      --device "${DEVICE:-auto}" ;;
  train-whole-release)
    release "paper_cells_40_wholetrain$SUFFIX" \
      "$RUNS/miscgrasp_paper_cells_wholetrain_40$SUFFIX.safetensors" ;;
  recipe)
    # Each stage in its own shell: the stages set STEPS and CONFIG for themselves. A stage
    # whose release exists (RUNS, SNAPSHOTS, or the shipped seed 0) is done: on a machine
    # whose RUNS lacks its run, training it again would start it from step 0.
    for stage in train release finetune-views views-release finetune-whole whole-release; do
      done_file=$(stage_release "$stage")
      if [ -f "$done_file" ]; then echo "$stage: done ($done_file is released)"; continue; fi
      sh "$0" "$stage"
    done ;;
  snapshot)
    n=${RUN:-paper_cells_40$SUFFIX}
    latest=$(latest_step "$n")
    stem=$(printf 'step_%08d' "$latest")
    rm -rf "$SNAPSHOTS/$n.tmp"; mkdir -p "$SNAPSHOTS/$n.tmp/checkpoints"
    cp "$RUNS/$n/config.yaml" "$RUNS/$n/log.csv" "$SNAPSHOTS/$n.tmp/"
    # The plot is drawn at the first validation: a young run has none yet.
    [ ! -f "$RUNS/$n/training.png" ] || cp "$RUNS/$n/training.png" "$SNAPSHOTS/$n.tmp/"
    cp "$RUNS/$n/checkpoints/latest.json" "$RUNS/$n/checkpoints/$stem".* "$SNAPSHOTS/$n.tmp/checkpoints/"
    rm -rf "$SNAPSHOTS/$n"; mv "$SNAPSHOTS/$n.tmp" "$SNAPSHOTS/$n"
    echo "snapshot of $RUNS/$n at step $latest in $SNAPSHOTS/$n" ;;
  snapshot-unfinished)
    found=0
    for latest in "$RUNS"/*/checkpoints/latest.json; do
      [ -f "$latest" ] || continue
      run=$(dirname "$(dirname "$latest")")
      # The run's own schedule (config.yaml), not STEPS: the fine-tunes are shorter.
      left=$("$PY" -c "import json, sys, yaml
step = json.load(open(sys.argv[1]))['step']
steps = yaml.safe_load(open(sys.argv[2]))['steps']
print(steps - step)" "$latest" "$run/config.yaml")
      if [ "$left" -gt 0 ]; then
        RUN=$(basename "$run") sh "$0" snapshot
        found=1
      fi
    done
    [ "$found" = 1 ] || echo "no unfinished run in $RUNS" ;;
  release)
    release "paper_cells_40$SUFFIX" "$(paper_release_file)" ;;
  probe)
    # The same first scenes of each set at both grids (folder names kept: the split hashes
    # them), the same 6,000-step schedule stopped at PROBE_STEPS, the same seed.
    for t in pile packed; do
      [ -f "$DATA/probe80/ap_$t/grasps.csv" ] ||
        cli dataset rebuild "datasets/ap_$t" "$DATA/probe80/ap_$t" --resolution 80 \
          --scenes "$PROBE_SCENES" --no-progress
      [ -f "$DATA/probe40/ap_$t/grasps.csv" ] ||
        cli dataset head "$DATA/ap_$t" "$DATA/probe40/ap_$t" --scenes "$PROBE_SCENES" --exact
      [ -f "$DATA/heldout80/heldout_$t/grasps.csv" ] || {
        cli dataset export "$DATA/heldout_$t" "$DATA/heldout_compact/heldout_$t"
        cli dataset rebuild "$DATA/heldout_compact/heldout_$t" "$DATA/heldout80/heldout_$t" \
          --resolution 80 --no-progress; }
    done
    paper_cells=$CONFIG
    CONFIG=models/tools/probe_80_crop48.yaml
    train miscgrasp "$DATA/probe80/ap_pile,$DATA/probe80/ap_packed" "probe_80_crop48" \
      --stop-at "$PROBE_STEPS"
    CONFIG=$paper_cells
    train miscgrasp-paper-cells "$DATA/probe40/ap_pile,$DATA/probe40/ap_packed" \
      "probe_40_paper_cells_crop24" --stop-at "$PROBE_STEPS" ;;
  *)
    sed -n '2,/^set -eu/p' "$0" | sed '$d'
    exit 2 ;;
esac

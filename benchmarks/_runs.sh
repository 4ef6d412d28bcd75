#!/usr/bin/env bash
# Shell helpers of the benchmark drivers: run folders and the checked-detection tuning
# (sourced by run_calibrated_benchmark.sh, run_seed_study.sh and run_validation_pair.sh).

copy_rounds() {  # $1 = a run folder, $2 = its copy: the files $2 lacks, never the lock
  local f rel
  # (not `cp -n`: coreutils ≥ 9.2 fails on every file it skips)
  while IFS= read -r f; do
    rel=${f#"$1"/}
    [ "$rel" != .lock ] && [ ! -e "$2/$rel" ] || continue
    mkdir -p "$(dirname "$2/$rel")"
    cp "$f" "$2/$rel"
  done < <(find "$1" -type f)
}

snapshot_runs() {  # $1 = the runs' root, $2 = the snapshot, $3... = run folders under $1:
  # their files (never a lock) into $2, which is replaced whole; prints how many were taken
  local root=$1 dst=$2 run n=0
  shift 2
  rm -rf "$dst.tmp"
  for run in "$@"; do
    [ -f "$run/run.json" ] || continue
    copy_rounds "$run" "$dst.tmp/${run#"$root/"}"
    n=$((n + 1))
  done
  if [ "$n" -gt 0 ]; then rm -rf "$dst"; mv "$dst.tmp" "$dst"; fi
  echo "$n"
}

continue_runs() {  # $1 = a snapshot, $2 = the runs' root: each snapshotted run's files that
  # $2 lacks are copied in (rounds played here stay), and named on stdout
  local run rel
  [ -d "$1" ] || return 0
  while IFS= read -r run; do
    run=$(dirname "$run")
    rel=${run#"$1/"}
    copy_rounds "$run" "$2/$rel"
    echo "continuing $rel from its snapshot ($(find "$run/rounds" -name 'round_*.json' 2>/dev/null | wc -l) rounds)"
  done < <(find "$1" -name run.json | sort)
}

tune_checked_threshold() {  # $1 = name, $2 = checkpoint, $3 = tuning runs' root, $4... =
  # evaluate flags (detection, workers, protocol, runtime): the release rule's tuning rounds on
  # the training objects (TUNE_SEED; TUNE_SINGLE procedural singles, TUNE_PILE rounds of
  # pile-pile-val), the threshold recorded in the checkpoint's header. A checkpoint whose header
  # holds one keeps it (RECORD=again chooses anew).
  local name=$1 ckpt=$2 root=$3 recorded
  shift 3
  recorded=$("$PY" -c "import sys
from miscgrasp_drake.learning.checkpoint import detection_calibration
print(int(detection_calibration(sys.argv[1], checks=True) is not None))" "$ckpt")
  if [ "$recorded" = 0 ] || [ "${RECORD:-}" = again ]; then
    echo "== $name: tuning rounds (training objects, seed $TUNE_SEED)"
    "$PY" -m miscgrasp_drake.cli evaluate --checkpoint "$ckpt" --name "$name+checked-low" "$@" \
      --seed "$TUNE_SEED" --out "$root" --scene single --objects procedural --scale paper \
      --rounds "${TUNE_SINGLE:-80}"
    "$PY" -m miscgrasp_drake.cli evaluate --checkpoint "$ckpt" --name "$name+checked-low" "$@" \
      --seed "$TUNE_SEED" --out "$root" --experiment pile-pile-val --rounds "${TUNE_PILE:-30}"
    "$PY" models/tools/record_checked_threshold.py "$ckpt" "$root"/*/"$name+checked-low"
  fi
}

checked_threshold() {  # $1 = checkpoint: its checked-detection threshold, two decimals
  "$PY" -c "import sys
from miscgrasp_drake.learning.checkpoint import checkpoint_threshold
print('%.2f' % checkpoint_threshold(sys.argv[1], checks=True)[0])" "$1"
}

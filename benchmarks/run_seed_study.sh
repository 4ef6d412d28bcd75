#!/usr/bin/env bash
# Training seeds of the three equal-budget networks (all 5,000 shipped scenes, 6,000 steps,
# the same split): VGN, the skip ablation with InfoNCE and the paper's network, on the test
# seed's Pile-Pile and Packed-Packed. Each seed's checked threshold is chosen on its own
# validation rounds (run_calibrated_benchmark.sh); seed 0 is the shipped releases, whose
# rounds are those of benchmarks/results/calibrated_s23/. Every stage resumes after a kill.
#
#   benchmarks/run_seed_study.sh train K   # seed K of the three (train_paper_cells.sh vgn,
#                                          # vgn-release, skip, skip-release, recipe)
#   benchmarks/run_seed_study.sh bench K   # seed K's releases: validation tuning, then the
#                                          # test rounds; a release not yet trained is skipped
#   benchmarks/run_seed_study.sh snapshot K  # seed K's rounds so far (tuning and test runs
#                                          # at 0.05) into UNFINISHED (git), so that
#                                          # `bench K` on another machine continues them
#   benchmarks/run_seed_study.sh tables    # every seed with rounds: one row a network (mean
#                                          # over seeds, Student-t interval) and the pairs
#
# The test rounds of every seed, read at its threshold, are kept in git (RECORDS: each run's
# folder as `threshold-sweep --derive` wrote it), so `tables` runs on a machine that never
# ran them; a run on this machine (STUDY_RUNS, SEED0_RUNS) takes precedence over its record.
# Seeds 0 and 1 are recorded by their totals alone (benchmarks/seed_totals_from_tables.py):
# they enter the seed means and the differences across seeds, not the seed-by-seed pairs.
# A seed's rounds that a machine could not finish are snapshotted (`snapshot K`, with the
# seed's files in SEEDS, whose headers hold the thresholds chosen so far) and committed;
# `bench K` copies them into STUDY_RUNS where that lacks them, and drops the snapshot once
# the seed's rounds are recorded.
# Environment: RUNS (runs: the seeds' releases), STUDY_RUNS (out/seeds_s23), SEED0_RUNS
# (out/calibrated_s23: seed 0's rounds), OUT (benchmarks/results/seeds_s23), RECORDS
# ($OUT/runs), UNFINISHED ($OUT/unfinished), SEEDS (models/checkpoints/seeds: the shipped
# seed releases, used where RUNS lacks one), WORKERS (1), PY.
# Cost on two cores, a seed: training ≈ 35 min (VGN) + 1.8 h (skip) + 5.5 h (paper's
# network); rounds ≈ 1 core-hour for VGN and the skip ablation each, ≈ 2 for the paper's.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benchmarks/_runs.sh
. benchmarks/_runs.sh
PY=${PY:-.venv/bin/python}
RUNS=${RUNS:-runs}
STUDY_RUNS=${STUDY_RUNS:-out/seeds_s23}
SEED0_RUNS=${SEED0_RUNS:-out/calibrated_s23}
OUT=${OUT:-benchmarks/results/seeds_s23}
RECORDS=${RECORDS:-$OUT/runs}
UNFINISHED=${UNFINISHED:-$OUT/unfinished}
SEEDS=${SEEDS:-models/checkpoints/seeds}
EXPERIMENTS="pile-pile packed-packed"
# method name = seed-0 release file = seed K's file stem in RUNS (…_sK.safetensors)
METHODS="vgn-all=models/checkpoints/vgn_all_40.safetensors
miscgrasp-skip-infonce-all=models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors
miscgrasp-paper-cells-whole=models/checkpoints/miscgrasp_paper_cells_whole_40.safetensors"

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 2; }
seed_arg() {
  [[ ${1:-} =~ ^[1-9][0-9]*$ ]] || { echo "training seed K must be an integer ≥ 1 (seed 0 is the shipped releases), not '${1:-}'" >&2; exit 2; }
}
record() {  # $1 = a derived run folder, $2 = experiment, $3 = its name in the study
  local dst=$RECORDS/$2/$3
  mkdir -p "$RECORDS/$2"
  rm -rf "$dst.tmp"
  cp -rL "$1" "$dst.tmp"
  rm -f "$dst.tmp/.lock"  # the run's lock on this machine, not part of its record
  rm -rf "$dst"
  mv "$dst.tmp" "$dst"
}
link() {  # $1 = a run folder, $2 = its name in the study: the first source found stays
  if [ -d "$1" ] && [ ! -e "$study/$exp/$2" ]; then ln -s "$(realpath "$1")" "$study/$exp/$2"; fi
}
seed_file() {  # $1 = seed-0 file, $2 = K: this machine's release, else the shipped one
  local stem; stem=$(basename "$1" .safetensors)
  if [ ! -f "$RUNS/${stem}_s$2.safetensors" ] && [ -f "$SEEDS/${stem}_s$2.safetensors" ]; then
    echo "$SEEDS/${stem}_s$2.safetensors"
  else
    echo "$RUNS/${stem}_s$2.safetensors"
  fi
}

case "${1:-}" in
  train)
    seed_arg "${2:-}"
    for stage in vgn vgn-release skip skip-release recipe; do
      TRAIN_SEED=$2 RUNS=$RUNS sh models/tools/train_paper_cells.sh "$stage"
    done ;;
  bench)
    seed_arg "${2:-}"
    specs=()
    while IFS== read -r name file; do
      f=$(seed_file "$file" "$2")
      if [ -f "$f" ]; then specs+=("$name@s$2=$f"); else echo "skipped $name@s$2: no $f (run: $0 train $2)"; fi
    done <<< "$METHODS"
    [ ${#specs[@]} -gt 0 ] || { echo "no release of training seed $2 in $RUNS" >&2; exit 2; }
    # Rounds another machine snapshotted: continued here, not run again.
    continue_runs "$UNFINISHED/s$2" "$STUDY_RUNS"
    # The heuristic's rounds are seed 0's (the same scenes): linked (or copied from their
    # record), not rerun.
    for exp in $EXPERIMENTS; do
      mkdir -p "$STUDY_RUNS/bench/$exp"
      if [ -e "$STUDY_RUNS/bench/$exp/top-down" ]; then :
      elif [ -d "$SEED0_RUNS/bench/$exp/top-down" ]; then
        ln -s "$(realpath "$SEED0_RUNS/bench/$exp/top-down")" "$STUDY_RUNS/bench/$exp/top-down"
      elif [ -d "$RECORDS/$exp/top-down/rounds" ]; then  # a record of its rounds, not totals
        cp -r "$RECORDS/$exp/top-down" "$STUDY_RUNS/bench/$exp/top-down"
      fi
    done
    RUNS=$STUDY_RUNS OUT=$STUDY_RUNS/tables SNAPSHOT=$STUDY_RUNS/tables/unfinished \
      WORKERS=${WORKERS:-1} EXPERIMENTS=$EXPERIMENTS \
      benchmarks/run_calibrated_benchmark.sh "${specs[@]}"
    for exp in $EXPERIMENTS; do
      for run in "$STUDY_RUNS/derived/$exp"/*@s"$2"+checked "$STUDY_RUNS/derived/$exp/top-down"; do
        if [ -d "$run" ]; then record "$run" "$exp" "$(basename "$run")"; fi
      done
    done
    # The snapshots of the networks benchmarked here are superseded by their records.
    for spec in "${specs[@]}"; do rm -rf "$UNFINISHED/s$2"/*/*/"${spec%%=*}+checked-low"; done
    find "$UNFINISHED" -depth -type d -empty -delete 2>/dev/null || true
    echo "seed $2's rounds recorded in $RECORDS (commit them: tables reads them on any machine)" ;;
  snapshot)
    seed_arg "${2:-}"
    n=$(snapshot_runs "$STUDY_RUNS" "$UNFINISHED/s$2" \
      "$STUDY_RUNS"/tune/*/*@s"$2"+checked-low "$STUDY_RUNS"/bench/*/*@s"$2"+checked-low)
    [ "$n" -gt 0 ] || { echo "no rounds of training seed $2 under $STUDY_RUNS" >&2; exit 2; }
    echo "seed $2: $n runs in $UNFINISHED/s$2 (commit it and $SEEDS: bench $2 continues them)" ;;
  tables)
    # One folder of derived runs: seed 0's as NAME@s0, the others as they are; each run from
    # this machine's folders, else from its record.
    study=$STUDY_RUNS/study
    rm -rf "$study"
    bases=()
    for exp in $EXPERIMENTS; do
      mkdir -p "$study/$exp"
      link "$SEED0_RUNS/derived/$exp/top-down" top-down
      link "$RECORDS/$exp/top-down" top-down
      while IFS== read -r name file; do
        link "$SEED0_RUNS/derived/$exp/$name+checked" "$name@s0+checked"
        for run in "$STUDY_RUNS/derived/$exp/$name"@s*+checked "$RECORDS/$exp/$name"@s*+checked; do
          link "$run" "$(basename "$run")"
        done
        [ -z "$(ls -d "$study/$exp/$name"@s*+checked 2>/dev/null)" ] ||
          [[ " ${bases[*]} " == *" $name "* ]] || bases+=("$name")
      done <<< "$METHODS"
      # Seed 0's runs join the records too, so the next machine has every seed.
      for run in "$study/$exp"/*; do
        if [ -d "$run" ] && [ ! -d "$RECORDS/$exp/$(basename "$run")" ]; then record "$run" "$exp" "$(basename "$run")"; fi
      done
      echo "$exp: $(cd "$study/$exp" && ls | tr '\n' ' ')"
    done
    [ ${#bases[@]} -gt 0 ] || { echo "no rounds of any seed under $SEED0_RUNS, $STUDY_RUNS or $RECORDS" >&2; exit 2; }
    # Each network against the heuristic and against the others as a whole (seed means);
    # the paper's network against its skip ablation seed by seed too.
    pairs=()
    for ((i = 0; i < ${#bases[@]}; i++)); do
      pairs+=("${bases[i]}+checked:top-down")
      for ((j = i + 1; j < ${#bases[@]}; j++)); do
        pairs+=("${bases[j]}+checked:${bases[i]}+checked")
      done
    done
    for run in "$study"/pile-pile/miscgrasp-paper-cells-whole@s*+checked; do
      [ -d "$run" ] || continue
      k=$(basename "$run" +checked); k=${k##*@s}
      [ ! -d "$study/pile-pile/miscgrasp-skip-infonce-all@s$k+checked" ] ||
        pairs+=("miscgrasp-paper-cells-whole@s$k+checked:miscgrasp-skip-infonce-all@s$k+checked")
    done
    "$PY" -m miscgrasp_drake.cli benchmark-tables --runs "$study" --out "$OUT" \
      --pairs "$(IFS=,; echo "${pairs[*]}")" ;;
  *) usage ;;
esac

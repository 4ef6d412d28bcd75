"""The shell drivers of releases and benchmarks parse, and the staged ones explain
themselves instead of starting work when called without a stage."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted([*ROOT.glob("models/tools/*.sh"), *ROOT.glob("benchmarks/*.sh")])
STAGED = ("make_release.sh", "train_paper_cells.sh", "train_giga_protocol.sh")


def _shell(path: Path) -> str:
    return "bash" if "bash" in path.read_text().splitlines()[0] else "sh"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_driver_parses(script):
    shell = _shell(script)
    if shutil.which(shell) is None:
        pytest.skip(f"no {shell} here")
    done = subprocess.run([shell, "-n", str(script)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("name", STAGED)
def test_a_staged_driver_without_a_stage_prints_its_stages_and_exits_2(name):
    script = ROOT / "models" / "tools" / name
    done = subprocess.run(["sh", str(script)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    # The usage is the script's own header: every stage it documents is a case it runs.
    stages = [line.split(name, 1)[1].split()[0] for line in done.stdout.splitlines()
              if f"models/tools/{name} " in line]
    assert stages, done.stdout
    body = script.read_text()
    for stage in stages:
        assert f"  {stage})" in body or f"|{stage})" in body or f"  {stage}|" in body, stage


@pytest.mark.parametrize("stage", ["release", "skip-release", "vgn-release", "snapshot"])
def test_a_release_of_a_missing_run_is_one_line_and_exit_2(stage, tmp_path):
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    done = subprocess.run(["sh", str(script), stage], capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "RUNS": str(tmp_path)})
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "holds no checkpoint" in done.stderr


def test_a_release_of_an_unfinished_run_names_its_step(tmp_path):
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    checkpoints = tmp_path / "vgn_all_6000" / "checkpoints"
    checkpoints.mkdir(parents=True)
    (checkpoints / "latest.json").write_text('{"step": 2500}')
    python = shutil.which("python3") or shutil.which("python")
    done = subprocess.run(["sh", str(script), "vgn-release"], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "RUNS": str(tmp_path),
                                           "PY": python})
    assert done.returncode == 2
    assert "is at step 2500 of 6000: not finished" in done.stderr


@pytest.mark.parametrize(("seed", "init"), [
    ("0", "models/checkpoints/miscgrasp_paper_cells_40.safetensors"),
    ("2", "{runs}/miscgrasp_paper_cells_40_s2.safetensors"),
])
def test_a_training_seeds_view_fine_tune_starts_from_that_seeds_release(seed, init, tmp_path):
    # Another seed's release lives in RUNS; starting its fine-tune from the shipped seed-0
    # weights would make every seed the same network after its first stage.
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    fake_python = tmp_path / "python"
    fake_python.write_text('#!/bin/sh\necho "$@"\n')
    fake_python.chmod(0o755)
    runs = tmp_path / "runs"
    # SNAPSHOTS empty: the repository's own (a seed's committed release) must not answer.
    done = subprocess.run(["sh", str(script), "finetune-views"], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "RUNS": str(runs),
                                           "SNAPSHOTS": str(tmp_path / "snapshots"),
                                           "PY": str(fake_python), "TRAIN_SEED": seed})
    assert done.returncode == 0, done.stderr
    suffix = "" if seed == "0" else f"_s{seed}"
    logged = (runs / f"paper_cells_40_views{suffix}.log").read_text()
    assert f"--init-weights {init.format(runs=runs)}" in logged
    assert f"--seed {seed}" in logged


def test_a_release_already_made_from_the_run_is_kept(tmp_path):
    # Its header holds the checked threshold recorded after the release; releasing again
    # would drop it.
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    checkpoints = tmp_path / "vgn_all_6000" / "checkpoints"
    checkpoints.mkdir(parents=True)
    (checkpoints / "latest.json").write_text('{"step": 6000}')
    os.utime(checkpoints / "latest.json", (1e9, 1e9))  # the run finished before its release
    released = tmp_path / "vgn_all_40.safetensors"
    released.write_bytes(b"recorded header")
    python = shutil.which("python3") or shutil.which("python")
    done = subprocess.run(["sh", str(script), "vgn-release"], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "RUNS": str(tmp_path),
                                           "PY": python})
    assert done.returncode == 0, done.stderr
    assert "already released" in done.stdout
    assert released.read_bytes() == b"recorded header"


TRAIN_CONFIGS = sorted([*ROOT.glob("models/tools/*.yaml"), *ROOT.glob("models/checkpoints/*.yaml")])


@pytest.mark.parametrize("path", TRAIN_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_training_config_loads(path):
    # TrainConfig raises on an unknown key: a recipe's YAML must not drift from the trainer.
    from miscgrasp_drake.learning.train import TrainConfig

    config = TrainConfig.from_yaml(path)
    assert config.scenes_per_batch >= 1


def test_a_seed_study_of_an_untrained_seed_says_what_to_train(tmp_path):
    script = ROOT / "benchmarks" / "run_seed_study.sh"
    done = subprocess.run(["bash", str(script), "bench", "3"], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "RUNS": str(tmp_path),
                                           # not the repository's shipped seed releases
                                           "SEEDS": str(tmp_path / "seeds")})
    assert done.returncode == 2
    assert done.stdout.count("skipped") == 3 and f"{script} train 3" in done.stdout
    assert done.stderr.strip() == f"no release of training seed 3 in {tmp_path}"


@pytest.mark.parametrize("seed", ["0", "x", ""])
def test_a_seed_study_refuses_a_seed_that_is_not_a_training_seed(seed):
    script = ROOT / "benchmarks" / "run_seed_study.sh"
    done = subprocess.run(["bash", str(script), "train", seed], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2 and "integer ≥ 1" in done.stderr


def test_snapshot_unfinished_takes_the_runs_whose_own_schedule_is_not_done(tmp_path):
    # A fine-tune's schedule is shorter than STEPS: each run is judged by its config.yaml.
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    runs, snapshots = tmp_path / "runs", tmp_path / "snapshots"
    for name, step, steps in (("paper_cells_40_s2", 3250, 6000), ("vgn_all_6000_s2", 6000, 6000),
                              ("paper_cells_40_whole_s2", 100, 250)):
        checkpoints = runs / name / "checkpoints"
        checkpoints.mkdir(parents=True)
        stem = f"step_{step:08d}"
        (checkpoints / "latest.json").write_text(f'{{"step": {step}}}')
        (checkpoints / f"{stem}.safetensors").write_bytes(b"w")
        (checkpoints / f"{stem}.state.pt").write_bytes(b"s")
        (runs / name / "config.yaml").write_text(f"steps: {steps}\n")
        (runs / name / "log.csv").write_text("step\n")
    done = subprocess.run(["sh", str(script), "snapshot-unfinished"], capture_output=True,
                          text=True, timeout=120,
                          env={"PATH": "/usr/bin:/bin", "RUNS": str(runs),
                               "SNAPSHOTS": str(snapshots), "PY": sys.executable})
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in snapshots.iterdir()) == ["paper_cells_40_s2",
                                                           "paper_cells_40_whole_s2"]
    kept = snapshots / "paper_cells_40_s2" / "checkpoints"
    assert sorted(p.name for p in kept.iterdir()) == [
        "latest.json", "step_00003250.safetensors", "step_00003250.state.pt"]
    again = subprocess.run(["sh", str(script), "snapshot-unfinished"], capture_output=True,
                           text=True, timeout=120,
                           env={"PATH": "/usr/bin:/bin", "RUNS": str(tmp_path / "none"),
                                "SNAPSHOTS": str(snapshots), "PY": sys.executable})
    assert again.returncode == 0 and "no unfinished run" in again.stdout


def _seed2_with_committed_first_stage(stage, tmp_path):
    """``stage`` of training seed 2 on a machine whose RUNS is empty and whose SNAPSHOTS
    holds the seed's first-stage release; the trainer a fake that echoes its arguments.
    Returns (the completed process, runs, snapshots)."""
    script = ROOT / "models" / "tools" / "train_paper_cells.sh"
    fake_python = tmp_path / "python"
    fake_python.write_text('#!/bin/sh\necho "$@"\n')
    fake_python.chmod(0o755)
    runs, snapshots = tmp_path / "runs", tmp_path / "snapshots"
    snapshots.mkdir()
    (snapshots / "miscgrasp_paper_cells_40_s2.safetensors").write_bytes(b"w")
    done = subprocess.run(["sh", str(script), stage], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "RUNS": str(runs),
                                           "SNAPSHOTS": str(snapshots),
                                           "PY": str(fake_python), "TRAIN_SEED": "2"})
    return done, runs, snapshots


def test_a_recipe_continued_elsewhere_fine_tunes_from_the_committed_release(tmp_path):
    # The seed's first-stage release was committed to SNAPSHOTS; RUNS on the new machine is
    # empty, and the fine-tune must start from that release, not fail or start afresh.
    done, runs, snapshots = _seed2_with_committed_first_stage("finetune-views", tmp_path)
    assert done.returncode == 0, done.stderr
    logged = (runs / "paper_cells_40_views_s2.log").read_text()
    assert f"--init-weights {snapshots}/miscgrasp_paper_cells_40_s2.safetensors" in logged


def test_a_recipe_skips_the_stages_already_released(tmp_path):
    # On a new machine RUNS is empty: the seed's crop stage, released into SNAPSHOTS, must
    # not train again from step 0; the recipe goes on with the view fine-tune from it.
    done, runs, snapshots = _seed2_with_committed_first_stage("recipe", tmp_path)
    assert "train: done" in done.stdout and "release: done" in done.stdout
    assert not (runs / "paper_cells_40_s2.log").exists()
    logged = (runs / "paper_cells_40_views_s2.log").read_text()
    assert f"--init-weights {snapshots}/miscgrasp_paper_cells_40_s2.safetensors" in logged
    # The fake trainer writes no checkpoint, so views-release stops the recipe there.
    assert done.returncode != 0 and "holds no checkpoint" in done.stderr


def _runs_with_a_round(root: Path, runs) -> None:
    """Run folders ``root/stage/experiment/name`` holding round 0, a run.json and a lock."""
    for stage, exp, name in runs:
        run = root / stage / exp / name
        (run / "rounds").mkdir(parents=True)
        (run / "run.json").write_text("{}")
        (run / ".lock").write_text("123")
        (run / "rounds" / "round_00000.json").write_text("{}")


def test_a_seed_studys_unfinished_rounds_continue_on_another_machine(tmp_path):
    script = ROOT / "benchmarks" / "run_seed_study.sh"
    study, out = tmp_path / "study", tmp_path / "out"
    _runs_with_a_round(study, (("bench", "pile-pile", "vgn-all@s2+checked-low"),
                               ("tune", "pile-pile-val", "vgn-all@s2+checked-low"),
                               ("bench", "pile-pile", "vgn-all@s1+checked-low")))
    (study / "bench/pile-pile/vgn-all@s2+checked-low/rounds/round_00001.json").write_text("{}")
    env = {"PATH": "/usr/bin:/bin", "STUDY_RUNS": str(study), "OUT": str(out)}
    done = subprocess.run(["bash", str(script), "snapshot", "2"], capture_output=True,
                          text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    snap = out / "unfinished" / "s2"
    assert sorted(str(p.relative_to(snap)) for p in snap.rglob("round_*.json")) == [
        "bench/pile-pile/vgn-all@s2+checked-low/rounds/round_00000.json",
        "bench/pile-pile/vgn-all@s2+checked-low/rounds/round_00001.json",
        "tune/pile-pile-val/vgn-all@s2+checked-low/rounds/round_00000.json"]
    assert not list(snap.rglob(".lock"))
    # Another machine: no rounds of its own; the benchmark itself fails at once (PY), after
    # the snapshot was copied in.
    seeds = tmp_path / "seeds"
    seeds.mkdir()
    (seeds / "vgn_all_40_s2.safetensors").write_bytes(b"w")
    elsewhere = tmp_path / "elsewhere"
    # That machine played round 0 itself: its own round is kept, the snapshot adds round 1.
    mine = elsewhere / "bench/pile-pile/vgn-all@s2+checked-low/rounds/round_00000.json"
    mine.parent.mkdir(parents=True)
    mine.write_text('{"mine": 1}')
    done = subprocess.run(["bash", str(script), "bench", "2"], capture_output=True, text=True,
                          timeout=60, env={**env, "STUDY_RUNS": str(elsewhere),
                                           "SEEDS": str(seeds), "RUNS": str(tmp_path / "none"),
                                           "SEED0_RUNS": str(tmp_path / "none"),
                                           "PY": "/bin/false"})
    assert done.returncode != 0
    assert "continuing bench/pile-pile/vgn-all@s2+checked-low from its snapshot (2 rounds)" \
        in done.stdout
    assert mine.read_text() == '{"mine": 1}'
    assert (mine.parent / "round_00001.json").is_file()
    assert not (mine.parent.parent / ".lock").exists()
    assert (elsewhere / "tune/pile-pile-val/vgn-all@s2+checked-low/run.json").is_file()
    assert snap.is_dir()  # kept until the seed's rounds are recorded
    empty = subprocess.run(["bash", str(script), "snapshot", "3"], capture_output=True,
                           text=True, timeout=60, env=env)
    assert empty.returncode == 2 and "no rounds of training seed 3" in empty.stderr


def test_a_calibrated_benchmarks_unfinished_rounds_continue_on_another_machine(tmp_path):
    script = ROOT / "benchmarks" / "run_calibrated_benchmark.sh"
    runs, snap = tmp_path / "runs", tmp_path / "snap"
    _runs_with_a_round(runs, (("tune", "pile-pile-val-giga", "vgn-giga+checked-low"),
                              ("bench", "pile-pile-giga", "vgn-giga+checked-low"),
                              ("bench", "pile-pile-giga", "top-down")))
    env = {"PATH": "/usr/bin:/bin", "RUNS": str(runs), "SNAPSHOT": str(snap)}
    done = subprocess.run(["bash", str(script), "snapshot"], capture_output=True, text=True,
                          timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"3 runs in {snap}")
    assert len(list(snap.rglob("round_00000.json"))) == 3 and not list(snap.rglob(".lock"))
    # Another machine played round 1 of the heuristic itself: kept; the snapshot adds the
    # rest. The benchmark then fails at once (PY) with the snapshot still there.
    elsewhere = tmp_path / "elsewhere"
    mine = elsewhere / "bench/pile-pile-giga/top-down/rounds/round_00001.json"
    mine.parent.mkdir(parents=True)
    mine.write_text('{"mine": 1}')
    again = subprocess.run(["bash", str(script), "vgn-giga=x.safetensors"], capture_output=True,
                           text=True, timeout=60,
                           env={**env, "RUNS": str(elsewhere), "PY": "/bin/false"})
    assert again.returncode != 0
    assert "continuing bench/pile-pile-giga/top-down from its snapshot (1 rounds)" in again.stdout
    assert mine.read_text() == '{"mine": 1}' and (mine.parent / "round_00000.json").is_file()
    assert (elsewhere / "tune/pile-pile-val-giga/vgn-giga+checked-low/run.json").is_file()
    assert snap.is_dir()
    empty = subprocess.run(["bash", str(script), "snapshot"], capture_output=True, text=True,
                           timeout=60, env={**env, "RUNS": str(tmp_path / "none")})
    assert empty.returncode == 2 and "no rounds under" in empty.stderr


@pytest.mark.parametrize("parallel", ["0", "1"])
def test_a_validation_pair_plays_only_the_validation_seed_and_tunes_what_lacks_a_threshold(
        parallel, tmp_path):
    script = ROOT / "benchmarks" / "run_validation_pair.sh"
    log = tmp_path / "calls"
    # The fake interpreter logs each call; asked about a checkpoint's header, it says the
    # release holds a threshold (0.10) and the candidate none yet.
    fake_python = tmp_path / "python"
    fake_python.write_text(f'''#!/bin/sh
if [ "$1" = -c ]; then
  case "$2" in
    *detection_calibration*) case "$3" in *cand*) echo 0 ;; *) echo 1 ;; esac ;;
    *) echo 0.10 ;;
  esac
  exit 0
fi
echo "$@" >> {log}
''')
    fake_python.chmod(0o755)
    for name in ("cand.safetensors", "release.safetensors"):
        (tmp_path / name).write_bytes(b"w")
    done = subprocess.run(
        ["bash", str(script), f"candidate={tmp_path}/cand.safetensors",
         f"release={tmp_path}/release.safetensors"], capture_output=True, text=True, timeout=60,
        env={"PATH": "/usr/bin:/bin", "PY": str(fake_python), "RUNS": str(tmp_path / "runs"),
             "OUT": str(tmp_path / "out"), "PARALLEL": parallel})
    assert done.returncode == 0, done.stderr
    calls = log.read_text().splitlines()
    evaluates = [c for c in calls if "evaluate" in c]
    assert evaluates and all("--seed 11" in c for c in evaluates)  # never the test seed
    tuning = [c for c in evaluates if "/runs/tune" in c]
    assert len(tuning) == 2 and all("--name candidate+checked-low" in c for c in tuning)
    assert any("record_checked_threshold.py" in c and "cand.safetensors" in c for c in calls)
    for name in ("candidate", "release"):
        for exp in ("pile-pile-val", "packed-packed-val"):
            assert any(f"--experiment {exp}" in c and f"--name {name}+checked-low" in c
                       and "--rounds 100" in c for c in evaluates), (name, exp)
    assert calls[-1].endswith("--pairs candidate+checked:release+checked")
    usage = subprocess.run(["bash", str(script)], capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and "validation seed" in usage.stdout

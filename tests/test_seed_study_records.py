"""The seed study's tables come from its recorded rounds on a machine that never ran them,
and the runs a machine has take precedence over the records."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from miscgrasp_drake.evaluation.clutter_removal import AttemptLog, RoundLog, round_path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "run_seed_study.sh"


def _round(i: int, script: str, planner: str) -> RoundLog:
    attempts = [AttemptLog(k, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 1.0,
                           "success" if c == "S" else "slipped", c == "S", None, None, 1,
                           0.1, 0.2, 5) for k, c in enumerate(script)]
    return RoundLog("pile-pile", planner, i, i, 5, attempts, "max_failures", {"objects": []},
                    wall_time=2.0)


def _run(folder: Path, name: str, scripts: list[str]) -> None:
    d = folder / name
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps({"planner": name}))
    for i, script in enumerate(scripts):
        _round(i, script, name).save(round_path(d, i))


def _tables(tmp_path: Path) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "PY": sys.executable, "STUDY_RUNS": str(tmp_path / "out"),
           "SEED0_RUNS": str(tmp_path / "seed0"), "OUT": str(tmp_path / "results"),
           "RECORDS": str(tmp_path / "records")}
    return subprocess.run(["bash", str(SCRIPT), "tables"], capture_output=True, text=True,
                          timeout=300, env=env, cwd=ROOT)


def test_tables_from_records_alone_and_seed_zero_joins_them(tmp_path):
    for exp in ("pile-pile", "packed-packed"):
        records = tmp_path / "records" / exp
        _run(records, "top-down", ["SF", "F"])
        _run(records, "vgn-all@s1+checked", ["SS", "SF"])
        _run(records, "vgn-all@s2+checked", ["SSS", "SF"])
        # Seed 0's runs exist on this machine only (the shipped release's folder).
        _run(tmp_path / "seed0" / "derived" / exp, "vgn-all+checked", ["S", "SF"])
    done = _tables(tmp_path)
    assert done.returncode == 0, done.stderr
    assert "pile-pile: top-down vgn-all@s0+checked vgn-all@s1+checked vgn-all@s2+checked" \
        in done.stdout
    md = (tmp_path / "results" / "benchmark_multi_object.md").read_text()
    assert "| vgn-all+checked |" in md and "2×3" in md  # two rounds × three training seeds
    # Seed 0 is now recorded too: the next machine needs no seed-0 folder.
    assert (tmp_path / "records" / "pile-pile" / "vgn-all@s0+checked" / "run.json").is_file()


def test_a_run_on_this_machine_takes_precedence_over_its_record(tmp_path):
    for exp in ("pile-pile", "packed-packed"):
        _run(tmp_path / "records" / exp, "top-down", ["SF"])
        _run(tmp_path / "records" / exp, "vgn-all@s1+checked", ["FF"])
        _run(tmp_path / "out" / "derived" / exp, "vgn-all@s1+checked", ["SS"])
    done = _tables(tmp_path)
    assert done.returncode == 0, done.stderr
    link = tmp_path / "out" / "study" / "pile-pile" / "vgn-all@s1+checked"
    assert link.resolve() == (tmp_path / "out" / "derived" / "pile-pile"
                              / "vgn-all@s1+checked").resolve()


def test_tables_without_any_rounds_say_where_they_looked(tmp_path):
    done = _tables(tmp_path)
    assert done.returncode == 2
    assert "no rounds of any seed under" in done.stderr and "records" in done.stderr


def test_the_records_are_not_ignored_by_git():
    """The records live under a folder named ``runs``: git must keep them (the run folders
    at the root are what stays outside git)."""
    import shutil

    root = Path(__file__).resolve().parents[1]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    record = "benchmarks/results/seeds_s23/runs/pile-pile/top-down/totals.json"
    kept = subprocess.run(["git", "check-ignore", "-q", record], cwd=root)
    assert kept.returncode == 1, f"{record} is ignored by .gitignore"
    ignored = subprocess.run(["git", "check-ignore", "-q", "runs/x/log.csv"], cwd=root)
    assert ignored.returncode == 0

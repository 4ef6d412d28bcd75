"""Runs known by their totals alone: seed means and differences across seeds read them as
they read rounds, and nothing resamples rounds they do not have."""

import json
import logging

import numpy as np
import pytest

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.evaluation.clutter_removal import AttemptLog, RoundLog, round_path, round_seed
from miscgrasp_drake.evaluation.metrics import (
    TOTALS_FILE,
    RunTotals,
    difference_across_seeds,
    paired_comparison,
)

RUN_SEED = 23


def _round(i, script, planner="p", seed=RUN_SEED):
    attempts = [AttemptLog(k, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 1.0,
                           "success" if c == "S" else "slipped", c == "S", None, None, 1,
                           0.1, 0.2, 5) for k, c in enumerate(script)]
    return RoundLog("pile-pile", planner, i, round_seed(seed, i), 5, attempts, "max_failures",
                    {"objects": []}, wall_time=2.0)


def _run(scripts, planner="p", seed=RUN_SEED):
    return [_round(i, s, planner, seed) for i, s in enumerate(scripts)]


A = {0: _run(["SS", "SF", "S"]), 1: _run(["SF", "FF", "S"]), 2: _run(["SSS", "SF", "SS"])}
B = {0: _run(["SF", "F", "S"]), 1: _run(["FF", "SF", "S"]), 2: _run(["S", "F", "SF"])}


def _totals(logs, seed=RUN_SEED):
    return RunTotals.from_rounds(logs, seed, "a test")


def test_totals_give_the_difference_across_seeds_their_rounds_give():
    exact = difference_across_seeds(A, B)
    mixed = difference_across_seeds({0: _totals(A[0]), 1: A[1], 2: _totals(A[2])},
                                    {0: B[0], 1: _totals(B[1]), 2: B[2]})
    for k in ("sr", "dr"):
        assert (mixed[k].estimate, mixed[k].low, mixed[k].high) == pytest.approx(
            (exact[k].estimate, exact[k].low, exact[k].high))
    # Against a single run (the heuristic) as totals too.
    single = difference_across_seeds(A, {None: _run(["F", "F", "F"])})
    assert difference_across_seeds(A, {None: _totals(_run(["F", "F", "F"]))})["sr"].estimate \
        == pytest.approx(single["sr"].estimate)


def test_totals_compare_only_with_runs_of_the_same_rounds_and_scenes():
    # Totals over rounds 0–1 compare with the others cut to those rounds; totals over 0–2
    # cannot be cut to the two rounds another run completed.
    short = difference_across_seeds({0: _totals(A[0][:2]), 1: A[1], 2: A[2]}, B)
    assert short["sr"].n == 2
    with pytest.raises(ValueError, match="rounds 0–2 only"):
        difference_across_seeds({0: _totals(A[0]), 1: A[1][:2], 2: A[2]}, B)
    other_scenes = {0: _totals(_run(["SS", "SF", "S"], seed=11), seed=11), 1: A[1], 2: A[2]}
    with pytest.raises(ValueError, match=r"round\(s\) 0, 1, 2 on other scenes than run seed 11"):
        difference_across_seeds(other_scenes, B)
    with pytest.raises(ValueError, match="totals only"):
        paired_comparison(_totals(A[0]), B[0])
    with pytest.raises(ValueError, match="gaps"):
        RunTotals.from_rounds([A[0][0], A[0][2]], RUN_SEED, "x")
    with pytest.raises(ValueError, match="run seed 11"):
        RunTotals.from_rounds(A[0], 11, "x")


def _save(root, experiment, method, logs=None, totals=None):
    d = root / experiment / method
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps({"planner": method}))
    for r in logs or []:
        r.save(round_path(d, r.round_index))
    if totals is not None:
        (d / TOTALS_FILE).write_text(json.dumps(totals.to_dict()))


def test_tables_mix_totals_with_rounds_and_say_which_runs_are_totals(tmp_path, caplog):
    from miscgrasp_drake.evaluation.tables import write_tables

    runs, exact = tmp_path / "runs", tmp_path / "exact"
    for s in A:
        _save(exact, "pile-pile", f"mg@s{s}+checked", A[s])
        _save(exact, "pile-pile", f"vgn@s{s}+checked", B[s])
    _save(runs, "pile-pile", "mg@s0+checked", totals=_totals(A[0]))
    for s in (1, 2):
        _save(runs, "pile-pile", f"mg@s{s}+checked", A[s])
    for s in A:
        _save(runs, "pile-pile", f"vgn@s{s}+checked", B[s])
    pairs = (("mg+checked", "vgn+checked"), ("mg@s0+checked", "vgn@s0+checked"),
             ("mg@s1+checked", "vgn@s1+checked"))
    with caplog.at_level(logging.WARNING):
        write_tables(runs, tmp_path / "out", plot=False, pairs=pairs)
    write_tables(exact, tmp_path / "out_exact", plot=False, pairs=pairs)
    md = (tmp_path / "out" / "benchmark_multi_object.md").read_text()
    md_exact = (tmp_path / "out_exact" / "benchmark_multi_object.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| mg+checked |"))
    assert row in md_exact  # the seed mean and its interval, as from the rounds
    seed_pair = "| Pile-Pile | mg+checked − vgn+checked |"
    assert next(x for x in md.splitlines() if x.startswith(seed_pair)) in md_exact
    # The seed with totals alone cannot pair seed by seed; seed 1 still does.
    assert "| Pile-Pile | mg@s0+checked − vgn@s0+checked |" not in md
    assert "| Pile-Pile | mg@s1+checked − vgn@s1+checked |" in md
    assert "totals only" in caplog.text
    assert "Runs known by their totals alone" in md and "- a test: `mg@s0+checked` (Pile-Pile)" in md
    assert "totals alone" not in md_exact
    # The table says which pairs it left out, and why.
    assert "Pairs asked for and not shown:\n\n- Pile-Pile, `mg@s0+checked` − `vgn@s0+checked`: " \
        "p holds totals only (a test): no rounds to pair" in md
    assert "not shown" not in md_exact


def test_a_broken_totals_file_is_one_line_naming_it(tmp_path):
    from miscgrasp_drake.evaluation.tables import collect_runs

    d = tmp_path / "pile-pile" / "mg@s0+checked"
    d.mkdir(parents=True)
    (d / TOTALS_FILE).write_text(json.dumps({"sr": 50.0}))
    with pytest.raises(UserError, match=r"totals\.json: not a run's totals \(run totals lack"):
        collect_runs(tmp_path)
    (d / TOTALS_FILE).write_text(json.dumps({**_totals(A[0]).to_dict(),
                                             "experiment": "packed-packed"}))
    with pytest.raises(UserError, match="totals of packed-packed in the folder of pile-pile"):
        collect_runs(tmp_path)


def test_totals_keep_a_single_runs_intervals_through_json():
    t = _totals(A[0])
    back = RunTotals.from_dict(json.loads(json.dumps(t.to_dict())))
    assert back == t
    bare = {k: v for k, v in t.to_dict().items() if not k.endswith("_interval")}
    assert not np.isfinite(RunTotals.from_dict(bare).sr_interval.low)


def test_seed_one_totals_from_the_tables_restore_their_seed_mean(tmp_path):
    # Seed 1 = 2 × mean − seed 0: the mean of the two written totals is the table's mean row.
    import csv
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "benchmarks"
    spec = importlib.util.spec_from_file_location("seed_totals", root / "seed_totals_from_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(["--records", str(tmp_path)])
    with (root / "results" / "seeds_s23" / "runs" / "seeds_0_1_mean.csv").open(newline="") as f:
        mean = {r["method"]: r for r in csv.DictReader(f)}
    for net in module.NETWORKS:
        s0, s1 = (RunTotals.from_dict(json.loads(
            (tmp_path / "pile-pile" / f"{net}@s{k}+checked" / TOTALS_FILE).read_text()))
            for k in (0, 1))
        assert (s0.sr + s1.sr) / 2 == pytest.approx(float(mean[f"{net}+checked"]["pile-pile SR"]))
        assert sum(s1.end_reasons.values()) == s1.rounds == 100

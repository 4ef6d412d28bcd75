"""Bootstrap intervals over rounds, paired differences and the tables that print them."""

import math

import numpy as np
import pytest

from miscgrasp_drake.evaluation.clutter_removal import AttemptLog, RoundLog
from miscgrasp_drake.evaluation.metrics import (
    BOOTSTRAP_SAMPLES,
    across_seeds,
    bootstrap_interval,
    difference_across_seeds,
    paired_comparison,
    paired_difference,
    rate_intervals,
    summarize,
)


def test_bootstrap_of_a_pooled_rate_against_hand_enumeration():
    # Two rounds: A = 1 success in 2 attempts, B = 3 in 3. Resampling two rounds with
    # replacement gives AA (p 1/4) → 2/4 = 0.5, AB or BA (p 1/2) → 4/5 = 0.8 (pooled; the mean
    # of the two rates would be 0.75), BB (p 1/4) → 6/6 = 1.0. The 2.5 % quantile is 0.5, the
    # 97.5 % quantile 1.0; at level 0.4 both quantiles (30 %, 70 %) fall on the 0.8 atom.
    iv = bootstrap_interval([1, 3], [2, 3])
    assert iv.estimate == pytest.approx(0.8) and iv.n == 2
    assert (iv.low, iv.high) == (pytest.approx(0.5), pytest.approx(1.0))
    narrow = bootstrap_interval([1, 3], [2, 3], level=0.4)
    assert (narrow.low, narrow.high) == (pytest.approx(0.8), pytest.approx(0.8))
    # The resample distribution itself: the share of AA draws is 1/4 within Monte Carlo error.
    idx = np.random.default_rng(18).integers(0, 2, size=(BOOTSTRAP_SAMPLES, 2))
    assert np.mean(idx.sum(axis=1) == 0) == pytest.approx(0.25, abs=0.015)
    # Fixed seed: the same numbers every time; another seed moves only Monte Carlo digits.
    assert bootstrap_interval([1, 3], [2, 3]) == iv
    assert bootstrap_interval([1, 3], [2, 3], seed=5).low == pytest.approx(0.5)


def test_bootstrap_of_a_mean_and_degenerate_cases():
    # Without denominators the statistic is the mean: constant values give a zero-width interval.
    iv = bootstrap_interval([0.3, 0.3, 0.3])
    assert (iv.estimate, iv.low, iv.high) == (pytest.approx(0.3),) * 3
    # A normal-theory check at n = 400: the bootstrap half-width ≈ 1.96 σ/√n.
    x = np.random.default_rng(0).normal(size=400)
    iv = bootstrap_interval(x)
    assert (iv.high - iv.low) / 2 == pytest.approx(1.96 * x.std() / 20, rel=0.08)
    assert math.isnan(bootstrap_interval([]).estimate)
    # Rounds with no attempt: resamples of only such rounds are dropped, not zero.
    iv = bootstrap_interval([0, 2], [0, 2])
    assert (iv.estimate, iv.low, iv.high) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="denominators"):
        bootstrap_interval([1, 2], [1])


def test_paired_difference_against_hand_enumeration():
    # A: rounds (1/2, 3/3); B: rounds (0/2, 3/3) on the same scenes. Paired resamples:
    # AA → 0.5 − 0 = 0.5, AB → 0.8 − 0.6 = 0.2, BB → 1 − 1 = 0: interval [0, 0.5], estimate 0.2.
    iv = paired_difference([1, 3], [2, 3], [0, 3], [2, 3])
    assert iv.estimate == pytest.approx(0.2)
    assert (iv.low, iv.high) == (pytest.approx(0.0), pytest.approx(0.5))
    assert iv.method.startswith("paired")
    # Pairing removes the shared scene variance: narrower than two independent intervals.
    rng = np.random.default_rng(1)
    hard = rng.uniform(0.1, 0.9, 60)  # per-scene difficulty shared by both planners
    a = rng.binomial(10, hard) + 0.0
    b = np.clip(a - rng.binomial(2, 0.5, 60), 0, None)
    d = paired_difference(a, np.full(60, 10.0), b, np.full(60, 10.0))
    ia, ib = bootstrap_interval(a, np.full(60, 10.0)), bootstrap_interval(b, np.full(60, 10.0))
    assert d.low > 0  # A is better on every scene where they differ
    assert (d.high - d.low) < 0.5 * ((ia.high - ia.low) + (ib.high - ib.low))
    with pytest.raises(ValueError, match="paired"):
        paired_difference([1], [1], [1, 2], [1, 2])


def test_across_seeds_is_a_t_interval():
    iv = across_seeds([10.0, 12.0, 14.0])
    half = 4.302652729911275 * 2.0 / math.sqrt(3)  # t(0.975, 2) · s / √n
    assert (iv.estimate, iv.low, iv.high, iv.n) == (12.0, pytest.approx(12 - half),
                                                    pytest.approx(12 + half), 3)
    one = across_seeds([7.0])
    assert one.estimate == 7.0 and math.isnan(one.low) and one.format() == "7.0"


def _round(i, script, objects, seed=None, planner="p"):
    attempts = [AttemptLog(k, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 1.0,
                           "success" if c == "S" else "slipped", c == "S", None, None, 1,
                           0.1, 0.2, objects) for k, c in enumerate(script)]
    return RoundLog("pile-pile", planner, i, i if seed is None else seed, objects, attempts,
                    "max_failures", {"objects": []}, wall_time=2.0)


def test_summary_intervals_and_paired_rounds_from_logs():
    a = [_round(0, "SF", 5), _round(1, "SSS", 5)]
    b = [_round(0, "FF", 5), _round(1, "SSS", 5)]
    m = summarize(a)
    assert m.sr_interval.estimate == pytest.approx(m.sr) == pytest.approx(80.0)
    assert (m.sr_interval.low, m.sr_interval.high) == (pytest.approx(50.0), pytest.approx(100.0))
    assert m.dr_interval.n == 2 and m.end_reasons == {"max_failures": 2}
    assert rate_intervals(a)["dr"].estimate == pytest.approx(40.0)
    d = paired_comparison(a, b)
    assert d["sr"].estimate == pytest.approx(20.0)
    assert (d["sr"].low, d["sr"].high) == (pytest.approx(0.0), pytest.approx(50.0))
    # Only common rounds pair; different scenes refuse to pair.
    assert paired_comparison(a + [_round(2, "S", 5)], b)["sr"].n == 2
    with pytest.raises(ValueError, match="scene seeds differ"):
        paired_comparison(a, [_round(0, "FF", 5, seed=99)])


def test_difference_across_seeds_against_hand_computed_t_intervals():
    from scipy import stats

    # One round of 10 attempts per run: A's seeds have SR 60 / 70 / 80, B's 50 / 50 / 60.
    def run(successes, extra_round=False):
        logs = [_round(0, "S" * successes + "F" * (10 - successes), 10)]
        return logs + ([_round(1, "FFFF", 10)] if extra_round else [])

    a = {0: run(6), 1: run(7, extra_round=True), 2: run(8)}  # round 1: not in every run
    b = {0: run(5), 1: run(5), 2: run(6)}
    d = difference_across_seeds(a, b)["sr"]
    va, vb = 100.0 / 3, (100.0 / 3) / 3  # sample variances / seeds: 100/3 and 33.3/3
    df = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 2)  # Welch-Satterthwaite, ≈ 3.2
    half = stats.t.ppf(0.975, df) * math.sqrt(va + vb)
    assert d.estimate == pytest.approx(70.0 - 160.0 / 3)
    assert (d.low, d.high) == (pytest.approx(d.estimate - half), pytest.approx(d.estimate + half))
    assert d.n == 1 and "Welch" in d.method  # only the round every run has
    # Against a single run (the heuristic): the per-seed differences 10 / 20 / 30, one-sample t.
    one = difference_across_seeds(a, {None: run(5)})["sr"]
    half = 4.302652729911275 * 10.0 / math.sqrt(3)
    assert (one.estimate, one.low, one.high) == (pytest.approx(20.0), pytest.approx(20 - half),
                                                  pytest.approx(20 + half))
    with pytest.raises(ValueError, match="scene seeds differ"):
        difference_across_seeds(a, {0: [_round(0, "S", 10, seed=99)]})
    with pytest.raises(ValueError, match="several seeds"):
        difference_across_seeds({0: run(5)}, {0: run(6)})


def _save_run(root, experiment, method, logs):
    import json

    from miscgrasp_drake.evaluation.clutter_removal import round_path

    d = root / experiment / method
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps({"planner": method}))
    for r in logs:
        r.save(round_path(d, r.round_index))


def test_tables_print_intervals_pairs_seeds_oracle_and_anchors(tmp_path):
    from miscgrasp_drake.evaluation.tables import write_tables

    runs = tmp_path / "runs"
    a = [_round(0, "SF", 5), _round(1, "SSS", 5)]
    b = [_round(0, "FF", 5), _round(1, "SSS", 5)]
    _save_run(runs, "pile-pile", "miscgrasp", a)
    _save_run(runs, "pile-pile", "vgn", b)
    for s, script in enumerate(("S", "SF", "SS")):
        _save_run(runs, "packed-packed", f"vgn@s{s}", [_round(0, script, 4)])
        # The calibrated benchmark's names: the seed before the detection variant.
        _save_run(runs, "packed-packed", f"vgn@s{s}+checked", [_round(0, script, 4)])
    oracle = [_round(0, "SS", 5), _round(1, "S", 5)]
    for r in oracle:
        r.end_reason = "no_grasp"
        r.planner_stats = [{"found": True, "trials_to_success": 3, "trials": 3,
                            "unpruned": 50}, {"found": False, "trials": 40, "unpruned": 40}]
        for x in r.attempts:
            x.lookahead = "success"
    _save_run(runs, "pile-pile", "oracle", oracle)
    _save_run(runs, "pile-pile-giga", "vgn", b)
    _save_run(runs, "pile-pile-val", "miscgrasp", a)
    _save_run(runs, "pile-pile-val", "vgn", b)
    for s, script in enumerate(("SS", "SSF", "SSS")):  # three seeds of a second method
        _save_run(runs, "packed-packed", f"mg@s{s}+checked", [_round(0, script, 4)])
    # A method with one seed so far pairs as that run, against one run or several seeds.
    _save_run(runs, "packed-packed", "one@s0+checked", [_round(0, "SF", 4)])
    out = tmp_path / "results"
    written = {p.name for p in write_tables(
        runs, out, plot=False, pairs=(("miscgrasp", "vgn"), ("mg+checked", "vgn+checked"),
                                      ("one+checked", "vgn@s0+checked"),
                                      ("one+checked", "mg+checked")))}
    assert {"benchmark_multi_object.md", "benchmark_multi_object_paired.csv",
            "benchmark_multi_object_oracle.csv", "benchmark_giga.md"} <= written
    md = (out / "benchmark_multi_object.md").read_text()
    assert "80.0 [50.0, 100.0]" in md  # miscgrasp's Pile-Pile SR with its interval
    assert "percentile bootstrap over rounds" in md
    assert "miscgrasp − vgn" in md and "20.0 [0.0, 50.0]" in md  # the paired difference
    assert "84.8" in md and "MISCGrasp paper, Table II" in md  # the anchors and their source
    # The paper's ablation rows our networks match, beside them.
    assert "| paper ablation: skip connection |" in md and "| 84.7 | 61.3 |" in md
    assert "1×3" in md  # vgn on Packed-Packed: 1 round × 3 training seeds
    assert "| vgn+checked |" in md and md.count("1×3") >= 2  # and so is vgn+checked
    # Seed means: mg 88.9 (100, 66.7, 100) against vgn 83.3 (100, 50, 100), Welch across seeds.
    assert "| Packed-Packed | mg+checked − vgn+checked | 1 | 3/3 | 5.6 [" in md
    assert "| Packed-Packed | one+checked − vgn@s0+checked | 1 | 1/1 | -50.0 [" in md
    assert "| Packed-Packed | one+checked − mg+checked | 1 | 1/3 |" in md
    assert "ceiling (physics look-ahead oracle)" in md
    oracle_csv = (out / "benchmark_multi_object_oracle.csv").read_text().splitlines()
    row = dict(zip(oracle_csv[0].split(","), oracle_csv[1].split(","), strict=True))
    assert float(row["no candidate succeeded %"]) == 100.0
    assert float(row["look-ahead = execution %"]) == 100.0
    giga = (out / "benchmark_giga.md").read_text()
    assert "69.8" in giga and "87.9" in giga and "GIGA paper" in giga
    # The validation twins get a table of their own, paired, with no paper rows.
    val = (out / "benchmark_validation.md").read_text()
    assert "Pile-Pile (validation)" in val and "84.8" not in val and "pile-pile-val" not in md
    assert "| Pile-Pile (validation) | miscgrasp − vgn | 2 | 1/1 | 20.0 [0.0, 50.0]" in val
    # Why rounds end: every round of these runs ended at the failure limit but the oracle's.
    assert "## Why rounds end" in md
    assert "| miscgrasp | Pile-Pile | 100.0 | 0.0 |" in md  # two failures 100 %, no grasp 0 %
    assert "| oracle | Pile-Pile | 0.0 | 100.0 |" in md


def test_reference_planners_keep_their_kind_under_variant_names():
    from miscgrasp_drake.evaluation.tables import _reference

    assert _reference("top-down+strict") == _reference("top-down@s1") == "top-down"
    assert _reference("oracle-protocol") == "oracle"
    assert _reference("top-downish") is None and _reference("miscgrasp+checked") is None

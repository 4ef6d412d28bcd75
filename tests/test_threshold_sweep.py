"""Every threshold from one run: truncation matches a real run; the choice rule."""

from pathlib import Path

import numpy as np
import pytest

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.evaluation.clutter_removal import (
    AttemptLog,
    RoundLog,
    load_rounds,
    run_experiment,
)
from miscgrasp_drake.evaluation.experiments import custom_experiment
from miscgrasp_drake.evaluation.threshold_sweep import (
    choose_threshold,
    derive_run,
    isotonic_success,
    sweep_rows,
    truncate_round,
)

VGN_CHECKPOINT = Path(__file__).resolve().parents[1] / "models" / "checkpoints" / "vgn_40.safetensors"


def _attempt(i, quality, success):
    return AttemptLog(i, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0.05, quality,
                      "success" if success else "slipped", success, None, None, 1, 0.1, 0.1, 5)


def _round(qualities, successes, end="max_failures"):
    attempts = [_attempt(i, q, s) for i, (q, s) in enumerate(zip(qualities, successes,
                                                                 strict=True))]
    return RoundLog("pile-pile", "net", 0, 1, 5, attempts, end, {"objects": []}, wall_time=6.0,
                    planner_stats=[{}] * (len(attempts) + 1))


def test_truncation_stops_at_the_first_grasp_below_the_threshold():
    r = _round([0.9, 0.7, 0.3, 0.8], [True, True, False, True])
    assert truncate_round(r, 0.2) is r
    cut = truncate_round(r, 0.5)
    assert [a.quality for a in cut.attempts] == [0.9, 0.7] and cut.cleared == 2
    assert cut.end_reason == "no_grasp" and len(cut.planner_stats) == 3
    assert cut.wall_time == pytest.approx(6.0 * 3 / 5)
    none = truncate_round(r, 0.95)
    assert none.attempts == [] and none.end_reason == "no_grasp"


def test_isotonic_fit_is_monotone_and_pools_violators():
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    y = np.array([0, 1, 0, 0, 1, 1], dtype=bool)
    fit = isotonic_success(q, y)
    assert np.all(np.diff(fit) >= 0)
    assert fit[:4] == pytest.approx([0.0, 1 / 3, 1 / 3, 1 / 3])
    assert fit[4:] == pytest.approx([1.0, 1.0])


def test_threshold_rises_above_the_grasps_more_likely_to_fail():
    rng = np.random.default_rng(0)
    q = rng.uniform(0.05, 0.95, 4000)
    y = rng.uniform(size=q.size) < q  # P(success | q) = q: the even point is 0.5
    choice = choose_threshold(q, y)
    assert 0.45 <= choice["threshold"] <= 0.6
    assert choose_threshold(q, np.ones_like(y), floor=0.1)["threshold"] == pytest.approx(0.1)
    with pytest.raises(UserError):
        choose_threshold(np.array([]), np.array([], dtype=bool))


def test_a_run_cannot_be_read_below_its_own_threshold(tmp_path):
    run = tmp_path / "runs" / "pile-pile" / "net-low"
    run.mkdir(parents=True)
    (run / "run.json").write_text('{"planner": "net", "planner_config": {"threshold": 0.3}}')
    _round([0.9, 0.4], [True, False]).save(run / "rounds" / "round_00000.json")
    assert [r["threshold"] for r in sweep_rows(run, [0.2, 0.3, 0.5])] == [0.3, 0.5]
    with pytest.raises(UserError, match="below"):
        derive_run(run, 0.2, tmp_path / "x")
    out = derive_run(run, 0.5, tmp_path / "runs" / "pile-pile" / "net@0.50", name="net@0.50")
    (r,) = load_rounds(out)
    assert r.planner == "net@0.50" and len(r.attempts) == 1 and r.end_reason == "no_grasp"
    # A run that rescanned on no grasp is not the first part of a run at a higher threshold.
    (run / "run.json").write_text('{"planner": "net", "planner_config": {"threshold": 0.3}, '
                                  '"experiment": {"rescan": true}}')
    with pytest.raises(UserError, match="rescan"):
        derive_run(run, 0.5, tmp_path / "y")


def test_truncated_low_threshold_rounds_are_the_rounds_run_at_the_higher_threshold(tmp_path):
    # The premise of the sweep, on the real benchmark: same scenes, same network, two
    # thresholds. The higher one is set between executed qualities so that rounds are cut.
    from miscgrasp_drake.evaluation.planners import network_planner
    from miscgrasp_drake.learning.detection import DetectionOptions

    # The embedded procedural set: runs on a fresh clone, without the shared object sets.
    exp = custom_experiment("pile", "procedural", count=4, scale="paper", rounds=2,
                            max_attempts=4, settle_time=0.3)
    detection = DetectionOptions.checked(turns=1, max_grasps=1)

    def run(threshold, name):
        planner = network_planner(VGN_CHECKPOINT, threshold=threshold, detection=detection)
        return run_experiment(planner, exp, tmp_path / name, seed=5, progress=False)

    low = run(0.05, "low")
    qualities = sorted(a.quality for r in low for a in r.attempts)
    assert len(qualities) >= 3
    high_threshold = float(np.mean(qualities[len(qualities) // 2 - 1:len(qualities) // 2 + 1]))
    high = run(high_threshold, "high")
    cut = [truncate_round(r, high_threshold) for r in low]
    assert sum(len(r.attempts) for r in cut) < len(qualities)  # some round was cut short
    for c, h in zip(cut, high, strict=True):
        assert c.end_reason == h.end_reason and c.cleared == h.cleared
        assert [(a.quality, a.success, a.position) for a in c.attempts] == \
            [(a.quality, a.success, a.position) for a in h.attempts]


def test_no_grasp_states_say_whether_the_network_or_the_checks_found_nothing():
    from miscgrasp_drake.evaluation.no_grasp import no_grasp_state, summarize_no_grasp

    r = _round([0.9, 0.7, 0.3, 0.8], [True, True, False, True])
    r.planner_stats = [{"best_quality": q, "proposed": 3} for q in (0.95, 0.8, 0.6, 0.85)] \
        + [{"best_quality": 0.02, "proposed": 0}]
    # At 0.5 the third call found nothing: its best quality 0.6 was ≥ 0.5, so the checks
    # rejected every candidate; the grasp the low run took there (0.3) failed.
    s = no_grasp_state(r, 0.5)
    assert (s.cause, s.best_quality, s.objects_left, s.next_grasp_success) == \
        ("checks rejected", 0.6, 5, False)
    # At 0.65 the network itself proposed nothing.
    assert no_grasp_state(r, 0.65).cause == "below threshold"
    assert no_grasp_state(r, 0.2) is None  # the round read there ends by two failures
    unlogged = _round([0.9, 0.3], [True, True])
    assert no_grasp_state(unlogged, 0.5).cause == "not logged"
    row = summarize_no_grasp([r, unlogged], 0.5)
    assert row["no-grasp ends"] == 2 and row["checks rejected %"] == 50.0
    assert row["next grasp below T"] == 2 and row["its success %"] == 50.0
    assert s.next_grasp_quality == 0.3 and row["its quality (median)"] == 0.3

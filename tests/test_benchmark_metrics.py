"""Benchmark arithmetic and the round protocol on scripted outcomes (no physics)."""

import numpy as np
import pytest

from miscgrasp_drake.evaluation.clutter_removal import (
    END_CLEARED,
    END_FAILURES,
    END_MAX_ATTEMPTS,
    END_NO_GRASP,
    AttemptLog,
    RoundLog,
    clutter_loop,
    round_seed,
)
from miscgrasp_drake.evaluation.egad_classes import CLASS_SIZES, assign_classes
from miscgrasp_drake.evaluation.experiments import (
    PAPER_EXPERIMENTS,
    custom_experiment,
    paper_experiment,
)
from miscgrasp_drake.evaluation.metrics import egad_single_metrics, summarize
from miscgrasp_drake.evaluation.planners import FunctionPlanner, Observation
from miscgrasp_drake.geometry import Grasp, Workspace
from miscgrasp_drake.sim.trial import Outcome, TrialResult


class ScriptedEnv:
    """A world whose grasp outcomes follow a script ('S' success, 'F' failure)."""

    def __init__(self, n_objects: int, script: str):
        self.n, self.script, self.executed = n_objects, list(script), 0

    def objects_remaining(self) -> int:
        return self.n

    def snapshot(self):
        return None

    def observe(self, resolution, truncation_voxels):
        ws = Workspace(resolution=resolution)
        return Observation(np.zeros((resolution,) * 3, np.float32), np.zeros((0, 3)),
                           np.zeros((0, 3)), ws)

    def execute(self, grasp):
        self.executed += 1
        if self.script.pop(0) == "S":
            self.n -= 1
            return TrialResult(Outcome.SUCCESS, 0, 0.05), "obj"
        return TrialResult(Outcome.MISS, None, 0.0), None


def _planner(grasps_per_call=None):
    calls = iter(grasps_per_call or [])

    def fn(obs):
        k = next(calls, 2)
        return [Grasp(np.eye(3), [0.2, 0.2, 0.05], quality=q) for q in (0.91, 0.97)][:k]

    return FunctionPlanner(fn, resolution=8)


@pytest.mark.parametrize("n, script, limit, attempts, reason", [
    (1, "F", 1, 1, END_FAILURES),  # single object: one failure ends the round
    (1, "S", 1, 1, END_CLEARED),
    (10, "SFSFFS", 2, 5, END_FAILURES),  # two in a row end it; a success resets the count
    (10, "FSFSFSFF", 2, 8, END_FAILURES),
    (3, "SFSS", 2, 4, END_CLEARED),
    (2, "FFF", 3, 3, END_FAILURES),
])
def test_consecutive_failure_rule(n, script, limit, attempts, reason):
    env = ScriptedEnv(n, script)
    logs, end = clutter_loop(_planner(), env, max_consecutive_failures=limit, max_attempts=50)
    assert (len(logs), end) == (attempts, reason)
    assert [a.success for a in logs] == [c == "S" for c in script[:attempts]]


def test_loop_ends_on_no_detection_and_attempt_cap_and_picks_best():
    env = ScriptedEnv(5, "SSSS")
    logs, end = clutter_loop(_planner([2, 2, 0]), env, max_consecutive_failures=2,
                             max_attempts=50)
    assert (len(logs), end) == (2, END_NO_GRASP)
    assert all(a.quality == pytest.approx(0.97) for a in logs)  # the highest quality
    assert logs[0].n_candidates == 2 and logs[0].objects_before == 5
    env = ScriptedEnv(5, "SSSS")
    logs, end = clutter_loop(_planner(), env, max_consecutive_failures=2, max_attempts=3)
    assert (len(logs), end) == (3, END_MAX_ATTEMPTS)


class RescanEnv(ScriptedEnv):
    rescans = 0

    def rescan(self, resolution, truncation_voxels):
        self.rescans += 1
        return self.observe(resolution, truncation_voxels)


def test_rescan_detects_once_more_before_a_round_ends_with_no_grasp():
    stats = []
    planner = _planner([2, 0, 1, 0, 0])
    planner.last_stats = {"proposed": 0}
    env = RescanEnv(5, "SSSS")
    logs, end = clutter_loop(planner, env, max_consecutive_failures=2, max_attempts=50,
                             planner_stats=stats, rescan=True)
    # Call 2 found nothing, its rescan (call 3) one grasp; calls 4 and 5 end the round.
    assert (len(logs), end, env.rescans) == (2, END_NO_GRASP, 2)
    assert [a.rescanned for a in logs] == [False, True]
    assert [bool(s.get("rescan")) for s in stats] == [False, False, True, False, True]
    env = RescanEnv(5, "SSSS")  # off by default: no rescan
    logs, end = clutter_loop(_planner([2, 0]), env, max_consecutive_failures=2, max_attempts=50)
    assert (len(logs), end, env.rescans) == (1, END_NO_GRASP, 0)


def _attempt(i, ok):
    return AttemptLog(i, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 0.95, "success" if ok else "slipped",
                      ok, 0 if ok else None, "o", 1, 0.1 * (i + 1), 0.5, 1)


def _round(i, n_objects, script, name="o"):
    return RoundLog("x", "p", i, i, n_objects, [_attempt(k, c == "S") for k, c in
                                               enumerate(script)], "max_failures",
                    {"objects": [{"name": name, "removed": False}]})


def test_sr_dr_pooled_and_per_round_match_hand_computation():
    logs = [_round(0, 10, "SSFF"), _round(1, 8, "SSSFSFF"), _round(2, 5, "")]
    m = summarize(logs)
    assert (m.grasps, m.successes, m.objects, m.cleared) == (11, 6, 23, 6)
    assert m.sr == pytest.approx(100 * 6 / 11)
    assert m.dr == pytest.approx(100 * 6 / 23)
    assert m.sr_round_mean == pytest.approx(100 * (2 / 4 + 4 / 7) / 2)
    assert m.dr_round_mean == pytest.approx(100 * (2 / 10 + 4 / 8 + 0 / 5) / 3)
    assert m.first_grasp_sr == pytest.approx(100.0) and m.no_grasp_rounds == 1
    plan = [0.1, 0.2, 0.3, 0.4, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert m.planning_time_mean == pytest.approx(np.mean(plan))


def test_egad_single_score_per_class():
    classes = {"a": ("easy", 40.0), "b": ("easy", 60.0), "c": ("medium", 100.0),
               "d": ("hard", 30.0), "e": ("hard", 30.0), "f": ("hard", 40.0)}
    logs = [_round(0, 1, "S", "a"), _round(1, 1, "F", "b"), _round(2, 1, "S", "c"),
            _round(3, 1, "S", "d"), _round(4, 1, "S", "f")]  # "e" has no round
    r = egad_single_metrics(logs, classes)
    assert r.score == {"easy": 40.0, "medium": 100.0, "hard": 70.0}
    assert r.overall_score == pytest.approx(210.0)
    assert (r.sr["easy"], r.dr["easy"]) == (50.0, 50.0)
    assert (r.sr["hard"], r.dr["hard"]) == (100.0, 100.0)  # over the rounds that exist
    assert r.missing == ["e"]


def test_class_assignment_by_hand_and_at_full_size():
    rows = assign_classes(["p", "q", "r"], [1, 2, 3], [3, 2, 1],
                          {"easy": 1, "medium": 1, "hard": 1})
    z = np.sqrt(1.5)  # population z-scores of (1, 2, 3): ∓√1.5, 0
    assert [r["name"] for r in rows] == ["r", "q", "p"]  # 0.3·z_c + 0.7·z_d ascending
    assert rows[0]["score"] == pytest.approx(0.3 * z - 0.7 * z)
    assert [r["class"] for r in rows] == ["easy", "medium", "hard"]
    assert all(r["weight"] == pytest.approx(100.0) for r in rows)

    rng = np.random.default_rng(0)
    names = [f"{chr(65 + i // 7)}{i % 7}-{s}" for i in range(49) for s in ("small", "medium",
                                                                             "large")]
    rows = assign_classes(names, rng.uniform(1, 9, 147), rng.uniform(0, 1, 147))
    for cls, k in CLASS_SIZES.items():
        m = [r for r in rows if r["class"] == cls]
        assert len(m) == k
        assert sum(r["weight"] for r in m) == pytest.approx(100.0)
    scores = [r["score"] for r in rows]
    assert scores == sorted(scores)
    hard = [r for r in rows if r["class"] == "hard"]
    assert max(r["weight"] for r in hard) == hard[-1]["weight"]  # harder weighs more


def test_round_seeds_depend_only_on_run_seed_and_index():
    assert round_seed(0, 3) == round_seed(0, 3)
    assert len({round_seed(s, i) for s in range(3) for i in range(50)}) == 150


def test_experiment_configs():
    e = paper_experiment("egad-single")
    assert (e.rounds, e.trial.max_consecutive_failures, e.scene_type) == (147, 1, "single")
    assert e.one_object_per_round and e.scale.mode == "fixed"
    for name in ("pile-pile", "packed-packed", "egad-adv-pile"):
        e = paper_experiment(name)
        assert (e.rounds, e.object_count, e.trial.max_consecutive_failures) == (100, 10, 2)
    assert paper_experiment("egad-adv-pile").scale.mode == "paper"
    assert set(PAPER_EXPERIMENTS) == {"egad-single", "pile-pile", "packed-packed",
                                      "egad-adv-pile"}
    c = custom_experiment("single", "procedural")
    assert c.trial.max_consecutive_failures == 1 and c.object_count == 1
    with pytest.raises(KeyError):
        paper_experiment("nope")


def test_a_diverging_simulation_ends_the_round_by_name_and_keeps_earlier_attempts():
    from miscgrasp_drake.evaluation.clutter_removal import END_DIVERGED

    class DivergingEnv(ScriptedEnv):
        """Raises ``message`` from Drake where the script says X."""

        def __init__(self, n, script, message):
            super().__init__(n, script)
            self.message = message

        def execute(self, grasp):
            if self.script and self.script[0] == "X":
                raise RuntimeError(self.message)
            return super().execute(grasp)

    # A non-finite pose during a grasp; SAP failing while the scene settles after one.
    for script, message, successes in [
            ("SFX", "SceneGraph encountered a non-finite value (e.g., NaN)", [True, False]),
            ("SX", "Call to Solve() failed: factorization not ready.", [True])]:
        logs, end = clutter_loop(_planner(), DivergingEnv(5, script, message),
                                 max_consecutive_failures=2, max_attempts=50)
        assert end == END_DIVERGED and [a.success for a in logs] == successes

    class BrokenEnv(ScriptedEnv):
        def execute(self, grasp):
            raise RuntimeError("some other failure")

    with pytest.raises(RuntimeError, match="other"):
        clutter_loop(_planner(), BrokenEnv(2, "S"), max_consecutive_failures=2, max_attempts=5)

"""The oracle planner: data generation's candidates, physics look-ahead, first success."""

import dataclasses as dc
import hashlib

import numpy as np
import pytest

from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.evaluation.clutter_removal import END_NO_GRASP, clutter_loop, run_round
from miscgrasp_drake.evaluation.experiments import custom_experiment
from miscgrasp_drake.evaluation.oracle import (
    PHYSICS_FAILURE,
    OracleConfig,
    OraclePlanner,
    sample_candidates,
)
from miscgrasp_drake.evaluation.planners import Observation
from miscgrasp_drake.geometry import GripperSpec, Workspace
from miscgrasp_drake.sim.trial import Outcome, TrialResult


def _box_cloud(n=600, seed=0):
    """Points and outward normals on a 4 × 4 × 6 cm box standing in a 0.4 m workspace."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.18, 0.18, 0.0]), np.array([0.22, 0.22, 0.06])
    pts, nrm = [], []
    for axis in range(3):
        for side, n_sign in ((lo, -1.0), (hi, 1.0)):
            if axis == 2 and n_sign < 0:
                continue  # the bottom faces the table
            p = rng.uniform(lo, hi, size=(n // 5, 3))
            p[:, axis] = side[axis]
            normal = np.zeros(3)
            normal[axis] = n_sign
            pts.append(p)
            nrm.append(np.tile(normal, (len(p), 1)))
    return np.concatenate(pts), np.concatenate(nrm)


class LookaheadEnv:
    """A stand-in world: look-ahead outcomes are a fixed function of the grasp (a hash), and
    execution reports what the look-ahead said, so the test sees exactly what ran where."""

    def __init__(self, n_objects=3, success_rate=0.1, world_spec=None):
        self.n, self.rate = n_objects, success_rate
        self.seed = 7
        self.world = type("W", (), {"config": type("C", (), {
            "gripper_spec": world_spec or GripperSpec()})()})()
        self.lookaheads: list[tuple[bytes, bool]] = []
        self.executed: list[bytes] = []
        self.saves = self.restores = 0
        self.last_trial_positions = None
        self.experiment = custom_experiment("pile", "procedural")

    @staticmethod
    def key(g) -> bytes:
        return np.round(np.concatenate([g.rotation.ravel(), g.position]), 9).tobytes()

    def _outcome(self, g) -> bool:
        h = int(hashlib.sha256(self.key(g)).hexdigest()[:8], 16) / 2**32
        return h < self.rate

    def objects_remaining(self):
        return self.n

    def snapshot(self):
        return None

    def observe(self, resolution, truncation_voxels):
        pts, nrm = _box_cloud()
        ws = Workspace(resolution=40)
        return Observation(np.zeros((40,) * 3, np.float32), pts, nrm, ws)

    def fuse(self, resolution, truncation_voxels, views=None, intrinsics=None):
        pts, nrm = _box_cloud()
        return Observation(np.zeros((resolution,) * 3, np.float32), pts, nrm,
                           Workspace(resolution=resolution))

    def render(self, rig, intrinsics, noise_rng=None):
        return []

    def save_state(self):
        self.saves += 1
        return "state"

    def restore_state(self, saved):
        self.restores += 1

    def object_positions(self):
        return np.zeros((self.n, 3))

    def lookahead(self, g, saved=None):
        ok = self._outcome(g)
        self.lookaheads.append((self.key(g), ok))
        self.last_trial_positions = np.zeros((self.n, 3))
        return TrialResult(Outcome.SUCCESS if ok else Outcome.DROPPED, 0 if ok else None, 0.05)

    def execute(self, g):
        self.executed.append(self.key(g))
        ok = self._outcome(g)  # the same physics: execution agrees with the look-ahead
        if ok:
            self.n -= 1
            return TrialResult(Outcome.SUCCESS, 0, 0.05), "box"
        return TrialResult(Outcome.DROPPED, 0, 0.05), "box"


@pytest.mark.parametrize("rate, select, views", [
    (0.1, "first", "clean"), (0.02, "first", "protocol"),
    (0.3, "least-disturbance", "clean"), (0.0, "first", "clean")])
def test_oracle_never_executes_a_grasp_that_failed_its_lookahead(rate, select, views):
    env = LookaheadEnv(n_objects=3, success_rate=rate)
    planner = OraclePlanner(OracleConfig(max_trials=25, select=select, views=views,
                                         prune=views == "protocol"))
    stats = []
    attempts, end = clutter_loop(planner, env, max_consecutive_failures=2, max_attempts=10,
                                 planner_stats=stats)
    outcome_of = {}
    for k, ok in env.lookaheads:
        outcome_of.setdefault(k, []).append(ok)
    for k in env.executed:
        assert k in outcome_of and all(outcome_of[k])  # tried ahead, and it succeeded there
    assert all(a.lookahead == "success" and a.success for a in attempts)
    assert all(st["trials"] <= 25 for st in stats) and len(stats) == len(attempts) + (
        end == END_NO_GRASP)
    assert env.saves == len(stats)  # one saved state per planner call, reused by its trials
    if rate == 0.0:
        assert (attempts, end, env.executed) == ([], END_NO_GRASP, [])
        assert stats[-1]["found"] is False and stats[-1]["trials"] == 25
    if select == "first":
        # The first success of each call is the one executed: nothing tried after it.
        for st in stats:
            if st["found"]:
                assert st["trials_to_success"] == st["trials"]


def test_a_lookahead_whose_physics_fails_is_a_failed_candidate():
    class UnstableEnv(LookaheadEnv):
        """Every other candidate's trial makes the copy's contact solver fail."""

        def lookahead(self, g, saved=None):
            if int(hashlib.sha256(self.key(g)).hexdigest()[8:10], 16) % 2:
                self.lookaheads.append((self.key(g), False))
                raise RuntimeError("Call to Solve() failed: factorization not ready.")
            return super().lookahead(g, saved)

    env = UnstableEnv(n_objects=3, success_rate=0.2)
    stats = []
    attempts, _ = clutter_loop(OraclePlanner(OracleConfig(max_trials=25)), env,
                               max_consecutive_failures=2, max_attempts=10, planner_stats=stats)
    failed = {k for k, ok in env.lookaheads if not ok}
    assert attempts and not failed & set(env.executed)
    assert sum(st["outcomes"].get(PHYSICS_FAILURE, 0) for st in stats) > 0

    class BrokenEnv(LookaheadEnv):
        def lookahead(self, g, saved=None):
            raise RuntimeError("a bug, not physics")

    with pytest.raises(RuntimeError, match="a bug"):
        clutter_loop(OraclePlanner(), BrokenEnv(), max_consecutive_failures=2, max_attempts=5)


def test_oracle_candidates_are_data_generations():
    cfg = OracleConfig()
    dg = DataGenConfig()
    for f in ("grasp_points", "yaws", "depth_range", "normal_z_min", "surface_margin", "prune",
              "prune_finger_samples", "prune_sweep_samples"):
        assert getattr(cfg, f) == getattr(dg, f), f
    assert (cfg.prune_resolution, cfg.prune_truncation_voxels) == (dg.resolution,
                                                                   dg.truncation_voxels)
    assert dg.prune_grid == "train"
    assert (cfg.sample_resolution, cfg.sample_truncation_voxels) == (
        dg.highres_resolution, dg.highres_truncation_voxels)
    pts, nrm = _box_cloud()
    c = sample_candidates(pts, nrm, dc.replace(cfg, grasp_points=10, antipodal_grasps=8),
                          GripperSpec(), 3)
    assert np.sum(c.source == "vgn") == 60  # 10 points × 6 yaws
    assert 0 < np.sum(c.source == "antipodal") <= 8
    again = sample_candidates(pts, nrm, dc.replace(cfg, grasp_points=10, antipodal_grasps=8),
                              GripperSpec(), 3)
    np.testing.assert_array_equal(c.positions, again.positions)  # seeded


def test_oracle_needs_a_lookahead_environment():
    with pytest.raises(RuntimeError, match="no environment"):
        OraclePlanner()(LookaheadEnv().observe(40, 4))

    class NoLookahead:
        pass

    with pytest.raises(TypeError, match="look-ahead"):
        OraclePlanner().bind_env(NoLookahead())
    with pytest.raises(ValueError):
        OracleConfig(max_trials=0)


def test_oracle_round_in_the_simulator():
    # A real round: two procedural objects, the benchmark's trial in look-ahead and execution.
    exp = custom_experiment("pile", "procedural", count=2, scale="paper", rounds=1,
                            max_attempts=3, settle_time=0.3)
    log = run_round(OraclePlanner(OracleConfig(max_trials=20)), 12345, exp)
    assert log.planner == "oracle" and log.planner_stats and log.attempts
    assert all(a.lookahead == "success" for a in log.attempts)
    assert all(st["trials"] <= 20 for st in log.planner_stats)
    assert all(st["candidates"] >= st["unpruned"] >= st["trials"] for st in log.planner_stats)
    found = [st for st in log.planner_stats if st["found"]]
    assert len(found) == len(log.attempts)
    if log.end_reason == END_NO_GRASP:
        assert log.planner_stats[-1]["found"] is False

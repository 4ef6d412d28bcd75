"""The oracle planner: data generation's candidates, tried with physics look-ahead.

It measures the harness's ceiling: how much of a scene this gripper, contact model and scaling
allow anyone to clear. From the current state it

1. looks at the scene as data generation does: six noise-free views (the paper's evaluation
   rig, ``views="clean"``, whatever the protocol's cameras; ``views="protocol"`` takes the
   protocol's own, noisy or single, views instead), fused at 120³ (data generation's
   high-resolution sampling TSDF) for the surface cloud and at the training grid (40³) for
   pre-pruning;
2. samples candidates as data generation does: VGN's grasp points (surface points with
   ``normal_z > −0.1`` moved out along the normal, six yaws each,
   ``datagen.candidates.sample_grasp_points``) and, where that module has them, the antipodal
   proposals (``sample_antipodal_grasps``);
3. drops those whose five-keypoint gripper model collides with the TSDF
   (``geometry.keypoints.tsdf_collision_mask``, data generation's pre-pruning);
4. tries at most ``max_trials`` of the rest, in a seeded random order, with **the benchmark's
   own trial** (``SimEnv.lookahead``: ``sim.trial.execute_grasp`` with the experiment's
   ``TrialConfig``, from a saved copy of the world's state, restored after each try);
5. returns the first grasp that succeeded (``select="first"``), or of those that succeeded
   among all ``max_trials`` the one that moved the other objects least
   (``"least-disturbance"``); nothing when none succeeded, which ends the round as
   ``no_grasp``: the share of such rounds is the share of scenes that cannot be cleared.

The returned grasp carries ``extras["lookahead"] = "success"``, logged with the attempt; the
loop executes it in the real world (the same state), so look-ahead and execution differ only
by the simulator's clock. ``last_stats`` (candidates, pruned, trials, seconds) goes to the
round log after each call.
"""

from __future__ import annotations

import dataclasses as dc
import logging
import time

import numpy as np

from miscgrasp_drake.geometry import Grasp, GripperSpec
from miscgrasp_drake.grasp_protocol import Outcome, is_physics_failure
from miscgrasp_drake.planning import Observation

logger = logging.getLogger(__name__)

SELECT = ("first", "least-disturbance")
#: The look-ahead outcome of a candidate whose trial made the physics fail (``outcomes``).
PHYSICS_FAILURE = "physics_failure"
VIEWS = ("clean", "protocol")


@dc.dataclass
class OracleConfig:
    """The oracle's candidates and budget (sampler values are ``DataGenConfig``'s defaults;
    ``tests/test_benchmark_oracle.py`` keeps them equal).

    Args:
        max_trials: K, look-ahead trials per planner call.
        select: ``first`` success, or ``least-disturbance`` among the K trials' successes.
        views: ``clean`` (six noise-free views: the scenes' ceiling) or ``protocol`` (the
            experiment's cameras and noise: the ceiling given that perception).
        sample_resolution, sample_truncation_voxels: the TSDF of the sampling cloud.
        grasp_points: VGN grasp points per call (× ``yaws`` orientations).
        yaws: orientations per point on [0, π).
        depth_range: fingertip depth past the surface, × finger depth.
        normal_z_min: sample only surface points whose normal's z exceeds this.
        antipodal_grasps: antipodal proposals per call (0: VGN's sampler only).
        surface_margin: crop of the cloud to the workspace minus this (xy), z > 5 mm.
        prune: pre-prune by the keypoint check (data generation's default).
        prune_resolution, prune_truncation_voxels: the grid pruned against (the training
            grid, data generation's ``prune_grid="train"``).
        prune_finger_samples, prune_sweep_samples: ``tsdf_collision_mask`` options.
        seed: mixed with the scene seed and the call index for the candidate streams.
    """

    max_trials: int = 100
    select: str = "first"
    views: str = "clean"
    sample_resolution: int = 120
    sample_truncation_voxels: float = 4.0
    grasp_points: int = 120
    yaws: int = 6
    depth_range: tuple[float, float] = (-0.1, 1.1)
    normal_z_min: float = -0.1
    antipodal_grasps: int = 64
    surface_margin: float = 0.02
    prune: bool = True
    prune_resolution: int = 40
    prune_truncation_voxels: float = 4.0
    prune_finger_samples: int = 2
    prune_sweep_samples: int = 0
    seed: int = 0

    def __post_init__(self):
        if self.max_trials < 1:
            raise ValueError(f"OracleConfig.max_trials must be ≥ 1, got {self.max_trials}")
        if self.select not in SELECT:
            raise ValueError(f"OracleConfig.select must be one of {SELECT}, got {self.select!r}")
        if self.views not in VIEWS:
            raise ValueError(f"OracleConfig.views must be one of {VIEWS}, got {self.views!r}")
        if self.grasp_points < 0 or self.antipodal_grasps < 0 or self.yaws < 1:
            raise ValueError("grasp_points and antipodal_grasps must be ≥ 0, yaws ≥ 1")
        self.depth_range = tuple(self.depth_range)


@dc.dataclass
class Candidates:
    """Sampled candidates of one call: rotations (M, 3, 3), positions (M, 3), and per
    candidate its source (``vgn`` / ``antipodal``) and whether pruning dropped it."""

    rotations: np.ndarray
    positions: np.ndarray
    source: np.ndarray
    pruned: np.ndarray

    def __len__(self) -> int:
        return len(self.positions)


def crop_cloud(points: np.ndarray, normals: np.ndarray, size: float,
               margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Data generation's crop of the sampling cloud (``datagen.pipeline.prepare_scene``)."""
    keep = ((points[:, 0] > margin) & (points[:, 0] < size - margin) & (points[:, 1] > margin)
            & (points[:, 1] < size - margin) & (points[:, 2] > 0.005) & (points[:, 2] < size)
            & (np.linalg.norm(normals, axis=1) > 0.5))
    return points[keep], normals[keep]


def sample_candidates(points: np.ndarray, normals: np.ndarray, config: OracleConfig,
                      gripper: GripperSpec, seed: np.random.SeedSequence | int,
                      prune_grid: np.ndarray | None = None, prune_workspace=None) -> Candidates:
    """Data generation's candidates on a (cropped) cloud, with its pre-pruning flags.

    ``seed`` spawns independent streams for the VGN points and the antipodal proposals.
    """
    from miscgrasp_drake.datagen import candidates as cand
    from miscgrasp_drake.geometry.keypoints import tsdf_collision_mask

    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    vgn_rng, ap_rng = (np.random.default_rng(s) for s in seq.spawn(2))
    rots, pos, src = [np.zeros((0, 3, 3))], [np.zeros((0, 3))], []
    if config.grasp_points and len(points):
        p, n, _ = cand.sample_grasp_points(points, normals, config.grasp_points, vgn_rng,
                                           gripper, depth_range=config.depth_range,
                                           normal_z_min=config.normal_z_min)
        if len(p):
            yaws = cand.yaw_angles(config.yaws)
            rots.append(np.concatenate([cand.candidate_rotations(nrm, yaws) for nrm in n]))
            pos.append(np.repeat(p, config.yaws, axis=0))
            src += ["vgn"] * (len(p) * config.yaws)
    antipodal = getattr(cand, "sample_antipodal_grasps", None)
    if config.antipodal_grasps and antipodal is not None and len(points) >= 2:
        p, R, _, _ = antipodal(points, normals, config.antipodal_grasps, ap_rng, gripper)
        if len(p):
            rots.append(R)
            pos.append(p)
            src += ["antipodal"] * len(p)
    R, p = np.concatenate(rots), np.concatenate(pos)
    pruned = np.zeros(len(p), dtype=bool)
    if config.prune and prune_grid is not None and len(p):
        pruned = tsdf_collision_mask(R, p, prune_grid, prune_workspace, gripper,
                                     finger_samples=config.prune_finger_samples,
                                     sweep_samples=config.prune_sweep_samples)
    return Candidates(R, p, np.asarray(src, dtype=object), pruned)


@dc.dataclass
class OraclePlanner:
    """``--planner oracle``: candidates as in data generation, physics look-ahead, first
    success executed (module doc). Needs an environment with ``lookahead`` (``SimEnv``).

    ``resolution`` / ``truncation_voxels`` are those of the loop's observation, which the
    oracle does not use beyond its views: it fuses its own grids (``OracleConfig``).
    """

    config: OracleConfig = dc.field(default_factory=OracleConfig)
    name: str = "oracle"
    resolution: int = 40
    truncation_voxels: float = 4.0
    last_stats: dict | None = dc.field(default=None, repr=False, compare=False)
    _env: object = dc.field(default=None, repr=False, compare=False)
    _calls: int = dc.field(default=0, repr=False, compare=False)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_env"] = None  # bound per round, in the worker
        return state

    def bind_env(self, env) -> None:
        """Called by ``clutter_loop`` at the start of each round."""
        if not hasattr(env, "lookahead"):
            raise TypeError(f"the oracle needs an environment with look-ahead (SimEnv), got "
                            f"{type(env).__name__}")
        self._env, self._calls = env, 0

    def _observe(self, obs: Observation):
        """(sampling observation, pruning grid or None, its workspace or None)."""
        from miscgrasp_drake.perception.rigs import CameraIntrinsics, EvalRig

        c, env = self.config, self._env
        e = env.experiment
        clean_already = (e.rig == EvalRig() and e.intrinsics == CameraIntrinsics.d435()
                         and e.depth_noise is None)
        if c.views == "clean" and not clean_already:
            K = CameraIntrinsics.d435()
            views = env.render(EvalRig(), K)
        else:
            K, views = None, None  # the loop's last observation

        def fused(res, trunc):
            if views is None and res == obs.workspace.resolution and \
                    trunc == self.truncation_voxels:
                return obs
            return env.fuse(res, trunc, views=views, intrinsics=K)

        sample = fused(c.sample_resolution, c.sample_truncation_voxels)
        if not c.prune:
            return sample, None, None
        grid = fused(c.prune_resolution, c.prune_truncation_voxels)
        return sample, grid.tsdf, grid.workspace

    def __call__(self, obs: Observation) -> list[Grasp]:
        if self._env is None:
            raise RuntimeError("OraclePlanner: no environment bound (run it through "
                               "clutter_loop / run_round, which call bind_env)")
        env, c = self._env, self.config
        t0 = time.perf_counter()
        sample_seed, order_seed = np.random.SeedSequence(
            [c.seed, int(getattr(env, "seed", 0)), 3, self._calls]).spawn(2)
        self._calls += 1
        spec = env.world.config.gripper_spec
        sample, grid, ws = self._observe(obs)
        pts, nrm = crop_cloud(sample.points, sample.normals, sample.workspace.size,
                              c.surface_margin)
        cands = sample_candidates(pts, nrm, c, spec, sample_seed, grid, ws)
        order = np.flatnonzero(~cands.pruned)
        order = order[np.random.default_rng(order_seed).permutation(len(order))]
        t1 = time.perf_counter()
        saved = env.save_state()
        before = env.object_positions() if c.select == "least-disturbance" else None
        outcomes: dict[str, int] = {}
        tried: list[tuple[int, str, float]] = []  # (candidate, outcome, disturbance)
        chosen = None
        for k in order[: c.max_trials]:
            g = Grasp(cands.rotations[k], cands.positions[k], spec.max_opening, quality=1.0)
            try:
                result = env.lookahead(g, saved)
            except RuntimeError as e:
                # The copy's physics blew up on this candidate (the state is restored): a
                # candidate that cannot be shown to succeed, not the end of the round.
                if not is_physics_failure(e):
                    raise
                outcomes[PHYSICS_FAILURE] = outcomes.get(PHYSICS_FAILURE, 0) + 1
                tried.append((int(k), PHYSICS_FAILURE, 0.0))
                continue
            outcomes[result.outcome.value] = outcomes.get(result.outcome.value, 0) + 1
            disturbance = 0.0
            if before is not None and result.success:
                disturbance = _disturbance(env, before, result.object_index)
            tried.append((int(k), result.outcome.value, disturbance))
            if result.outcome is Outcome.SUCCESS and c.select == "first":
                chosen = int(k)
                break
        if c.select == "least-disturbance":
            ok = [t for t in tried if t[1] == Outcome.SUCCESS.value]
            chosen = min(ok, key=lambda t: t[2])[0] if ok else None
        t2 = time.perf_counter()
        self.last_stats = {
            "candidates": len(cands), "pruned": int(cands.pruned.sum()),
            "unpruned": int(len(order)),
            "antipodal": int(np.sum(cands.source == "antipodal")),
            "trials": len(tried), "outcomes": outcomes, "found": chosen is not None,
            "trials_to_success": next((i + 1 for i, t in enumerate(tried)
                                       if t[0] == chosen), None),
            "source": None if chosen is None else str(cands.source[chosen]),
            "sample_seconds": t1 - t0, "lookahead_seconds": t2 - t1}
        if chosen is None:
            return []
        g = Grasp(cands.rotations[chosen], cands.positions[chosen], spec.max_opening,
                  quality=1.0)
        g.extras["lookahead"] = Outcome.SUCCESS.value
        return [g]


def _disturbance(env, before: np.ndarray, grasped: int | None) -> float:
    """Largest displacement (m) of the objects other than the grasped one during a trial:
    the positions the trial left (``env.last_trial_positions``, kept by ``SimEnv.lookahead``
    before it restores the state) against those before it."""
    after = getattr(env, "last_trial_positions", None)
    if after is None or len(after) != len(before):
        return 0.0
    d = np.linalg.norm(after - before, axis=1)
    if grasped is not None:
        d[grasped] = 0.0
    d[np.linalg.norm(before, axis=1) > 10.0] = 0.0  # parked (removed) objects
    return float(d.max()) if len(d) else 0.0

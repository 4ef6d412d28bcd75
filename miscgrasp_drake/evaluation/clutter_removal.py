"""The clutter-removal protocol (VGN, as used by the paper), with resumable parallel rounds.

One round: build the round's scene from its seed → repeat { six-view TSDF at the planner's
resolution → planner → execute its highest-quality grasp with the free-floating hand
(``remove_grasped=True``) → let disturbed objects settle; objects that left the workspace are
removed (not counted as cleared) } until the workspace is clear, the planner returns no
grasp, or ``max_consecutive_failures`` grasps in a row have failed.

Determinism: a round's scene seed depends only on the run seed and the round index
(``round_seed``), never on the planner or the worker, so every model sees the same scenes.
Depth noise (``ExperimentConfig.depth_noise``, off in the paper's protocol) is drawn from the
scene seed and the observation's index in the round.

Look-ahead planners (the oracle, ``evaluation.oracle``): a planner with a ``bind_env(env)``
method is handed the round's environment before the first observation; ``SimEnv.lookahead``
runs the benchmark's own grasp trial from the current state and restores that state after
it. A grasp whose ``extras["lookahead"]`` is set has its look-ahead outcome logged with the
attempt, and a planner's ``last_stats`` dict after each call goes to ``RoundLog.planner_stats``.

Storage (``run_experiment``): ``OUT/run.json`` (experiment, seed, planner), one atomic
``OUT/rounds/round_NNNNN.json`` per completed round (a killed run resumes by skipping those),
and the tidy tables ``OUT/rounds.csv`` and ``OUT/grasps.csv`` rewritten at the end.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm.auto import tqdm

from miscgrasp_drake.atomic import atomic_write, atomic_write_text
from miscgrasp_drake.errors import MissingDependencyError, UserError
from miscgrasp_drake.evaluation.experiments import ExperimentConfig, resolve_object_set
from miscgrasp_drake.geometry import Grasp, Workspace
from miscgrasp_drake.grasp_protocol import RoundPolicy, StopReason, is_physics_failure
from miscgrasp_drake.machine import machine_record
from miscgrasp_drake.objects.registry import ObjectSet
from miscgrasp_drake.planning import (
    Observation,
    planner_name,
    planner_resolution,
    planner_truncation,
)
from miscgrasp_drake.seeds import derive_seed
from miscgrasp_drake.sim.scene import SceneDescription
from miscgrasp_drake.sim.scene_builders import (
    UNCHECKED_COUNT,
    SceneError,
    build_scene_retrying,
    check_object_count,
)
from miscgrasp_drake.sim.trial import TrialResult, execute_grasp
from miscgrasp_drake.worker_pool import RecyclingPool, runs_in_process

logger = logging.getLogger(__name__)

LOG_FORMAT = "miscgrasp-round/1"
#: End reasons as the round logs store them: the protocol's ``StopReason`` values.
END_CLEARED, END_NO_GRASP, END_FAILURES, END_MAX_ATTEMPTS = (
    StopReason.WORKSPACE_CLEAR.value, StopReason.NO_GRASP.value,
    StopReason.FAILURE_LIMIT.value, StopReason.ATTEMPT_LIMIT.value)
#: Drake's contact diverged (non-finite poses) during a grasp or the settling after it: the
#: round ends there, the unfinished attempt is not counted, earlier removals are.
END_DIVERGED = StopReason.SIMULATION_DIVERGED.value


#: The scene seed of round ``round_index`` of a run (planner- and worker-independent).
round_seed = derive_seed


# -- logs --------------------------------------------------------------------------------------
@dc.dataclass
class AttemptLog:
    """One executed grasp."""

    index: int
    position: list[float]  # p_WG (m)
    quaternion_xyzw: list[float]  # R_WG
    width: float
    quality: float
    outcome: str  # grasp_protocol.Outcome value
    success: bool
    object_index: int | None  # the object grasped (success) or held after closing
    object_name: str | None
    n_candidates: int  # grasps the planner returned
    planning_time: float  # s, planner call
    integration_time: float  # s, rendering + TSDF fusion
    objects_before: int  # objects in the workspace before this grasp
    scene_before: dict | None = None  # SceneDescription (JSON dict) before the grasp
    lookahead: str | None = None  # the look-ahead trial's outcome (oracle planners)
    rescanned: bool = False  # found by the rescan after a call that detected nothing


@dc.dataclass
class RoundLog:
    """Everything about one round; ``metrics`` reads only these."""

    experiment: str
    planner: str
    round_index: int
    scene_seed: int
    object_count: int  # objects in the workspace after settling (the DR denominator)
    attempts: list[AttemptLog]
    end_reason: str
    scene: dict  # the initial SceneDescription (JSON dict)
    wall_time: float = 0.0
    format: str = LOG_FORMAT
    planner_stats: list[dict] = dc.field(default_factory=list)  # one per planner call, if any

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def cleared(self) -> int:
        """Objects removed by successful grasps (VGN's cleared count)."""
        return self.successes

    @property
    def object_names(self) -> list[str]:
        return [o["name"] for o in self.scene["objects"] if not o.get("removed", False)]

    def to_dict(self) -> dict:
        return dc.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RoundLog:
        d = dict(d)
        if d.get("format") != LOG_FORMAT:
            raise ValueError(f"not a {LOG_FORMAT} round log (format {d.get('format')!r})")
        d["attempts"] = [AttemptLog(**a) for a in d["attempts"]]
        return cls(**d)

    def save(self, path: str | Path) -> Path:
        return atomic_write_text(path, json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> RoundLog:
        return cls.from_dict(json.loads(Path(path).read_text()))


# -- the loop ----------------------------------------------------------------------------------
class GraspEnv(Protocol):
    """What the loop needs from a world (the simulator, or a scripted stand-in in tests)."""

    def objects_remaining(self) -> int: ...

    def observe(self, resolution: int, truncation_voxels: float) -> Observation: ...

    def execute(self, grasp: Grasp) -> tuple[TrialResult, str | None]: ...

    def snapshot(self) -> dict | None: ...

    def rescan(self, resolution: int, truncation_voxels: float) -> Observation: ...


def clutter_loop(planner, env: GraspEnv, *, max_consecutive_failures: int,
                 max_attempts: int, planner_stats: list | None = None,
                 rescan: bool = False) -> tuple[list[AttemptLog], str]:
    """Runs the protocol on ``env`` until it ends; returns (attempts, end reason: a
    ``StopReason`` value). The stop rule is the protocol's ``RoundPolicy``, as in the arm's
    executive; ``max_consecutive_failures`` is ``GraspProtocol.max_consecutive_failures``.

    ``planner_stats``, when given, receives the planner's ``last_stats`` after each call
    (a rescan's call marked ``"rescan": True``). With ``rescan``, a call that detects
    nothing is followed by one call on ``env.rescan``'s observation before the round ends.
    """
    res, trunc = planner_resolution(planner), planner_truncation(planner)
    bind = getattr(planner, "bind_env", None)
    if bind is not None:
        bind(env)
    attempts: list[AttemptLog] = []
    policy = RoundPolicy(max_consecutive_failures, max_attempts)
    while True:
        remaining = env.objects_remaining()
        if not policy.check(workspace_clear=remaining == 0):
            return attempts, policy.stop_reason.value
        snapshot = env.snapshot()
        t0 = time.perf_counter()
        obs = env.observe(res, trunc)
        t1 = time.perf_counter()
        grasps = list(planner(obs))
        t2 = time.perf_counter()
        _log_stats(planner, planner_stats)
        rescanned = False
        if not grasps and rescan:
            obs = env.rescan(res, trunc)
            t1 = time.perf_counter()
            grasps, rescanned = list(planner(obs)), True
            t2 = time.perf_counter()
            _log_stats(planner, planner_stats, rescan=True)
        if not policy.check_grasps(bool(grasps)):
            return attempts, policy.stop_reason.value
        # The planner ranks; take the maximum anyway (first among equals) to be safe.
        grasp = max(grasps, key=lambda g: g.quality)
        try:
            result, name = env.execute(grasp)
        except RuntimeError as e:
            if not is_physics_failure(e):
                raise
            logger.warning("round ended: the simulation diverged during a grasp (%s)", e)
            return attempts, END_DIVERGED
        attempts.append(AttemptLog(
            index=len(attempts), position=[float(x) for x in grasp.position],
            quaternion_xyzw=[float(x) for x in grasp.quaternion_xyzw],
            width=float(grasp.width), quality=float(grasp.quality),
            outcome=result.outcome.value, success=bool(result.success),
            object_index=result.object_index, object_name=name, n_candidates=len(grasps),
            planning_time=t2 - t1, integration_time=t1 - t0, objects_before=remaining,
            scene_before=snapshot, lookahead=grasp.extras.get("lookahead"),
            rescanned=rescanned))
        policy.record(result.outcome)


def _log_stats(planner, planner_stats: list | None, **marks) -> None:
    stats = getattr(planner, "last_stats", None)
    if planner_stats is not None and stats is not None:
        planner_stats.append({**stats, **marks})


class SimEnv:
    """``GraspEnv`` on a ``GraspWorld``: rig rendering, TSDF fusion and the VGN grasp trial.

    Args:
        world, scene: the round's world and its initial scene.
        experiment: rig, camera, depth noise, trial and settling settings.
        tsdf_backend: ``open3d`` or ``torch``.
        seed: the scene seed (the depth noise's stream).
    """

    def __init__(self, world, scene: SceneDescription, experiment: ExperimentConfig,
                 tsdf_backend: str = "open3d", seed: int = 0):
        from miscgrasp_drake.perception.depth_noise import make_depth_noise

        self.world, self.scene, self.experiment = world, scene, experiment
        self.tsdf_backend = tsdf_backend
        self.seed = int(seed)
        self.noise = make_depth_noise(experiment.depth_noise)
        self.observations = 0
        self.views: list[tuple[np.ndarray, np.ndarray]] = []  # last (depth, X_WC) per camera

    def objects_remaining(self) -> int:
        return len(self.world.objects_in_workspace())

    def snapshot(self) -> dict:
        poses = self.world.object_poses()
        scene = self.scene.with_poses(poses)
        for i in range(len(scene.objects)):
            if self.world.is_removed(i):
                scene.objects[i] = dc.replace(scene.objects[i], removed=True)
        return json.loads(scene.to_json())

    def observe(self, resolution: int, truncation_voxels: float) -> Observation:
        """Renders the rig (plus depth noise, if any) and fuses it at ``resolution``."""
        e = self.experiment
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2, self.observations]))
        self.observations += 1
        self.views = self.render(e.rig, e.intrinsics, noise_rng=rng)
        return self.fuse(resolution, truncation_voxels)

    def render(self, rig, intrinsics, *, noise_rng: np.random.Generator | None = None
               ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(depth, X_WC) of each camera of ``rig``; depth noise only with ``noise_rng``."""
        from miscgrasp_drake.perception.depth_noise import apply_depth_noise

        ws = Workspace(size=self.experiment.world.workspace_size)
        views = []
        for X_WC in rig.poses(ws):
            depth = self.world.render_depth(X_WC, intrinsics)
            if self.noise is not None and noise_rng is not None:
                depth = apply_depth_noise(depth, self.noise, noise_rng, focal_px=intrinsics.fx)
            views.append((depth, X_WC))
        return views

    def rescan(self, resolution: int, truncation_voxels: float) -> Observation:
        """The rig turned by half its camera spacing, rendered and fused together with the
        last observation's views (twice the views, none of them repeated)."""
        e = self.experiment
        turned = dc.replace(e.rig, azimuth_offset=e.rig.azimuth_offset + math.pi / e.rig.n_views)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 3, self.observations]))
        self.views = self.views + self.render(turned, e.intrinsics, noise_rng=rng)
        return self.fuse(resolution, truncation_voxels)

    def fuse(self, resolution: int, truncation_voxels: float, views=None,
             intrinsics=None) -> Observation:
        """``views`` (default: the last observation's) fused at ``resolution``, no rendering."""
        from miscgrasp_drake.perception.tsdf import fuse_views

        e = self.experiment
        ws = Workspace(size=e.world.workspace_size, resolution=resolution)
        trunc = e.truncation_voxels if e.truncation_voxels is not None else truncation_voxels
        views = self.views if views is None else views
        fuser = fuse_views([depth for depth, _ in views], e.intrinsics if intrinsics is None
                           else intrinsics, [X_WC for _, X_WC in views],
                           backend=self.tsdf_backend, workspace=ws, truncation_voxels=trunc)
        points, normals = fuser.point_cloud()
        return Observation(fuser.grid(), points, normals, ws)

    # -- look-ahead (oracle planners) -------------------------------------------------------
    def save_state(self):
        """A copy of the world's state and parameters (object poses, locks, hand, gripper)."""
        return self.world.context.Clone()

    def restore_state(self, saved) -> None:
        """Puts the state saved by ``save_state`` back; time runs on (the physics is
        time-invariant, and the simulator's clock never goes backwards)."""
        self.world.context.SetStateAndParametersFrom(saved)

    def lookahead(self, grasp: Grasp, saved=None) -> TrialResult:
        """The benchmark's grasp trial of ``grasp`` from the current state, then the state
        back as it was (``saved``: a ``save_state`` of the current state, to reuse)."""
        saved = self.save_state() if saved is None else saved
        try:
            result = execute_grasp(self.world, grasp, self.experiment.trial,
                                   remove_grasped=False)
            self.last_trial_positions = self.object_positions()
            return result
        finally:
            self.restore_state(saved)

    def object_positions(self) -> np.ndarray:
        """(n, 3) object positions (removed objects at their parking places)."""
        return np.array([p for p, _ in self.world.object_poses()])

    def execute(self, grasp: Grasp) -> tuple[TrialResult, str | None]:
        result = execute_grasp(self.world, grasp, self.experiment.trial, remove_grasped=True)
        self._settle()
        i = result.object_index
        return result, (self.scene.objects[i].name if i is not None else None)

    def _settle(self) -> None:
        """Lets disturbed objects come to rest; removes those that left the workspace."""
        w = self.world
        t_end = w.time + self.experiment.settle_time
        while w.time < t_end - 1e-9:
            w.advance(min(0.25, t_end - w.time))
            w.remove_fallen()
        inside = set(w.objects_in_workspace())
        for i in range(len(w.object_bodies)):
            if not w.is_removed(i) and i not in inside:
                w.remove_object(i)


def build_round_scene(experiment: ExperimentConfig, object_set: ObjectSet, scene_seed: int,
                      round_index: int = 0) -> tuple[SceneDescription, list, int]:
    """The round's settled scene; retries with seeds derived from ``scene_seed`` on failure.

    Returns (scene, assets, seed actually used). With ``one_object_per_round`` the round's
    object is entry ``round_index mod len(set)``.
    """
    if experiment.one_object_per_round:
        entry = object_set.entries[round_index % len(object_set)]
        object_set = ObjectSet(object_set.name, (entry,), object_set.root, object_set.cache_dir)
    config = experiment.scene_config()
    try:
        return build_scene_retrying(object_set, config, scene_seed,
                                    retries=experiment.scene_retries,
                                    scene_id=f"{experiment.name}-{round_index:05d}")
    except SceneError as e:  # the same class: a SceneCapacityError stays a user's error
        raise type(e)(f"round {round_index}: {e}") from None


def run_round(planner, scene_seed: int, experiment: ExperimentConfig, *, round_index: int = 0,
              object_set: ObjectSet | None = None, objects_root: str | Path | None = None,
              tsdf_backend: str = "open3d", log_scenes: bool = True) -> RoundLog:
    """One clutter-removal round of ``planner`` on the scene of ``scene_seed``."""
    from miscgrasp_drake.sim.world import GraspWorld

    t0 = time.perf_counter()
    if object_set is None:
        object_set = resolve_object_set(experiment, objects_root)
    scene, assets, seed = build_round_scene(experiment, object_set, scene_seed, round_index)
    world = GraspWorld(scene, assets, experiment.world, renderer=True)
    world.set_object_poses(scene)
    env = SimEnv(world, scene, experiment, tsdf_backend, seed=seed)
    if not log_scenes:
        env.snapshot = lambda: None
    object_count = env.objects_remaining()
    stats: list[dict] = []
    attempts, reason = clutter_loop(planner, env,
                                    max_consecutive_failures=experiment.trial.max_consecutive_failures,
                                    max_attempts=experiment.attempt_cap, planner_stats=stats,
                                    rescan=experiment.rescan)
    log = RoundLog(experiment.name, planner_name(planner), round_index, seed, object_count,
                   attempts, reason, json.loads(scene.to_json()), time.perf_counter() - t0,
                   planner_stats=stats)
    logger.debug("round %d: %d/%d cleared in %d grasps (%s)", round_index, log.cleared,
                 object_count, len(attempts), reason)
    return log


# -- runs --------------------------------------------------------------------------------------
def round_path(out_dir: Path, round_index: int) -> Path:
    return Path(out_dir) / "rounds" / f"round_{round_index:05d}.json"


def _round_job(planner, experiment: ExperimentConfig, run_seed: int, round_index: int,
               out_dir: str, objects_root: str | None, tsdf_backend: str) -> dict:
    log = run_round(planner, round_seed(run_seed, round_index), experiment,
                    round_index=round_index, objects_root=objects_root,
                    tsdf_backend=tsdf_backend)
    log.save(round_path(Path(out_dir), round_index))
    return log.to_dict()


def _init_worker(threads: int) -> None:
    try:
        import torch

        torch.set_num_threads(threads)
    except ImportError:  # the heuristic planners need no torch
        pass


def load_rounds(out_dir: str | Path) -> list[RoundLog]:
    """Every completed round under ``out_dir``, by round index."""
    files = sorted((Path(out_dir) / "rounds").glob("round_*.json"))
    return [RoundLog.load(f) for f in files]


def _run_meta(planner, experiment: ExperimentConfig, seed: int,
              tsdf_backend: str = "open3d") -> dict:
    meta = {"experiment": experiment.to_dict(), "seed": int(seed),
            "planner": planner_name(planner), "resolution": planner_resolution(planner),
            "truncation_voxels": planner_truncation(planner), "tsdf_backend": tsdf_backend,
            # Not a resume setting: a run may continue elsewhere, and says where it ran.
            "machines": [machine_record()]}
    config = getattr(planner, "config", None)
    if dc.is_dataclass(config):
        meta["planner_config"] = json.loads(json.dumps(dc.asdict(config), default=str))
    checkpoint = getattr(planner, "checkpoint", None)
    if checkpoint and Path(checkpoint).is_file():
        from miscgrasp_drake.learning.checkpoint import weights_sha256

        meta["checkpoint_sha256"] = _sha256(Path(checkpoint))
        weights = weights_sha256(checkpoint)
        if weights is not None:
            meta["weights_sha256"] = weights
    return meta


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: Settings a resumed run must share with the rounds already in its folder (besides the
#: experiment, seed and planner), with the value a run that predates the key used.
_RESUME_SETTINGS = {"resolution": None, "truncation_voxels": None, "tsdf_backend": "open3d",
                    "checkpoint_sha256": None}


def _note_machine(meta_file: Path, stored: dict, here: dict) -> None:
    """A run resumed on a machine it has not run on adds it to its ``machines``: whether a
    pile settles, and so which scene a round plays, can differ between processors."""
    machines = stored.get("machines", [])
    if here in machines:
        return
    if machines:
        logger.warning("%s: continuing on %s a run begun on %s: its rounds may play other "
                       "scenes or outcomes than one machine would", meta_file.parent,
                       here.get("cpu"), ", ".join(str(m.get("cpu")) for m in machines))
    atomic_write_text(meta_file, json.dumps({**stored, "machines": [*machines, here]},
                                            indent=1))


class RunMismatchError(UserError, ValueError):
    """The output folder holds rounds of another experiment, seed or planner."""


def _differences(old: dict, new: dict, keys: list[str]) -> str:
    """``experiment.count 5 → 3, seed 0 → 1``: what a resumed run would change."""
    diffs = []
    for k in keys:
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{k}.{f} {a.get(f)!r} → {b.get(f)!r}" for f in sorted({*a, *b})
                      if a.get(f) != b.get(f)]
        elif a != b:
            diffs.append(f"{k} {a!r} → {b!r}")
    return ", ".join(diffs[:4]) + (", …" if len(diffs) > 4 else "")


def _with_defaults(old: dict, defaults: dict) -> dict:
    """``old`` with every key of ``defaults`` it lacks, nested dicts merged the same way."""
    out = dict(old)
    for key, default in defaults.items():
        if key not in out:
            out[key] = default
        elif isinstance(out[key], dict) and isinstance(default, dict):
            out[key] = _with_defaults(out[key], default)
    return out


def _upgrade_experiment(old: dict, defaults: dict) -> dict:
    """An experiment dict of an earlier run in today's shape: the failure limit moved into
    the grasp protocol (``trial``), protocol fields added since compare at their defaults,
    and a trial without ``allow_approach_contact`` ran the strict rule (False)."""
    old = dict(old)
    # A run from before the approach rule was a field ran the strict rule.
    trial = {**defaults["trial"], "allow_approach_contact": False, **old.get("trial", {})}
    if "max_consecutive_failures" in old:
        trial["max_consecutive_failures"] = old.pop("max_consecutive_failures")
    old["trial"] = trial
    return old


def _upgrade_planner_config(old: dict) -> dict:
    """A network planner's record of an earlier run in today's shape: detection options
    added since compare at their defaults (every option is off by default, as the run ran
    without it), and a run recorded before the planner had a runtime ran PyTorch."""
    detection = old.get("detection")
    if not isinstance(detection, dict):
        return old
    from miscgrasp_drake.learning.detection import DetectionOptions

    defaults = json.loads(json.dumps(dc.asdict(DetectionOptions()), default=str))
    return {"runtime": "torch", **old, "detection": {**defaults, **detection}}


#: Rounds a benchmark worker runs before it is replaced: pydrake keeps every round's world
#: (``worker_pool.RecyclingPool``), measured 13–15 MB a Pile-Pile round (25 heuristic rounds
#: in one process: RSS 479 → 873 MB), so 50 bound a worker's growth to about 0.7 GB whatever
#: the run's length (1,000 rounds in one process would add ~14 GB). A fresh process costs a
#: few seconds against ~250 s of rounds; 100 rounds on 2 workers never replace one.
WORKER_ROUNDS = 50

#: Resident memory (MB) after which a benchmark worker is replaced before its WORKER_ROUNDS:
#: a round of EGAD's or Berkeley's meshes keeps ~10× a procedural round's memory (a worker
#: of an EGAD-Single run reached 7 GB within its 50 rounds).
WORKER_MAX_RSS_MB = 2500


def run_experiment(planner, experiment: ExperimentConfig, out_dir: str | Path, *,
                   seed: int = 0, rounds: int | None = None, workers: int = 1,
                   backend: str = "local", objects_root: str | Path | None = None,
                   tsdf_backend: str = "open3d", progress: bool = True,
                   worker_rounds: int = WORKER_ROUNDS) -> list[RoundLog]:
    """Runs (or resumes) ``rounds`` rounds and writes the logs under ``out_dir``.

    Args:
        planner: a planner (picklable when ``workers > 1``).
        seed: the run seed; round ``i`` uses ``round_seed(seed, i)``.
        rounds: default ``experiment.rounds``.
        workers: parallel rounds; 1 runs in this process (a run of more than
            ``worker_rounds`` rounds in one recycled worker process).
        backend: ``local`` (processes) or ``ray`` (needs ``ray`` installed).
        worker_rounds: rounds a worker process runs before a fresh one replaces it (0:
            never); the rounds do not change (each is seeded alone).
    """
    out = Path(out_dir)
    n = experiment.rounds if rounds is None else int(rounds)
    if experiment.object_count > UNCHECKED_COUNT:  # a count no scene holds: refused up front
        check_object_count(resolve_object_set(experiment, objects_root),
                           experiment.scene_config())
    meta = _run_meta(planner, experiment, seed, tsdf_backend)
    meta_file = out / "run.json"
    wrote_meta = False
    if meta_file.is_file():
        old = json.loads(meta_file.read_text())
        # Fields added to ExperimentConfig (or to its nested configs, e.g. EvalRig.radius)
        # since the run began compare at their defaults.
        defaults = json.loads(json.dumps(dc.asdict(ExperimentConfig("x", ("x",)))))
        defaults.pop("name")
        old["experiment"] = _with_defaults(
            _upgrade_experiment(old.get("experiment", {}), defaults), defaults)
        keys = ["experiment", "seed", "planner"]
        if "planner_config" in old and "planner_config" in meta:
            keys.append("planner_config")
            old["planner_config"] = _upgrade_planner_config(old["planner_config"])
        settings = dict(_RESUME_SETTINGS)
        if "weights_sha256" in old and "weights_sha256" in meta:
            # The weights decide the grasps, the planner config the threshold: a calibration
            # recorded in the file's header since (record_checked_threshold.py) changes
            # neither. A run that predates the key compares the whole file.
            settings.pop("checkpoint_sha256")
            settings["weights_sha256"] = None
        for key, before in settings.items():
            if before is not None:
                old.setdefault(key, before)
            if key in old and key in meta:
                keys.append(key)
        new = {k: json.loads(json.dumps(meta[k])) for k in keys}
        if {k: old.get(k) for k in keys} != new:
            raise RunMismatchError(f"{out} holds a run with another experiment, seed or "
                                   f"planner ({_differences(old, new, keys)}); use a new "
                                   f"output folder (--out or --name)")
        _note_machine(meta_file, json.loads(meta_file.read_text()), meta["machines"][0])
    else:
        atomic_write_text(meta_file, json.dumps(meta, indent=1))
        wrote_meta = True
    try:
        return _run_rounds(planner, experiment, out, n, seed, workers, backend, objects_root,
                           tsdf_backend, progress, worker_rounds)
    except BaseException:
        # A run that fails before its first round leaves no run.json behind (a rerun into
        # the folder would keep its stale settings).
        if wrote_meta and not any((out / "rounds").glob("round_*.json")):
            meta_file.unlink(missing_ok=True)
        raise


def _run_rounds(planner, experiment: ExperimentConfig, out: Path, n: int, seed: int,
                workers: int, backend: str, objects_root, tsdf_backend: str, progress: bool,
                worker_rounds: int) -> list[RoundLog]:
    todo = [i for i in range(n) if not round_path(out, i).is_file()]
    if len(todo) < n:
        logger.info("%s: resuming, %d of %d rounds already done", out, n - len(todo), n)
    root = None if objects_root is None else str(objects_root)
    bar = tqdm(total=n, initial=n - len(todo), desc=f"{experiment.name}/{planner_name(planner)}",
               unit="round", disable=not progress)
    args = (experiment, seed)
    try:
        if len(todo) <= 1 or runs_in_process(workers, worker_rounds, len(todo)):
            object_set = resolve_object_set(experiment, root)
            for i in todo:
                log = run_round(planner, round_seed(seed, i), experiment, round_index=i,
                                object_set=object_set, tsdf_backend=tsdf_backend)
                log.save(round_path(out, i))
                bar.update()
        elif backend == "local":
            threads = max(1, (os.cpu_count() or 1) // workers)
            # Spawned (Drake and torch do not survive fork) and replaced every worker_rounds
            # rounds: each round's world stays in memory for good (worker_pool.RecyclingPool).
            pool = RecyclingPool(_round_job, workers, worker_rounds, initializer=_init_worker,
                                 initargs=(threads,), max_rss_mb=WORKER_MAX_RSS_MB)
            for _ in pool.map_unordered((planner, *args, i, str(out), root, tsdf_backend)
                                        for i in todo):
                bar.update()
        elif backend == "ray":
            _run_ray(planner, args, todo, out, root, tsdf_backend, workers, bar, worker_rounds)
        else:
            raise ValueError(f"unknown backend {backend!r} (local, ray)")
    finally:
        bar.close()
    every = load_rounds(out)
    logs = [r for r in every if r.round_index < n]
    # The tidy tables list every completed round in the folder, as threshold-sweep and
    # benchmark-tables read them: rewriting them to the first n (a smaller --rounds on a
    # larger run) made the folder's tables and its round files disagree.
    write_tables(every, out)
    if len(every) > len(logs):
        logger.warning("%s holds %d completed rounds; this run's figures are the first %d "
                       "(rounds.csv and grasps.csv list all %d)", out, len(every), n,
                       len(every))
    return logs


def _run_ray(planner, args, todo, out, root, tsdf_backend, workers, bar,
             worker_rounds: int) -> None:
    try:
        import ray
    except ImportError as e:
        raise MissingDependencyError("--backend ray needs `pip install ray==2.60.0`") from e
    ray.init(ignore_reinit_error=True, num_cpus=workers, log_to_driver=False)
    # max_calls: a Ray worker is recycled like a local one (0: never, Ray's default).
    job = ray.remote(num_cpus=1, max_calls=worker_rounds)(_round_job)
    pending = [job.remote(planner, *args, i, str(out), root, tsdf_backend) for i in todo]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        ray.get(done)
        bar.update(len(done))


def write_tables(logs: list[RoundLog], out_dir: str | Path) -> None:
    """``rounds.csv`` and ``grasps.csv`` (VGN's tidy layout) from the round logs."""
    out = Path(out_dir)
    round_rows = [{"round_id": r.round_index, "scene_seed": r.scene_seed,
                   "object_count": r.object_count, "grasps": len(r.attempts),
                   "cleared": r.cleared, "end_reason": r.end_reason,
                   "objects": " ".join(r.object_names), "wall_time": round(r.wall_time, 3)}
                  for r in logs]
    grasp_rows = [{"round_id": r.round_index, "attempt": a.index,
                   "qx": a.quaternion_xyzw[0], "qy": a.quaternion_xyzw[1],
                   "qz": a.quaternion_xyzw[2], "qw": a.quaternion_xyzw[3],
                   "x": a.position[0], "y": a.position[1], "z": a.position[2],
                   "width": a.width, "score": a.quality, "label": int(a.success),
                   "outcome": a.outcome, "object": a.object_name or "",
                   "n_candidates": a.n_candidates, "planning_time": a.planning_time,
                   "integration_time": a.integration_time, "lookahead": a.lookahead or ""}
                  for r in logs for a in r.attempts]
    for name, rows, cols in (("rounds.csv", round_rows, None), ("grasps.csv", grasp_rows, None)):
        if not rows:
            continue
        cols = cols or list(rows[0])

        def write_csv(f, cols=cols, rows=rows):
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
        atomic_write(out / name, write_csv)

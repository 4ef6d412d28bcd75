"""Grasp planners: one contract for the diagram and the benchmark.

A planner is any callable ``planner(obs: Observation) -> list[Grasp]``: ranked grasps, best
first, world frame (the design of VGN's ``run(grasp_plan_fn)``). ``systems.GraspInference``
builds the observation from its TSDF input (:func:`observation_from_tsdf`), the benchmark
from its fused views (``evaluation.clutter_removal``). Two optional attributes tell the
benchmark how to build the observation: ``resolution`` (TSDF voxels per side, default 40)
and ``truncation_voxels`` (default 4). For parallel rounds the planner must be picklable: the
network planner loads its checkpoint lazily in each worker.

Planners here: :class:`TopDownPlanner` (the geometric heuristic: baselines, smoke runs,
plumbing tests), :class:`NetworkPlanner` (a grasp network + VGN detection) and
:class:`FunctionPlanner` (a plain function with the attributes). Drake-free.
"""

from __future__ import annotations

import dataclasses as dc
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from miscgrasp_drake.errors import InputValueError
from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
from miscgrasp_drake.grasp_protocol import GraspProtocol
from miscgrasp_drake.learning.detection import DetectionOptions

logger = logging.getLogger(__name__)

DEFAULT_RESOLUTION = 40
DEFAULT_TRUNCATION_VOXELS = 4.0


@dc.dataclass
class Observation:
    """What a planner sees: the fused TSDF and its surface points.

    Args:
        tsdf: (N, N, N) grid in the VGN convention (``perception.tsdf`` module doc).
        points, normals: surface points and outward normals (P, 3), world frame (the
            benchmark: the fuser's point cloud; the diagram: :func:`tsdf_surface`).
        workspace: the grid's placement in the world (in the benchmark the world frame is
            the workspace frame; in the station the workspace sits on the table).
    """

    tsdf: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    workspace: Workspace


@runtime_checkable
class Planner(Protocol):
    """The planner contract: an observation in, ranked world-frame grasps out, best first."""

    def __call__(self, obs: Observation) -> list[Grasp]: ...


def tsdf_surface(tsdf: np.ndarray, workspace: Workspace) -> tuple[np.ndarray, np.ndarray]:
    """Surface points and outward normals (P, 3) of a VGN-convention TSDF grid.

    The points are the centres of the inside voxels (0 < value < 0.5) with an observed
    outside 6-neighbour (value ≥ 0.5), the last voxels before the zero crossing; the normals
    are the TSDF's normalized gradient there (values grow outwards).
    """
    t = np.asarray(tsdf, np.float32)
    inside = (t > 0) & (t < 0.5)
    padded = np.pad(t, 1, constant_values=0.0)
    n = t.shape
    outside_neighbour = np.zeros_like(inside)
    for axis in range(3):
        for step in (-1, 1):
            sl = [slice(1, 1 + n[0]), slice(1, 1 + n[1]), slice(1, 1 + n[2])]
            sl[axis] = slice(1 + step, 1 + step + n[axis])
            outside_neighbour |= padded[tuple(sl)] >= 0.5
    idx = np.argwhere(inside & outside_neighbour)
    if len(idx) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    grad = np.stack(np.gradient(t), axis=-1)[tuple(idx.T)].astype(float)
    norm = np.linalg.norm(grad, axis=1, keepdims=True)
    normals = np.divide(grad, norm, out=np.zeros_like(grad), where=norm > 0)
    return workspace.voxel_to_world(idx.astype(float)), normals


def observation_from_tsdf(tsdf: np.ndarray, workspace: Workspace) -> Observation:
    """The observation of a TSDF grid alone (the diagram's): surface from :func:`tsdf_surface`."""
    tsdf = np.asarray(tsdf, np.float32)
    points, normals = tsdf_surface(tsdf, workspace)
    return Observation(tsdf, points, normals, workspace)


def planner_resolution(planner) -> int:
    return int(getattr(planner, "resolution", DEFAULT_RESOLUTION))


def planner_truncation(planner) -> float:
    return float(getattr(planner, "truncation_voxels", DEFAULT_TRUNCATION_VOXELS))


def planner_name(planner) -> str:
    return str(getattr(planner, "name", getattr(planner, "__name__", type(planner).__name__)))


@dc.dataclass
class FunctionPlanner:
    """Wraps a plain function ``fn(obs) -> grasps`` with the attributes the harness reads."""

    fn: Callable[[Observation], list[Grasp]]
    name: str = "function"
    resolution: int = DEFAULT_RESOLUTION
    truncation_voxels: float = DEFAULT_TRUNCATION_VOXELS

    def __call__(self, obs: Observation) -> list[Grasp]:
        return self.fn(obs)


@dc.dataclass
class TopDownPlanner:
    """The geometric heuristic: top-down grasps on the highest surface points.

    Upward-facing surface points (normal z > ``min_normal_z``, 2 cm inside the workspace,
    more than 1 cm above its floor) are ranked by height; each gives a vertical grasp with
    its palm ``depth`` above the point (so the fingertips reach ``finger_depth − depth``
    below it), closing along world −y at the gripper's full opening. With
    ``table_clearance`` the palm never goes lower than the finger depth plus that clearance
    above the workspace floor (the table), so the fingertips do not hit it. Not a method of
    the paper: baselines, smoke runs and the diagram's plumbing tests.
    """

    name: str = "top-down"
    resolution: int = DEFAULT_RESOLUTION
    truncation_voxels: float = DEFAULT_TRUNCATION_VOXELS
    depth: float = 0.02
    max_grasps: int = 10
    min_normal_z: float = 0.8
    table_clearance: float | None = None
    gripper: GripperSpec = dc.field(default_factory=GripperSpec)

    def __call__(self, obs: Observation) -> list[Grasp]:
        floor = float(obs.workspace.origin[2])
        up = obs.normals[:, 2] > self.min_normal_z
        inside = obs.workspace.contains(obs.points, margin=0.02)
        pts = obs.points[up & inside & (obs.points[:, 2] - floor > 0.01)]
        if len(pts) == 0:
            return []
        pts = pts[np.argsort(-pts[:, 2], kind="stable")][: self.max_grasps]
        R_down = np.diag([1.0, -1.0, -1.0])  # approach (z of G) straight down
        top = float(pts[0, 2])
        grasps = []
        for p in pts:
            palm = p + [0.0, 0.0, self.depth]
            if self.table_clearance is not None:
                palm[2] = max(palm[2], floor + self.gripper.finger_depth + self.table_clearance)
            grasps.append(Grasp(R_down, palm, self.gripper.max_opening,
                                quality=float(np.clip(1.0 - (top - p[2]), 0.0, 1.0))))
        return grasps


@dc.dataclass(frozen=True)
class NetworkPlannerRecord:
    """A ``NetworkPlanner``'s checkpoint, threshold, truncation, detection options and
    runtime."""

    checkpoint: str | None
    threshold: float
    truncation_voxels: float
    detection: DetectionOptions
    runtime: str = "torch"


@dc.dataclass
class NetworkPlanner:
    """A trained grasp network + VGN detection (threshold, NMS, ranking): the network path
    of both the benchmark and ``systems.GraspInference``.

    The resolution and workspace size come from the network's ``NetConfig``; a checkpoint's
    network is loaded on first use (and again in each worker process, as it is not pickled);
    :meth:`from_network` wraps a network already in memory.

    Args:
        checkpoint: a checkpoint file or run directory (``learning.checkpoint``).
        device: torch device for inference.
        threshold: detection quality threshold; None: the checkpoint's calibrated one
            (``checkpoint.detection_threshold``; with checks in ``detection``, the one
            calibrated on simulated rounds where the checkpoint has it), else the paper's 0.9.
        truncation_voxels: TSDF truncation for the observation (VGN 4, authors' code 8);
            None reads ``truncation_voxels`` from the checkpoint's training config, else 4.
        name: label in logs and tables (default: the checkpoint's network name).
        detection: how the volumes become grasps (``learning.detection.DetectionOptions``:
            the paper's by default; ``DetectionOptions.checked()`` the project's checks).
        threads: PyTorch threads for the network (``inference.INFERENCE_THREADS``: rounds
            do not depend on what the process set before; None: the process's setting).
        turn_threads: test-time turns run side by side (``inference.predict_volumes``);
            the grasps do not depend on it, the time of a several-turn detection does.
        runtime: what runs the network (``learning.runtimes.RUNTIMES``): ``torch``, or
            ``openvino`` (the network compiled by OpenVINO at first use: the same grasps up
            to float32 rounding, 1.1–2× faster on two cores; ``turn_threads`` streams of
            ``threads`` threads each), or ``openvino-bf16`` (compiled to bfloat16 where the
            CPU has it: ≈ 2× faster again, qualities within ≈ 0.02; not the bits of f32).
        protocol: the grasp protocol the arm runs the grasps with: detection's collision
            checks start at its pre-grasp (``pregrasp_distance``; the body check sweeps the
            gripper from there). ``GraspInference`` passes the scenario's
            ``grasping.protocol``; the default is the protocol's defaults.
    """

    checkpoint: str | None
    device: str = "cpu"
    threshold: float | None = None
    truncation_voxels: float | None = None
    name: str | None = None
    detection: DetectionOptions = dc.field(default_factory=DetectionOptions)
    threads: int | None = 1
    turn_threads: int = 1
    protocol: GraspProtocol = dc.field(default_factory=GraspProtocol)
    runtime: str = "torch"
    _net: object = dc.field(default=None, repr=False, compare=False)
    #: The network compiled for ``runtime`` (None: PyTorch runs it); built at first use in
    #: each process, never pickled.
    _compiled: object = dc.field(default=None, repr=False, compare=False)
    #: The detection funnel of the last call (``inference.detect_gripper_grasps``' ``funnel``);
    #: the benchmark logs it per call (``RoundLog.planner_stats``).
    last_stats: dict | None = dc.field(default=None, repr=False, compare=False)

    @classmethod
    def from_network(cls, net, *, threshold: float | None = None,
                     truncation_voxels: float | None = None, **kwargs) -> NetworkPlanner:
        """The planner of a network in memory (``threshold`` None: the calibration the
        network carries from ``load_network``, by ``checkpoint.detection_threshold``, else
        the paper's 0.9)."""
        return cls(None, threshold=threshold,
                   truncation_voxels=(DEFAULT_TRUNCATION_VOXELS if truncation_voxels is None
                                      else truncation_voxels), _net=net, **kwargs)

    def __post_init__(self):
        from miscgrasp_drake.learning.checkpoint import detection_threshold, read_checkpoint
        from miscgrasp_drake.learning.runtimes import check_runtime

        check_runtime(self.runtime)
        if self.runtime != "torch" and str(self.device) != "cpu":
            raise InputValueError(f"runtime {self.runtime!r} runs on the CPU, not on device "
                                  f"{self.device!r}", field="runtime")
        if self.checkpoint is None:
            if self._net is None:
                raise ValueError("NetworkPlanner needs a checkpoint or a network")
            self.net_config = self._net.config
        else:
            self.checkpoint = str(self.checkpoint)
            self.net_config, train_config, _, _ = read_checkpoint(self.checkpoint)
            if self.truncation_voxels is None:
                self.truncation_voxels = float(_find_key(train_config, "truncation_voxels")
                                               or DEFAULT_TRUNCATION_VOXELS)
        if self.name is None:
            self.name = self.net_config.name
        self.threshold, source = detection_threshold(
            self._net if self.checkpoint is None else self.checkpoint, self.detection,
            self.threshold)
        logger.info("%s: detection threshold %.2f, %s", self.checkpoint or self.name,
                    self.threshold, source)

    @property
    def resolution(self) -> int:
        return int(self.net_config.resolution)

    @property
    def gripper(self) -> GripperSpec:
        """The gripper detection checks: its pre-grasp is ``protocol``'s."""
        return GripperSpec().with_pregrasp_of(self.protocol)

    @property
    def config(self) -> NetworkPlannerRecord:
        """What decides this planner's grasps, for a benchmark run's ``run.json`` (a resumed
        run with other options is refused)."""
        return NetworkPlannerRecord(self.checkpoint, float(self.threshold),
                                    float(self.truncation_voxels), self.detection, self.runtime)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_compiled"] = None  # a compiled model is not picklable: compiled again there
        if self.checkpoint is not None:
            state["_net"] = None  # reloaded lazily in the worker
        return state

    def _network(self):
        if self._net is None:
            from miscgrasp_drake.learning.checkpoint import load_network

            self._net = load_network(self.checkpoint, device=self.device)
            logger.info("loaded %s (%s at %d³) from %s", self.name,
                        self.net_config.architecture, self.resolution, self.checkpoint)
        return self._net

    def compile_runtime(self) -> NetworkPlanner:
        """Compiles the network for ``runtime`` now rather than at the first detection
        (seconds for OpenVINO; nothing for PyTorch). Returns the planner."""
        self._forward()
        return self

    @property
    def precision(self) -> str:
        """The floating-point precision the network runs in: ``f32`` on PyTorch, the compiled
        model's on OpenVINO (``openvino-bf16`` is ``bf16`` only where the CPU has it);
        compiles the network if it is not yet."""
        forward = self._forward()
        return "f32" if forward is None else forward.precision

    def _forward(self):
        """The network's forward for ``predict_volumes``: None (PyTorch runs ``_network()``)
        or the network compiled for ``runtime``."""
        if self.runtime == "torch":
            return None
        if self._compiled is None:
            import torch

            from miscgrasp_drake.learning.runtimes import OPENVINO_PRECISIONS, OpenVINONetwork

            threads = self.threads or torch.get_num_threads()
            streams = self.turn_threads if self.detection.turns > 1 else 1
            self._compiled = OpenVINONetwork(self._network(), threads=threads, streams=streams,
                                             precision=OPENVINO_PRECISIONS[self.runtime])
            logger.info("%s: compiled by OpenVINO (%d stream%s of %d thread%s, %s)", self.name,
                        streams, "s" * (streams > 1), threads, "s" * (threads > 1),
                        self._compiled.precision)
        return self._compiled

    def __call__(self, obs: Observation) -> list[Grasp]:
        return self.detect(obs)[0]

    def volumes(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The network's quality, orientation and width volumes for ``obs``, as ``detect``
        computes them (its threads and test-time turns)."""
        from miscgrasp_drake.learning.inference import predict_volumes, torch_threads

        if not np.isclose(obs.workspace.size, self.net_config.workspace_size):
            raise ValueError(f"{self.name} was trained on a {self.net_config.workspace_size} m "
                             f"workspace, the observation's is {obs.workspace.size} m")
        with torch_threads(self.threads):
            return predict_volumes(self._network(), obs.tsdf, device=self.device,
                                   turns=self.detection.turns, turn_threads=self.turn_threads,
                                   forward=self._forward())

    def detect(self, obs: Observation) -> tuple[list[Grasp], np.ndarray]:
        """The ranked grasps and the quality volume behind them."""
        from miscgrasp_drake.learning.inference import detect_gripper_grasps

        q, rot, width = self.volumes(obs)
        funnel: dict = {}
        grasps = detect_gripper_grasps(q, rot, width, obs.tsdf, obs.workspace,
                                       threshold=self.threshold,
                                       truncation_voxels=self.truncation_voxels,
                                       gripper=self.gripper, options=self.detection,
                                       funnel=funnel)
        self.last_stats = funnel
        return grasps, q


def _find_key(d, key: str):
    """A value under ``key`` anywhere in a nested dict (training configs nest sections)."""
    if isinstance(d, dict):
        if key in d:
            return d[key]
        for v in d.values():
            found = _find_key(v, key)
            if found is not None:
                return found
    return None


def network_planner(checkpoint_path: str | Path, device: str = "cpu", **kwargs) -> NetworkPlanner:
    """The planner of a trained checkpoint: ``load_network`` + ``predict_volumes`` + detection."""
    return NetworkPlanner(str(checkpoint_path), device=device, **kwargs)

"""Grasp planners for the clutter-removal benchmark: an observation in, ranked grasps out.

A planner is any callable ``planner(obs: Observation) -> list[Grasp]`` (best first), the
design of VGN's ``run(grasp_plan_fn)``. Two optional attributes tell the harness how to build
the observation: ``resolution`` (TSDF voxels per side, default 40) and
``truncation_voxels`` (default 4). For parallel rounds the planner must be picklable: the
network planner loads its checkpoint lazily in each worker.
"""

from __future__ import annotations

import dataclasses as dc
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace

logger = logging.getLogger(__name__)

DEFAULT_RESOLUTION = 40
DEFAULT_TRUNCATION_VOXELS = 4.0


@dc.dataclass
class Observation:
    """What a planner sees: the fused six-view TSDF and its surface points.

    Args:
        tsdf: (N, N, N) grid in the VGN convention (``perception.tsdf`` module doc).
        points, normals: surface points and outward normals (P, 3), world frame.
        workspace: the grid's placement (world frame = workspace frame).
    """

    tsdf: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    workspace: Workspace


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
    """A geometric baseline for smoke runs: top-down grasps on the highest surface points.

    Upward-facing surface points are ranked by height; each gives a vertical grasp with its
    palm ``depth`` above the point (so the fingertips reach ``finger_depth − depth`` below
    it). Not a method of the paper, just enough to clear simple scenes without a network.
    """

    name: str = "top-down"
    resolution: int = DEFAULT_RESOLUTION
    truncation_voxels: float = DEFAULT_TRUNCATION_VOXELS
    depth: float = 0.02
    max_grasps: int = 10
    min_normal_z: float = 0.8

    def __call__(self, obs: Observation) -> list[Grasp]:
        up = obs.normals[:, 2] > self.min_normal_z
        inside = obs.workspace.contains(obs.points, margin=0.02)
        pts = obs.points[up & inside & (obs.points[:, 2] > 0.01)]
        if len(pts) == 0:
            return []
        pts = pts[np.argsort(-pts[:, 2], kind="stable")][: self.max_grasps]
        R_down = np.diag([1.0, -1.0, -1.0])  # approach (z of G) straight down
        top = float(pts[0, 2])
        return [Grasp(R_down, p + [0.0, 0.0, self.depth], GripperSpec().max_opening,
                      quality=float(np.clip(1.0 - (top - p[2]), 0.0, 1.0))) for p in pts]


@dc.dataclass
class NetworkPlanner:
    """A trained grasp network + VGN detection (threshold, NMS, ranking).

    The resolution and workspace size come from the checkpoint's ``NetConfig``; the network
    is loaded on first use (and again in each worker process, as it is not pickled).

    Args:
        checkpoint: a checkpoint file or run directory (``learning.checkpoint``).
        device: torch device for inference.
        threshold: detection quality threshold; None: the checkpoint's calibrated one
            (``checkpoint.checkpoint_threshold``), else the paper's 0.9.
        max_width: widest grasp kept (m); None is the gripper's maximum opening (0.085 m
            for the 2F-85; the detector's own default, VGN's 70 mm, would mask the widest
            grasps of a gripper that opens 85 mm).
        truncation_voxels: TSDF truncation for the observation (VGN 4, authors' code 8);
            None reads ``truncation_voxels`` from the checkpoint's training config, else 4.
        name: label in logs and tables (default: the checkpoint's network name).
        geometric_check: drop grasps that close on no object voxel of the TSDF or put the
            gripper into one (``learning.grasp_checks``); off by default, as in the paper.
        band_dilation: voxels the valid band extends past the TSDF's outside band; None:
            ``detection.gripper_band_dilation`` (up to one finger depth from the surface).
        refine_yaw: turn each detected grasp about its approach axis to the nearest closing
            yaw that neither closes on nothing nor collides (``grasp_checks.refine_yaw``);
            not in the paper.
        threads: PyTorch threads for the network (``inference.INFERENCE_THREADS``: rounds
            do not depend on what the process set before).
    """

    checkpoint: str
    device: str = "cpu"
    threshold: float | None = None
    max_width: float | None = None
    truncation_voxels: float | None = None
    name: str | None = None
    geometric_check: bool = False
    band_dilation: int | None = None
    refine_yaw: bool = False
    threads: int | None = 1
    _net: object = dc.field(default=None, repr=False, compare=False)

    def __post_init__(self):
        from miscgrasp_drake.learning.checkpoint import read_checkpoint

        self.checkpoint = str(self.checkpoint)
        config, train_config, _, _ = read_checkpoint(self.checkpoint)
        self.net_config = config
        if self.threshold is None:
            from miscgrasp_drake.learning.checkpoint import checkpoint_threshold

            self.threshold, source = checkpoint_threshold(self.checkpoint)
            logger.info("%s: detection threshold %.2f, %s", self.checkpoint, self.threshold,
                        source)
        if self.truncation_voxels is None:
            self.truncation_voxels = float(_find_key(train_config, "truncation_voxels")
                                           or DEFAULT_TRUNCATION_VOXELS)
        if self.name is None:
            self.name = config.name

    @property
    def resolution(self) -> int:
        return int(self.net_config.resolution)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_net"] = None  # reloaded lazily in the worker
        return state

    def _network(self):
        if self._net is None:
            from miscgrasp_drake.learning.checkpoint import load_network

            self._net = load_network(self.checkpoint, device=self.device)
            logger.info("loaded %s (%s at %d³) from %s", self.name,
                        self.net_config.architecture, self.resolution, self.checkpoint)
        return self._net

    def __call__(self, obs: Observation) -> list[Grasp]:
        from miscgrasp_drake.learning.inference import (
            detect_gripper_grasps,
            predict_volumes,
            torch_threads,
        )

        if not np.isclose(obs.workspace.size, self.net_config.workspace_size):
            raise ValueError(f"{self.name} was trained on a {self.net_config.workspace_size} m "
                             f"workspace, the benchmark's is {obs.workspace.size} m")
        with torch_threads(self.threads):
            q, rot, width = predict_volumes(self._network(), obs.tsdf, device=self.device)
        return detect_gripper_grasps(q, rot, width, obs.tsdf, obs.workspace,
                                     threshold=self.threshold,
                                     truncation_voxels=self.truncation_voxels,
                                     max_width=self.max_width, band_dilation=self.band_dilation,
                                     geometric_check=self.geometric_check,
                                     refine_yaw=self.refine_yaw)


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

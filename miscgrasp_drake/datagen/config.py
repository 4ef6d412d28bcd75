"""Typed configuration of a data-generation run (``DataGenConfig``), YAML-friendly.

The high-resolution TSDF (used for surface sampling and the label geometry, not stored) is
120³ by default, VGN's count (a 3.3 mm voxel over the 0.4 m workspace). 160³ (the MISCGrasp
authors; 2.5 mm, VGN's voxel size over its 0.3 m workspace) is a flag away but measured
dearer: scene preparation (build, 6 renders, both fusions, cloud, sampling, pruning) took
2.3 s per scene at 120³ against 3.5 s at 160³ (benchmarks/results/datagen.md), ~15 % of a
pile scene's total, for a denser cloud that the 40³ training grid cannot resolve anyway.
"""

from __future__ import annotations

import dataclasses as dc
import math
import os
from typing import Any

from miscgrasp_drake.datagen.observation import OBSERVATIONS
from miscgrasp_drake.errors import (
    TSDF_BYTES_PER_VOXEL,
    InputValueError,
    check_choice,
    check_grid,
    check_range,
    check_types,
)

#: ``sim.scene_builders.ScaleConfig.mode`` values (not imported: that module pulls in Drake).
SCALE_MODES = ("paper", "vgn-pile", "vgn-packed", "fixed")
#: Fields that say how a run executes, not what it generates: they may differ on resume.
EXECUTION_FIELDS = ("num_scenes", "workers", "worker_scenes", "ray_address", "objects_root",
                    "merge_every_s", "progress")


@dc.dataclass
class RigConfig:
    """VGN's randomised rig (``perception.rigs.RandomRig``) plus the camera model.

    The paper fuses 6 views; VGN draws 1–6 (``min_views=1``).
    """

    min_views: int = 6
    max_views: int = 6
    radius_range: tuple[float, float] = (1.6, 2.4)  # × workspace size
    polar_range: tuple[float, float] = (0.0, math.pi / 4)
    target_height: float = 0.5  # look-at point, fraction of the cube height
    intrinsics: str = "d435"  # "d435" or "vgn" (CameraIntrinsics classmethods)


@dc.dataclass
class DataGenConfig:
    """Everything that determines a generated dataset (plus a few execution settings).

    Labels of scene ``i`` depend only on this config (minus ``EXECUTION_FIELDS``) and
    ``i``: never on worker count or scheduling.
    """

    # -- scenes ------------------------------------------------------------------------
    scene_type: str = "pile"  # "pile", "packed" or "single"
    object_sets: tuple[str, ...] = ("procedural",)  # each scene draws from one set, uniformly
    scale_mode: str = "paper"  # sim.scene_builders.ScaleConfig.mode
    poisson_mean: float = 4.0
    min_objects: int = 2  # the authors' clip of Poisson(4)+1
    max_objects: int = 12
    settle_time: float = 1.5
    num_scenes: int = 100
    seed: int = 0
    # -- perception ----------------------------------------------------------------------
    workspace_size: float = 0.4
    resolution: int = 40  # the stored training grid
    truncation_voxels: float = 4.0
    highres_resolution: int = 120  # surface sampling / label geometry (see module doc)
    highres_truncation_voxels: float = 4.0
    tsdf_backend: str = "open3d"
    rig: RigConfig = dc.field(default_factory=RigConfig)
    # The views of the stored training volume: "rig" (the rig's, which also sample and label
    # the grasps) or an evaluation protocol's cameras and noise ("giga": GIGA's one noisy
    # side view); datagen.observation.
    observation: str = "rig"
    # -- grasp candidates ----------------------------------------------------------------
    grasp_points: int = 120  # at most this many surface points per scene (VGN: 120)
    yaws: int = 6  # evenly spaced on [0, π), endpoint excluded (π ≡ 0 for a parallel jaw)
    depth_range: tuple[float, float] = (-0.1, 1.1)  # × finger depth, fingertips past surface
    normal_z_min: float = -0.1  # VGN: sample only surface points whose normal_z exceeds this
    # Antipodal proposals (candidates.sample_antipodal_grasps) beside VGN's points: each is
    # one orientation, one trial (or pruned), one label. 0 = VGN's sampler only.
    antipodal_grasps: int = 0
    surface_margin: float = 0.02  # m: crop the cloud to the workspace minus this (xy), z > 5 mm
    # -- pre-pruning (paper §III-B) ----------------------------------------------------
    prune: bool = True
    prune_grid: str = "train"  # TSDF checked: "train" (4-voxel band = 4 cm) or "highres"
    prune_finger_samples: int = 2
    prune_sweep_samples: int = 0
    # -- labels ------------------------------------------------------------------------
    positives: int = 8  # kept per scene (paper); fewer when the scene has fewer
    negatives: int = 64
    stop_when_balanced: bool = True  # stop sampling points once both quotas are full
    # Keep every labelled candidate (VGN keeps every trial): no quotas, no early stop.
    keep_all: bool = False
    # power if the width across the fingers ≥ this × max opening, else pinch
    pinch_width_fraction: float = 0.5
    # -- stored extras ---------------------------------------------------------------------
    occupancy_points: int = 10000  # GIGA occupancy samples, uniform in the workspace
    save_depth: bool = True
    # -- execution (EXECUTION_FIELDS) ----------------------------------------------------
    workers: int = 1
    # Scenes a worker process runs before a fresh one replaces it (0: never). pydrake 1.51
    # never frees a Diagram that holds a Python LeafSystem (``worker_pool.RecyclingPool``), so a
    # long run in one process grows by 5–11 MB a scene. A run of at most this many scenes
    # with workers=1 stays in this process.
    worker_scenes: int = 200
    ray_address: str | None = None  # "local" starts a local Ray; else a cluster address
    objects_root: str | None = None  # default $MISCGRASP_OBJECTS_ROOT
    merge_every_s: float = 30.0  # how often grasps.csv is re-merged while running
    progress: bool = True

    def __post_init__(self):
        """Refuses values no run can use; each message names the field (``InputValueError``,
        a ``ValueError``, with ``.field``), before anything is allocated or written."""
        if isinstance(self.object_sets, str | os.PathLike):
            self.object_sets = (self.object_sets,)
        if isinstance(self.object_sets, list | tuple):  # folders may come as paths
            self.object_sets = tuple(os.fspath(x) if isinstance(x, os.PathLike) else x
                                     for x in self.object_sets)
        if isinstance(self.objects_root, os.PathLike):
            self.objects_root = os.fspath(self.objects_root)
        if isinstance(self.rig, dict):
            self.rig = RigConfig(**_tuples(RigConfig, self.rig))
        check_types(self)
        check_types(self.rig, "rig.")
        check_choice("scene_type", self.scene_type, ("pile", "packed", "single"),
                     field="scene_type")
        if not self.object_sets:
            raise InputValueError("object_sets is empty", field="object_sets")
        check_choice("scale_mode", self.scale_mode, SCALE_MODES, field="scale_mode")
        check_choice("tsdf_backend", self.tsdf_backend, ("open3d", "torch"), field="tsdf_backend")
        check_choice("prune_grid", self.prune_grid, ("train", "highres"), field="prune_grid")
        check_choice("rig.intrinsics", self.rig.intrinsics, ("d435", "vgn"),
                     field="rig.intrinsics")
        check_choice("observation", self.observation, OBSERVATIONS, field="observation")
        at_least = {"num_scenes": 1, "workers": 1, "worker_scenes": 0, "seed": 0,
                    "min_objects": 1, "yaws": 1,
                    "grasp_points": 0, "antipodal_grasps": 0, "prune_finger_samples": 1,
                    "prune_sweep_samples": 0, "positives": 0, "negatives": 0,
                    "occupancy_points": 0}
        for name, lo in at_least.items():
            check_range(name, getattr(self, name), lo=lo, integer=True, field=name)
        check_range("max_objects", self.max_objects, lo=self.min_objects, integer=True,
                    field="max_objects")
        positive = ("workspace_size", "truncation_voxels", "highres_truncation_voxels",
                    "merge_every_s")
        for name in positive:
            check_range(name, getattr(self, name), lo=0, lo_open=True, field=name)
        for name in ("poisson_mean", "settle_time", "surface_margin"):
            check_range(name, getattr(self, name), lo=0, field=name)
        check_range("pinch_width_fraction", self.pinch_width_fraction, lo=0, hi=1,
                    field="pinch_width_fraction")
        check_range("normal_z_min", self.normal_z_min, lo=-1, hi=1, field="normal_z_min")
        if self.grasp_points + self.antipodal_grasps < 1:
            raise InputValueError("grasp_points + antipodal_grasps must be ≥ 1",
                                  field="grasp_points")
        _check_interval("depth_range", self.depth_range)
        r = self.rig
        check_range("rig.min_views", r.min_views, lo=1, integer=True, field="rig.min_views")
        check_range("rig.max_views", r.max_views, lo=r.min_views, integer=True,
                    field="rig.max_views")
        _check_interval("rig.radius_range", r.radius_range, lo=0)
        _check_interval("rig.polar_range", r.polar_range, lo=0, hi=math.pi / 2)
        check_range("rig.target_height", r.target_height, lo=0, hi=1, field="rig.target_height")
        # Grids: the stored one (the networks need a multiple of 8, so `train` can read the
        # data) and the high-resolution one, both held at once by a scene's two fusers.
        check_grid("resolution", self.resolution, multiple_of=8, field="resolution")
        check_grid("highres_resolution", self.highres_resolution, field="highres_resolution",
                   others=self.resolution**3 * TSDF_BYTES_PER_VOXEL)

    # -- (de)serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-safe data (tuples as lists)."""
        return _plain(dc.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DataGenConfig:
        """The inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        if not isinstance(data, dict):
            raise InputValueError(f"a DataGenConfig is a mapping of fields, got {data!r}")
        known = {f.name for f in dc.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise InputValueError(f"unknown DataGenConfig keys: {sorted(unknown)}",
                                  field=sorted(unknown)[0])
        return cls(**_tuples(cls, data))

    def identity(self) -> dict[str, Any]:
        """The fields that determine the data (compared when resuming)."""
        d = self.to_dict()
        for k in EXECUTION_FIELDS:
            d.pop(k, None)
        return d


def _check_interval(name: str, pair, *, lo: float | None = None,
                    hi: float | None = None) -> None:
    for i, v in enumerate(pair):
        check_range(f"{name}[{i}]", v, lo=lo, hi=hi, field=name)
    if pair[0] > pair[1]:
        raise InputValueError(f"{name} must be (low, high) with low ≤ high, got {list(pair)}",
                              field=name)


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def _tuples(cls, data: dict) -> dict:
    """Lists back to tuples for the tuple-typed fields of ``cls``."""
    out = dict(data)
    for f in dc.fields(cls):
        if f.name in out and isinstance(out[f.name], list) and "tuple" in str(f.type):
            out[f.name] = tuple(out[f.name])
    return out

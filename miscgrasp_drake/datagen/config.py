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
from typing import Any

#: Fields that say how a run executes, not what it generates: they may differ on resume.
EXECUTION_FIELDS = ("num_scenes", "workers", "ray_address", "objects_root", "merge_every_s",
                    "progress")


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
    scale_mode: str = "paper"  # sim.scenes.ScaleConfig.mode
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
    ray_address: str | None = None  # "local" starts a local Ray; else a cluster address
    objects_root: str | None = None  # default $MISCGRASP_OBJECTS_ROOT
    merge_every_s: float = 30.0  # how often grasps.csv is re-merged while running
    progress: bool = True

    def __post_init__(self):
        if self.scene_type not in ("pile", "packed", "single"):
            raise ValueError(f"scene_type must be pile, packed or single, got {self.scene_type!r}")
        if not self.object_sets:
            raise ValueError("object_sets is empty")
        if self.yaws < 1 or self.grasp_points < 0:
            raise ValueError("yaws must be ≥ 1 and grasp_points ≥ 0")
        if self.antipodal_grasps < 0:
            raise ValueError(f"antipodal_grasps must be ≥ 0, got {self.antipodal_grasps}")
        if self.grasp_points + self.antipodal_grasps < 1:
            raise ValueError("grasp_points + antipodal_grasps must be ≥ 1")
        if self.prune_grid not in ("train", "highres"):
            raise ValueError(f"prune_grid must be train or highres, got {self.prune_grid!r}")
        self.object_sets = tuple(self.object_sets)
        if isinstance(self.rig, dict):
            self.rig = RigConfig(**_tuples(RigConfig, self.rig))

    # -- (de)serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-safe data (tuples as lists)."""
        return _plain(dc.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DataGenConfig:
        """The inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        known = {f.name for f in dc.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown DataGenConfig keys: {sorted(unknown)}")
        return cls(**_tuples(cls, data))

    def identity(self) -> dict[str, Any]:
        """The fields that determine the data (compared when resuming)."""
        d = self.to_dict()
        for k in EXECUTION_FIELDS:
            d.pop(k, None)
        return d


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

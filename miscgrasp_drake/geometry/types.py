"""Workspace, gripper and grasp types.

Frames and conventions (used everywhere in the project):

* ``W`` world; ``T`` the workspace frame: a cube of side ``size`` whose lower corner is the
  origin of ``T`` and whose z axis points up from the table surface.
* ``G`` the grasp frame: origin at the centre between the two finger *bases* (the palm plane),
  ``z`` the approach direction (from the palm towards the object), ``y`` the closing direction
  (fingers move along ±y), ``x = y × z``. The fingertips lie at ``z = finger_depth``.
  This matches VGN's TCP convention: a grasp point on the surface offset outward along the
  normal by a depth in ``[0, finger_depth]`` puts the fingers around the surface.
* A parallel-jaw gripper is symmetric under a rotation of π about its approach axis
  (``R_z(π)``): ``Grasp.flipped()`` returns that equivalent grasp.
* Quaternions are stored ``(x, y, z, w)`` as in VGN's ``grasps.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from miscgrasp_drake.grasp_protocol import GraspProtocol

_R_Z_PI = np.diag([-1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Workspace:
    """The cubic volume that the TSDF covers, placed in the world.

    Args:
        origin: world position of the cube's lower corner (m).
        size: side length of the cube (m); the paper uses 0.4, VGN 0.3.
        resolution: voxels per side (40 for CPU runs, 80 in the paper).
    """

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: float = 0.4
    resolution: int = 40

    def __post_init__(self):
        if not (self.size > 0):
            raise ValueError(f"Workspace.size must be positive, got {self.size}")
        if int(self.resolution) != self.resolution or self.resolution < 2:
            raise ValueError(f"Workspace.resolution must be an integer ≥ 2, got {self.resolution}")

    @property
    def voxel_size(self) -> float:
        return self.size / self.resolution

    @property
    def center(self) -> np.ndarray:
        return np.asarray(self.origin, dtype=float) + self.size / 2.0

    def with_resolution(self, resolution: int) -> Workspace:
        return Workspace(origin=self.origin, size=self.size, resolution=resolution)

    def world_to_voxel(self, p_W: np.ndarray) -> np.ndarray:
        """World points (..., 3) to continuous voxel coordinates (voxel centres at integers)."""
        p = (np.asarray(p_W, dtype=float) - np.asarray(self.origin)) / self.voxel_size
        return p - 0.5

    def voxel_to_world(self, ijk: np.ndarray) -> np.ndarray:
        """Continuous voxel coordinates (..., 3) to world points (the inverse of the above)."""
        return (np.asarray(ijk, dtype=float) + 0.5) * self.voxel_size + np.asarray(self.origin)

    def contains(self, p_W: np.ndarray, margin: float = 0.0) -> np.ndarray:
        p = np.asarray(p_W, dtype=float) - np.asarray(self.origin)
        return np.all((p >= margin) & (p <= self.size - margin), axis=-1)


def spaced(lo: float, hi: float, spacing: float) -> np.ndarray:
    """Points from ``lo`` to ``hi``, both included, at most ``spacing`` apart (≥ 2)."""
    return np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / spacing)) + 1))


@dataclass(frozen=True)
class GripperSpec:
    """Dimensions of a parallel-jaw gripper, enough for sampling, pruning and detection.

    Defaults are the Robotiq 2F-85 as modelled in ``models/robotiq_2f85``.

    Args:
        max_opening: largest distance between the finger pads (m).
        finger_depth: length of the pads along the approach axis, palm plane to tip (m).
        finger_width: pad extent along the grasp x axis (m).
        finger_thickness: finger extent along the closing axis, behind the pad (m).
        pregrasp_distance: the pre-grasp stands this far back along the approach (m), where
            the collision checks start (pruning's second pose, detection's swept body). It
            is the grasp protocol's (``grasp_protocol.GraspProtocol.pregrasp_distance``):
            the default is the protocol's default, and a check of grasps that an arm runs
            with another protocol takes it from that protocol (``with_pregrasp_of``; the
            network planner's detection does, from the scenario's ``grasping.protocol``).
        housing_size: the housing's collision box (x, y, z) behind the palm plane (m): the
            body the five keypoints reduce to one point (``body_points_G``).
    """

    max_opening: float = 0.085
    finger_depth: float = 0.04
    finger_width: float = 0.022
    finger_thickness: float = 0.008
    pregrasp_distance: float = GraspProtocol.pregrasp_distance
    housing_size: tuple[float, float, float] = (0.055, 0.1, 0.09)

    def with_pregrasp_of(self, protocol: GraspProtocol) -> GripperSpec:
        """This gripper with the pre-grasp of ``protocol`` (the one source of the distance)."""
        return replace(self, pregrasp_distance=float(protocol.pregrasp_distance))

    def keypoints_G(self, opening: float | None = None) -> np.ndarray:
        """The paper's five-keypoint gripper model in the grasp frame, shape (5, 3).

        Order: palm centre, finger base (+y), finger base (−y), fingertip (+y), fingertip (−y).
        The finger points sit on the outside faces of the pads' centre lines, half a
        thickness beyond the opening, so a finger intersecting an object is caught.
        """
        w = self.max_opening if opening is None else float(opening)
        y = w / 2.0 + self.finger_thickness / 2.0
        d = self.finger_depth
        return np.array(
            [[0.0, 0.0, 0.0], [0.0, y, 0.0], [0.0, -y, 0.0], [0.0, y, d], [0.0, -y, d]]
        )

    def body_points_G(self, opening: float | None = None, spacing: float = 0.01,
                      housing_depth: float = 0.02) -> np.ndarray:
        """Points (K, 3) filling the gripper's collision geometry in the grasp frame.

        The two fingers (pad width × thickness × depth, behind the pads' inner faces at
        ``opening``, default the full opening) and the first ``housing_depth`` of the
        housing behind the palm plane, at most ``spacing`` apart: an object surface that
        cuts the gripper's volume passes within ``spacing`` / 2 of a point. The five
        keypoints see one point of the 55 × 100 mm housing face and the pads' centre lines
        only; with them, 40 % of ``vgn_40``'s Pile grasps collided on the approach
        (``benchmarks/results/grasp_diagnosis_seed1.md``).
        """
        w = self.max_opening if opening is None else float(opening)

        def axis(lo: float, hi: float) -> np.ndarray:
            return spaced(lo, hi, spacing)

        fx = axis(-self.finger_width / 2, self.finger_width / 2)
        fy = axis(w / 2, w / 2 + self.finger_thickness)
        fz = axis(0.0, self.finger_depth)
        finger = np.stack(np.meshgrid(fx, fy, fz, indexing="ij"), -1).reshape(-1, 3)
        hx, hy, _ = self.housing_size
        housing = np.stack(np.meshgrid(axis(-hx / 2, hx / 2), axis(-hy / 2, hy / 2),
                                       axis(-housing_depth, 0.0), indexing="ij"),
                           -1).reshape(-1, 3)
        other = finger * np.array([1.0, -1.0, 1.0])
        return np.concatenate([housing, finger, other], axis=0)


@dataclass
class Grasp:
    """A grasp: the pose of frame ``G`` in the world, the opening width and a quality.

    Args:
        rotation: 3×3 rotation matrix R_WG.
        position: p_WG (m), the palm-plane centre.
        width: finger opening (m).
        quality: detector score in [0, 1] (1.0 for labelled or scripted grasps).
    """

    rotation: np.ndarray
    position: np.ndarray
    width: float = 0.085
    quality: float = 1.0
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        self.rotation = np.array(self.rotation, dtype=float).reshape(3, 3)
        self.position = np.array(self.position, dtype=float).reshape(3)
        if not np.allclose(self.rotation @ self.rotation.T, np.eye(3), atol=1e-6) or not np.isclose(
            np.linalg.det(self.rotation), 1.0, atol=1e-6
        ):
            raise ValueError("Grasp.rotation must be a proper rotation matrix")

    @classmethod
    def from_quaternion(cls, quat_xyzw, position, width=0.085, quality=1.0) -> Grasp:
        q = np.asarray(quat_xyzw, dtype=float)
        n = np.linalg.norm(q)
        if not np.isfinite(n) or n < 1e-9:
            raise ValueError(f"Grasp quaternion must be a non-zero finite 4-vector, got {q}")
        return cls(Rotation.from_quat(q / n).as_matrix(), position, width, quality)

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        return Rotation.from_matrix(self.rotation).as_quat()

    @property
    def approach(self) -> np.ndarray:
        """The approach direction (z axis of G) in the world."""
        return self.rotation[:, 2].copy()

    def as_matrix(self) -> np.ndarray:
        """4×4 homogeneous transform X_WG."""
        X = np.eye(4)
        X[:3, :3] = self.rotation
        X[:3, 3] = self.position
        return X

    def flipped(self) -> Grasp:
        """The same grasp turned by π about its approach axis (physically identical)."""
        return Grasp(self.rotation @ _R_Z_PI, self.position.copy(), self.width, self.quality,
                     dict(self.extras))

    def pregrasp(self, distance: float) -> Grasp:
        """This grasp moved ``distance`` back along its approach axis."""
        return Grasp(self.rotation.copy(), self.position - distance * self.approach, self.width,
                     self.quality, dict(self.extras))

    def transformed(self, R: np.ndarray, t: np.ndarray) -> Grasp:
        """The grasp expressed after applying the rigid transform (R, t) to it."""
        R = np.asarray(R, dtype=float)
        return Grasp(R @ self.rotation, R @ self.position + np.asarray(t, dtype=float),
                     self.width, self.quality, dict(self.extras))

"""Camera intrinsics and camera rigs around the workspace.

Every pose returned here is ``X_WC`` as a 4×4 numpy array, with the camera frame ``C`` in the
OpenCV / Drake convention: ``z`` forward (optical axis), ``x`` right, ``y`` down in the image.
All rig cameras look at a target point on the workspace's vertical centre line.

Spherical placement: a camera at polar angle θ (from the world +z axis) and azimuth φ sits at
``target + r·(sinθ cosφ, sinθ sinφ, cosθ)``. Its image ``x`` axis is the horizontal tangent
``(−sin φ, cos φ, 0)``, which stays well defined when θ = 0 (looking straight down); this is the
same camera as a look-at with world +z as "up" whenever θ > 0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from miscgrasp_drake.geometry.types import Workspace


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole depth camera.

    Args:
        width, height: image size (pixels).
        fx, fy: focal lengths (pixels).
        cx, cy: principal point (pixels, pixel centres at integers).
        depth_min, depth_max: valid depth range (m); readings outside are treated as missing.
    """

    width: int = 640
    height: int = 480
    fx: float = 386.0
    fy: float = 386.0
    cx: float = 319.5
    cy: float = 239.5
    depth_min: float = 0.1
    depth_max: float = 10.0

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"CameraIntrinsics: image size must be positive, got "
                             f"{self.width}×{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"CameraIntrinsics: focal lengths must be positive, got "
                             f"fx={self.fx}, fy={self.fy}")
        if not (0 <= self.depth_min < self.depth_max):
            raise ValueError(f"CameraIntrinsics: need 0 ≤ depth_min < depth_max, got "
                             f"[{self.depth_min}, {self.depth_max}]")

    @classmethod
    def d435(cls) -> CameraIntrinsics:
        """A RealSense D435-like depth stream at 640×480 (the default)."""
        return cls()

    @classmethod
    def vgn(cls) -> CameraIntrinsics:
        """VGN's simulated camera: 640×480 with a 540 px focal length."""
        return cls(fx=540.0, fy=540.0)

    @property
    def K(self) -> np.ndarray:
        """The 3×3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_y(self) -> float:
        """Vertical field of view (rad), as Drake's ``CameraInfo`` computes it."""
        return 2.0 * math.atan(self.height / (2.0 * self.fy))

    def project(self, p_C: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) to pixel coordinates (..., 2)."""
        p = np.asarray(p_C, dtype=float)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy],
                        axis=-1)


def camera_on_sphere(target: np.ndarray, radius: float, polar: float, azimuth: float) -> np.ndarray:
    """The pose X_WC of a camera on a sphere around ``target``, looking at it (see module doc)."""
    if not radius > 0:
        raise ValueError(f"camera radius must be positive, got {radius}")
    st, ct = math.sin(polar), math.cos(polar)
    sp, cp = math.sin(azimuth), math.cos(azimuth)
    offset = np.array([st * cp, st * sp, ct])
    z_C = -offset
    x_C = np.array([-sp, cp, 0.0])
    y_C = np.cross(z_C, x_C)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x_C, y_C, z_C])
    X[:3, 3] = np.asarray(target, dtype=float) + radius * offset
    return X


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """X_WC for a camera at ``eye`` looking at ``target`` with image-up close to ``up``."""
    eye = np.asarray(eye, dtype=float)
    z_C = np.asarray(target, dtype=float) - eye
    n = np.linalg.norm(z_C)
    if n < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z_C /= n
    x_C = np.cross(z_C, np.asarray(up, dtype=float))
    if np.linalg.norm(x_C) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x_C /= np.linalg.norm(x_C)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x_C, np.cross(z_C, x_C), z_C])
    X[:3, 3] = eye
    return X


def _target(workspace: Workspace, target_height: float) -> np.ndarray:
    # The target is on the cube's vertical centre line, at a fraction of its height.
    c = workspace.center.copy()
    c[2] = workspace.origin[2] + target_height * workspace.size
    return c


@dataclass(frozen=True)
class EvalRig:
    """The evaluation rig: ``n_views`` cameras evenly spaced on a horizontal circle.

    Args:
        n_views: number of cameras (6 in MISCGrasp's evaluation).
        polar: polar angle from vertical (rad); π/4 as the MISCGrasp authors (VGN: π/6).
        radius_factor: distance to the target as a multiple of the workspace size. At 2.0 a
            0.4 m cube stays inside a 640×480 D435 image (its bounding sphere subtends ±26°
            against a ±32° vertical field of view); VGN uses 2.0 too.
        radius: distance to the target in metres, in place of ``radius_factor`` (None). A
            camera whose depth noise grows with distance keeps its error in metres only at
            its own distance: a protocol copied from a smaller workspace names it here.
        azimuth_offset: azimuth of the first camera (rad).
        target_height: look-at point as a fraction of the cube height; 0.5 is the cube centre
            (VGN looks at the table centre, 0.0).
    """

    n_views: int = 6
    polar: float = math.pi / 4
    radius_factor: float = 2.0
    azimuth_offset: float = 0.0
    target_height: float = 0.5
    radius: float | None = None

    def poses(self, workspace: Workspace) -> list[np.ndarray]:
        """Camera poses X_WC (4×4) for this rig around ``workspace``."""
        if self.n_views < 1:
            raise ValueError(f"EvalRig.n_views must be ≥ 1, got {self.n_views}")
        if self.radius is not None and self.radius <= 0:
            raise ValueError(f"EvalRig.radius must be > 0 m, got {self.radius}")
        target = _target(workspace, self.target_height)
        r = self.radius_factor * workspace.size if self.radius is None else self.radius
        return [
            camera_on_sphere(target, r, self.polar,
                             self.azimuth_offset + 2.0 * math.pi * i / self.n_views)
            for i in range(self.n_views)
        ]


@dataclass(frozen=True)
class RandomRig:
    """VGN's randomised data-generation rig: each view has its own radius, polar angle and
    azimuth, drawn independently.

    Args:
        min_views, max_views: the number of views is uniform in [min_views, max_views].
        radius_range: radius range as multiples of the workspace size.
        polar_range: polar angle range (rad).
        target_height: look-at point as a fraction of the cube height (see ``EvalRig``).
    """

    min_views: int = 1
    max_views: int = 6
    radius_range: tuple[float, float] = (1.6, 2.4)
    polar_range: tuple[float, float] = (0.0, math.pi / 4)
    target_height: float = 0.5

    def poses(self, workspace: Workspace, rng: np.random.Generator) -> list[np.ndarray]:
        """Draw camera poses X_WC (4×4); all randomness comes from ``rng``."""
        if not 1 <= self.min_views <= self.max_views:
            raise ValueError(f"RandomRig: need 1 ≤ min_views ≤ max_views, got "
                             f"{self.min_views}, {self.max_views}")
        n = int(rng.integers(self.min_views, self.max_views + 1))
        target = _target(workspace, self.target_height)
        poses = []
        for _ in range(n):
            r = rng.uniform(*self.radius_range) * workspace.size
            polar = rng.uniform(*self.polar_range)
            azimuth = rng.uniform(0.0, 2.0 * math.pi)
            poses.append(camera_on_sphere(target, r, polar, azimuth))
        return poses


#: GIGA's single side view (``vgn.simulation.ClutterRemovalSim.acquire_tsdf`` with
#: ``sideview``): polar π/3, azimuth −π/2, looking at (s/2, s/2, s/3), at GIGA's distance
#: 2 × its 0.3 m workspace = 0.6 m, not 2 × ours: its dex noise scales the whole depth image
#: by one gamma factor (σ ≈ 3 %), so at 0.8 m the scene would shift by σ ≈ 2.4 cm along the
#: ray instead of GIGA's 1.8 cm. Measured on the validation seed (top-down heuristic,
#: pile-pile-val, 60 rounds): SR / DR 27.4 / 15.2 at 0.8 m, 40.1 / 26.2 at 0.6 m, 50.0 /
#: 39.5 at 0.6 m without noise (benchmarks/results/giga_camera_distance.md).
GIGA_SIDE_VIEW = EvalRig(n_views=1, polar=math.pi / 3, radius=0.6,
                         azimuth_offset=-math.pi / 2, target_height=1.0 / 3.0)


@dataclass(frozen=True)
class ProtocolCameras:
    """What an evaluation protocol's cameras see: the rig, its depth camera and the name of
    its depth-noise model (``perception.depth_noise.make_depth_noise``; None: noise-free).
    The evaluation protocols (``evaluation.experiments.EVALUATION_PROTOCOLS``) and the
    training volumes fused as a protocol sees them (``datagen.observation``) read these."""

    rig: EvalRig
    intrinsics: CameraIntrinsics
    depth_noise: str | None

    def record(self) -> dict:
        """Plain data of what these cameras are (rig, intrinsics, noise), for metadata: a
        volume fused by other cameras under the same protocol name is another dataset."""
        return dataclasses.asdict(self)  # scalars only: what metadata.yaml stores and reads back


PROTOCOL_CAMERAS: dict[str, ProtocolCameras] = {
    # MISCGrasp §IV: six noise-free views on a circle (polar π/4), a D435-like camera.
    "paper": ProtocolCameras(EvalRig(), CameraIntrinsics.d435(), None),
    # GIGA's clutter removal: one side view with its dex depth noise, VGN's 540 px camera.
    "giga": ProtocolCameras(GIGA_SIDE_VIEW, CameraIntrinsics.vgn(), "dex-giga"),
}


def eval_rig_poses(workspace: Workspace, **kwargs) -> list[np.ndarray]:
    """Shorthand for ``EvalRig(**kwargs).poses(workspace)``."""
    return EvalRig(**kwargs).poses(workspace)


def random_rig_poses(workspace: Workspace, rng: np.random.Generator, **kwargs) -> list[np.ndarray]:
    """Shorthand for ``RandomRig(**kwargs).poses(workspace, rng)``."""
    return RandomRig(**kwargs).poses(workspace, rng)


def fraction_in_view(points_W: np.ndarray, intrinsics: CameraIntrinsics,
                     X_WC: np.ndarray) -> float:
    """The fraction of world points (K, 3) in front of the camera and inside its image."""
    X_CW = np.linalg.inv(np.asarray(X_WC, dtype=float))
    p_C = np.asarray(points_W, dtype=float) @ X_CW[:3, :3].T + X_CW[:3, 3]
    uv = intrinsics.project(p_C)
    ok = ((p_C[:, 2] > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= intrinsics.width - 0.5)
          & (uv[:, 1] >= -0.5) & (uv[:, 1] <= intrinsics.height - 0.5))
    return float(np.mean(ok))


def workspace_corners(workspace: Workspace) -> np.ndarray:
    """The eight corners (8, 3) of the workspace cube in the world."""
    o = np.asarray(workspace.origin, dtype=float)
    c = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    return o + workspace.size * c

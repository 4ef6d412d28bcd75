"""Occupancy samples for GIGA: points in the workspace, inside / outside the scene's objects.

Inside-ness is tested against the objects' convex collision pieces (scaled and posed), an
exact half-space test that needs no ray library (trimesh's ``contains`` wants ``rtree``,
which is not installed). The pieces approximate the visual mesh to CoACD's tolerance.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from miscgrasp_drake.sim.scene import SceneDescription


def _piece_halfspaces(path) -> np.ndarray:
    vertices = np.asarray(trimesh.load(path, force="mesh", process=False).vertices)
    return ConvexHull(vertices).equations  # (F, 4): n·x + b ≤ 0 inside


def occupancy(scene: SceneDescription, assets, points_T: np.ndarray) -> np.ndarray:
    """(P,) bool: which workspace-frame points lie inside an active object of ``scene``."""
    pts = np.asarray(points_T, dtype=float)
    inside = np.zeros(len(pts), dtype=bool)
    for obj, asset in zip(scene.objects, assets, strict=True):
        if obj.removed:
            continue
        w, x, y, z = obj.quaternion_wxyz
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        # Object-frame coordinates at scale 1: p_O = Rᵀ (p − t) / s.
        q = (pts - np.asarray(obj.position)) @ R / obj.scale
        for piece in asset.collision_pieces:
            eq = _piece_halfspaces(piece)
            inside |= np.all(q @ eq[:, :3].T + eq[:, 3] <= 1e-9, axis=1)
    return inside


def sample_occupancy(scene: SceneDescription, assets, n: int, size: float,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform in the workspace cube (GIGA) and their occupancy (float32, uint8)."""
    pts = rng.uniform(0.0, size, size=(n, 3))
    return pts.astype(np.float32), occupancy(scene, assets, pts).astype(np.uint8)

"""EGAD's shape-complexity metric (Morrison et al., 2020).

Per-vertex angular deficit Φ = 2π − Σ (angles of the faces incident to the vertex); the
histogram of Φ over all vertices, 512 bins on [−2π, 2π), normalised to a distribution p; the
complexity is the Shannon entropy H = −Σ p·log₂ p in bits (0 … log₂ 512 = 9).

Flat regions give Φ = 0 and smooth convex regions small positive Φ, so a cube (8 corners with
Φ = π/2, any extra vertices on faces or edges with Φ = 0) has H ≤ 1 bit, while an irregular,
noisy surface spreads Φ over many bins. The metric depends on the tessellation as well as the
shape, so compare meshes of similar resolution (EGAD's meshes are all of one generator).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

N_BINS = 512


def angular_deficits(mesh: trimesh.Trimesh) -> np.ndarray:
    """Φ per vertex (radians); vertices must be merged so that seams do not look like holes."""
    faces = np.asarray(mesh.faces)
    angle_sum = np.bincount(
        faces.ravel(), weights=np.asarray(mesh.face_angles).ravel(), minlength=len(mesh.vertices)
    )
    return 2.0 * np.pi - angle_sum


def deficit_entropy(deficits: np.ndarray, bins: int = N_BINS) -> float:
    """Entropy (bits) of the normalised histogram of ``deficits`` over [−2π, 2π)."""
    edges = np.linspace(-2.0 * np.pi, 2.0 * np.pi, bins + 1)
    idx = np.clip(np.searchsorted(edges, deficits, side="right") - 1, 0, bins - 1)  # [lo, hi)
    counts = np.bincount(idx, minlength=bins)
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log2(p)).sum())


def shape_complexity(mesh: trimesh.Trimesh | str | Path, bins: int = N_BINS) -> float:
    """EGAD shape complexity (bits) of a mesh or mesh file."""
    if not isinstance(mesh, trimesh.Trimesh):
        from .assets import read_obj_groups

        path = Path(mesh)
        if path.suffix.lower() == ".obj":
            mesh = trimesh.util.concatenate(read_obj_groups(path))
        else:
            mesh = trimesh.load(path, force="mesh", process=True)
    return deficit_entropy(angular_deficits(mesh), bins)

"""A tiny, learnable synthetic dataset in the project layout (tests, smoke runs, benchmarks).

Each scene is one box standing on the table. Positive grasps sit at the box centre (within a
voxel), approach from above, close across the box's narrower side (so the label orientation
depends on the scene) with the box's width; negatives are random poses in free space.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from miscgrasp_drake.atomic import atomic_write
from miscgrasp_drake.dataset_format import (
    CSV_COLUMNS,
    OCCUPANCY_KEY,
    OCCUPANCY_POINTS_KEY,
    TSDF_KEY,
    format_metadata,
    scene_path,
    write_grasps_csv,
    write_metadata,
)
from miscgrasp_drake.geometry.types import Workspace


def box_tsdf(ws: Workspace, lo: np.ndarray, hi: np.ndarray, truncation_voxels: float = 4.0):
    """Unit-convention TSDF (0.5 on the surface, 1 far outside, 0 deep inside) of a box."""
    n = ws.resolution
    c = (np.indices((n, n, n)).transpose(1, 2, 3, 0) + 0.5) * ws.voxel_size
    q = np.maximum(lo - c, c - hi)  # per-axis distance outside (negative inside)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    sd = (outside + inside) / (truncation_voxels * ws.voxel_size)
    return (0.5 + 0.5 * np.clip(sd, -1.0, 1.0)).astype(np.float32)


def write_box_dataset(root: str | Path, *, n_scenes: int = 2, resolution: int = 24,
                      size: float = 0.3, positives: int = 16, negatives: int = 48,
                      occupancy_points: int = 512, seed: int = 0) -> Path:
    """Write ``n_scenes`` box scenes to ``root`` in the project layout of
    :mod:`miscgrasp_drake.dataset_format` (metadata.yaml, grasps.csv with VGN's columns,
    scenes/*.npz with ``tsdf`` and occupancy samples)."""
    root = Path(root)
    ws = Workspace(size=size, resolution=resolution)
    rng = np.random.default_rng(seed)
    vs = ws.voxel_size
    rows = []
    for s in range(n_scenes):
        scene_id = f"box{s:03d}"
        half = np.array([rng.uniform(0.1, 0.14), rng.uniform(0.05, 0.07), 0.0]) * size
        if s % 2:
            half = half[[1, 0, 2]]
        height = rng.uniform(0.25, 0.35) * size
        centre = np.array([rng.uniform(0.35, 0.65) * size, rng.uniform(0.35, 0.65) * size, 0.0])
        lo = np.array([centre[0] - half[0], centre[1] - half[1], 0.0])
        hi = np.array([centre[0] + half[0], centre[1] + half[1], height])
        tsdf = box_tsdf(ws, lo, hi)
        # Top-down approach (G's z pointing down), closing (G's y) across the narrow side.
        yaw = 0.0 if half[0] > half[1] else np.pi / 2
        q_pos = (Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)).as_quat()
        width = 2 * min(half[0], half[1])
        grasp_centre = np.array([centre[0], centre[1], height / 2])
        for _ in range(positives):
            p = grasp_centre + rng.uniform(-0.5, 0.5, 3) * vs
            rows.append([scene_id, *q_pos, *p, width, 1])
        count = 0
        while count < negatives:
            p = rng.uniform(0.1, 0.9, 3) * size
            if np.all(p > lo - 3 * vs) and np.all(p < hi + 3 * vs):
                continue
            q = Rotation.random(random_state=rng.integers(1 << 31)).as_quat()
            rows.append([scene_id, *q, *p, rng.uniform(0.02, 0.08), 0])
            count += 1
        occ_p = rng.uniform(0, size, (occupancy_points, 3))
        occ = np.all((occ_p >= lo) & (occ_p <= hi), axis=1)
        arrays = {TSDF_KEY: tsdf, OCCUPANCY_POINTS_KEY: occ_p.astype(np.float32),
                  OCCUPANCY_KEY: occ}
        atomic_write(scene_path(root, scene_id, ".npz"),
                     lambda f, a=arrays: np.savez_compressed(f, **a), mode="wb")
    write_grasps_csv(root, (dict(zip(CSV_COLUMNS, r, strict=True)) for r in rows), CSV_COLUMNS)
    write_metadata(root, {**format_metadata(size, resolution, columns=CSV_COLUMNS),
                          "generator": "miscgrasp_drake.learning.synthetic.write_box_dataset"})
    return root

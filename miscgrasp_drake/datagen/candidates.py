"""Grasp candidates from surface points (VGN's sampler) and VGN's yaw-run labelling rule."""

from __future__ import annotations

import numpy as np

from miscgrasp_drake.geometry import GripperSpec


def surface_frame(normal: np.ndarray) -> np.ndarray:
    """VGN's initial grasp frame at a surface point: z = −normal, x from world x (or y)."""
    z = -np.asarray(normal, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0])
    if np.isclose(abs(x @ z), 1.0, atol=1e-4):
        x = np.array([0.0, 1.0, 0.0])
    y = np.cross(z, x)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def yaw_angles(n: int) -> np.ndarray:
    """``n`` yaws evenly spaced on the half circle [0, π) (π is yaw 0 flipped, so excluded)."""
    return np.pi * np.arange(n) / n


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def candidate_rotations(normal: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """R_WG (len(yaws), 3, 3): the surface frame turned by each yaw about its approach."""
    R0 = surface_frame(normal)
    return np.stack([R0 @ _rot_z(a) for a in yaws])


def sample_grasp_points(points: np.ndarray, normals: np.ndarray, n: int,
                        rng: np.random.Generator, gripper: GripperSpec, *,
                        depth_range: tuple[float, float] = (-0.1, 1.1),
                        normal_z_min: float = -0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """VGN's grasp points: (positions (n,3), normals (n,3), depths (n,)).

    A surface point with ``normal_z > normal_z_min`` is moved out along its normal by
    ``finger_depth − depth``, depth ~ U(depth_range)·finger_depth: the fingertips then reach
    ``depth`` past the surface. Returns fewer than ``n`` only when no point qualifies.
    """
    ok = np.flatnonzero(normals[:, 2] > normal_z_min)
    if len(ok) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    idx = ok[rng.integers(len(ok), size=n)]
    fd = gripper.finger_depth
    depth = rng.uniform(*depth_range, size=n) * fd
    nrm = normals[idx] / np.linalg.norm(normals[idx], axis=1, keepdims=True)
    return points[idx] + nrm * (fd - depth)[:, None], nrm, depth


def widest_run_middle(success: np.ndarray) -> int | None:
    """Index of the middle of the widest run of successes, runs wrapping around the circle.

    The yaws cover a half circle of a π-symmetric gripper, so the last yaw neighbours the
    first (VGN's rule, which ignored this periodicity). Ties: the first widest run. An even
    run takes its lower middle, as VGN's ``find_peaks`` plateau does. None when no success.
    """
    s = np.asarray(success, dtype=bool)
    n = len(s)
    if not s.any():
        return None
    if s.all():
        return (n - 1) // 2
    start = int(np.flatnonzero(~s)[0]) + 1  # begin scanning just after a failure
    best_len, best_mid, run_start, run_len = 0, None, None, 0
    for k in range(n):
        i = (start + k) % n
        if s[i]:
            if run_len == 0:
                run_start = k
            run_len += 1
            if run_len > best_len:
                best_len = run_len
                best_mid = (start + run_start + (run_len - 1) // 2) % n
        else:
            run_len = 0
    return best_mid


def closing_extent(points: np.ndarray, R: np.ndarray, p: np.ndarray,
                   gripper: GripperSpec) -> float:
    """Width of the observed surface between the fingers of grasp (R, p), m (0 if empty).

    Surface points inside the closing volume (|x| < finger width / 2, 0 ≤ z ≤ finger depth,
    |y| ≤ max opening / 2 in G) give max(y) − min(y): the width the fingers would close on.
    """
    q = (np.asarray(points) - p) @ R
    m = ((np.abs(q[:, 0]) < gripper.finger_width / 2) & (q[:, 2] >= 0)
         & (q[:, 2] <= gripper.finger_depth) & (np.abs(q[:, 1]) <= gripper.max_opening / 2))
    if not m.any():
        return 0.0
    return float(q[m, 1].max() - q[m, 1].min())

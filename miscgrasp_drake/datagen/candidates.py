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


def sample_antipodal_grasps(points: np.ndarray, normals: np.ndarray, n: int,
                            rng: np.random.Generator, gripper: GripperSpec, *,
                            friction_cone: float = np.deg2rad(25.0),
                            approach_cone: float = np.deg2rad(45.0),
                            depth_range: tuple[float, float] = (0.45, 0.95),
                            min_width: float = 0.004, clearance: float = 0.02,
                            table_clearance: float = 0.004,
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Antipodal grasp proposals on a surface cloud: (positions, rotations, depths, widths).

    A proposal pairs a surface point ``p`` with a point ``q`` behind it (inward along
    ``−n_p``, within ``friction_cone`` of that ray) whose normal is opposite (within the
    cone) and which lies within the opening: ``q − p`` is the closing axis ``y``. The approach
    ``z ⊥ y`` starts from the downward direction projected off ``y`` and turns about ``y`` by
    U(±``approach_cone``) (top-down approaches reach in clutter); the palm stands back from
    the contacts' midpoint so that the midpoint lies ``depth`` × finger depth inside the
    pads, depth ~ U(``depth_range``). Fewer than ``n`` come back when fewer pairs exist.

    These are proposals only: every label they yield is still a physics trial.
    """
    from scipy.spatial import cKDTree

    empty = (np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0))
    if len(points) < 2 or n <= 0:
        return empty
    nrm = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    tree = cKDTree(points)
    reach = gripper.max_opening - clearance  # the pads need room around the contacts
    cos_f = np.cos(friction_cone)
    pos, rots, depths, widths = [], [], [], []
    tries = 0
    while len(pos) < n and tries < 20 * n:
        tries += 1
        i = int(rng.integers(len(points)))
        p, n_p = points[i], nrm[i]
        nb = np.asarray(tree.query_ball_point(p, reach), dtype=int)
        if len(nb) < 2:
            continue
        v = points[nb] - p
        d = np.linalg.norm(v, axis=1)
        ok = d > min_width
        ok[ok] &= (v[ok] @ -n_p) / d[ok] > cos_f  # q lies behind p, inside the object
        ok &= nrm[nb] @ n_p < -cos_f  # q's normal points against p's
        cand = nb[ok]
        if len(cand) == 0:
            continue
        j = int(cand[rng.integers(len(cand))])
        q = points[j]
        y = (q - p) / np.linalg.norm(q - p)
        down = np.array([0.0, 0.0, -1.0]) + y * y[2]  # −z minus its part along y
        if np.linalg.norm(down) < 1e-3:  # vertical closing axis: any horizontal approach
            down = np.cross(y, [1.0, 0.0, 0.0])
        z0 = down / np.linalg.norm(down)
        a = rng.uniform(-approach_cone, approach_cone)
        x0 = np.cross(y, z0)
        z = np.cos(a) * z0 + np.sin(a) * x0  # turned about y
        x = np.cross(y, z)
        R = np.column_stack([x, y, z])
        depth = rng.uniform(*depth_range)
        mid = 0.5 * (p + q)
        # The table lies below the TSDF (z = 0), so pruning cannot see it: keep the
        # fingertips above it by standing the palm further back, else drop the pair.
        half = gripper.max_opening / 2 + gripper.finger_thickness
        tip_low = mid[2] + (1 - depth) * gripper.finger_depth * z[2] - half * abs(y[2])
        if tip_low < table_clearance:
            depth += (table_clearance - tip_low) / (gripper.finger_depth * max(-z[2], 1e-3))
            if depth > depth_range[1]:
                continue
        pos.append(mid - depth * gripper.finger_depth * z)
        rots.append(R)
        depths.append(depth * gripper.finger_depth)
        widths.append(float(np.linalg.norm(q - p)))
    if not pos:
        return empty
    return np.asarray(pos), np.asarray(rots), np.asarray(depths), np.asarray(widths)

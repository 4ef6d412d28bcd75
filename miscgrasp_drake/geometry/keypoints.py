"""The five-keypoint gripper model and a vectorised TSDF collision check of candidate grasps.

This is data generation's pre-pruning primitive (paper §III-B): a candidate whose gripper
keypoints fall inside occupied TSDF space, at the grasp pose or at its pre-grasp, is dropped
without a physics trial.

Grid convention: the VGN grid of ``perception.tsdf`` (``(tsdf + 1)/2`` inside the truncation
band, 0 where unobserved or beyond the band). A point is **occupied** when the interpolated
value is below ``occupied_below`` (default 0.5, i.e. behind the observed surface, sdf < 0).

Interpolation: trilinear, but only over the corner voxels that hold a value (> 0); the weights
of the others are dropped and the rest renormalised. Plain trilinear interpolation would mix
in the zeros that mark free space beyond the band and report phantom "inside" values at the
band's outer edge. A point with no valued corner (unobserved, far from any surface, or
outside the workspace) counts as free: the check only prunes on evidence.

Extra points: besides the five keypoints, ``finger_samples`` points are spaced evenly between
each finger's base and tip (default 2, so a finger that pierces a thin object between its
keypoints is caught), and ``sweep_samples`` intermediate poses between the pre-grasp and the
grasp can be checked too (default 0: the paper checks only the two poses; a few sweep poses
also catch grasps whose fingers end deep inside a large object, beyond the band, where the
TSDF holds no value).
"""

from __future__ import annotations

import numpy as np

from miscgrasp_drake.geometry.types import GripperSpec, Workspace


def gripper_points_G(gripper: GripperSpec, *, opening: float | None = None,
                     finger_samples: int = 2) -> np.ndarray:
    """Check points in the grasp frame: the five keypoints, then the finger samples, (K, 3)."""
    kp = gripper.keypoints_G(opening)
    if finger_samples <= 0:
        return kp
    s = np.arange(1, finger_samples + 1) / (finger_samples + 1)
    extra = []
    for base, tip in ((kp[1], kp[3]), (kp[2], kp[4])):
        extra.append(base + s[:, None] * (tip - base))
    return np.concatenate([kp, *extra], axis=0)


def grasp_check_points_W(rotations: np.ndarray, positions: np.ndarray, gripper: GripperSpec, *,
                         opening: float | None = None, finger_samples: int = 2,
                         check_pregrasp: bool = True, sweep_samples: int = 0) -> np.ndarray:
    """World-frame check points of M grasps, shape (M, S·K, 3).

    S poses per grasp: the grasp itself, then (when ``check_pregrasp``) the pre-grasp
    ``gripper.pregrasp_distance`` back along the approach axis and ``sweep_samples`` poses in
    between.
    """
    R = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(R) != len(p):
        raise ValueError(f"got {len(R)} rotations but {len(p)} positions")
    pts_G = gripper_points_G(gripper, opening=opening, finger_samples=finger_samples)
    back = [0.0]
    if check_pregrasp:
        back += list(np.linspace(0.0, 1.0, sweep_samples + 2)[1:] * gripper.pregrasp_distance)
    return swept_points_W(R, p, pts_G, np.array(back))


def swept_points_W(R: np.ndarray, p: np.ndarray, pts_G: np.ndarray,
                   back: np.ndarray) -> np.ndarray:
    """Grasp-frame points ``pts_G`` (K, 3) of M grasps (R (M, 3, 3), p (M, 3)) at each pose
    ``back`` (S,) metres behind the grasp along its approach: world points (M, S·K, 3)."""
    # Shifting back along the approach (z_G) is a z offset in the grasp frame.
    pts = (pts_G[None, :, :] - np.asarray(back)[:, None, None]
           * np.array([0.0, 0.0, 1.0])).reshape(-1, 3)
    return np.einsum("mij,kj->mki", R, pts) + p[:, None, :]


def interpolate_valid(grid: np.ndarray, workspace: Workspace,
                      points_W: np.ndarray) -> np.ndarray:
    """Grid values at world points (..., 3) by valid-corner trilinear interpolation.

    NaN where no corner holds a value (> 0) or the point is outside the grid.
    """
    g = np.asarray(grid)
    n = g.shape[0]
    if g.shape != (workspace.resolution,) * 3:
        raise ValueError(f"grid shape {g.shape} does not match the workspace resolution "
                         f"{workspace.resolution}")
    shape = np.shape(points_W)[:-1]
    q = workspace.world_to_voxel(np.reshape(points_W, (-1, 3)))
    inside = np.all((q >= -0.5) & (q <= n - 0.5), axis=1)
    # Points within half a voxel of the boundary clamp onto the outer voxel layer.
    qc = np.clip(q, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(qc).astype(np.int64), n - 2)
    r = qc - i0
    num = np.zeros(len(q))
    den = np.zeros(len(q))
    for dx in (0, 1):
        wx = r[:, 0] if dx else 1.0 - r[:, 0]
        for dy in (0, 1):
            wy = r[:, 1] if dy else 1.0 - r[:, 1]
            for dz in (0, 1):
                wz = r[:, 2] if dz else 1.0 - r[:, 2]
                v = g[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
                w = wx * wy * wz * (v > 0)
                num += w * v
                den += w
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(inside & (den > 1e-9), num / den, np.nan)
    return out.reshape(shape)


def tsdf_collision_mask(rotations: np.ndarray, positions: np.ndarray, grid: np.ndarray,
                        workspace: Workspace, gripper: GripperSpec | None = None, *,
                        opening: float | None = None, check_pregrasp: bool = True,
                        finger_samples: int = 2, sweep_samples: int = 0,
                        occupied_below: float = 0.5, chunk: int = 16384) -> np.ndarray:
    """Which of M candidate grasps put a gripper check point into occupied TSDF space.

    Args:
        rotations: R_WG, (M, 3, 3).
        positions: p_WG (palm-plane centre), (M, 3) in metres.
        grid: VGN-convention TSDF grid (N, N, N) over ``workspace``.
        workspace: the grid's placement.
        gripper: gripper dimensions (default ``GripperSpec()``).
        opening: finger opening for the keypoints (default the gripper's maximum).
        check_pregrasp: also check the pre-grasp pose (and the sweep poses).
        finger_samples: extra points per finger between base and tip.
        sweep_samples: extra poses between the pre-grasp and the grasp.
        occupied_below: grid values below this (and > 0) are occupied.
        chunk: grasps per vectorised batch (bounds memory).

    Returns:
        (M,) bool, True where the candidate collides (prune it).
    """
    gripper = GripperSpec() if gripper is None else gripper

    def points(R, p):
        return grasp_check_points_W(R, p, gripper, opening=opening,
                                    finger_samples=finger_samples,
                                    check_pregrasp=check_pregrasp, sweep_samples=sweep_samples)

    return _any_occupied(rotations, positions, points, grid, workspace, occupied_below, chunk)


def _any_occupied(rotations, positions, points_W, grid: np.ndarray, workspace: Workspace,
                  occupied_below: float, chunk: int) -> np.ndarray:
    """(M,) bool: any of ``points_W(R, p)`` (per grasp, world frame) in occupied TSDF space,
    evaluated ``chunk`` grasps at a time (bounds memory)."""
    R = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    out = np.zeros(len(R), dtype=bool)
    for s in range(0, len(R), chunk):
        v = interpolate_valid(grid, workspace, points_W(R[s:s + chunk], p[s:s + chunk]))
        with np.errstate(invalid="ignore"):
            out[s:s + chunk] = np.any(v < occupied_below, axis=1)
    return out


def tsdf_body_collision_mask(rotations: np.ndarray, positions: np.ndarray, grid: np.ndarray,
                             workspace: Workspace, gripper: GripperSpec | None = None, *,
                             opening: float | None = None, spacing: float | None = None,
                             occupied_below: float = 0.5, chunk: int = 512) -> np.ndarray:
    """Which of M grasps bring the gripper's body into occupied TSDF space on the approach.

    The points of ``GripperSpec.body_points_G`` (fingers and the housing's leading face, at
    most ``spacing`` apart, default one voxel) at every pose from the pre-grasp to the grasp,
    ``spacing`` apart along the approach: the volume the gripper sweeps, where
    ``tsdf_collision_mask`` reads five keypoints at two poses. Same grid convention and
    occupancy rule (valid-corner interpolation below ``occupied_below``). (M,) bool.
    """
    gripper = GripperSpec() if gripper is None else gripper
    spacing = workspace.voxel_size if spacing is None else float(spacing)
    pts_G = gripper.body_points_G(opening, spacing=spacing)
    n_back = max(1, int(np.ceil(gripper.pregrasp_distance / spacing)))
    back = np.linspace(0.0, gripper.pregrasp_distance, n_back + 1)
    return _any_occupied(rotations, positions, lambda R, p: swept_points_W(R, p, pts_G, back),
                         grid, workspace, occupied_below, chunk)

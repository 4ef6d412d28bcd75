"""Grasps that fail by geometry alone, known from the TSDF without simulation.

* **empty**: the closing volume holds nothing of the observed scene.
* **colliding**: a gripper check point (the paper's five keypoints and finger samples, at the
  grasp and at the pre-grasp; ``geometry.keypoints``) lies inside an observed object. This is
  data generation's pre-pruning rule, so such grasps are labelled negative in the data too.

The fingers of grasp ``(R, p)`` sweep the box ``|x| ≤ w/2, |y| ≤ opening/2, 0 ≤ z ≤ depth`` of
the grasp frame (``geometry.types``). When no voxel inside an object (the TSDF's inside band)
lies in that box, the fingers close on air: the grasp cannot succeed. That is known from the
TSDF alone, without simulation.

Why this exists: grasp labels sit near object surfaces, so a network is never told what
quality to give the rest of the band that detection scores. With VGN's band rule (2 voxels
past the outside band at 40³: 6 cm from the surface here) 233 of 245 tried MISCGrasp grasps
closed on air (``benchmarks/bench_grasp_checks.py``); detection's band now stops at one
finger depth (``detection.gripper_band_dilation``), and this check removes what is left as a
detection option. Training can add such grasps (and colliding ones) as hard negatives at band
voxels, with the network's *own* predicted orientation (quality means "the predicted grasp
here works", which is how detection reads it); see ``TrainConfig.geometric_queries_per_scene``
(at CPU scale it did not help: models/checkpoints/MODEL_CARD.md).

Grids are in the *unit* convention (``perception.tsdf``): inside band ``0.001 < t < 0.5``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
from miscgrasp_drake.geometry.keypoints import (
    grasp_check_points_W,
    tsdf_body_collision_mask,
    tsdf_collision_mask,
)
from miscgrasp_drake.geometry.types import spaced
from miscgrasp_drake.learning.detection import YAW_SELECTIONS

logger = logging.getLogger(__name__)

#: inside-band limits of the unit-convention TSDF
INSIDE_LOW, INSIDE_HIGH = 1e-3, 0.5


def closing_lattice(gripper: GripperSpec, voxel_size: float,
                    spacing_voxels: float = 1.0) -> np.ndarray:
    """Points (L, 3) filling the closing volume in the grasp frame, in voxel units.

    ``spacing_voxels`` ≤ 1 so that an inside region a voxel thick cannot fall between lattice
    points (the test reads the nearest voxel of each lattice point).
    """
    half = np.array([gripper.finger_width / 2, gripper.max_opening / 2]) / voxel_size
    depth = gripper.finger_depth / voxel_size

    def axis(lo: float, hi: float) -> np.ndarray:
        return spaced(lo, hi, spacing_voxels)

    xs, ys, zs = axis(-half[0], half[0]), axis(-half[1], half[1]), axis(0.0, depth)
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)


def inside_indicator(unit_grid: torch.Tensor) -> torch.Tensor:
    """1 where a voxel is inside an observed object (the TSDF inside band), else 0."""
    return ((unit_grid > INSIDE_LOW) & (unit_grid < INSIDE_HIGH)).to(torch.float32)


def quat_xyzw_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) stored ``(x, y, z, w)``."""
    q = q / q.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    x, y, z, w = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(*q.shape[:-1], 3, 3)


def empty_grasp_mask(unit_grid: torch.Tensor, points: torch.Tensor, quats: torch.Tensor,
                     lattice: torch.Tensor) -> torch.Tensor:
    """True for grasps whose closing volume holds no inside voxel.

    Args:
        unit_grid: (B, 1, N, N, N) TSDF grids, unit convention, ``[i, j, k] = [x, y, z]``.
        points: (B, M, 3) grasp positions in voxel coordinates (centres at integers).
        quats: (B, M, 4) grasp orientations ``R_TG``, xyzw.
        lattice: (L, 3) ``closing_lattice`` in voxel units.

    Returns (B, M) bool. Lattice points outside the grid read 0 (empty), like unobserved space.
    """
    return ~lattice_inside(unit_grid, points, quat_xyzw_to_matrix(quats.float()),
                           lattice).any(-1)


def lattice_inside(unit_grid: torch.Tensor, points: torch.Tensor, R: torch.Tensor,
                   lattice: torch.Tensor) -> torch.Tensor:
    """(B, M, L) bool: which lattice points of each grasp lie in an inside voxel.

    ``points`` (B, M, 3) in voxel coordinates, ``R`` (B, M, 3, 3) the grasps' rotations,
    ``lattice`` (L, 3) in the grasp frame, voxel units. Points outside the grid read 0.
    """
    B, _, n, _, _ = unit_grid.shape
    pts = points.float()[:, :, None, :] + torch.einsum("bmij,lj->bmli", R.float(),
                                                        lattice.to(points.device).float())
    # Nearest voxel, not trilinear: a trilinear read is non-zero a voxel beyond the inside
    # band, which kept 3 of 27 measured air grasps (palm 4–6 cm above an object) as non-empty.
    # align_corners=True: normalised −1/+1 are the centres of voxels 0 and N−1.
    g = pts / (n - 1) * 2.0 - 1.0
    g = g.flip(-1).reshape(B, 1, 1, -1, 3)  # grid_sample wants (z, y, x) = (k, j, i) order
    v = F.grid_sample(inside_indicator(unit_grid), g, mode="nearest", padding_mode="zeros",
                      align_corners=True)
    return v.reshape(B, points.shape[1], -1) > 0.0


def empty_grasps(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
                 gripper: GripperSpec | None = None) -> np.ndarray:
    """(M,) bool: which world-frame grasps close on nothing of the grid (N, N, N).

    The workspace must be axis-aligned with the grasps' frame (as ``detection`` assumes).
    """
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    grid = np.asarray(unit_grid, dtype=np.float32)
    if grid.shape != (workspace.resolution,) * 3:
        raise ValueError(f"grid shape {grid.shape} does not match the workspace resolution "
                         f"{workspace.resolution}")
    lattice = torch.from_numpy(closing_lattice(gripper or GripperSpec(), workspace.voxel_size))
    points = workspace.world_to_voxel(np.array([g.position for g in grasps]))
    quats = Rotation.from_matrix(np.array([g.rotation for g in grasps])).as_quat()
    m = empty_grasp_mask(torch.from_numpy(grid)[None, None],
                         torch.from_numpy(points).float()[None],
                         torch.from_numpy(quats).float()[None], lattice)
    return m[0].numpy()


def colliding_grasps(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
                     gripper: GripperSpec | None = None, body: bool = False) -> np.ndarray:
    """(M,) bool: which grasps put a gripper check point inside an observed object.

    ``body``: the gripper's whole collision volume swept from the pre-grasp to the grasp
    (``keypoints.tsdf_body_collision_mask``) instead of data generation's five keypoints at
    two poses.
    """
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    check = tsdf_body_collision_mask if body else tsdf_collision_mask
    return check(np.array([g.rotation for g in grasps]), np.array([g.position for g in grasps]),
                 unit_grid, workspace, gripper)


def failing_grasps(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
                   gripper: GripperSpec | None = None, body: bool = False) -> np.ndarray:
    """(M,) bool: empty or colliding (data generation's pre-pruning rule; ``body``: the
    swept whole-gripper collision check, ``colliding_grasps``)."""
    return (empty_grasps(grasps, unit_grid, workspace, gripper)
            | colliding_grasps(grasps, unit_grid, workspace, gripper, body))


def drop_failing_grasps(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
                        gripper: GripperSpec | None = None, body: bool = False) -> list[Grasp]:
    """``grasps`` without the empty and the colliding ones (order kept)."""
    bad = failing_grasps(grasps, unit_grid, workspace, gripper, body)
    if bad.any():
        logger.debug("dropped %d of %d grasps that close on nothing or collide",
                     int(bad.sum()), len(grasps))
    return [g for g, b in zip(grasps, bad, strict=True) if not b]


def geometric_failure_mask(unit_grid: torch.Tensor, points: torch.Tensor, quats: torch.Tensor,
                           lattice: torch.Tensor, workspace: Workspace,
                           gripper: GripperSpec | None = None) -> torch.Tensor:
    """(B, M) bool: empty or colliding, for training batches (voxel-coordinate points).

    ``workspace`` is the grid's (its origin is irrelevant: points are in voxels).
    """
    empty = empty_grasp_mask(unit_grid, points, quats, lattice)
    R = quat_xyzw_to_matrix(quats.float()).cpu().numpy()
    p = workspace.voxel_to_world(points.cpu().numpy().astype(np.float64))
    grids = unit_grid[:, 0].cpu().numpy()
    coll = np.stack([tsdf_collision_mask(R[b].astype(np.float64), p[b], grids[b], workspace,
                                         gripper) for b in range(len(grids))])
    return empty | torch.from_numpy(coll).to(empty.device)


#: Closing-yaw turns tried about a grasp's approach axis, nearest to the network's first.
REFINE_YAWS = tuple(np.pi / 8 * k for k in (0, 1, -1, 2, -2, 3, -3, 4))


def closing_extents(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
                    gripper: GripperSpec | None = None) -> np.ndarray:
    """(M,) extent (m) of the observed object along each grasp's closing axis between the
    pads: the spread of the closing-volume lattice points that lie inside an object (0 when
    none does). A parallel-jaw grasp across the object's narrow side holds; one along its
    long side closes on an edge or not at all."""
    if len(grasps) == 0:
        return np.zeros(0)
    gripper = gripper or GripperSpec()
    grid = torch.from_numpy(np.asarray(unit_grid, dtype=np.float32))[None, None]
    lattice = torch.from_numpy(closing_lattice(gripper, workspace.voxel_size)).float()
    points = torch.from_numpy(workspace.world_to_voxel(
        np.array([g.position for g in grasps]))).float()
    R = torch.from_numpy(np.array([g.rotation for g in grasps])).float()
    inside = lattice_inside(grid, points[None], R[None], lattice)[0]
    y = lattice[:, 1][None].expand_as(inside)
    hi = torch.where(inside, y, torch.full_like(y, -np.inf)).amax(1)
    lo = torch.where(inside, y, torch.full_like(y, np.inf)).amin(1)
    extent = torch.where(inside.any(1), hi - lo, torch.zeros_like(hi))
    return extent.numpy().astype(np.float64) * workspace.voxel_size


def refine_yaw(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
               gripper: GripperSpec | None = None, yaws: Sequence[float] = REFINE_YAWS,
               select: str = "nearest", body: bool = False) -> list[Grasp]:
    """Each grasp turned about its own approach axis to a yaw (of ``yaws``) at which it
    neither closes on nothing nor collides; grasps with no such yaw are dropped (order
    kept). ``select``: ``"nearest"`` takes the first passing yaw in ``yaws``' order (nearest
    the network's own); ``"narrowest"`` the passing yaw that closes across the narrowest
    extent of the object (``closing_extents``; ties to the nearest).

    The network keeps the position, the approach direction, the width and the quality; only
    the closing direction about the approach is chosen by the geometric checks that data
    generation's pre-pruning also uses. At CPU scale the rotation head stays near a
    constant (MODEL_CARD.md), and a constant closing direction collides or closes on air in
    most of the voxels it is asked about.
    """
    if select not in YAW_SELECTIONS:
        raise ValueError(f"select must be one of {YAW_SELECTIONS}, got {select!r}")
    if not grasps:
        return []
    yaws = list(yaws)
    turned = []
    for g in grasps:
        for a in yaws:
            c, s_ = np.cos(a), np.sin(a)
            Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            turned.append(Grasp(g.rotation @ Rz, g.position, g.width, g.quality,
                                dict(g.extras, yaw_turn=float(a))))
    bad = failing_grasps(turned, unit_grid, workspace, gripper, body).reshape(len(grasps), -1)
    extent = (closing_extents(turned, unit_grid, workspace, gripper).reshape(len(grasps), -1)
              if select == "narrowest" else None)
    out = []
    for i in range(len(grasps)):
        ok = np.flatnonzero(~bad[i])
        if len(ok):
            # argmin keeps the first (nearest) of equal extents
            k = int(ok[np.argmin(extent[i, ok])]) if extent is not None else int(ok[0])
            out.append(turned[i * len(yaws) + k])
    return out


#: Shifts (m) along the approach tried by ``deepen``, deepest first; the last is none.
DEEPEN_SHIFTS = (0.02, 0.015, 0.01, 0.005, 0.0)


def deepen(grasps: Sequence[Grasp], unit_grid: np.ndarray, workspace: Workspace,
           gripper: GripperSpec | None = None, shifts: Sequence[float] = DEEPEN_SHIFTS,
           body: bool = False, table_z: float | None = None,
           table_clearance: float | None = None) -> list[Grasp]:
    """Each grasp moved along its approach by the first of ``shifts`` (deepest first) at
    which it neither closes on nothing nor collides, nor (with ``table_clearance``) puts an
    open finger lower than that above the table top ``table_z``; grasps with none are
    dropped. With a last shift of 0, a grasp that already passes those checks is kept: the
    search only moves it (``DetectionOptions.deepen`` runs it after the yaw refinement, on
    grasps that pass).

    Why: how deep the object sits between the pads decides whether it slips out in the lift
    (``benchmarks/results/grasp_geometry_validation_depth.md``: a palm gap of 30 mm or more,
    only the last centimetre of the pads on the object, slipped 70–75 % for the paper's
    network and VGN, below 10 mm 0–16 %), and a network whose features are coarser than a
    voxel does not resolve the depth in its score (the paper's network scores its grasps at a
    30 mm gap 0.71 and at < 10 mm 0.83). Moving in until the gripper would collide gives the
    pads more of the object.
    """
    if not grasps:
        return []
    shifts = list(shifts)
    moved = [Grasp(g.rotation, g.position + d * g.rotation[:, 2], g.width, g.quality,
                   dict(g.extras, depth_shift=float(d))) for g in grasps for d in shifts]
    bad = failing_grasps(moved, unit_grid, workspace, gripper, body)
    if table_clearance is not None:
        if table_z is None:
            raise ValueError("deepen: a table_clearance needs the table's height table_z")
        bad |= below_table(moved, table_z, table_clearance, gripper)
    bad = bad.reshape(len(grasps), -1)
    out = []
    for i in range(len(grasps)):
        ok = np.flatnonzero(~bad[i])
        if len(ok):
            out.append(moved[i * len(shifts) + int(ok[0])])
    return out


def below_table(grasps: Sequence[Grasp], table_z: float, clearance: float,
                gripper: GripperSpec | None = None) -> np.ndarray:
    """(M,) bool: which grasps put a finger check point (``geometry.keypoints``, fingers at
    the full opening they approach with) lower than ``clearance`` above the table top
    ``table_z``.

    The TSDF holds no inside band for the table, so the collision check cannot see it.
    Measured on a 40³ VGN checkpoint trained at CPU scale (Pile-Pile, 397 grasps): 78 put a fingertip below
    the table, and 74 % of those ended in an approach collision (14 % success); 0–5 mm
    above it 41 % collided, 5–10 mm 15 %.
    """
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    return _lowest_finger_z(grasps, gripper or GripperSpec()) < table_z + clearance


def _lowest_finger_z(grasps: Sequence[Grasp], gripper: GripperSpec) -> np.ndarray:
    """(M,) height of each grasp's lowest finger check point, fingers open, at the grasp."""
    pts = grasp_check_points_W(np.array([g.rotation for g in grasps]),
                               np.array([g.position for g in grasps]), gripper,
                               check_pregrasp=False)
    return pts[:, :, 2].min(axis=1)


#: How far past the table clearance ``lift_above_table`` lifts (m): far above rounding errors,
#: far below anything the simulation or a robot resolves.
LIFT_MARGIN = 1e-6


def lift_above_table(grasps: Sequence[Grasp], table_z: float, clearance: float,
                     gripper: GripperSpec | None = None, max_lift: float = 0.02,
                     min_descent: float = 0.3) -> list[Grasp]:
    """Each grasp moved back along its approach until its open fingers (``below_table``'s
    points) pass at least ``clearance`` above the table top ``table_z``; grasps that would
    need more than ``max_lift`` (m) of travel, or whose approach descends less than
    ``min_descent`` (the approach's downward component) are dropped (order kept).

    Measured on a 40³ VGN checkpoint trained at CPU scale (Pile-Pile, threshold 0.4): after non-maximum
    suppression, the table check dropped 8 of 15 grasps on average and every grasp in
    some states with six objects left; the network's position sits a few millimetres low
    over flat objects. Lifting keeps the prediction and what the checks that follow
    (closing on something, collisions) decide.
    """
    if len(grasps) == 0:
        return []
    # Lifted to LIFT_MARGIN past the clearance: a grasp lifted exactly onto it lands a
    # rounding error below as often as above, and ``below_table`` after the lift then
    # dropped about half of the lifted grasps (measured: 14 of 30 kept).
    lowest = _lowest_finger_z(grasps, gripper or GripperSpec())
    deficit = table_z + clearance + LIFT_MARGIN - lowest
    out = []
    for g, d in zip(grasps, deficit, strict=True):
        if d <= LIFT_MARGIN:  # clears the table already
            out.append(g)
            continue
        descent = -float(g.rotation[2, 2])  # approach z_G pointing down: positive
        if descent < min_descent or d / descent > max_lift:
            continue
        lift = d / descent
        out.append(Grasp(g.rotation, g.position - lift * g.rotation[:, 2], g.width, g.quality,
                         dict(g.extras, table_lift=float(lift))))
    return out

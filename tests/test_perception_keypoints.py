"""The five-keypoint gripper model and the vectorised TSDF collision check."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_perception_scenes import (
    INTRINSICS,
    TABLE_Z,
    WORKSPACE,
    box_scene,
    render_scene,
    scene_sdf,
)

from miscgrasp_drake.geometry.keypoints import (
    grasp_check_points_W,
    gripper_points_G,
    interpolate_valid,
    tsdf_body_collision_mask,
    tsdf_collision_mask,
)
from miscgrasp_drake.geometry.types import GripperSpec, Workspace
from miscgrasp_drake.perception.tsdf import fuse_views

GRIPPER = GripperSpec()


@pytest.fixture(scope="module", params=[40, 80])
def box_grid(request):
    objects = box_scene()
    depths, poses = render_scene(objects)
    ws = WORKSPACE.with_resolution(request.param)
    return objects, fuse_views(depths, INTRINSICS, poses, workspace=ws).grid(), ws


def _top_down(box, yaw_extra: float, palm_above_top: float):
    """A vertical grasp over the box centre: approach −z; closing along the box's y axis
    (yaw_extra = 0) or its x axis (π/2)."""
    X = box.X_WO
    yaw = np.arctan2(X[1, 0], X[0, 0]) + yaw_extra
    # G: z down, y along the box's y axis rotated by yaw.
    R = Rotation.from_euler("z", yaw).as_matrix() @ np.diag([-1.0, 1.0, -1.0])
    top = X[2, 3] + box.dims[2] / 2
    p = np.array([X[0, 3], X[1, 3], top + palm_above_top])
    return R, p


def test_gripper_points():
    pts = gripper_points_G(GRIPPER, finger_samples=2)
    assert pts.shape == (9, 3)
    np.testing.assert_array_equal(pts[:5], GRIPPER.keypoints_G())
    # Extra points lie on the finger segments, strictly between base and tip.
    assert np.all((pts[5:, 2] > 0) & (pts[5:, 2] < GRIPPER.finger_depth))
    np.testing.assert_allclose(np.abs(pts[5:, 1]), GRIPPER.keypoints_G()[1, 1])
    R = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    p = np.array([0.1, 0.2, 0.3])
    w = grasp_check_points_W(R[None], p[None], GRIPPER, finger_samples=0, sweep_samples=1)
    assert w.shape == (1, 15, 3)
    np.testing.assert_allclose(w[0, :5], GRIPPER.keypoints_G() @ R.T + p)
    # Pre-grasp poses are the same points shifted back along the approach axis.
    for sl, frac in ((slice(10, 15), 1.0), (slice(5, 10), 0.5)):
        shift = np.broadcast_to(-frac * GRIPPER.pregrasp_distance * R[:, 2], (5, 3))
        np.testing.assert_allclose(w[0, sl] - w[0, :5], shift, atol=1e-12)


def test_accepts_grasp_around_box_and_rejects_finger_inside(box_grid):
    objects, grid, ws = box_grid
    box = objects[0]
    # Fingers either side of the 6 cm side, tips 3 cm below the top: free.
    R_ok, p_ok = _top_down(box, 0.0, 0.01)
    # The same grasp turned 90°: fingers at ±4.65 cm along the 10 cm side, inside the box.
    R_bad, p_bad = _top_down(box, np.pi / 2, 0.01)
    # High above everything: free.
    R_free, p_free = R_ok, p_ok + [0.0, 0.0, 0.12]
    # Palm inside the box top.
    R_deep, p_deep = R_ok, p_ok - [0.0, 0.0, 0.025]
    mask = tsdf_collision_mask(np.stack([R_ok, R_bad, R_free, R_deep]),
                               np.stack([p_ok, p_bad, p_free, p_deep]), grid, ws, GRIPPER)
    assert mask.tolist() == [False, True, False, True]
    # The exact geometry agrees: the bad grasp's fingertips are inside the box.
    pts = grasp_check_points_W(R_bad[None], p_bad[None], GRIPPER, check_pregrasp=False)[0]
    assert scene_sdf(objects, pts[[3, 4]]).max() < 0
    pts = grasp_check_points_W(R_ok[None], p_ok[None], GRIPPER)[0]
    assert scene_sdf(objects, pts).min() > 0.01


def _away_from_box(box):
    """Palm 1 cm outside the box's +y face, approaching away from the box (fingers in free
    space): backing off along the approach goes into the box."""
    X = box.X_WO
    y_box = X[:3, 1]
    R = np.column_stack([np.cross(X[:3, 2], y_box), X[:3, 2], y_box])
    return R, X[:3, 3] + (box.dims[1] / 2 + 0.01) * y_box + [0, 0, 0.01]


def test_pregrasp_is_checked(box_grid):
    objects, grid, ws = box_grid
    # The grasp pose is free but the pre-grasp, 5 cm back, is inside the box.
    R, p = _away_from_box(objects[0])
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert not tsdf_collision_mask(R[None], p[None], grid, ws, check_pregrasp=False)[0]
    assert tsdf_collision_mask(R[None], p[None], grid, ws, check_pregrasp=True)[0]


def test_band_edge_is_not_occupied():
    ws = Workspace(size=0.4, resolution=10)
    grid = np.zeros((10, 10, 10), np.float32)
    grid[4] = 0.95  # a layer just inside the outer band edge; beyond it free space (0)
    grid[3] = 0.3  # an inside layer
    pts = ws.voxel_to_world(np.array([[4.5, 5, 5], [4.0, 5, 5], [3.5, 5, 5], [8.0, 5, 5]]))
    v = interpolate_valid(grid, ws, pts)
    # Half-way to free space the value stays 0.95 (plain trilinear would say 0.475: "inside").
    assert v[0] == pytest.approx(0.95)
    assert v[1] == pytest.approx(0.95)
    assert v[2] == pytest.approx(0.625)
    assert np.isnan(v[3])
    assert np.isnan(interpolate_valid(grid, ws, np.array([[1.0, 0.2, 0.2]])))[0]


def test_agrees_with_exact_geometry_and_is_fast(box_grid):
    objects, grid, ws = box_grid
    rng = np.random.default_rng(7)
    m = 20000
    c = np.asarray(objects[0].xyz)
    p = c + rng.uniform(-0.12, 0.12, (m, 3))
    p[:, 2] = np.maximum(p[:, 2], TABLE_Z + 0.005)
    R = Rotation.random(m, random_state=1).as_matrix()
    t0 = time.perf_counter()
    mask = tsdf_collision_mask(R, p, grid, ws, GRIPPER)
    dt = time.perf_counter() - t0
    assert mask.shape == (m,) and mask.dtype == bool
    # Against the exact signed distance of the same check points.
    pts = grasp_check_points_W(R, p, GRIPPER)
    sd = scene_sdf(objects, pts)
    vox = ws.voxel_size
    clear = sd.min(axis=1) > 1.5 * vox
    # Inside an object by more than a voxel and less than the truncation (where the TSDF
    # holds a value); the table counts only near its surface for the same reason.
    sd_obj = scene_sdf(objects, pts, table=False)
    hit = np.any((sd_obj < -vox) & (sd_obj > -3 * vox), axis=1)
    assert clear.sum() > 1000 and hit.sum() > 1000
    assert np.mean(~mask[clear]) > 0.98
    assert np.mean(mask[hit]) > 0.98
    assert m / dt > 20000, f"only {m / dt:.0f} checks/s"


def test_body_points_fill_the_collision_geometry():
    pts = GRIPPER.body_points_G(spacing=0.01)
    hx, hy, _ = GRIPPER.housing_size
    fingers = pts[:, 2] > 0
    # Fingers: behind the pads' inner faces, no wider than a pad, palm plane to tip.
    f = pts[fingers]
    assert np.all(np.abs(f[:, 1]) >= GRIPPER.max_opening / 2 - 1e-12)
    assert np.all(np.abs(f[:, 1]) <= GRIPPER.max_opening / 2 + GRIPPER.finger_thickness + 1e-12)
    assert np.abs(f[:, 0]).max() == pytest.approx(GRIPPER.finger_width / 2)
    assert f[:, 2].max() == pytest.approx(GRIPPER.finger_depth)
    # Housing: its whole leading face (corners included) and the layers behind it.
    h = pts[pts[:, 2] < 0]
    assert np.abs(h[:, 0]).max() == pytest.approx(hx / 2)
    assert np.abs(h[:, 1]).max() == pytest.approx(hy / 2)
    for corner in ([hx / 2, hy / 2, 0.0], [-hx / 2, -hy / 2, 0.0]):
        assert np.min(np.linalg.norm(pts - corner, axis=1)) < 1e-12
    # No two neighbours further apart than the spacing along any axis.
    for axis in range(3):
        gaps = np.diff(np.unique(np.round(h[:, axis], 9)))
        assert gaps.max() <= 0.01 + 1e-9


def test_body_check_sees_the_housing_the_keypoints_miss(box_grid):
    objects, grid, ws = box_grid
    box = objects[0]
    x_box = box.X_WO[:3, 0]
    R_ok, p_ok = _top_down(box, 0.0, 0.01)
    # Palm 1 cm below the box top, 1.8 cm beyond the box's end along its long axis: fingers
    # and palm centre are in free space, the housing's edge (2.75 cm out) is in the box top.
    R_edge, p_edge = _top_down(box, 0.0, -0.01)
    p_edge = p_edge + (box.dims[0] / 2 + 0.018) * x_box
    R = np.stack([R_ok, R_edge, R_ok])
    p = np.stack([p_ok, p_edge, p_ok + [0.0, 0.0, 0.12]])
    assert tsdf_collision_mask(R, p, grid, ws, GRIPPER).tolist() == [False, False, False]
    assert tsdf_body_collision_mask(R, p, grid, ws, GRIPPER).tolist() == [False, True, False]
    # The exact geometry agrees: the housing's body points reach into the box.
    pts = GRIPPER.body_points_G() @ R_edge.T + p_edge
    assert scene_sdf(objects, pts, table=False).min() < -0.005


def test_body_check_sweeps_the_approach(box_grid):
    objects, grid, ws = box_grid
    # With a 20 cm pre-grasp distance the pre-grasp lies beyond the box's far face: the grasp
    # and the pre-grasp are free, only the way between them passes through the box.
    R, p = _away_from_box(objects[0])
    gripper = GripperSpec(pregrasp_distance=0.20)
    assert not tsdf_collision_mask(R[None], p[None], grid, ws, gripper)[0]
    assert tsdf_body_collision_mask(R[None], p[None], grid, ws, gripper)[0]

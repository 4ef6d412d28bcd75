"""Geometric grasp checks (empty closing volume, gripper collision) on a fused box TSDF."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from test_perception_scenes import INTRINSICS, WORKSPACE, box_scene, render_scene

from miscgrasp_drake.geometry import Grasp, GripperSpec
from miscgrasp_drake.learning.grasp_checks import (
    closing_lattice,
    colliding_grasps,
    drop_failing_grasps,
    empty_grasps,
    geometric_failure_mask,
    quat_xyzw_to_matrix,
)
from miscgrasp_drake.perception.tsdf import fuse_views

# box_scene: a 0.10 × 0.06 × 0.08 m box on the table (z 0.05), yawed 0.4 rad.
(BOX,) = box_scene()
TOP = BOX.xyz[2] + BOX.dims[2] / 2
YAW = BOX.rpy[2]


@pytest.fixture(scope="module")
def grid():
    depths, poses = render_scene(box_scene())
    return fuse_views(depths, INTRINSICS, poses, backend="open3d", workspace=WORKSPACE).grid()


def top_down(xy, palm_z, yaw=YAW):
    """Approach straight down, closing across the box's 6 cm side by default."""
    R = (Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)).as_matrix()
    return Grasp(R, np.array([xy[0], xy[1], palm_z]), 0.085, 1.0)


def side(offset):
    """Approach horizontally towards the box's long face from ``offset`` m outside it."""
    n = np.array([-np.sin(YAW), np.cos(YAW), 0.0])  # outward normal of the +y face
    z = -n
    y = np.array([np.cos(YAW), np.sin(YAW), 0.0])
    R = np.column_stack([np.cross(y, z), y, z])
    p = np.array([BOX.xyz[0], BOX.xyz[1], BOX.xyz[2]]) + n * (BOX.dims[1] / 2 + offset)
    return Grasp(R, p, 0.085, 1.0)


def test_quaternion_matrix_matches_scipy():
    q = Rotation.random(20, random_state=0).as_quat()
    R = quat_xyzw_to_matrix(torch.from_numpy(q))
    np.testing.assert_allclose(R.numpy(), Rotation.from_quat(q).as_matrix(), atol=1e-6)


def test_lattice_fills_the_closing_volume_at_voxel_spacing():
    g = GripperSpec()
    lat = closing_lattice(g, 0.01)
    np.testing.assert_allclose(lat.min(0), [-g.finger_width / 0.02, -g.max_opening / 0.02, 0])
    np.testing.assert_allclose(lat.max(0), [g.finger_width / 0.02, g.max_opening / 0.02,
                                            g.finger_depth / 0.01])
    for axis in range(3):
        steps = np.diff(np.unique(lat[:, axis]))
        assert steps.max() <= 1.0 + 1e-9


def test_grasps_around_the_box_are_not_empty_and_grasps_in_air_are(grid):
    x, y = BOX.xyz[0], BOX.xyz[1]
    around = [top_down((x, y), TOP + 0.02),  # fingertips 2 cm down the sides
              top_down((x, y), TOP + 0.035),  # tips 5 mm below the top
              side(0.01)]  # palm 1 cm off the face: the pads straddle the box
    air = [top_down((x, y), TOP + 0.07),  # tips 3 cm above the top
           top_down((x + 0.13, y - 0.06), TOP + 0.02),  # beside the box, above the table
           side(0.07)]  # tips 3 cm short of the face
    assert not empty_grasps(around, grid, WORKSPACE).any()
    assert empty_grasps(air, grid, WORKSPACE).all()


def test_only_grasps_that_neither_close_on_air_nor_collide_are_kept(grid):
    x, y = BOX.xyz[0], BOX.xyz[1]
    good = [top_down((x, y), TOP + 0.02), top_down((x, y), TOP + 0.035)]
    # Closing along the 10 cm side: the 8.5 cm-open fingers come down inside the box.
    colliding = [top_down((x, y), TOP + 0.02, yaw=YAW + np.pi / 2)]
    air = [top_down((x, y), TOP + 0.07)]
    assert colliding_grasps(colliding, grid, WORKSPACE).all()
    assert not colliding_grasps(good + air, grid, WORKSPACE).any()
    kept = drop_failing_grasps(air + good[:1] + colliding + good[1:], grid, WORKSPACE)
    assert [id(g) for g in kept] == [id(g) for g in good]
    # The batched training form agrees (points in voxels, quaternions xyzw).
    grasps = good + colliding + air
    pts = torch.tensor(WORKSPACE.world_to_voxel(np.array([g.position for g in grasps])))[None]
    quats = torch.tensor(Rotation.from_matrix(np.array([g.rotation for g in grasps])).as_quat())
    lattice = torch.from_numpy(closing_lattice(GripperSpec(), WORKSPACE.voxel_size))
    fails = geometric_failure_mask(torch.from_numpy(grid)[None, None], pts.float(),
                                   quats[None].float(), lattice, WORKSPACE)
    assert fails[0].tolist() == [False, False, True, True]


def test_near_the_table_counts_as_not_empty(grid):
    # Beside the box but with the fingertips at the table top: the table is in the grid and a
    # grasp there is not "air" (it would hit the table), so it is never a free negative.
    g = top_down((BOX.xyz[0] + 0.13, BOX.xyz[1]), 0.05 + GripperSpec().finger_depth)
    assert not empty_grasps([g], grid, WORKSPACE).any()


def test_bad_grid_is_refused():
    with pytest.raises(ValueError, match="resolution"):
        empty_grasps([top_down((0.3, 0.0), 0.2)], np.zeros((20, 20, 20)), WORKSPACE)


def test_refine_yaw_turns_a_colliding_grasp_across_the_narrow_side(grid):
    from miscgrasp_drake.learning.grasp_checks import refine_yaw

    x, y = BOX.xyz[0], BOX.xyz[1]
    good = top_down((x, y), TOP + 0.02)  # already closes across the 6 cm side: kept as is
    wrong = top_down((x, y), TOP + 0.02, yaw=YAW + np.pi / 2)  # across 10 cm: collides
    air = top_down((x, y), TOP + 0.07)  # no yaw makes it close on the box: dropped
    out = refine_yaw([good, wrong, air], grid, WORKSPACE)
    assert len(out) == 2 and out[0].extras["yaw_turn"] == 0.0
    # The turned grasp keeps position, approach and quality, and closes along the short side.
    assert np.allclose(out[1].position, wrong.position) and out[1].quality == wrong.quality
    assert np.allclose(out[1].rotation[:, 2], wrong.rotation[:, 2])
    short_axis = np.array([-np.sin(YAW), np.cos(YAW), 0.0])
    assert abs(out[1].rotation[:, 1] @ short_axis) > np.cos(np.pi / 8) - 1e-9
    assert not colliding_grasps(out, grid, WORKSPACE).any()


def test_narrowest_yaw_closes_across_the_short_side(grid):
    from miscgrasp_drake.learning.grasp_checks import closing_extents, refine_yaw

    x, y = BOX.xyz[0], BOX.xyz[1]
    across = top_down((x, y), TOP + 0.02)
    oblique = top_down((x, y), TOP + 0.02, yaw=YAW + np.pi / 8)  # 6.5 cm across: passes
    ext = closing_extents([across, oblique], grid, WORKSPACE)
    assert 0.05 <= ext[0] <= 0.075 and ext[1] > ext[0]
    nearest = refine_yaw([oblique], grid, WORKSPACE)
    assert nearest[0].extras["yaw_turn"] == 0.0  # already passes: kept
    narrow = refine_yaw([oblique], grid, WORKSPACE, select="narrowest")
    short_axis = np.array([-np.sin(YAW), np.cos(YAW), 0.0])
    assert abs(narrow[0].rotation[:, 1] @ short_axis) > np.cos(np.pi / 16)
    with pytest.raises(ValueError, match="select"):
        refine_yaw([oblique], grid, WORKSPACE, select="widest")


def test_deepen_moves_a_fingertip_grasp_in_along_its_approach(grid):
    from miscgrasp_drake.learning.grasp_checks import deepen

    x, y = BOX.xyz[0], BOX.xyz[1]
    fingertips = top_down((x, y), TOP + GripperSpec().finger_depth - 0.005)  # pads 5 mm in
    air = top_down((x, y), TOP + 0.10)
    out = deepen([fingertips, air], grid, WORKSPACE)
    assert len(out) == 1 and out[0].extras["depth_shift"] > 0.0
    # moved along the approach (down), still passing the checks
    assert out[0].position[2] < fingertips.position[2]
    assert np.allclose(out[0].position[:2], fingertips.position[:2])
    assert not colliding_grasps(out, grid, WORKSPACE).any()
    assert not empty_grasps(out, grid, WORKSPACE).any()


def test_deepen_stops_short_of_the_table_and_keeps_every_grasp_that_passes():
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.learning.grasp_checks import below_table, deepen, failing_grasps

    # A 4 × 4 × 2 cm block on the table (unit grid: observed free space 1, inside 0.25).
    ws = Workspace(resolution=40)
    unit = np.ones((40, 40, 40), dtype=np.float32)
    unit[18:22, 18:22, 0:2] = 0.25
    d = GripperSpec().finger_depth
    # Top-down across it, the pads' tips 4 mm below its top (16 mm above the table): 1.5 cm
    # deeper would put them 1 mm above the table, 1 cm deeper leaves them 6 mm above it.
    shallow = top_down((0.2, 0.2), 0.02 + d - 0.004, yaw=0.0)
    assert not failing_grasps([shallow], unit, ws).any()
    free = deepen([shallow], unit, ws)
    assert free[0].extras["depth_shift"] == pytest.approx(0.02)
    kept = deepen([shallow], unit, ws, table_z=0.0, table_clearance=0.005)
    assert kept[0].extras["depth_shift"] == pytest.approx(0.01)
    assert not below_table(kept, 0.0, 0.005).any()
    # already at the table: no shift clears it, and the grasp that passed is kept as it was
    at_table = top_down((0.2, 0.2), d + 0.006, yaw=0.0)
    same = deepen([at_table], unit, ws, table_z=0.0, table_clearance=0.005)
    assert len(same) == 1 and same[0].extras["depth_shift"] == 0.0
    with pytest.raises(ValueError, match="table_z"):
        deepen([shallow], unit, ws, table_clearance=0.005)


def test_checked_detection_with_deepen_keeps_the_same_grasps_only_deeper():
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.learning.inference import detect_gripper_grasps

    ws = Workspace(resolution=40)
    unit = np.ones((40, 40, 40), dtype=np.float32)
    unit[18:22, 18:22, 0:3] = 0.25  # a 4 × 4 × 3 cm block
    quality = np.zeros((40, 40, 40))
    quality[19:21, 19:21, 5:7] = 0.9  # palms 2.5–3.5 cm above its top: fingertips only
    # (σ = 1 smoothing leaves a plateau of ≈ 0.24, eight voxels that all pass NMS)
    rotation = np.zeros((40, 40, 40, 4))
    rotation[..., 0] = 1.0  # approach straight down (180° about x)
    width = np.full((40, 40, 40), 0.06)

    def detect(**kw):
        return detect_gripper_grasps(quality, rotation, width, unit, ws, threshold=0.2,
                                     truncation_voxels=4,
                                     options=DetectionOptions.checked(turns=1, **kw))

    plain, deeper = detect(), detect(deepen=True)
    assert len(plain) == len(deeper) >= 1
    for a, b in zip(plain, deeper, strict=True):
        assert b.extras["depth_shift"] > 0.0
        np.testing.assert_allclose(b.position, a.position + [0, 0, -b.extras["depth_shift"]])


def test_fingers_below_the_table_are_found_with_the_fingers_open():
    from miscgrasp_drake.learning.grasp_checks import below_table

    d = GripperSpec().finger_depth
    level = top_down((0.2, 0.2), d + 0.01)  # tips 1 cm above the table
    low = top_down((0.2, 0.2), d + 0.002)
    # a 30° turn about the grasp's x axis lowers one open finger by ~(opening/2)·sin 30°
    tilt = Grasp(level.rotation @ Rotation.from_euler("x", np.pi / 6).as_matrix(),
                 level.position, 0.085, 1.0)
    m = below_table([level, low, tilt], 0.0, 0.005)
    assert m.tolist() == [False, True, True]
    assert not below_table([low], 0.0, 0.0).any()


def test_low_grasps_are_lifted_along_their_approach_until_they_clear_the_table():
    from miscgrasp_drake.learning.grasp_checks import below_table, lift_above_table

    d = GripperSpec().finger_depth
    level = top_down((0.2, 0.2), d + 0.01)
    low = top_down((0.2, 0.2), d - 0.004)  # tips 4 mm into the table
    too_low = top_down((0.2, 0.2), d - 0.03)  # would need 3.5 cm
    # Approaching 60° from vertical: the lift runs along the approach, 2× the height.
    tilted = Grasp(low.rotation @ Rotation.from_euler("x", np.pi / 3).as_matrix(),
                   low.position + [0.0, 0.0, 0.02], 0.085, 1.0)  # needs 1.85 cm
    out = lift_above_table([level, low, too_low, tilted], 0.0, 0.005)
    assert out[0] is level and len(out) == 3
    np.testing.assert_allclose(out[1].position, low.position + [0.0, 0.0, 0.009], atol=2e-6)
    assert out[1].extras["table_lift"] == pytest.approx(0.009, abs=2e-6)
    np.testing.assert_allclose(out[1].rotation, low.rotation)
    lift = out[2].position - tilted.position
    np.testing.assert_allclose(lift / np.linalg.norm(lift), -tilted.rotation[:, 2], atol=1e-9)
    assert not below_table(out, 0.0, 0.005).any()
    # Every lifted grasp clears the very check that follows it in detection (lifted exactly
    # onto the clearance, rounding dropped about half of them).
    for table_z in (0.0, 0.013):
        many = [top_down((0.2, 0.2), table_z + z, yaw)
                for z in np.linspace(d - 0.012, d + 0.005, 41) for yaw in (0.0, 0.3, 1.1)]
        lifted = lift_above_table(many, table_z, 0.005)
        assert len(lifted) == len(many) and not below_table(lifted, table_z, 0.005).any()
    # Horizontal approaches cannot rise by backing off: dropped.
    assert lift_above_table([side(0.0)], BOX.xyz[2] + 0.1, 0.0) == []



def test_body_check_keeps_clear_grasps_and_drops_colliding_ones(grid):
    x, y = BOX.xyz[0], BOX.xyz[1]
    good = [top_down((x, y), TOP + 0.02), top_down((x, y), TOP + 0.035)]
    colliding = top_down((x, y), TOP + 0.02, yaw=YAW + np.pi / 2)
    # Straddling the box's 6 cm side from above, the whole swept gripper stays clear.
    kept = drop_failing_grasps([good[0], colliding, good[1]], grid, WORKSPACE, body=True)
    assert kept == good
    assert colliding_grasps([colliding], grid, WORKSPACE, body=True).all()


@pytest.mark.parametrize("keep", [1, 3])
def test_checking_best_first_in_chunks_keeps_what_checking_all_keeps(grid, keep):
    # Random qualities over the box scene, top-down orientations of random yaw: most
    # candidates fail a check, so the survivors lie deep in the ranked list.
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.learning.inference import detect_gripper_grasps

    rng = np.random.default_rng(0)
    n = grid.shape[0]
    quality = rng.uniform(0.0, 1.0, (n, n, n))
    yaw = rng.uniform(0.0, np.pi, n ** 3)
    quats = (Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", np.pi)).as_quat()
    rotation = quats.reshape(n, n, n, 4)
    width = np.full((n, n, n), 0.08)
    options = DetectionOptions.checked(turns=1)
    args = (quality, rotation, width, grid, WORKSPACE)
    every = detect_gripper_grasps(*args, threshold=0.05, truncation_voxels=4, options=options)
    first = detect_gripper_grasps(*args, threshold=0.05, truncation_voxels=4,
                                  options=options.replace(max_grasps=keep))
    candidates = detect_gripper_grasps(*args, threshold=0.05, truncation_voxels=4)
    # Few pass, from many candidates: the first chunk alone would not hold them.
    assert len(candidates) > 10 * len(every) and len(every) >= keep
    assert len(first) == keep
    for a, b in zip(first, every[:keep], strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.rotation, b.rotation)
        assert a.quality == b.quality


def test_the_detection_funnel_accounts_for_every_candidate(grid):
    """What a no-grasp state was shown: every proposed grasp is checked when too few pass,
    and each one is kept or rejected by exactly one check."""
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.learning.inference import detect_gripper_grasps

    rng = np.random.default_rng(1)
    n = grid.shape[0]
    quality = rng.uniform(0.0, 1.0, (n, n, n))
    yaw = rng.uniform(0.0, np.pi, n ** 3)
    quats = (Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", np.pi)).as_quat()
    args = (quality, quats.reshape(n, n, n, 4), np.full((n, n, n), 0.08), grid, WORKSPACE)
    funnel: dict = {}
    kept = detect_gripper_grasps(*args, threshold=0.05, truncation_voxels=4,
                                 options=DetectionOptions.checked(turns=1), funnel=funnel)
    assert funnel["kept"] == len(kept) and funnel["checked"] == funnel["proposed"] > len(kept)
    assert funnel["checked"] == (funnel["kept"] + funnel["rejected_table"]
                                 + funnel["rejected_gripper"] + funnel["rejected_table_after"])
    assert funnel["rejected_gripper"] > 0 and 0.05 <= funnel["best_quality"] <= 1.0
    # A horizontal approach closing vertically low at the box: its lower finger passes under
    # the clearance and the lift cannot raise it (the approach does not descend): the table
    # check's rejection.
    band = np.argwhere((grid > 0.5) & (grid < 0.95))
    x, y, z = band[np.argmin(band[:, 2])]
    block = np.zeros_like(quality)
    block[max(x - 1, 0):x + 2, max(y - 1, 0):y + 2, max(z - 1, 0):z + 2] = 1.0
    sideways = np.broadcast_to(Rotation.from_euler("x", np.pi / 2).as_quat(), (n, n, n, 4))
    funnel = {}
    assert detect_gripper_grasps(block, sideways, np.full((n, n, n), 0.08), grid, WORKSPACE,
                                 threshold=0.5, truncation_voxels=4, funnel=funnel,
                                 options=DetectionOptions.checked(turns=1, table_clearance=0.1)
                                 ) == []
    assert funnel["proposed"] == funnel["checked"] == funnel["rejected_table"] == 1
    # Above every quality nothing is proposed; the best quality is still reported.
    none: dict = {}
    assert detect_gripper_grasps(*args, threshold=0.999999, truncation_voxels=4,
                                 options=DetectionOptions.checked(turns=1), funnel=none) == []
    assert none["proposed"] == none["kept"] == 0 and none["best_quality"] > 0.5

"""TSDF fusion: surface accuracy on rendered scenes, backend agreement, state and bad input."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from test_perception_scenes import (
    INTRINSICS,
    TABLE_Z,
    WORKSPACE,
    Primitive,
    box_scene,
    pile_scene,
    render_scene,
    scene_sdf,
    sphere_scene,
)

from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.perception.tsdf import (
    BAND,
    TsdfState,
    compare_states,
    fuse_views,
    make_tsdf_fuser,
    vgn_grid,
)

logger = logging.getLogger(__name__)
BACKENDS = ["open3d", "torch"]


def _fuse(scene, backend, resolution):
    depths, poses = render_scene(scene)
    return fuse_views(depths, INTRINSICS, poses, backend=backend,
                      workspace=WORKSPACE.with_resolution(resolution))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("resolution", [40, 80])
@pytest.mark.parametrize("scene", [sphere_scene, box_scene], ids=["sphere", "box"])
def test_zero_crossing_on_true_surface(scene, resolution, backend):
    objects = scene()
    fuser = _fuse(objects, backend, resolution)
    ws = fuser.workspace
    pts, nrm = fuser.point_cloud()
    assert len(pts) == len(nrm) > 100
    err = np.abs(scene_sdf(objects, pts)) / ws.voxel_size
    # The zero crossing is within one voxel of the true surface. Projective fusion (Open3D's
    # as well as ours) averages in views that see a voxel just behind an edge as "inside", so
    # next to the box's edges a few crossings sit up to ~1.2 voxels out (0.4 % of points at
    # 40³): 99 % within one voxel, all within 1.5.
    assert np.percentile(err, 99) < 1.0, f"99th percentile {np.percentile(err, 99):.2f} voxels"
    assert err.max() < 1.5, f"max error {err.max():.2f} voxels"
    # The object itself is reconstructed, not just the table.
    on_obj = np.abs(scene_sdf(objects, pts, table=False)) < ws.voxel_size
    assert on_obj.sum() > 50
    # Normals point out of the object (into free space).
    h = 1e-3
    grad = np.stack([(scene_sdf(objects, pts + h * e) - scene_sdf(objects, pts - h * e))
                     for e in np.eye(3)], axis=1)
    grad /= np.linalg.norm(grad, axis=1, keepdims=True)
    assert np.median(np.sum(grad * nrm, axis=1)) > 0.9
    # The grid's sign agrees with the true signed distance away from the surface.
    grid = fuser.grid()
    centres = ws.voxel_to_world(np.argwhere(grid > 0).astype(float))
    sd = scene_sdf(objects, centres)
    g = grid[grid > 0]
    far = np.abs(sd) > ws.voxel_size
    assert np.mean((g[far] > 0.5) == (sd[far] > 0)) > 0.99
    logger.info("%s %d³ %s: %d points, max err %.2f vox", scene.__name__, resolution, backend,
                len(pts), err.max())


@pytest.mark.parametrize("resolution", [40, 80])
def test_backends_agree_on_pile(resolution):
    objects = pile_scene()
    a = _fuse(objects, "open3d", resolution)
    b = _fuse(objects, "torch", resolution)
    cmp = compare_states(a.state(), b.state())
    logger.info("pile %d³ open3d vs torch: %s", resolution, cmp)
    print(f"pile {resolution}³ open3d vs torch: {cmp}")
    assert cmp["n_both"] > 1000
    assert cmp["same_sign"] >= 0.99
    assert cmp["mean_abs_diff"] < 0.01
    # The observed-band masks agree too, and so do the point clouds' sizes.
    sa, sb = a.state(), b.state()
    assert np.mean(sa.in_band == sb.in_band) > 0.99
    na, nb = len(a.point_cloud()[0]), len(b.point_cloud()[0])
    assert abs(na - nb) <= 0.02 * na


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_object_lower_than_two_voxels_has_surface_points_on_the_floor_layer(backend):
    # The station's volume starts at the table top. A 12 mm plate's top lies between voxel
    # layers 0 and 1 at 40³, where Open3D's extraction starts no crossing: without the floor
    # points the executive saw an empty table beside a flat ring.
    c = WORKSPACE.center
    plate = (Primitive("box", (0.08, 0.06, 0.012), (c[0], c[1], TABLE_Z + 0.006)),)
    depths, poses = render_scene(plate)
    ws = Workspace(origin=(WORKSPACE.origin[0], WORKSPACE.origin[1], TABLE_Z), size=0.4,
                   resolution=40)
    fuser = fuse_views(depths, INTRINSICS, poses, backend=backend, workspace=ws)
    pts, _ = fuser.point_cloud()
    assert not np.any(pts[:, 2] > TABLE_Z + 0.007)  # Open3D's cloud: the plate is missing
    floor, normals = fuser.floor_points()
    assert len(floor) >= 0.8 * (0.08 * 0.06) / ws.voxel_size**2  # 48 voxel columns
    assert np.all(np.abs(floor[:, 2] - (TABLE_Z + 0.012)) < 0.5 * ws.voxel_size)
    assert np.all(np.abs(floor[:, :2] - c[:2]) < np.array([0.04, 0.03]) + ws.voxel_size)
    assert np.all(normals[:, 2] == 1.0)
    both, _ = fuser.point_cloud_with_floor()
    assert len(both) == len(pts) + len(floor)


def test_grid_convention_and_state_roundtrip():
    fuser = _fuse(sphere_scene(), "open3d", 40)
    s = fuser.state()
    grid = fuser.grid()
    assert grid.dtype == np.float32 and grid.shape == (40, 40, 40)
    assert grid.min() >= 0.0 and grid.max() <= 1.0
    band = s.in_band
    np.testing.assert_allclose(grid[band], (s.tsdf[band] + 1) / 2, rtol=1e-6)
    assert np.all(grid[~band] == 0)
    assert np.all(np.abs(s.tsdf[band]) < BAND)
    # Volumes move between backends through their raw state.
    for backend in BACKENDS:
        other = make_tsdf_fuser(backend, WORKSPACE)
        other.set_state(s)
        np.testing.assert_array_equal(other.grid(), grid)
        other.reset()
        assert not other.grid().any() and other.n_integrated == 0
    np.testing.assert_array_equal(vgn_grid(TsdfState.empty(40)), np.zeros((40,) * 3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_invalid_depth_values_are_ignored(backend):
    depths, poses = render_scene(sphere_scene())
    clean = make_tsdf_fuser(backend, WORKSPACE)
    dirty = make_tsdf_fuser(backend, WORKSPACE)
    rng = np.random.default_rng(0)
    d = depths[0].copy()
    clean_d = d.copy()
    bad = rng.random(d.shape) < 0.05
    # NaN, +inf, 0, negative, too close and too far readings all count as missing.
    d[bad] = rng.choice([np.nan, np.inf, -np.inf, 0.0, -1.0, 0.05, 50.0], size=bad.sum())
    clean_d[bad] = 0.0
    clean.integrate(clean_d, INTRINSICS, poses[0])
    dirty.integrate(d, INTRINSICS, poses[0])
    assert np.all(np.isfinite(dirty.state().tsdf))
    np.testing.assert_array_equal(dirty.grid(), clean.grid())
    # An image with no valid reading changes nothing.
    empty = make_tsdf_fuser(backend, WORKSPACE)
    empty.integrate(np.full(d.shape, np.nan, np.float32), INTRINSICS, poses[0])
    assert not empty.state().weight.any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_inputs_raise(backend):
    fuser = make_tsdf_fuser(backend, WORKSPACE)
    X = np.eye(4)
    X[:3, 3] = [0.3, 0.0, 0.8]
    good = np.ones((INTRINSICS.height, INTRINSICS.width), np.float32)
    with pytest.raises(ValueError, match="does not match the intrinsics"):
        fuser.integrate(good[:, :-1], INTRINSICS, X)
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        fuser.integrate(good[None, None], INTRINSICS, X)
    skew = X.copy()
    skew[0, 1] = 0.2
    with pytest.raises(ValueError, match="not orthonormal"):
        fuser.integrate(good, INTRINSICS, skew)
    mirror = X.copy()
    mirror[:3, 0] *= -1
    with pytest.raises(ValueError, match="det"):
        fuser.integrate(good, INTRINSICS, mirror)
    scaled = X.copy()
    scaled[:3, :3] *= 2
    with pytest.raises(ValueError, match="not orthonormal"):
        fuser.integrate(good, INTRINSICS, scaled)
    with pytest.raises(ValueError, match="4×4"):
        fuser.integrate(good, INTRINSICS, X[:3])
    nan = X.copy()
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        fuser.integrate(good, INTRINSICS, nan)
    with pytest.raises(ValueError, match="resolution"):
        fuser.set_state(TsdfState.empty(20))
    assert fuser.n_integrated == 0


def test_factory_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown TSDF backend"):
        make_tsdf_fuser("pcl", WORKSPACE)
    with pytest.raises(ValueError, match="CPU only"):
        make_tsdf_fuser("open3d", WORKSPACE, device="cuda")
    with pytest.raises(ValueError, match="truncation"):
        make_tsdf_fuser("torch", WORKSPACE, truncation_voxels=0)


def test_accepts_drake_rigid_transform_and_image():
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import ImageDepth32F

    depths, poses = render_scene(sphere_scene())
    ref = make_tsdf_fuser("torch", WORKSPACE, device="cpu")
    ref.integrate(depths[0], INTRINSICS, poses[0])
    img = ImageDepth32F(INTRINSICS.width, INTRINSICS.height)
    img.mutable_data[:, :, 0] = depths[0]
    f = make_tsdf_fuser("torch", WORKSPACE, device="cpu")
    f.integrate(img, INTRINSICS, RigidTransform(poses[0]))
    np.testing.assert_array_equal(f.grid(), ref.grid())


@pytest.mark.parametrize("backend", BACKENDS)
def test_fuse_views_is_integrate_in_order_with_one_or_per_view_intrinsics(backend):
    """``fuse_views`` (the package's one render-and-fuse) is ``integrate`` view by view."""
    depths, poses = render_scene(sphere_scene(), n_views=3)
    ref = make_tsdf_fuser(backend, WORKSPACE, device="cpu")
    for depth, X in zip(depths, poses, strict=True):
        ref.integrate(depth, INTRINSICS, X)
    for K in (INTRINSICS, [INTRINSICS] * 3, iter([INTRINSICS] * 3)):
        fused = fuse_views(iter(depths), K, poses, backend=backend, workspace=WORKSPACE,
                           device="cpu")
        assert fused.n_integrated == 3
        np.testing.assert_array_equal(fused.grid(), ref.grid())
    with pytest.raises(ValueError, match="2 intrinsics for 3 depth images"):
        fuse_views(depths, [INTRINSICS] * 2, poses, backend=backend, workspace=WORKSPACE,
                   device="cpu")
    with pytest.raises(ValueError):
        fuse_views(depths, INTRINSICS, poses[:2], backend=backend, workspace=WORKSPACE,
                   device="cpu")

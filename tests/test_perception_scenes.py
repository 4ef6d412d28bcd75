"""Rendered test scenes for the perception tests (Drake RgbdSensor + RenderEngineVtk), and
checks of the camera rigs and the renderer itself.

Other ``test_perception_*`` files import ``render_scene`` and the scene builders from here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    ClippingRange,
    Cylinder,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import RgbdSensor

from miscgrasp_drake.geometry.types import Workspace
from miscgrasp_drake.perception.rigs import (
    CameraIntrinsics,
    EvalRig,
    RandomRig,
    fraction_in_view,
    workspace_corners,
)
from miscgrasp_drake.systems.tsdf_fusion import camera_info_from_intrinsics

WORKSPACE = Workspace(origin=(0.1, -0.2, 0.0), size=0.4, resolution=40)
TABLE_Z = 0.05  # table top (world z), inside the workspace as in VGN
INTRINSICS = CameraIntrinsics.d435()


@dataclass(frozen=True)
class Primitive:
    """A shape for the test scenes: kind 'sphere' (a=r), 'box' (a,b,c full sizes) or
    'cylinder' (a=r, b=length along local z), with pose (rpy, xyz) in the world."""

    kind: str
    dims: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def X_WO(self) -> np.ndarray:
        return RigidTransform(RollPitchYaw(*self.rpy), self.xyz).GetAsMatrix4()

    def shape(self):
        if self.kind == "sphere":
            return Sphere(self.dims[0])
        if self.kind == "box":
            return Box(*self.dims)
        return Cylinder(self.dims[0], self.dims[1])

    def sdf(self, p_W: np.ndarray) -> np.ndarray:
        X = self.X_WO
        q = (np.asarray(p_W) - X[:3, 3]) @ X[:3, :3]  # into the object frame
        if self.kind == "sphere":
            return np.linalg.norm(q, axis=-1) - self.dims[0]
        if self.kind == "box":
            d = np.abs(q) - np.asarray(self.dims) / 2
        else:
            d = np.stack([np.linalg.norm(q[..., :2], axis=-1) - self.dims[0],
                          np.abs(q[..., 2]) - self.dims[1] / 2], axis=-1)
        return np.linalg.norm(np.maximum(d, 0), axis=-1) + np.minimum(d.max(axis=-1), 0)


def scene_sdf(objects: tuple[Primitive, ...], p_W: np.ndarray, table: bool = True) -> np.ndarray:
    """The exact signed distance of the union of the objects (and the table half-space)."""
    d = np.full(np.shape(p_W)[:-1], np.inf)
    for o in objects:
        d = np.minimum(d, o.sdf(p_W))
    if table:
        d = np.minimum(d, np.asarray(p_W)[..., 2] - TABLE_Z)
    return d


def sphere_scene() -> tuple[Primitive, ...]:
    c = WORKSPACE.center
    return (Primitive("sphere", (0.06,), (c[0], c[1], TABLE_Z + 0.06)),)


def box_scene() -> tuple[Primitive, ...]:
    c = WORKSPACE.center
    return (Primitive("box", (0.10, 0.06, 0.08), (c[0], c[1], TABLE_Z + 0.04),
                      (0.0, 0.0, 0.4)),)


def pile_scene() -> tuple[Primitive, ...]:
    c = WORKSPACE.center
    return (
        Primitive("box", (0.07, 0.05, 0.04), (c[0] - 0.06, c[1] - 0.03, TABLE_Z + 0.02),
                  (0.0, 0.0, 0.7)),
        Primitive("cylinder", (0.03, 0.10), (c[0] + 0.05, c[1] + 0.04, TABLE_Z + 0.05)),
        Primitive("box", (0.05, 0.05, 0.05), (c[0] + 0.07, c[1] - 0.07, TABLE_Z + 0.025),
                  (0.0, 0.0, 0.3)),
        Primitive("cylinder", (0.025, 0.12), (c[0] - 0.04, c[1] + 0.08, TABLE_Z + 0.025),
                  (math.pi / 2, 0.0, 0.5)),
        Primitive("box", (0.04, 0.04, 0.04), (c[0] - 0.06, c[1] - 0.03, TABLE_Z + 0.06),
                  (0.3, 0.2, 0.1)),
    )


def build_render_diagram(objects, poses, intrinsics: CameraIntrinsics = INTRINSICS,
                         table: bool = True):
    """A MultibodyPlant/SceneGraph with the objects as world-fixed visuals and one
    RgbdSensor per pose. Returns (diagram, sensors)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    world = plant.world_body()
    if table:
        plant.RegisterVisualGeometry(world, RigidTransform([0.3, 0.0, TABLE_Z - 0.05]),
                                     Box(2.0, 2.0, 0.1), "table", [0.6, 0.5, 0.4, 1.0])
    for n, o in enumerate(objects):
        plant.RegisterVisualGeometry(world, RigidTransform(o.X_WO), o.shape(), f"obj{n}",
                                     [0.2, 0.4, 0.8, 1.0])
    plant.Finalize()
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = camera_info_from_intrinsics(intrinsics)
    camera = DepthRenderCamera(
        RenderCameraCore("vtk", info, ClippingRange(0.01, 20.0), RigidTransform()),
        DepthRange(intrinsics.depth_min, intrinsics.depth_max))
    sensors = []
    for i, X in enumerate(poses):
        s = builder.AddSystem(RgbdSensor(scene_graph.world_frame_id(),
                                         RigidTransform(np.asarray(X)), camera))
        s.set_name(f"camera{i}")
        builder.Connect(scene_graph.get_query_output_port(), s.query_object_input_port())
        sensors.append(s)
    return builder, sensors


@functools.lru_cache(maxsize=16)
def render_scene(objects: tuple[Primitive, ...], n_views: int = 6, table: bool = True):
    """Rendered depth images (float32, m, inf where nothing) and poses X_WC from the eval rig."""
    poses = EvalRig(n_views=n_views).poses(WORKSPACE)
    builder, sensors = build_render_diagram(objects, poses, table=table)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    depths = []
    for s in sensors:
        img = s.GetOutputPort("depth_image_32f").Eval(s.GetMyContextFromRoot(context))
        depths.append(np.array(img.data[:, :, 0], dtype=np.float32))
    return tuple(depths), tuple(poses)


# ---- tests of the rigs and the renderer ------------------------------------------------------


def test_eval_rig_geometry():
    poses = EvalRig().poses(WORKSPACE)
    assert len(poses) == 6
    target = WORKSPACE.center
    for X in poses:
        R = X[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        to_target = target - X[:3, 3]
        assert np.linalg.norm(to_target) == pytest.approx(2.0 * WORKSPACE.size)
        # z forward at the target, image y pointing down (negative world z component).
        np.testing.assert_allclose(R[:, 2], to_target / np.linalg.norm(to_target), atol=1e-12)
        assert R[2, 1] < 0 and abs(R[2, 0]) < 1e-12
        polar = math.acos(-R[2, 2])
        assert polar == pytest.approx(math.pi / 4)
        # The whole 0.4 m cube is in view of the D435-like camera.
        assert fraction_in_view(workspace_corners(WORKSPACE), INTRINSICS, X) == 1.0
    az = [math.atan2(X[1, 3] - target[1], X[0, 3] - target[0]) for X in poses]
    np.testing.assert_allclose(np.diff(np.unwrap(az)), 2 * math.pi / 6, atol=1e-12)


def test_an_eval_rigs_radius_in_metres_replaces_the_factor():
    near = EvalRig(radius=0.6).poses(WORKSPACE)
    for X, X_factor in zip(near, EvalRig().poses(WORKSPACE), strict=True):
        assert np.linalg.norm(WORKSPACE.center - X[:3, 3]) == pytest.approx(0.6)
        np.testing.assert_allclose(X[:3, :3], X_factor[:3, :3], atol=1e-12)  # same directions
    with pytest.raises(ValueError, match="radius must be > 0 m"):
        EvalRig(radius=0.0).poses(WORKSPACE)


def test_random_rig_is_seeded_and_in_range():
    rig = RandomRig()
    a = rig.poses(WORKSPACE, np.random.default_rng(3))
    b = rig.poses(WORKSPACE, np.random.default_rng(3))
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    counts = set()
    for seed in range(40):
        poses = rig.poses(WORKSPACE, np.random.default_rng(seed))
        counts.add(len(poses))
        for X in poses:
            off = X[:3, 3] - WORKSPACE.center
            r = np.linalg.norm(off)
            assert 1.6 * 0.4 - 1e-9 <= r <= 2.4 * 0.4 + 1e-9
            assert 0.0 <= math.acos(off[2] / r) <= math.pi / 4 + 1e-9
            np.testing.assert_allclose(X[:3, 2], -off / r, atol=1e-12)
    assert counts <= set(range(1, 7)) and len(counts) >= 4


def test_rendered_depth_matches_geometry():
    objects = sphere_scene()
    depths, poses = render_scene(objects)
    K = INTRINSICS
    v, u = np.mgrid[0:K.height:7, 0:K.width:7]
    for d, X in zip(depths, poses, strict=True):
        z = d[v, u]
        hit = np.isfinite(z)
        assert hit.mean() > 0.5  # the table fills most of the image
        rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)], -1)
        p_W = (rays[hit] * z[hit, None]) @ X[:3, :3].T + X[:3, 3]
        err = np.abs(scene_sdf(objects, p_W))
        # Unprojected depth lies on the true surface (up to silhouette pixels), which also
        # checks the half-pixel convention of camera_info_from_intrinsics.
        assert np.percentile(err, 95) < 1e-5

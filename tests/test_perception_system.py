"""The TsdfFusion Drake system: ports, commands, state in the Context, outputs."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F
from test_perception_scenes import (
    INTRINSICS,
    WORKSPACE,
    build_render_diagram,
    render_scene,
    sphere_scene,
)

from miscgrasp_drake.perception.tsdf import fuse_views
from miscgrasp_drake.systems.tsdf_fusion import (
    INTEGRATE,
    RESET,
    TsdfFusion,
    camera_info_from_intrinsics,
    intrinsics_from_camera_info,
)

N_VIEWS = 3


@pytest.fixture(scope="module")
def station():
    objects = sphere_scene()
    _, poses = render_scene(objects, n_views=N_VIEWS)
    builder, sensors = build_render_diagram(objects, poses)
    fusion = TsdfFusion.AddToBuilder(builder, sensors, workspace=WORKSPACE, backend="torch",
                                     device="cpu")
    builder.ExportInput(fusion.GetInputPort("command"), "command")
    builder.ExportOutput(fusion.GetOutputPort("tsdf"), "tsdf")
    builder.ExportOutput(fusion.GetOutputPort("point_cloud"), "point_cloud")
    return builder.Build(), fusion, objects


def test_ports(station):
    _, fusion, _ = station
    names = [fusion.get_input_port(i).get_name() for i in range(fusion.num_input_ports())]
    assert names == ["depth_image_0", "X_WC_0", "camera_info_0", "depth_image_1", "X_WC_1",
                     "camera_info_1", "depth_image_2", "X_WC_2", "camera_info_2", "command"]
    assert [fusion.get_output_port(i).get_name()
            for i in range(fusion.num_output_ports())] == ["tsdf", "point_cloud"]
    assert "pydrake_system" in TsdfFusion.__doc__


def test_camera_info_conversion_round_trips():
    info = camera_info_from_intrinsics(INTRINSICS)
    assert info.center_x() == INTRINSICS.cx + 0.5
    assert intrinsics_from_camera_info(info) == INTRINSICS


def test_commands_integrate_once_and_reset(station):
    diagram, fusion, _ = station
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    fctx = fusion.GetMyContextFromRoot(ctx)
    cmd = diagram.GetInputPort("command")
    cmd.FixValue(ctx, [INTEGRATE])
    sim.AdvanceTo(0.12)  # three periodic updates while the command is held
    assert fusion.fusion_state(fctx).n_integrated == N_VIEWS
    grid = diagram.GetOutputPort("tsdf").Eval(ctx)
    # The same as fusing the rendered views directly.
    depths, poses = render_scene(sphere_scene(), n_views=N_VIEWS)
    ref = fuse_views(depths, INTRINSICS, poses, backend="torch", workspace=WORKSPACE)
    np.testing.assert_allclose(grid, ref.grid(), atol=1e-6)
    pc = diagram.GetOutputPort("point_cloud").Eval(ctx)
    assert pc.has_normals() and pc.size() == len(ref.point_cloud()[0]) > 100
    # Integrate again only after going through idle.
    cmd.FixValue(ctx, [0])
    sim.AdvanceTo(0.16)
    cmd.FixValue(ctx, [INTEGRATE])
    sim.AdvanceTo(0.21)
    assert fusion.fusion_state(fctx).n_integrated == 2 * N_VIEWS
    cmd.FixValue(ctx, [RESET])
    sim.AdvanceTo(0.26)
    assert fusion.fusion_state(fctx).n_integrated == 0
    assert not diagram.GetOutputPort("tsdf").Eval(ctx).any()
    assert diagram.GetOutputPort("point_cloud").Eval(ctx).size() == 0


def test_contexts_are_independent(station):
    diagram, fusion, _ = station
    a = diagram.CreateDefaultContext()
    b = diagram.CreateDefaultContext()
    fusion.integrate_views(fusion.GetMyMutableContextFromRoot(a))
    assert diagram.GetOutputPort("tsdf").Eval(a).any()
    assert not diagram.GetOutputPort("tsdf").Eval(b).any()
    c = a.Clone()
    fusion.reset_volume(fusion.GetMyMutableContextFromRoot(a))
    assert not diagram.GetOutputPort("tsdf").Eval(a).any()
    assert diagram.GetOutputPort("tsdf").Eval(c).any()


def _standalone_inputs(system, context, depth, X):
    img = ImageDepth32F(depth.shape[1], depth.shape[0])
    img.mutable_data[:, :, 0] = depth
    system.GetInputPort("depth_image_0").FixValue(context, AbstractValue.Make(img))
    system.GetInputPort("X_WC_0").FixValue(context, AbstractValue.Make(RigidTransform(X)))


def test_standalone_and_bad_input():
    depths, poses = render_scene(sphere_scene())
    # No camera info anywhere: a clear error.
    dut = TsdfFusion(num_cameras=1, workspace=WORKSPACE, backend="open3d")
    ctx = dut.CreateDefaultContext()
    _standalone_inputs(dut, ctx, depths[0], poses[0])
    with pytest.raises(RuntimeError, match="camera_info_0"):
        dut.integrate_views(ctx)
    # Camera info on the port; a depth image of the wrong size is rejected.
    dut.GetInputPort("camera_info_0").FixValue(
        ctx, AbstractValue.Make(camera_info_from_intrinsics(INTRINSICS)))
    dut.integrate_views(ctx)
    assert dut.fusion_state(ctx).n_integrated == 1
    _standalone_inputs(dut, ctx, depths[0][:-2], poses[0])
    with pytest.raises(ValueError, match="does not match the intrinsics"):
        dut.integrate_views(ctx)
    assert dut.fusion_state(ctx).n_integrated == 1
    with pytest.raises(ValueError, match="at least one camera"):
        TsdfFusion(num_cameras=0, workspace=WORKSPACE)

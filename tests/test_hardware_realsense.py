"""RealSenseCamera system against a fake frame source."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import RenderLabel
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, ImageRgba8U

from miscgrasp_drake.driver_configs import PoseConfig, RealSenseDriver
from miscgrasp_drake.hardware.realsense_driver import (
    Intrinsics,
    RealSenseCamera,
    RealSenseTimeoutError,
    RgbdFrame,
    connect_realsense,
)

W, H = 64, 48  # small frames keep the tests fast
INTRINSICS = Intrinsics(width=W, height=H, fx=50.0, fy=51.0, ppx=31.2, ppy=24.7)
DEPTH_SCALE = 0.001


class FakeFrameSource:
    """Returns a fixed colour/depth pattern; ``fail`` makes it time out."""

    def __init__(self):
        self.intrinsics = INTRINSICS
        self.fail = False
        self.calls: list[int] = []
        self.color = np.zeros((H, W, 3), np.uint8)
        self.color[..., 0] = 200
        self.color[..., 2] = np.arange(W, dtype=np.uint8)[None, :]
        self.depth = np.full((H, W), 750, np.uint16)
        self.depth[0, 0] = 0  # no data

    def wait_for_frames(self, timeout_ms: int) -> RgbdFrame:
        self.calls.append(timeout_ms)
        if self.fail:
            raise TimeoutError("Frame didn't arrive within 100")
        return RgbdFrame(color=self.color, depth=self.depth, depth_scale=DEPTH_SCALE)


def make_camera(parent_frame: str = "world", **kwargs):
    config = RealSenseDriver(
        width=W,
        height=H,
        parent_frame=parent_frame,
        X_PC=PoseConfig(translation=[0.1, 0.0, 0.5], rpy_deg=[180.0, 0.0, 90.0]),
        timeout_ms=100,
        **kwargs,
    )
    source = FakeFrameSource()
    camera = RealSenseCamera(config=config, source=source)
    context = camera.CreateDefaultContext()
    return camera, context, source, config


def refresh(camera, context):
    """Runs the initialization event (one frame grab) on a bare context."""
    camera.ExecuteInitializationEvents(context)


def test_ports_world_mounted():
    camera, _, _, _ = make_camera()
    assert camera.num_input_ports() == 0
    names = [camera.get_output_port(i).get_name() for i in range(camera.num_output_ports())]
    assert names == ["rgb_image", "depth_image", "label_image", "X_WC", "camera_info"]


def test_images_depth_in_metres_and_labels():
    camera, context, source, _ = make_camera()
    refresh(camera, context)
    rgb = camera.GetOutputPort("rgb_image").Eval(context)
    depth = camera.GetOutputPort("depth_image").Eval(context)
    label = camera.GetOutputPort("label_image").Eval(context)
    assert isinstance(rgb, ImageRgba8U) and isinstance(depth, ImageDepth32F)
    assert isinstance(label, ImageLabel16I)
    assert (rgb.width(), rgb.height()) == (W, H)
    assert np.array_equal(rgb.data[..., :3], source.color) and np.all(rgb.data[..., 3] == 255)
    assert depth.data[5, 5, 0] == pytest.approx(0.75)
    assert depth.data[0, 0, 0] == 0.0  # no data stays 0
    assert np.all(label.data == int(RenderLabel.kEmpty))


def test_camera_info_from_intrinsics():
    camera, context, _, _ = make_camera()
    info = camera.GetOutputPort("camera_info").Eval(context)
    assert isinstance(info, CameraInfo)
    assert (info.width(), info.height()) == (W, H)
    assert (info.focal_x(), info.focal_y()) == (50.0, 51.0)
    assert (info.center_x(), info.center_y()) == pytest.approx((31.2, 24.7))


def test_X_WC_world_mounted():  # noqa: N802
    camera, context, _, config = make_camera()
    X_WC = camera.GetOutputPort("X_WC").Eval(context)
    assert X_WC.IsNearlyEqualTo(config.X_PC.to_rigid_transform(), 1e-12)
    assert np.allclose(X_WC.translation(), [0.1, 0.0, 0.5])
    assert np.allclose(X_WC.rotation().col(2), [0, 0, -1])  # looking down


def test_X_WC_wrist_mounted_composes_parent_pose():  # noqa: N802
    camera, context, _, config = make_camera(parent_frame="ur5::tool0")
    assert camera.get_input_port().get_name() == "X_WP"
    X_WP = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.4, -0.1, 0.6])
    camera.get_input_port().FixValue(context, AbstractValue.Make(X_WP))
    X_WC = camera.GetOutputPort("X_WC").Eval(context)
    assert X_WC.IsNearlyEqualTo(X_WP @ config.X_PC.to_rigid_transform(), 1e-12)
    X_WP2 = RigidTransform([1.0, 0.0, 0.0])
    camera.get_input_port().FixValue(context, AbstractValue.Make(X_WP2))
    assert np.allclose(camera.GetOutputPort("X_WC").Eval(context).translation(), [1.1, 0.0, 0.5])


def test_timeout_is_a_clear_error():
    camera, context, source, _ = make_camera()
    source.fail = True
    with pytest.raises(RealSenseTimeoutError, match="no frame from RealSense .* within 100 ms"):
        refresh(camera, context)
    assert source.calls == [100]


def test_size_mismatch_rejected():
    source = FakeFrameSource()
    with pytest.raises(ValueError, match="intrinsics"):
        RealSenseCamera(config=RealSenseDriver(), source=source)  # 640×480 vs 64×48


def test_connect_without_pyrealsense2_is_a_clear_error():
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pyrealsense2"):
            connect_realsense(RealSenseDriver())
    else:
        pytest.skip("pyrealsense2 is installed here")

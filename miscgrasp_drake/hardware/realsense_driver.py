"""RealSense D435 camera system: colour, depth aligned to colour, intrinsics and camera pose.

The system reads from an injected frame source; ``connect_realsense`` builds the real one from
pyrealsense2 (imported only there). The real source grabs frames on a background thread, so a
tick takes the newest frame without blocking the arm's control loop.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import RenderLabel
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, ImageRgba8U

from miscgrasp_drake.driver_configs import RealSenseDriver
from miscgrasp_drake.errors import MissingDependencyError

_log = logging.getLogger(__name__)


class RealSenseTimeoutError(TimeoutError):
    """No frame arrived within the configured timeout."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels); pixel centres at integer coordinates, as Drake and rs2."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float

    def to_camera_info(self) -> CameraInfo:
        K = np.array([[self.fx, 0.0, self.ppx], [0.0, self.fy, self.ppy], [0.0, 0.0, 1.0]])
        return CameraInfo(self.width, self.height, K)


@dataclass(frozen=True)
class RgbdFrame:
    """One aligned frame: colour (H×W×3 uint8 RGB), depth (H×W uint16, × depth_scale = m)."""

    color: np.ndarray
    depth: np.ndarray
    depth_scale: float
    timestamp: float = 0.0


class FrameSource(Protocol):
    """What ``RealSenseCamera`` needs from a camera: intrinsics and the newest frame."""

    intrinsics: Intrinsics

    def wait_for_frames(self, timeout_ms: int) -> RgbdFrame:
        """The newest frame; raises TimeoutError if none arrives within timeout_ms."""
        ...


class RealSenseCamera(LeafSystem):
    """Images and pose of one RealSense camera, refreshed at the camera's frame rate.

    .. pydrake_system::

        name: RealSenseCamera
        input_ports:
        - X_WP (wrist-mounted only)
        output_ports:
        - rgb_image
        - depth_image
        - label_image
        - X_WC
        - camera_info

    ``rgb_image`` is ImageRgba8U (alpha 255); ``depth_image`` ImageDepth32F in metres (0 where
    the camera has no depth); ``label_image`` ImageLabel16I filled with ``RenderLabel.kEmpty``
    (hardware has no labels). ``X_WC`` is the optical frame C (z forward, x right, y down) in the
    world: ``X_PC`` from the hand-eye calibration when ``parent_frame`` is "world", else
    ``X_WP · X_PC`` with ``X_WP`` (abstract RigidTransform) the parent's pose, e.g. the wrist
    flange from forward kinematics. ``camera_info`` holds the colour intrinsics (depth is
    aligned to colour). A frame that does not arrive within ``timeout_ms`` raises
    ``RealSenseTimeoutError`` from the tick.

    Args:
        config: camera settings.
        source: frame source, e.g. from ``connect_realsense``.
    """

    def __init__(self, *, config: RealSenseDriver, source: FrameSource):
        super().__init__()
        self._config = config
        self._source = source
        intr = source.intrinsics
        if (intr.width, intr.height) != (config.width, config.height):
            raise ValueError(
                f"camera intrinsics are {intr.width}×{intr.height}, config asks {config.width}×{config.height}"
            )
        self._info = intr.to_camera_info()
        self._X_PC = config.X_PC.to_rigid_transform()
        w, h = config.width, config.height
        self._rgb_index = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(w, h)))
        self._depth_index = self.DeclareAbstractState(AbstractValue.Make(ImageDepth32F(w, h)))
        label = ImageLabel16I(w, h)
        label.mutable_data[:] = int(RenderLabel.kEmpty)
        self._X_WP_port = None
        if not config.is_world_mounted:
            self._X_WP_port = self.DeclareAbstractInputPort(
                "X_WP", AbstractValue.Make(RigidTransform())
            )
        self.DeclareStateOutputPort("rgb_image", self._rgb_index)
        self.DeclareStateOutputPort("depth_image", self._depth_index)
        self.DeclareAbstractOutputPort(
            "label_image",
            lambda: AbstractValue.Make(label),
            lambda c, out: out.set_value(label),
            {self.nothing_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "X_WC",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_X_WC,
            {self.all_input_ports_ticket()},
        )
        self.DeclareAbstractOutputPort(
            "camera_info",
            lambda: AbstractValue.Make(self._info),
            lambda c, out: out.set_value(self._info),
            {self.nothing_ticket()},
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.fps, 0.0, self._tick)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._tick)

    def _calc_X_WC(self, context: Context, output) -> None:  # noqa: N802 (monogram)
        if self._X_WP_port is None:
            output.set_value(self._X_PC)
        else:
            output.set_value(self._X_WP_port.Eval(context) @ self._X_PC)

    def _tick(self, context: Context, state) -> None:
        try:
            frame = self._source.wait_for_frames(self._config.timeout_ms)
        except TimeoutError as e:
            raise RealSenseTimeoutError(
                f"no frame from RealSense {self._config.serial_number or '(first found)'} within "
                f"{self._config.timeout_ms} ms: {e}"
            ) from e
        h, w = self._config.height, self._config.width
        if frame.color.shape != (h, w, 3) or frame.depth.shape != (h, w):
            raise ValueError(
                f"frame shapes {frame.color.shape}, {frame.depth.shape}; expected ({h}, {w})"
            )
        rgb = ImageRgba8U(w, h)
        rgb.mutable_data[:, :, :3] = frame.color
        rgb.mutable_data[:, :, 3] = 255
        depth = ImageDepth32F(w, h)
        depth.mutable_data[:, :, 0] = frame.depth.astype(np.float32) * np.float32(frame.depth_scale)
        state.get_mutable_abstract_state(self._rgb_index).set_value(rgb)
        state.get_mutable_abstract_state(self._depth_index).set_value(depth)


class RealSenseFrameSource:
    """A pyrealsense2 pipeline (colour rgb8 + depth z16, depth aligned to colour) read on a
    background thread; ``wait_for_frames`` returns the newest frame, waiting only if the last
    one is older than the timeout. Use ``connect_realsense`` to build it; ``close()`` stops it.
    """

    def __init__(self, rs, config: RealSenseDriver):
        self._rs = rs
        self._pipeline = rs.pipeline()
        rs_config = rs.config()
        if config.serial_number:
            rs_config.enable_device(config.serial_number)
        rs_config.enable_stream(
            rs.stream.depth, config.width, config.height, rs.format.z16, config.fps
        )
        rs_config.enable_stream(
            rs.stream.color, config.width, config.height, rs.format.rgb8, config.fps
        )
        profile = self._pipeline.start(rs_config)
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align = rs.align(rs.stream.color)
        self._filters = self._make_filters(rs, config)
        self._lock = threading.Condition()
        self._frame: RgbdFrame | None = None
        self._received = 0.0
        self._error: Exception | None = None
        self._stop = threading.Event()
        first = self._grab(timeout_ms=max(5000, config.timeout_ms))  # intrinsics need a frame
        self._frame, self._received = first[0], time.monotonic()
        self.intrinsics = first[1]
        self._thread = threading.Thread(target=self._run, name="realsense", daemon=True)
        self._thread.start()

    @staticmethod
    def _make_filters(rs, config: RealSenseDriver) -> list:
        # Order from librealsense post-processing-filters.md; no decimation, so the aligned
        # depth keeps the colour resolution.
        filters = []
        if config.spatial_filter or config.temporal_filter:
            filters.append(rs.disparity_transform(True))
            if config.spatial_filter:
                filters.append(rs.spatial_filter())
            if config.temporal_filter:
                filters.append(rs.temporal_filter())
            filters.append(rs.disparity_transform(False))
        if config.hole_filling_filter:
            filters.append(rs.hole_filling_filter())
        return filters

    def _grab(self, timeout_ms: int) -> tuple[RgbdFrame, Intrinsics]:
        frames = self._align.process(self._pipeline.wait_for_frames(timeout_ms))
        depth, color = frames.get_depth_frame(), frames.get_color_frame()
        for f in self._filters:
            depth = f.process(depth)
        i = color.profile.as_video_stream_profile().get_intrinsics()
        intrinsics = Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy)
        frame = RgbdFrame(
            color=np.asanyarray(color.get_data()).copy(),
            depth=np.asanyarray(depth.get_data()).copy(),
            depth_scale=self._depth_scale,
            timestamp=frames.get_timestamp() / 1000.0,
        )
        return frame, intrinsics

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame, _ = self._grab(timeout_ms=1000)
            except RuntimeError as e:  # pyrealsense2 reports timeouts as RuntimeError
                with self._lock:
                    self._error = e
                continue
            with self._lock:
                self._frame, self._received, self._error = frame, time.monotonic(), None
                self._lock.notify_all()

    def wait_for_frames(self, timeout_ms: int) -> RgbdFrame:
        timeout = timeout_ms / 1000.0
        with self._lock:
            if time.monotonic() - self._received > timeout:
                self._lock.wait(timeout)
            if self._frame is None or time.monotonic() - self._received > timeout:
                raise TimeoutError(f"newest frame is too old (last error: {self._error})")
            return self._frame

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._pipeline.stop()


def connect_realsense(config: RealSenseDriver) -> RealSenseFrameSource:
    """Starts the camera (needs the ``pyrealsense2`` package)."""
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise MissingDependencyError(
            "the scenario's !RealSenseDriver needs pyrealsense2: "
            "pip install 'pyrealsense2>=2.55' "
            "(or the project's [hardware] extra)"
        ) from e
    return RealSenseFrameSource(rs, config)

"""``TsdfFusion``: a Drake system that fuses depth cameras into the workspace TSDF."""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from miscgrasp_drake.geometry.types import Workspace
from miscgrasp_drake.perception.rigs import CameraIntrinsics
from miscgrasp_drake.perception.tsdf import TsdfState, make_tsdf_fuser, vgn_grid
from miscgrasp_drake.robot_plant import (  # the camera convention, re-exported here
    DRAKE_VTK_PIXEL_OFFSET,
    camera_info_from_intrinsics,
    intrinsics_from_camera_info,
)

logger = logging.getLogger(__name__)

#: Values of the ``command`` input port.
IDLE, INTEGRATE, RESET = 0, 1, 2
#: The command that ``AsyncPerception`` adds: fuse and infer the captured scan.
PROCESS = 3


@dataclass
class FusionState:
    """The system's abstract state: the raw volume, the number of fused images, and the last
    command seen (commands act on a change of value)."""

    volume: TsdfState
    n_integrated: int = 0
    last_command: int = IDLE


def declare_camera_inputs(system: LeafSystem, num_cameras: int) -> tuple[list, list, list]:
    """Declares ``depth_image_i``, ``X_WC_i`` and ``camera_info_i`` for i < ``num_cameras``
    on ``system`` (the camera inputs of ``TsdfFusion`` and ``AsyncPerception``); returns the
    three port lists."""
    model_info = camera_info_from_intrinsics(CameraIntrinsics.d435())
    depth, pose, info = [], [], []
    for i in range(num_cameras):
        depth.append(system.DeclareAbstractInputPort(
            f"depth_image_{i}", AbstractValue.Make(ImageDepth32F())))
        pose.append(system.DeclareAbstractInputPort(
            f"X_WC_{i}", AbstractValue.Make(RigidTransform())))
        info.append(system.DeclareAbstractInputPort(
            f"camera_info_{i}", AbstractValue.Make(model_info)))
    return depth, pose, info


def read_intrinsics(system_name: str, port, context, fallback: CameraInfo | None, i: int,
                    depth_range: tuple[float, float], pixel_offset: float) -> CameraIntrinsics:
    """Camera ``i``'s intrinsics: its ``camera_info_i`` input, else ``fallback`` (the
    constructor's ``camera_infos[i]``); a clear error when neither is there."""
    if port.HasValue(context):
        info = port.Eval(context)
    elif fallback is not None:
        info = fallback
    else:
        raise RuntimeError(f"{system_name}: camera_info_{i} is not connected and no "
                           f"camera_infos were given")
    return intrinsics_from_camera_info(info, depth_range, pixel_offset=pixel_offset)


def read_command(port, context) -> int:
    """The ``command`` input's value (``IDLE`` when unconnected)."""
    return int(round(float(port.Eval(context)[0]))) if port.HasValue(context) else IDLE


def surface_point_cloud(points: np.ndarray, normals: np.ndarray) -> PointCloud:
    """A ``PointCloud`` with xyz and normals from (n, 3) arrays (world frame)."""
    pc = PointCloud(len(points), Fields(BaseField.kXYZs | BaseField.kNormals))
    if len(points):
        pc.mutable_xyzs()[:] = np.asarray(points).T
        pc.mutable_normals()[:] = np.asarray(normals).T
    return pc


class TsdfFusion(LeafSystem):
    """Fuses N depth cameras into a TSDF of the workspace when commanded.

    .. pydrake_system::

        name: TsdfFusion
        input_ports:
        - depth_image_0
        - X_WC_0
        - camera_info_0
        - ...
        - depth_image_{N-1}
        - X_WC_{N-1}
        - camera_info_{N-1}
        - command
        output_ports:
        - tsdf
        - point_cloud

    ``depth_image_i`` takes an ``ImageDepth32F`` (m), ``X_WC_i`` the ``RigidTransform`` of
    that depth camera's optical frame in the world (z forward, x right, y down; for an
    ``RgbdSensor`` this is ``body_pose_in_world`` composed with the depth camera's
    ``sensor_pose_in_camera_body``), ``camera_info_i`` its ``CameraInfo``. A camera-info port
    left unconnected falls back to the constructor's ``camera_infos[i]``.

    ``command`` (vector of size 1, optional) is sampled by a periodic unrestricted update:
    0 idle, 1 integrate the current views of all cameras once, 2 reset the volume. A command
    acts when its value changes, so a state machine can hold 1 for as long as it likes and the
    views are fused once; to fuse again, send 0 (or 2) in between. Unconnected means idle.
    Outside a simulation, ``integrate_views(context)`` and ``reset_volume(context)`` do the
    same on demand.

    The volume lives in the Context's abstract state (``FusionState``), so contexts are
    independent and a Monte-Carlo run starts from a clean one. ``tsdf`` is the (N, N, N)
    float32 grid in the VGN convention of ``perception.tsdf`` (0.5 at the surface, 0 where
    unobserved or beyond the band); ``point_cloud`` is a ``PointCloud`` with xyz and outward
    normals in the world frame: Open3D's surface extraction plus the crossings between the two
    lowest layers that it skips (``perception.tsdf.floor_crossings``: the top of an object
    lower than 1.5 voxels, such as a flat ring at 40³).
    """

    def __init__(self, *, num_cameras: int, workspace: Workspace, backend: str = "torch",
                 truncation_voxels: float = 4.0, device=None, update_period: float = 0.05,
                 camera_infos: list[CameraInfo] | None = None,
                 depth_range: tuple[float, float] = (0.1, 10.0),
                 pixel_offset: float = DRAKE_VTK_PIXEL_OFFSET):
        """
        Args:
            num_cameras: number of depth cameras N (≥ 1).
            workspace: the TSDF volume's placement, size (m) and resolution.
            backend: ``"torch"`` or ``"open3d"`` (see ``perception.tsdf``).
            truncation_voxels: truncation distance in voxels.
            device: torch device for the torch backend (``None``: CUDA if available).
            update_period: how often the ``command`` port is sampled (s).
            camera_infos: fallback intrinsics for unconnected ``camera_info_i`` ports.
            depth_range: depth readings outside [min, max] (m) are ignored.
            pixel_offset: principal-point convention of the incoming ``CameraInfo``
                (``intrinsics_from_camera_info``): 0.5 for Drake VTK renderings, 0.0 for
                OpenCV intrinsics of a real camera.
        """
        super().__init__()
        if num_cameras < 1:
            raise ValueError(f"TsdfFusion needs at least one camera, got {num_cameras}")
        if camera_infos is not None and len(camera_infos) != num_cameras:
            raise ValueError(f"camera_infos has {len(camera_infos)} entries for "
                             f"{num_cameras} cameras")
        if not update_period > 0:
            raise ValueError(f"update_period must be positive, got {update_period}")
        self._num_cameras = num_cameras
        self._workspace = workspace
        self._depth_range = (float(depth_range[0]), float(depth_range[1]))
        self._pixel_offset = float(pixel_offset)
        self._camera_infos = list(camera_infos) if camera_infos is not None else None
        # A scratch fuser: its contents are loaded from the Context before every use and
        # never read otherwise, so the system stays stateless outside its Context.
        self._fuser = make_tsdf_fuser(backend, workspace, truncation_voxels=truncation_voxels,
                                      device=device)

        self._depth_ports, self._pose_ports, self._info_ports = declare_camera_inputs(
            self, num_cameras)
        self._command_port = self.DeclareVectorInputPort("command", BasicVector(1))

        self._state_index = self.DeclareAbstractState(AbstractValue.Make(
            FusionState(TsdfState.empty(workspace.resolution))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(update_period, 0.0, self._on_period)

        n = workspace.resolution
        ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareAbstractOutputPort(
            "tsdf", lambda: AbstractValue.Make(np.zeros((n, n, n), np.float32)),
            self._calc_tsdf, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "point_cloud",
            lambda: AbstractValue.Make(PointCloud(0, Fields(BaseField.kXYZs | BaseField.kNormals))),
            self._calc_point_cloud, prerequisites_of_calc=ticket)

    @property
    def workspace(self) -> Workspace:
        return self._workspace

    @property
    def num_cameras(self) -> int:
        return self._num_cameras

    # ---- on-demand interface -------------------------------------------------------------

    def fusion_state(self, context) -> FusionState:
        """The ``FusionState`` held in ``context`` (read-only use)."""
        return context.get_abstract_state(self._state_index).get_value()

    def integrate_views(self, context) -> None:
        """Fuse the current image of every camera into the volume held in ``context``."""
        s = self.fusion_state(context)
        context.get_mutable_abstract_state(self._state_index).set_value(
            self._integrated(context, s))

    def reset_volume(self, context) -> None:
        """Clear the volume held in ``context``."""
        s = self.fusion_state(context)
        context.get_mutable_abstract_state(self._state_index).set_value(
            self._cleared(s))

    # ---- internals -------------------------------------------------------------------------

    def _intrinsics(self, context, i: int) -> CameraIntrinsics:
        return read_intrinsics("TsdfFusion", self._info_ports[i], context,
                               self._camera_infos[i] if self._camera_infos else None, i,
                               self._depth_range, self._pixel_offset)

    def _integrated(self, context, s: FusionState) -> FusionState:
        self._fuser.set_state(s.volume)
        for i in range(self._num_cameras):
            image = self._depth_ports[i].Eval(context)
            X_WC = self._pose_ports[i].Eval(context)
            self._fuser.integrate(image.data, self._intrinsics(context, i), X_WC.GetAsMatrix4())
        logger.debug("TsdfFusion: integrated %d views", self._num_cameras)
        return replace(s, volume=self._fuser.state(),
                       n_integrated=s.n_integrated + self._num_cameras)

    def _cleared(self, s: FusionState) -> FusionState:
        return replace(s, volume=TsdfState.empty(self._workspace.resolution), n_integrated=0)

    def _on_period(self, context, state) -> None:
        s = self.fusion_state(context)
        cmd = read_command(self._command_port, context)
        if cmd == s.last_command:
            return
        if cmd == INTEGRATE:
            s = self._integrated(context, s)
        elif cmd == RESET:
            s = self._cleared(s)
        elif cmd != IDLE:
            logger.warning("TsdfFusion: unknown command %d ignored", cmd)
        state.get_mutable_abstract_state(self._state_index).set_value(
            replace(s, last_command=cmd))

    def _calc_tsdf(self, context, output) -> None:
        output.set_value(vgn_grid(self.fusion_state(context).volume))

    def _calc_point_cloud(self, context, output) -> None:
        self._fuser.set_state(self.fusion_state(context).volume)
        output.set_value(surface_point_cloud(*self._fuser.point_cloud_with_floor()))

    @staticmethod
    def AddToBuilder(builder, sensors, *, workspace: Workspace, name: str = "tsdf_fusion",
                     **kwargs) -> TsdfFusion:
        """Add a ``TsdfFusion`` fed by the given ``RgbdSensor`` systems.

        Connects each sensor's ``depth_image_32f`` and ``body_pose_in_world`` and takes its
        intrinsics from the depth camera. Sensors whose depth camera is offset from the
        sensor body are rejected (connect those ``X_WC_i`` ports yourself). Extra keyword
        arguments go to the constructor; ``command`` is left for the caller.
        """
        infos = []
        for sensor in sensors:
            core = sensor.default_depth_render_camera().core()
            if not core.sensor_pose_in_camera_body().IsExactlyIdentity():
                raise ValueError(f"sensor {sensor.get_name()!r}: depth camera is offset from "
                                 f"the sensor body; connect X_WC yourself")
            infos.append(core.intrinsics())
        fusion = builder.AddSystem(TsdfFusion(num_cameras=len(sensors), workspace=workspace,
                                              camera_infos=infos, **kwargs))
        fusion.set_name(name)
        for i, sensor in enumerate(sensors):
            builder.Connect(sensor.GetOutputPort("depth_image_32f"),
                            fusion.GetInputPort(f"depth_image_{i}"))
            builder.Connect(sensor.GetOutputPort("body_pose_in_world"),
                            fusion.GetInputPort(f"X_WC_{i}"))
        return fusion

"""The hardware station: the real drivers behind the same exported ports as the simulated one.

``make_hardware_station_from_scenario`` (what ``station.make_station`` calls for a scenario
with hardware driver tags) adds the robot-model ports (``body_poses``, ``query_object``) to
the drivers' diagram, which ``make_hardware_station`` builds::

    diagram = make_hardware_station(scenario.model_drivers)   # connects to the hardware
    diagram.GetSubsystemByName("ur5.driver").enable()         # nothing moves before this
    diagram.GetSubsystemByName("gripper.driver").enable()     # activates the gripper

Subsystems are named ``{name}.driver`` (``{name}.flange_pose`` for a wrist camera's parent).
Tests pass fakes through ``clients``; missing entries are connected for real.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem, PortDataType
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from miscgrasp_drake.driver_configs import (
    HARDWARE_DRIVERS,
    RealSenseDriver,
    RobotiqModbusDriver,
    Ur5RtdeDriver,
)
from miscgrasp_drake.hardware.realsense_driver import RealSenseCamera, connect_realsense
from miscgrasp_drake.hardware.robotiq_modbus import RobotiqDriver, RobotiqModbusClient
from miscgrasp_drake.hardware.ur5_kinematics import ur5_forward_kinematics
from miscgrasp_drake.hardware.ur_rtde_driver import Ur5RtdeDriverSystem, connect_ur_rtde
from miscgrasp_drake.station_ports import BODY_POSES, INPUT, OUTPUT, QUERY_OBJECT, port_kind

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat

    from miscgrasp_drake.scenario import Scenario

FLANGE_FRAME = "tool0"


class Ur5FlangePose(LeafSystem):
    """World pose of the UR5 flange from measured joints: ``X_WF = X_WB · FK(q)``.

    .. pydrake_system::

        name: Ur5FlangePose
        input_ports:
        - position
        output_ports:
        - X_WF

    Args:
        X_WB: the controller base frame B in the world.
    """

    def __init__(self, *, X_WB: RigidTransform):  # noqa: N803 (monogram)
        super().__init__()
        self._X_WB = X_WB
        self._q_port = self.DeclareVectorInputPort("position", 6)
        self.DeclareAbstractOutputPort(
            "X_WF", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context: Context, output) -> None:
        X_BF = RigidTransform(ur5_forward_kinematics(self._q_port.Eval(context)))
        output.set_value(self._X_WB @ X_BF)


def make_hardware_station(
    drivers: Mapping[str, Any],
    cameras: Mapping[str, RealSenseDriver] | None = None,
    *,
    clients: Mapping[str, Any] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Diagram:
    """Builds the hardware station diagram.

    Args:
        drivers: driver config per name: ``Ur5RtdeDriver`` (exports ``{name}.position`` in,
            ``{name}.position_measured``/``velocity_estimated``/``state_estimated`` out),
            ``RobotiqModbusDriver`` (``{name}.position``, ``{name}.force_limit`` in,
            ``{name}.position_measured``/``object_detected`` out) or ``RealSenseDriver``
            (a camera, as in ``cameras``). Other driver types (the sim ones) raise.
        cameras: RealSense config per camera name (exports ``{name}.rgb_image``,
            ``depth_image``, ``label_image``, ``X_WC``, ``camera_info``). A wrist camera's
            ``parent_frame`` is ``"<arm name>::tool0"``; its pose comes from that arm's
            measured joints.
        clients: per name, an already built client to use instead of connecting:
            ``UrRtdeClients`` for an arm, ``RobotiqModbusClient`` for a gripper, a frame source
            for a camera.
        clock: wall clock for the drivers' watchdogs.
    """
    clients = dict(clients or {})
    arms: dict[str, Ur5RtdeDriver] = {}
    grippers: dict[str, RobotiqModbusDriver] = {}
    all_cameras: dict[str, RealSenseDriver] = {}
    for name, config in drivers.items():
        if isinstance(config, Ur5RtdeDriver):
            arms[name] = config
        elif isinstance(config, RobotiqModbusDriver):
            grippers[name] = config
        elif isinstance(config, RealSenseDriver):
            all_cameras[name] = config
        else:
            raise TypeError(f"driver '{name}': {type(config).__name__} is not a hardware driver")
    for name, config in (cameras or {}).items():
        if name in drivers:
            raise ValueError(f"camera '{name}' also appears in drivers")
        all_cameras[name] = config

    builder = DiagramBuilder()
    arm_systems = {}
    for name, config in arms.items():
        client = clients.get(name) or connect_ur_rtde(config)
        arm = builder.AddNamedSystem(
            f"{name}.driver", Ur5RtdeDriverSystem(config=config, clients=client, clock=clock)
        )
        arm_systems[name] = arm
        builder.ExportInput(arm.GetInputPort("position"), f"{name}.position")
        for port in ("position_measured", "velocity_estimated", "state_estimated"):
            builder.ExportOutput(arm.GetOutputPort(port), f"{name}.{port}")
    for name, config in grippers.items():
        client = clients.get(name) or RobotiqModbusClient.from_config(config)
        gripper = builder.AddNamedSystem(
            f"{name}.driver", RobotiqDriver(config=config, client=client)
        )
        for port in ("position", "force_limit"):
            builder.ExportInput(gripper.GetInputPort(port), f"{name}.{port}")
        for port in ("position_measured", "object_detected"):
            builder.ExportOutput(gripper.GetOutputPort(port), f"{name}.{port}")
    flange_poses: dict[str, Ur5FlangePose] = {}
    for name, config in all_cameras.items():
        parent_pose = None
        if not config.is_world_mounted:
            arm_name, _, frame = config.parent_frame.partition("::")
            if arm_name not in arm_systems or frame != FLANGE_FRAME:
                raise ValueError(
                    f"camera '{name}': parent_frame '{config.parent_frame}' must be 'world' or "
                    f"'<arm>::{FLANGE_FRAME}' with <arm> one of {sorted(arm_systems)}"
                )
            parent_pose = flange_poses.get(arm_name)
            if parent_pose is None:
                parent_pose = builder.AddNamedSystem(
                    f"{arm_name}.flange_pose",
                    Ur5FlangePose(X_WB=arms[arm_name].X_WB.to_rigid_transform()),
                )
                builder.Connect(
                    arm_systems[arm_name].GetOutputPort("position_measured"),
                    parent_pose.GetInputPort("position"),
                )
                flange_poses[arm_name] = parent_pose
        source = clients.get(name) or connect_realsense(config)
        camera = builder.AddNamedSystem(
            f"{name}.driver", RealSenseCamera(config=config, source=source)
        )
        if parent_pose is not None:
            builder.Connect(parent_pose.GetOutputPort("X_WF"), camera.GetInputPort("X_WP"))
        for port in ("rgb_image", "depth_image", "label_image", "X_WC", "camera_info"):
            builder.ExportOutput(camera.GetOutputPort(port), f"{name}.{port}")
    return builder.Build()


_IMAGE_TYPES = {
    ImageRgba8U: "ImageRgba8U",
    ImageDepth32F: "ImageDepth32F",
    ImageLabel16I: "ImageLabel16I",
}


def _type_name(value: Any) -> str:
    for cls, name in _IMAGE_TYPES.items():
        if isinstance(value, cls):
            return name
    return re.sub(r"_?\[.*\]$", "", type(value).__name__)  # QueryObject_[float] → QueryObject


def list_ports(system) -> dict[str, tuple[str, int | str]]:
    """``{port name: (kind, size or value type name)}`` of a system's inputs and outputs, with
    kind such as 'input vector' or 'output abstract' (same form as ``expected_ports``)."""
    ports: dict[str, tuple[str, int | str]] = {}
    for direction, count, get in (
        (INPUT, system.num_input_ports(), system.get_input_port),
        (OUTPUT, system.num_output_ports(), system.get_output_port),
    ):
        for i in range(count):
            port = get(i)
            if port.get_data_type() == PortDataType.kVectorValued:
                shape: int | str = port.size()
            else:
                shape = _type_name(port.Allocate().get_value())
            ports[port.get_name()] = (port_kind(direction, shape), shape)
    return ports


def make_hardware_station_from_scenario(scenario: Scenario, meshcat: Meshcat | None = None, *,
                                        clients: dict | None = None) -> Diagram:
    """The hardware station of a scenario: the drivers' ports plus robot-model ports.

    Exports exactly the simulated station's port names and types (tests compare them).
    """
    from miscgrasp_drake.hardware.model_ports import add_robot_model_ports
    from miscgrasp_drake.robot_plant import driver_instance_names
    from miscgrasp_drake.scenario import ScenarioError

    arm_name, gripper_name = driver_instance_names(scenario)
    if scenario.cameras:
        raise ScenarioError("hardware scenarios declare cameras as !RealSenseDriver entries of "
                            f"model_drivers, not under cameras: ({sorted(scenario.cameras)})")
    sim_drivers = [k for k, v in scenario.model_drivers.items()
                   if not isinstance(v, HARDWARE_DRIVERS)]
    if sim_drivers:
        raise ScenarioError(f"model_drivers: mix of simulated and hardware drivers: {sim_drivers}")
    builder = DiagramBuilder()
    drivers = builder.AddNamedSystem(
        "drivers", make_hardware_station(scenario.model_drivers, clients=clients))
    for i in range(drivers.num_input_ports()):
        builder.ExportInput(drivers.get_input_port(i), drivers.get_input_port(i).get_name())
    for i in range(drivers.num_output_ports()):
        builder.ExportOutput(drivers.get_output_port(i), drivers.get_output_port(i).get_name())
    scene_graph, body_poses = add_robot_model_ports(
        builder, scenario, arm_name, gripper_name,
        drivers.GetOutputPort(f"{arm_name}.position_measured"),
        drivers.GetOutputPort(f"{gripper_name}.position_measured"))
    builder.ExportOutput(body_poses.get_output_port(), BODY_POSES)
    builder.ExportOutput(scene_graph.get_query_output_port(), QUERY_OBJECT)
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram

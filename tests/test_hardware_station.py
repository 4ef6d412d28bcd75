"""The hardware station builds with injected clients and exports exactly the contract ports."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from test_hardware_realsense import FakeFrameSource, H, W
from test_hardware_ur import Q_HOME, make_fake_ur

from miscgrasp_drake.driver_configs import (
    PoseConfig,
    RealSenseDriver,
    RobotiqModbusDriver,
    Ur5RtdeDriver,
)
from miscgrasp_drake.hardware.robotiq_emulator import RobotiqEmulator
from miscgrasp_drake.hardware.robotiq_modbus import RobotiqModbusClient
from miscgrasp_drake.hardware.station_hw import list_ports, make_hardware_station
from miscgrasp_drake.hardware.ur5_kinematics import ur5_forward_kinematics
from miscgrasp_drake.station_ports import STATION_INPUT_PORTS, expected_ports

X_WB = PoseConfig(translation=[0.0, 0.0, 0.1], rpy_deg=[0.0, 0.0, 180.0])
X_FC = PoseConfig(translation=[0.0, 0.05, 0.03], rpy_deg=[0.0, 0.0, -90.0])


@pytest.fixture
def station():
    emu = RobotiqEmulator(activation_time=0.1)
    host, port = emu.start_tcp()
    gripper_config = RobotiqModbusDriver(tcp_host=host, tcp_port=port, activation_timeout=2.0)
    ur_clients, clock = make_fake_ur()
    drivers = {
        "ur5": Ur5RtdeDriver(X_WB=X_WB),
        "gripper": gripper_config,
        "camera0": RealSenseDriver(width=W, height=H),
    }
    cameras = {"wrist": RealSenseDriver(width=W, height=H, parent_frame="ur5::tool0", X_PC=X_FC)}
    clients = {
        "ur5": ur_clients,
        "gripper": RobotiqModbusClient.from_config(gripper_config),
        "camera0": FakeFrameSource(),
        "wrist": FakeFrameSource(),
    }
    diagram = make_hardware_station(drivers, cameras, clients=clients, clock=clock)
    yield diagram, ur_clients
    diagram.GetSubsystemByName("gripper.driver").close()
    emu.stop()


def test_exports_exactly_the_contract_ports(station):
    diagram, _ = station
    assert list_ports(diagram) == expected_ports(["camera0", "wrist"])
    assert diagram.HasSubsystemNamed("ur5.flange_pose")


def test_same_driver_ports_as_the_simulated_station():
    from miscgrasp_drake import DIAGRAMS_DIR
    from miscgrasp_drake.scenario import load_scenario
    from miscgrasp_drake.station import make_station
    from miscgrasp_drake.station_ports import STATION_MODEL_OUTPUT_PORTS

    scenario = load_scenario(DIAGRAMS_DIR / "sim_ur5_robotiq.yaml")
    sim_ports = list_ports(make_station(scenario))
    for spec in STATION_MODEL_OUTPUT_PORTS:
        sim_ports.pop(spec.name, None)
    ur_clients, clock = make_fake_ur()
    cameras = {name: RealSenseDriver(width=W, height=H) for name in scenario.cameras}
    with RobotiqEmulator() as emu:
        host, port = emu.start_tcp()
        gripper = RobotiqModbusDriver(tcp_host=host, tcp_port=port)
        hw = make_hardware_station(
            {"ur5": Ur5RtdeDriver(), "gripper": gripper},
            cameras,
            clients={"ur5": ur_clients, **{name: FakeFrameSource() for name in cameras}},
            clock=clock,
        )
        try:
            assert list_ports(hw) == sim_ports
        finally:
            hw.GetSubsystemByName("gripper.driver").close()
    assert sim_ports == expected_ports(scenario.cameras)


def test_list_ports_notices_a_difference(station):
    diagram, _ = station
    assert list_ports(diagram) != expected_ports(["camera0"])
    ports = expected_ports(["camera0", "wrist"])
    assert ports["ur5.position"] == ("input vector", 6)
    assert ports["wrist.X_WC"] == ("output abstract", "RigidTransform")
    assert len([n for n in ports if ports[n][0].startswith("input")]) == len(STATION_INPUT_PORTS)


def test_runs_and_wrist_camera_follows_the_arm(station):
    diagram, ur_clients = station
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("ur5.position").FixValue(context, Q_HOME + 0.05)
    diagram.GetInputPort("gripper.position").FixValue(context, [0.085])
    diagram.GetInputPort("gripper.force_limit").FixValue(context, [40.0])
    simulator.Initialize()
    diagram.GetSubsystemByName("ur5.driver").enable()
    simulator.AdvanceTo(0.05)
    assert ur_clients.control.names().count("servoJ") >= 5
    q = diagram.GetOutputPort("ur5.position_measured").Eval(context)
    assert not np.allclose(q, Q_HOME)  # the fake arm followed the (rate-limited) command
    X_WC = diagram.GetOutputPort("wrist.X_WC").Eval(context)
    expected = (
        X_WB.to_rigid_transform()
        @ RigidTransform(ur5_forward_kinematics(q))
        @ X_FC.to_rigid_transform()
    )
    assert X_WC.IsNearlyEqualTo(expected, 1e-9)
    depth = diagram.GetOutputPort("camera0.depth_image").Eval(context)
    assert depth.data[5, 5, 0] == pytest.approx(0.75)


def test_rejects_sim_drivers_and_unknown_parent_frames():
    from miscgrasp_drake.scenario import SimUr5Driver

    with pytest.raises(TypeError, match="not a hardware driver"):
        make_hardware_station({"ur5": SimUr5Driver()})
    ur_clients, _ = make_fake_ur()
    bad_camera = {"cam": RealSenseDriver(width=W, height=H, parent_frame="ur5::wrist_2_link")}
    with pytest.raises(ValueError, match="parent_frame"):
        make_hardware_station(
            {"ur5": Ur5RtdeDriver()},
            bad_camera,
            clients={"ur5": ur_clients, "cam": FakeFrameSource()},
        )


def test_configs_load_from_typed_yaml():
    from miscgrasp_drake.scenario import load_scenario

    text = """
model_drivers:
  ur5: !Ur5RtdeDriver
    hostname: 10.0.0.2
    frequency: 500.0
    X_WB: {rpy_deg: [0, 0, 180]}
  gripper: !RobotiqModbusDriver {serial_port: /dev/ttyUSB1, default_force: 30.0}
  wrist_camera: !RealSenseDriver
    parent_frame: ur5::tool0
    X_PC: {translation: [0, 0.05, 0.03]}
    temporal_filter: true
"""
    drivers = load_scenario(scenario_text=text).model_drivers
    assert isinstance(drivers["ur5"], Ur5RtdeDriver) and drivers["ur5"].frequency == 500.0
    assert drivers["ur5"].X_WB.rpy_deg == [0, 0, 180] and drivers["ur5"].servoj_gain == 300.0
    assert drivers["gripper"].slave_id == 9 and drivers["gripper"].default_force == 30.0
    camera = drivers["wrist_camera"]
    assert not camera.is_world_mounted and camera.temporal_filter and camera.fps == 30

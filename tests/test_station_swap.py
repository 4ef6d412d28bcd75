"""The design promise: the simulated and the hardware scenario build stations with exactly the
same port names and types (hardware clients replaced at the boundary)."""

import pytest
from test_hardware_realsense import FakeFrameSource
from test_hardware_ur import make_fake_ur

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.hardware.robotiq_emulator import RobotiqEmulator
from miscgrasp_drake.hardware.robotiq_modbus import RobotiqModbusClient
from miscgrasp_drake.hardware.station_hw import list_ports
from miscgrasp_drake.scenario import ScenarioError, load_scenario
from miscgrasp_drake.station import make_station


def test_sim_and_hardware_scenarios_export_identical_ports():
    sim_scenario = load_scenario(DIAGRAMS_DIR / "sim_ur5_robotiq.yaml")
    for name in ("scene_camera", "left_camera", "right_camera"):
        del sim_scenario.cameras[name]  # the hardware cell has the wrist camera only
    sim = make_station(sim_scenario)
    hw_scenario = load_scenario(DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml")
    ur_clients, _ = make_fake_ur()
    with RobotiqEmulator() as emu:
        host, port = emu.start_tcp()
        gripper = hw_scenario.model_drivers["gripper"]
        gripper.tcp_host, gripper.tcp_port = host, port
        camera = hw_scenario.model_drivers["wrist_camera"]
        camera.width, camera.height = FakeFrameSource().intrinsics.width, \
            FakeFrameSource().intrinsics.height  # the fake streams small frames
        clients = {"ur5": ur_clients, "gripper": RobotiqModbusClient.from_config(gripper),
                   "wrist_camera": FakeFrameSource()}
        hw = make_station(hw_scenario, hardware_clients=clients)
        try:
            sim_ports, hw_ports = list_ports(sim), list_ports(hw)
            assert hw_ports == sim_ports
            assert "wrist_camera.depth_image" in hw_ports and "query_object" in hw_ports
        finally:
            hw.GetSubsystemByName("drivers").GetSubsystemByName("gripper.driver").close()


def test_hardware_scenario_rejects_sim_camera_section():
    s = load_scenario(DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml",
                      scenario_text="cameras: {c: {name: c}}")
    with pytest.raises(ScenarioError, match="RealSenseDriver"):
        make_station(s, hardware_clients={})

"""The whole closed loop built from the hardware scenario, run against stand-ins at the
device boundary (dry-run UR client, Modbus gripper emulator on 127.0.0.1, a camera that
renders the scene at the measured pose): a scan and a grasp, and faults mid-round."""

from __future__ import annotations

import pytest
from test_closed_loop import TOP_DOWN

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.hil_dry_run import CAMERA_LOST, GRIPPER_FAULT, HilDryRun
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene
from miscgrasp_drake.systems.grasp_executive import Mode

HARDWARE = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
#: A short round: three views, one attempt, the arm at 1.2 rad/s. The host watchdog is the
#: driver's real code at 1 s instead of the cell's 50 ms: this test machine shares its two
#: cores with other jobs, and the stand-in renderer runs in the tick
#: (benchmarks/results/tick_gaps.md measures the gaps against 50 ms).
SHORT = """
model_drivers: {ur5: !Ur5RtdeDriver {max_joint_speed: 1.2, watchdog_timeout: 1.0}}
grasping: {max_attempts: 1, wrist_scan: {views: 3}}
"""


@pytest.fixture(scope="module")
def scene():
    return build_scene(load_object_set("procedural"),
                       SceneConfig(scene_type="pile", fixed_count=2), seed=0)


def _mode(hil):
    ctx = hil.handles.executive.GetMyContextFromRoot(hil.simulator.get_context())
    return hil.handles.executive.state(ctx).mode


def test_a_scan_and_a_grasp_on_the_hardware_diagram(scene):
    scenario = load_scenario(HARDWARE, scenario_text=SHORT)
    with HilDryRun(scenario, *scene, planner=TOP_DOWN) as hil:
        assert hil.handles.perception is not None  # the hardware scenario is asynchronous
        # Real time: the perception process's start (imports) and a scan fit well within it.
        result = hil.run(max_sim_time=60.0)
        renders = hil.camera.renders
    assert result.stop_reason == "ATTEMPT_LIMIT", result
    assert result.fault == "" and result.driver_faults == {"arm": "", "gripper": ""}
    assert [a["outcome"] for a in result.attempts] == ["SUCCESS"]  # jaws met the emulated object
    assert result.scans >= 1 and renders >= 3  # the camera rendered at each view
    # The gripper was commanded through Modbus: opened (rPR 3), closed (230), opened again.
    assert result.modbus_requests > 50
    assert result.gripper_commands[-3:] == [3, 230, 3], result.gripper_commands
    assert len(result.tick_gaps) > 500  # the UR driver streamed servoJ all along


def test_a_gripper_fault_mid_round_stops_the_arm_and_names_the_reason(scene):
    scenario = load_scenario(HARDWARE, scenario_text=SHORT)

    def overheat_when_scanning(hil, t):
        if _mode(hil) in (Mode.SCAN_MOVE, Mode.PERCEIVE):
            hil.emulator.inject_fault(8)  # gFLT 8: overheating

    with HilDryRun(scenario, *scene, planner=TOP_DOWN) as hil:
        result = hil.run(max_sim_time=20.0, on_step=overheat_when_scanning)
        streaming = hil.arm_driver.enabled
    assert result.stop_reason == GRIPPER_FAULT and "gFLT 8" in result.fault, result
    assert result.servo_stops >= 1 and not streaming  # servoStop sent, streaming ended
    assert result.attempts == []


def test_a_lost_camera_stream_mid_scan_stops_the_arm_and_names_the_reason(scene):
    scenario = load_scenario(HARDWARE, scenario_text=SHORT)

    def unplug_when_scanning(hil, t):
        if _mode(hil) == Mode.SCAN_MOVE:
            hil.camera.lose_stream()

    with HilDryRun(scenario, *scene, planner=TOP_DOWN) as hil:
        result = hil.run(max_sim_time=20.0, on_step=unplug_when_scanning)
    assert result.stop_reason == CAMERA_LOST and "no frame" in result.fault, result
    assert result.servo_stops >= 1
    assert result.driver_faults["arm"] == ""  # stopped by the round, not by a latched fault

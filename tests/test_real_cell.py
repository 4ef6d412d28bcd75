"""``miscgrasp run``: the declutter loop of the hardware scenario, against the HIL dry run's
stand-ins (``--dry-run``) and, through the real path, against fake devices: the checks
before motion, the refusals (nothing moves), the confirmation, a fault stop."""

from __future__ import annotations

import numpy as np
import pytest

from miscgrasp_drake import DIAGRAMS_DIR, cli, real_cell
from miscgrasp_drake.scenario import load_scenario

HARDWARE = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
SIM = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"
#: A short round, as tests/test_hil_dry_run.py's: three views, one attempt. The host
#: watchdog at 5 s instead of the cell's 50 ms: these tests are of the command, and the
#: machines that run them share their cores (a starved stand-in thread holding the
#: interpreter lock stalled the loop's thread for 2.2 s once).
SHORT = """
model_drivers: {ur5: !Ur5RtdeDriver {max_joint_speed: 1.2, watchdog_timeout: 5.0}}
grasping: {max_attempts: 1, wrist_scan: {views: 3}}
"""


def test_the_hardware_scenario_ships_the_simulations_release_and_detection():
    sim, hw = load_scenario(SIM).grasping, load_scenario(HARDWARE).grasping
    assert hw.checkpoint == sim.checkpoint
    assert hw.detection == sim.detection and hw.detection.any_check
    assert hw.quality_threshold == sim.quality_threshold


def test_dry_run_runs_a_round_with_one_line_per_attempt(capsys):
    rc = cli.main(["run", "--dry-run", "--scenario", str(HARDWARE), "--scenario-text", SHORT,
                   "--objects", "2", "--max-time", "90"])
    out = capsys.readouterr().out
    assert rc == real_cell.OK, out
    for name in ("reach", "checkpoint", "arm", "gripper", "camera"):
        assert f"check {name:<12} ok" in out, out
    lines = out.splitlines()
    header = lines.index(real_cell._AttemptPrinter.HEADER)
    assert lines[header + 1].split()[0] == "1" and lines[header + 1].endswith("SUCCESS")
    assert lines[header + 2].startswith("stopped: ATTEMPT_LIMIT; 1 attempt, 1 succeeded")


def _run(capsys, *args):
    rc = cli.main(["run", *args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_a_simulated_scenario_is_refused(capsys):
    rc, out, err = _run(capsys, "--scenario", str(SIM), "--dry-run")
    assert rc == real_cell.REFUSED and "needs one !Ur5RtdeDriver" in err and "demo" in err
    assert "Traceback" not in err


def test_missing_hardware_packages_are_one_line(capsys, monkeypatch):
    monkeypatch.setattr(real_cell, "HARDWARE_MODULES", {  # not installed, wherever this runs
        "ur-rtde": ("miscgrasp_test_no_rtde_control",),
        "pyrealsense2": ("miscgrasp_test_no_pyrealsense2",)})
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE))
    assert rc == real_cell.REFUSED
    assert err.count("\n") == 1 and "ur-rtde and pyrealsense2" in err and "--dry-run" in err


def test_a_place_position_outside_the_box_is_refused_before_anything_connects(capsys,
                                                                              monkeypatch):
    monkeypatch.setattr(real_cell, "check_packages", lambda: None)
    monkeypatch.setattr(real_cell, "connect_devices", lambda *a: pytest.fail("connected"))
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE), "--scenario-text",
                        "grasping: {place_position: [0.45, 0.42, 1.5]}")
    assert rc == real_cell.REFUSED, out + err
    assert "check reach        FAILED" in out and "place_position" in out
    assert "nothing moved" in err


def test_a_controller_that_cannot_be_reached_is_one_line(capsys, monkeypatch):
    import sys
    import types

    def refuse(*args):
        raise RuntimeError("ur_rtde: Connection refused")

    for name, cls in (("rtde_receive", "RTDEReceiveInterface"),
                      ("rtde_control", "RTDEControlInterface")):
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**{cls: refuse}))
    monkeypatch.setattr(real_cell, "check_packages", lambda: None)
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE))
    assert rc == real_cell.REFUSED, out + err
    assert "cannot connect to the UR controller" in err and "nothing moved" in err
    assert err.count("\n") == 1


# ---- the real path against fake devices -----------------------------------------------------

class _Receive:
    """The dry-run UR's state, with a protective stop after ``stop_after`` reads of it."""

    def __init__(self, receive, stop_after=None, protective=False):
        self._receive, self._stop_after, self._reads = receive, stop_after, 0
        self._protective = protective

    def isProtectiveStopped(self):  # noqa: N802
        self._reads += 1
        return self._protective or (self._stop_after is not None and
                                    self._reads > self._stop_after)

    def __getattr__(self, name):
        return getattr(self._receive, name)


@pytest.fixture
def fake_devices(monkeypatch):
    """``connect_devices`` returns the dry-run UR, a Modbus client of the gripper emulator
    and a camera that sees a flat table; ``devices["servo"]`` counts the servoJ calls."""
    from miscgrasp_drake.hardware.dry_run import StaticFrameSource, dry_run_ur
    from miscgrasp_drake.hardware.robotiq_emulator import RobotiqEmulator
    from miscgrasp_drake.hardware.robotiq_modbus import RobotiqModbusClient
    from miscgrasp_drake.hardware.ur_rtde_driver import UrRtdeClients

    emulator = RobotiqEmulator(object_opening=None)
    host, port = emulator.start_tcp()
    devices = {"stop_after": None, "protective": False}

    def connect(scenario, names):
        arm, gripper, camera = names
        ur = dry_run_ur()
        devices["control"] = ur.control
        gripper_config = scenario.model_drivers[gripper]
        gripper_config.tcp_host, gripper_config.tcp_port = host, port
        return {arm: UrRtdeClients(control=ur.control, receive=_Receive(
                    ur.receive, devices["stop_after"], devices["protective"])),
                gripper: RobotiqModbusClient.from_config(gripper_config),
                camera: StaticFrameSource(depth=0.7)}

    monkeypatch.setattr(real_cell, "check_packages", lambda: None)
    monkeypatch.setattr(real_cell, "connect_devices", connect)
    yield devices
    emulator.stop()


def test_a_protective_stop_fails_the_checks_and_nothing_moves(capsys, fake_devices):
    fake_devices["protective"] = True
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE), "--yes")
    assert rc == real_cell.REFUSED, out + err
    assert "check arm          FAILED" in out and "protective stop" in out
    assert "check gripper      ok" in out and "check camera       ok" in out
    assert fake_devices["control"].servo_calls == 0


def test_check_only_moves_nothing(capsys, fake_devices):
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE), "--check-only")
    assert rc == real_cell.OK, out + err
    assert "checks passed; nothing moved" in out
    assert fake_devices["control"].servo_calls == 0


def test_without_confirmation_nothing_moves(capsys, fake_devices, monkeypatch):
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE), "--scenario-text", SHORT)
    assert rc == real_cell.REFUSED, out + err
    assert "confirm with --yes" in err
    assert fake_devices["control"].servo_calls == 0


def test_a_protective_stop_mid_round_stops_the_arm_with_exit_3(capsys, fake_devices):
    """The real path's round (``RealCellRound``, the dry run's loop on the connected
    devices): a protective stop two seconds in ends it, the arm stopped."""
    fake_devices["stop_after"] = 250  # ticks at 125 Hz
    rc, out, err = _run(capsys, "--scenario", str(HARDWARE), "--yes", "--scenario-text",
                        SHORT + "simulator_config: {target_realtime_rate: 1.0}")
    assert rc == real_cell.FAULT_STOP, out + err
    assert "stopped: ARM_FAULT (UR5 stopped: robot protective stop" in out, out
    assert out.rstrip().endswith("the arm was stopped")
    assert fake_devices["control"].servo_calls > 100  # it streamed until the stop


def test_exit_codes_follow_the_stop():
    from miscgrasp_drake.hil_dry_run import HilResult

    def result(reason, attempts):
        return HilResult(attempts, reason, "", 1.0, 1.0, np.zeros(0), {}, 0, [], 0, 1)

    assert real_cell.exit_code(result("CLEAR", [{"outcome": "SUCCESS"}])) == 0
    assert real_cell.exit_code(result("NO_GRASP", [])) == 1
    for reason in real_cell.FAULT_STOPS:
        assert real_cell.exit_code(result(reason, [{"outcome": "SUCCESS"}])) == 3

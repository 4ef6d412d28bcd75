"""Robotiq 2F-85 client and driver against the real Modbus emulator server on 127.0.0.1."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from miscgrasp_drake.driver_configs import RobotiqModbusDriver
from miscgrasp_drake.hardware.robotiq_emulator import RobotiqEmulator
from miscgrasp_drake.hardware.robotiq_modbus import (
    MAX_OPENING,
    RobotiqCommand,
    RobotiqCommunicationError,
    RobotiqDriver,
    RobotiqFaultError,
    RobotiqModbusClient,
    RobotiqStatus,
    byte_to_force,
    fault_message,
    force_to_byte,
    opening_to_position,
    position_to_opening,
)
from miscgrasp_drake.hardware.safety import SafetyError

ACTIVATION_TIME = 0.2  # s, shorter than the default 0.5 to keep tests quick


def wait_until(predicate, timeout: float = 3.0, period: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    raise AssertionError(f"condition not met within {timeout} s")


@pytest.fixture
def rigs():
    made = []
    yield made
    for rig in made:
        rig.driver.close()


@pytest.fixture
def emulator():
    emu = RobotiqEmulator(activation_time=ACTIVATION_TIME, object_opening=0.04)
    emu.start_tcp()
    yield emu
    emu.stop()


def config_for(emu: RobotiqEmulator, **kwargs) -> RobotiqModbusDriver:
    host, port = emu._address
    return RobotiqModbusDriver(
        tcp_host=host, tcp_port=port, speed=0.15, activation_timeout=2.0, **kwargs
    )


@pytest.fixture
def client(emulator):
    c = RobotiqModbusClient.from_config(config_for(emulator))
    c.connect()
    yield c
    c.close()


# ---- registers and conversions


def test_register_packing_matches_the_manual_example():
    # Manual p.78: 09 10 03E8 0003 06 0900 0000 FFFF = activate, open at full speed and force.
    command = RobotiqCommand(rACT=1, rGTO=1, rPR=0, rSP=255, rFR=255)
    assert command.to_registers() == [0x0900, 0x0000, 0xFFFF]
    assert RobotiqCommand.from_registers([0x0900, 0x0000, 0xFFFF]) == command
    status = RobotiqStatus.from_registers([0xF900, 0x0AE6, 0x7B17])
    assert (status.gACT, status.gGTO, status.gSTA, status.gOBJ) == (1, 1, 3, 3)
    assert (status.gFLT, status.gPR, status.gPO, status.gCU) == (10, 0xE6, 0x7B, 0x17)
    assert status.to_registers() == [0xF900, 0x0AE6, 0x7B17]


def test_conversions():
    assert opening_to_position(MAX_OPENING) == 3 and opening_to_position(0.0) == 230
    assert position_to_opening(3) == pytest.approx(0.085)
    assert position_to_opening(230) == 0.0 and position_to_opening(255) == 0.0
    for width in (0.0, 0.021, 0.05, 0.085):
        assert position_to_opening(opening_to_position(width)) == pytest.approx(
            width, abs=0.085 / 227
        )
    assert force_to_byte(20.0) == 0 and force_to_byte(235.0) == 255 and force_to_byte(1000) == 255
    assert byte_to_force(force_to_byte(100.0)) == pytest.approx(100.0, abs=1.0)
    assert "1 s" in fault_message(9) and "unknown" in fault_message(4)


# ---- client against the emulator


def test_activation_sequence(client, emulator):
    assert not client.read_status().is_activated
    t0 = time.monotonic()
    status = client.activate(timeout=2.0)
    elapsed = time.monotonic() - t0
    assert status.is_activated and status.gACT == 1 and status.gFLT == 0
    assert ACTIVATION_TIME * 0.9 <= elapsed < ACTIVATION_TIME + 1.0
    assert status.opening == pytest.approx(MAX_OPENING)  # the sweep ends open


def test_move_to_position_and_object_detection(client, emulator):
    client.activate(timeout=2.0)
    emulator.set_object(None)
    client.move(0.06, speed=0.15, force=60)
    status = wait_until(lambda: (s := client.read_status()).gOBJ and s)
    assert status.gOBJ == 3 and not status.object_detected
    assert status.opening == pytest.approx(0.06, abs=0.001)
    emulator.set_object(0.03)
    client.move(0.0, speed=0.15, force=60)
    status = wait_until(lambda: (s := client.read_status()).gOBJ and s)
    assert status.gOBJ == 2 and status.object_detected
    assert status.opening == pytest.approx(0.03, abs=0.001)
    assert status.gCU > 0


def test_comm_gap_sets_fault_9(client):
    client.activate(timeout=2.0)
    time.sleep(1.1)
    assert client.read_status().gFLT == 9
    client.move(0.05)  # the next write clears it
    assert client.read_status().gFLT == 0


def test_command_without_activation_gives_fault_7(client):
    client.write_command(RobotiqCommand(rACT=0, rGTO=1, rPR=100))
    assert client.read_status().gFLT == 7


def test_timeout_when_gripper_goes_silent(client, emulator):
    emulator.set_silent(True)
    t0 = time.monotonic()
    with pytest.raises(RobotiqCommunicationError, match="No response"):
        client.read_status()
    assert time.monotonic() - t0 < 1.0  # 0.2 s timeout, no retries


def test_connect_refused_is_clear():
    emu = RobotiqEmulator()
    host, port = emu.start_tcp()
    emu.stop()
    c = RobotiqModbusClient.from_config(RobotiqModbusDriver(tcp_host=host, tcp_port=port))
    with pytest.raises(RobotiqCommunicationError, match="cannot connect"):
        c.connect()


# ---- the Drake driver


class Rig:
    def __init__(self, emu: RobotiqEmulator, **config_kwargs):
        self.config = config_for(emu, **config_kwargs)
        self.client = RobotiqModbusClient.from_config(self.config)
        self.driver = RobotiqDriver(config=self.config, client=self.client)
        self.simulator = Simulator(self.driver)
        self.context = self.simulator.get_mutable_context()
        self.simulator.set_target_realtime_rate(1.0)  # the emulator runs on the wall clock
        self.command(MAX_OPENING, 50.0)
        self.simulator.Initialize()

    def command(self, opening: float, force: float | None = None) -> None:
        self.driver.GetInputPort("position").FixValue(self.context, [opening])
        if force is not None:
            self.driver.GetInputPort("force_limit").FixValue(self.context, [force])

    def advance(self, duration: float) -> None:
        self.simulator.ResetStatistics()  # pace from now: enable() may have taken a while
        self.simulator.AdvanceTo(self.context.get_time() + duration)

    def opening(self) -> float:
        return float(self.driver.GetOutputPort("position_measured").Eval(self.context)[0])

    def detected(self) -> float:
        return float(self.driver.GetOutputPort("object_detected").Eval(self.context)[0])


def test_driver_writes_nothing_before_enable(emulator, rigs):
    rig = Rig(emulator)
    rigs.append(rig)
    rig.command(0.0)
    rig.advance(0.1)
    status = emulator.status()
    assert status.gSTA == 0 and status.gGTO == 0  # polled, never commanded
    assert emulator.requests >= 5
    assert rig.opening() == pytest.approx(MAX_OPENING)


def test_driver_activates_moves_and_detects_object(emulator, rigs):
    rig = Rig(emulator)
    rigs.append(rig)
    rig.driver.enable()  # activates (the jaws sweep)
    assert emulator.status().is_activated
    rig.command(0.07, force=100.0)
    rig.advance(0.3)
    assert rig.opening() == pytest.approx(0.07, abs=0.001)
    assert rig.detected() == 0.0
    rig.command(0.0)
    rig.advance(0.5)
    assert rig.opening() == pytest.approx(0.04, abs=0.001)  # stopped on the object
    assert rig.detected() == 1.0
    assert emulator.status().gPR == 230 and emulator.model.command.rFR == force_to_byte(100.0)


def test_driver_fault_raises_and_latches(emulator, rigs):
    rig = Rig(emulator)
    rigs.append(rig)
    rig.driver.enable()
    rig.advance(0.05)
    emulator.inject_fault(14)
    with pytest.raises(RobotiqFaultError, match="overcurrent"):
        rig.advance(0.1)
    assert "overcurrent" in rig.driver.fault and not rig.driver.enabled
    with pytest.raises(SafetyError):
        rig.driver.enable()
    rig.driver.reset_fault()
    rig.driver.enable()  # re-activation clears the major fault
    assert emulator.status().gFLT == 0 and rig.driver.enabled


def test_disconnect_mid_motion_stops_with_clear_error_in_bounded_time(emulator, rigs):
    rig = Rig(emulator)
    rigs.append(rig)
    rig.driver.enable()
    emulator.set_object(None)
    rig.command(0.0)
    rig.advance(0.1)
    assert 0.0 < rig.opening() < MAX_OPENING  # moving
    emulator.stop()  # link gone mid-motion
    t0 = time.monotonic()
    with pytest.raises(RobotiqCommunicationError, match="failed on Robotiq 2F-85"):
        rig.advance(1.0)
    assert time.monotonic() - t0 < 0.5
    assert "lost connection" in rig.driver.fault


def test_silent_gripper_latches_without_raising(emulator, rigs):
    rig = Rig(emulator, raise_on_fault=False)
    rigs.append(rig)
    rig.driver.enable()
    rig.advance(0.05)
    emulator.set_silent(True)
    t0 = time.monotonic()
    rig.advance(0.3)  # keeps running; no further writes
    assert time.monotonic() - t0 < 3.0
    assert "lost connection" in rig.driver.fault
    emulator.set_silent(False)
    n = emulator.model.command
    rig.command(0.01)
    rig.advance(0.1)
    assert emulator.model.command == n  # latched: the new target was not written
    assert np.isfinite(rig.opening())


def test_emulator_over_a_pseudo_terminal():
    pytest.importorskip("serial", reason="the RTU-over-pty emulator needs pyserial")
    with RobotiqEmulator(activation_time=ACTIVATION_TIME) as emu:
        device = emu.start_pty()
        c = RobotiqModbusClient.from_config(RobotiqModbusDriver(serial_port=device, timeout=0.5))
        c.connect()
        try:
            assert c.activate(timeout=2.0).is_activated
        finally:
            c.close()

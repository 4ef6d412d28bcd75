"""UR5 ur_rtde driver against a fake client pair at the ur_rtde boundary; safety functions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from miscgrasp_drake.driver_configs import Ur5RtdeDriver
from miscgrasp_drake.hardware.safety import (
    ChangeMonitor,
    Fault,
    SafetyError,
    SafetyGate,
    Watchdog,
    WorkspaceBox,
    clamp_to_limits,
    limit_step,
    require_finite,
)
from miscgrasp_drake.hardware.ur5_kinematics import ur5_forward_kinematics, ur5_tcp_positions
from miscgrasp_drake.hardware.ur_rtde_driver import (
    Ur5RtdeDriverSystem,
    UrRtdeClients,
    UrRtdeFaultError,
    connect_ur_rtde,
)

# A reachable pose in front of the robot (flange about 0.49 m out, 0.3 m up).
Q_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class FakeReceive:
    """RTDEReceiveInterface look-alike; the robot tracks servoJ targets perfectly."""

    def __init__(self, q):
        self.q = np.array(q, dtype=float)
        self.qd = np.zeros(6)
        self.connected = True
        self.protective_stop = False
        self.safety_mode = 1

    def isConnected(self):  # noqa: N802 (ur_rtde names)
        return self.connected

    def getActualQ(self):  # noqa: N802
        if not self.connected:
            raise RuntimeError("RTDE receive: not connected")
        return list(self.q)

    def getActualQd(self):  # noqa: N802
        return list(self.qd)

    def isProtectiveStopped(self):  # noqa: N802
        return self.protective_stop

    def getSafetyMode(self):  # noqa: N802
        return self.safety_mode


class FakeControl:
    """RTDEControlInterface look-alike that records calls; servoJ 'blocks' for its time."""

    def __init__(self, receive: FakeReceive, clock: FakeClock):
        self.receive = receive
        self.clock = clock
        self.calls: list[tuple] = []
        self.connected = True

    def _record(self, name, *args):
        self.calls.append((name, *args))

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]

    def servo_targets(self) -> np.ndarray:
        return np.array([c[1] for c in self.calls if c[0] == "servoJ"])

    def isConnected(self):  # noqa: N802
        return self.connected

    def servoJ(self, q, speed, acceleration, time, lookahead, gain):  # noqa: N802
        if not self.connected:
            raise RuntimeError("RTDE control: not connected")
        self._record("servoJ", list(q), speed, acceleration, time, lookahead, gain)
        self.receive.q = np.array(q)
        self.clock.now += time

    def servoStop(self, a=10.0):  # noqa: N802
        self._record("servoStop", a)

    def setWatchdog(self, min_frequency=10.0):  # noqa: N802
        self._record("setWatchdog", min_frequency)

    def kickWatchdog(self):  # noqa: N802
        self._record("kickWatchdog")

    def initPeriod(self):  # noqa: N802
        self._record("initPeriod")
        return 0.0

    def waitPeriod(self, t_start):  # noqa: N802
        self._record("waitPeriod", t_start)


def make_fake_ur(q0=Q_HOME):
    clock = FakeClock()
    receive = FakeReceive(q0)
    control = FakeControl(receive, clock)
    return UrRtdeClients(control=control, receive=receive), clock


class Rig:
    """The driver alone in a simulator with a fixed command input."""

    def __init__(self, config: Ur5RtdeDriver | None = None, q0=Q_HOME):
        self.config = config or Ur5RtdeDriver(frequency=125.0, max_joint_speed=0.5)
        self.clients, self.clock = make_fake_ur(q0)
        self.control, self.receive = self.clients.control, self.clients.receive
        self.driver = Ur5RtdeDriverSystem(
            config=self.config, clients=self.clients, clock=self.clock
        )
        self.simulator = Simulator(self.driver)
        self.context = self.simulator.get_mutable_context()
        self.command(q0)
        self.simulator.Initialize()

    def command(self, q) -> None:
        self.driver.get_input_port().FixValue(self.context, np.asarray(q, dtype=float))

    def advance(self, duration: float) -> None:
        self.simulator.AdvanceTo(self.context.get_time() + duration)

    def output(self, name: str) -> np.ndarray:
        return self.driver.GetOutputPort(name).Eval(self.context)


# ---- pure safety pieces


def test_require_finite_rejects_nan_and_inf():
    assert np.allclose(require_finite([1, 2]), [1, 2])
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(SafetyError, match="NaN or inf"):
            require_finite(bad)


def test_clamp_and_step_limit():
    assert np.allclose(clamp_to_limits([-5, 0, 5], -1, 1), [-1, 0, 1])
    q = limit_step([1.0, -1.0, 0.001], [0.0, 0.0, 0.0], 0.5, 0.01)
    assert np.allclose(q, [0.005, -0.005, 0.001])


def test_workspace_box():
    box = WorkspaceBox((-1, -1, 0), (1, 1, 1))
    assert box.contains([0, 0, 0.5])
    assert not box.contains([0, 0, -0.01])
    assert not box.contains([np.nan, 0, 0.5])


def test_watchdog_and_change_monitor():
    clock = FakeClock()
    dog = Watchdog(0.1, clock)
    assert not dog.expired()  # not armed before the first kick
    dog.kick()
    clock.now += 0.05
    assert not dog.expired()
    clock.now += 0.06
    assert dog.expired()
    hold = ChangeMonitor(0.2, clock)
    assert not hold.update([1.0])
    clock.now += 0.3
    assert hold.update([1.0])
    assert not hold.update([2.0])
    assert not ChangeMonitor(0.0, clock).update([1.0])  # disabled


def test_gate_latches_until_reset():
    gate = SafetyGate()
    assert not gate.enabled
    gate.enable()
    assert gate.enabled
    assert gate.latch(Fault.WATCHDOG, "late")
    assert not gate.latch(Fault.DISCONNECTED)  # first fault wins
    assert not gate.enabled and "stalled" in gate.fault_message
    with pytest.raises(SafetyError, match="reset first"):
        gate.enable()
    gate.reset()
    assert not gate.enabled  # reset does not re-enable
    gate.enable()
    assert gate.enabled


def test_ur5_forward_kinematics_known_poses():
    p_flange, _ = ur5_tcp_positions(np.zeros(6))
    # Zero pose: arm stretched along -x; y = -(d4 + d6), z = d1 - d5.
    assert np.allclose(p_flange, [-0.81725, -0.19145, -0.005491], atol=1e-6)
    X = ur5_forward_kinematics([math.pi / 2, 0, 0, 0, 0, 0])
    assert np.allclose(X[:3, 3], [0.19145, -0.81725, -0.005491], atol=1e-6)
    _, p_tcp = ur5_tcp_positions(np.zeros(6), tcp_offset=[0, 0, 0.1])
    # At zero the flange z axis points along -y of the base.
    assert np.allclose(p_tcp - p_flange, [0.0, -0.1, 0.0], atol=1e-9)


def test_config_validation():
    Ur5RtdeDriver().validate()
    for bad in (dict(servoj_lookahead=0.01), dict(servoj_gain=50.0), dict(max_joint_speed=4.0)):
        with pytest.raises(ValueError):
            Ur5RtdeDriver(**bad).validate()


def test_connect_without_ur_rtde_is_a_clear_error():
    try:
        import rtde_control  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="ur-rtde"):
            connect_ur_rtde(Ur5RtdeDriver())
    else:
        pytest.skip("ur-rtde is installed here")


# ---- the driver system


def test_outputs_report_measured_state_and_nothing_sent_before_enable():
    rig = Rig()
    rig.receive.qd = np.arange(6) * 0.01
    rig.command(Q_HOME + 0.3)
    rig.advance(0.1)
    assert rig.control.calls == []  # not a single control call before enable()
    assert np.allclose(rig.output("position_measured"), Q_HOME)
    assert np.allclose(rig.output("velocity_estimated"), np.arange(6) * 0.01)
    assert np.allclose(rig.output("state_estimated"), np.concatenate([Q_HOME, np.arange(6) * 0.01]))


def test_streams_rate_limited_servoj_after_enable():
    rig = Rig()
    rig.command(Q_HOME + np.array([0.2, 0, 0, 0, 0, -0.2]))
    rig.driver.enable()
    rig.advance(0.2)
    names = rig.control.names()
    assert names[:3] == ["initPeriod", "setWatchdog", "servoJ"]
    assert names.count("setWatchdog") == 1
    assert names.count("servoJ") == names.count("kickWatchdog") >= 20
    servo = [c for c in rig.control.calls if c[0] == "servoJ"]
    assert all(c[2:] == (0.0, 0.0, 1 / 125, 0.1, 300.0) for c in servo)
    targets = np.vstack([Q_HOME, rig.control.servo_targets()])
    step_cap = 0.5 / 125
    assert np.max(np.abs(np.diff(targets, axis=0))) <= step_cap + 1e-12
    assert np.isclose(np.max(np.abs(np.diff(targets, axis=0))), step_cap)  # it is moving
    assert targets[-1][0] < Q_HOME[0] + 0.2  # not there yet: 0.2 rad at 0.5 rad/s takes 0.4 s


def test_command_clamped_to_joint_limits():
    config = Ur5RtdeDriver(max_joint_speed=3.0, joint_upper=[1.0, 6.28, 3.14, 6.28, 6.28, 6.28])
    rig = Rig(config, q0=Q_HOME + np.array([0.95, 0, 0, 0, 0, 0]))
    rig.command(Q_HOME + np.array([2.0, 0, 0, 0, 0, 0]))
    rig.driver.enable()
    rig.advance(0.1)
    assert np.max(rig.control.servo_targets()[:, 0]) == pytest.approx(1.0)


def test_nan_command_rejected_and_latched():
    rig = Rig(Ur5RtdeDriver(raise_on_fault=False))
    rig.driver.enable()
    rig.advance(0.05)
    n_sent = rig.control.names().count("servoJ")
    rig.command(np.array([np.nan, 0, 0, 0, 0, 0]))
    rig.advance(0.05)
    assert rig.control.names().count("servoJ") == n_sent
    assert rig.control.names()[-1] == "servoStop"
    assert "non-finite" in rig.driver.fault and not rig.driver.enabled
    rig.command(Q_HOME)
    rig.advance(0.05)
    assert rig.control.names().count("servoJ") == n_sent  # stays latched
    with pytest.raises(SafetyError):
        rig.driver.enable()
    rig.driver.reset_fault()
    rig.driver.enable()
    rig.advance(0.05)
    assert rig.control.names().count("servoJ") > n_sent


def test_nan_raises_by_default():
    rig = Rig()
    rig.driver.enable()
    rig.advance(0.02)
    rig.command(np.full(6, np.inf))
    with pytest.raises(UrRtdeFaultError, match="non-finite"):
        rig.advance(0.02)
    assert rig.control.names()[-1] == "servoStop"


def test_fault_before_streaming_sends_nothing():
    rig = Rig()
    rig.driver.enable()
    rig.command(np.full(6, np.nan))
    with pytest.raises(UrRtdeFaultError):
        rig.advance(0.02)
    assert rig.control.calls == []  # nothing was streamed, so nothing to stop


def test_workspace_violation_latches():
    config = Ur5RtdeDriver(max_joint_speed=3.0, raise_on_fault=False)
    rig = Rig(config)
    rig.command(Q_HOME + np.array([0, 0.6, 0, 0, 0, 0]))  # shoulder down: TCP into the table
    rig.driver.enable()
    rig.advance(0.5)
    assert "workspace" in rig.driver.fault
    p_flange, p_tcp = ur5_tcp_positions(rig.control.servo_targets()[-1], config.tcp_offset)
    assert p_tcp[2] >= config.workspace_lower[2] and p_flange[2] >= config.workspace_lower[2]
    assert rig.control.names()[-1] == "servoStop"


def test_watchdog_fires_when_ticks_stop_arriving():
    rig = Rig(Ur5RtdeDriver(raise_on_fault=False))
    rig.driver.enable()
    rig.advance(0.05)
    assert not rig.driver.fault
    rig.clock.now += 0.2  # the host loop stalled for 200 ms
    rig.advance(0.01)
    assert "stalled" in rig.driver.fault
    assert rig.control.names()[-1] == "servoStop"


def test_hold_timeout_fires_when_command_stops_changing():
    rig = Rig(Ur5RtdeDriver(command_hold_timeout=0.1, raise_on_fault=False))
    rig.driver.enable()
    for i in range(10):  # a changing command keeps it alive
        rig.command(Q_HOME + 0.001 * i)
        rig.advance(0.02)
    assert not rig.driver.fault
    rig.advance(0.2)  # constant command
    assert "unchanged" in rig.driver.fault
    assert rig.control.names()[-1] == "servoStop"


def test_disconnect_calls_servo_stop_and_latches():
    rig = Rig()
    rig.driver.enable()
    rig.advance(0.05)
    rig.control.connected = False
    with pytest.raises(UrRtdeFaultError, match="lost connection"):
        rig.advance(0.02)
    assert rig.control.names()[-1] == "servoStop"
    rig.control.connected = True
    n_sent = rig.control.names().count("servoJ")
    rig.simulator.Initialize()  # the exception left the simulator mid-step
    rig.advance(0.05)  # latched: still nothing sent
    assert rig.control.names().count("servoJ") == n_sent


def test_receive_exception_is_a_disconnect():
    rig = Rig(Ur5RtdeDriver(raise_on_fault=False))
    rig.driver.enable()
    rig.advance(0.03)
    rig.receive.connected = False
    rig.advance(0.03)
    assert "lost connection" in rig.driver.fault
    assert rig.control.names()[-1] == "servoStop"


def test_protective_stop_latched_and_reseeded_on_enable():
    rig = Rig(Ur5RtdeDriver(raise_on_fault=False))
    rig.command(Q_HOME + 0.1)
    rig.driver.enable()
    rig.advance(0.05)
    rig.receive.protective_stop = True
    rig.advance(0.02)
    assert "protective stop" in rig.driver.fault
    rig.receive.protective_stop = False
    rig.advance(0.05)
    assert "protective stop" in rig.driver.fault  # latched after it clears
    rig.receive.q = Q_HOME - 0.05  # the arm was pushed while stopped
    rig.driver.reset_fault()
    with pytest.raises(SafetyError):
        rig.receive.safety_mode = 3
        rig.driver.enable()
    rig.receive.safety_mode = 1
    rig.driver.enable()
    n = len(rig.control.servo_targets())
    rig.advance(0.02)
    first = rig.control.servo_targets()[n]
    assert np.max(np.abs(first - (Q_HOME - 0.05))) <= 0.5 / 125 + 1e-12  # from getActualQ


def test_safety_mode_fault():
    rig = Rig(Ur5RtdeDriver(raise_on_fault=False))
    rig.driver.enable()
    rig.advance(0.02)
    rig.receive.safety_mode = 5  # safeguard stop
    rig.advance(0.02)
    assert "safety mode" in rig.driver.fault

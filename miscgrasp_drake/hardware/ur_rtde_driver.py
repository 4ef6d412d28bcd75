"""UR5 driver over ur_rtde: streams guarded servoJ targets and reports the measured state.

``ur_rtde`` is imported only by ``connect_ur_rtde``; the system takes the client pair as an
argument, so tests inject fakes with the same method names.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.systems.framework import Context, LeafSystem

from miscgrasp_drake.driver_configs import Ur5RtdeDriver
from miscgrasp_drake.errors import MissingDependencyError
from miscgrasp_drake.hardware.safety import (
    ChangeMonitor,
    Fault,
    GatedDriver,
    SafetyError,
    SafetyGate,
    Watchdog,
    WorkspaceBox,
    clamp_to_limits,
    limit_step,
    require_finite,
)
from miscgrasp_drake.hardware.ur5_kinematics import ur5_tcp_positions

_log = logging.getLogger(__name__)

#: getSafetyMode values in which streaming may continue: 1 normal, 2 reduced (URCL datatypes.h).
SAFE_MODES = frozenset({1, 2})


class UrRtdeFaultError(RuntimeError):
    """The UR driver latched a fault and stopped the arm; the message says which."""


@dataclass
class UrRtdeClients:
    """The ur_rtde pair (or fakes with the same method names)."""

    control: Any  # rtde_control.RTDEControlInterface
    receive: Any  # rtde_receive.RTDEReceiveInterface


def connect_ur_rtde(config: Ur5RtdeDriver) -> UrRtdeClients:
    """Connects to the controller at ``config.hostname`` (needs the ``ur-rtde`` package)."""
    try:
        import rtde_control
        import rtde_receive
    except ImportError as e:
        raise MissingDependencyError(
            "the scenario's !Ur5RtdeDriver (UR5 hardware driver) needs ur-rtde: "
            "pip install 'ur-rtde>=1.6' "
            "(or the project's [hardware] extra)"
        ) from e
    config.validate()
    try:
        receive = rtde_receive.RTDEReceiveInterface(config.hostname, config.frequency)
        control = rtde_control.RTDEControlInterface(config.hostname, config.frequency)
    except RuntimeError as e:
        raise RuntimeError(
            f"cannot connect to the UR controller at {config.hostname}: {e}. Check the network, "
            "that PolyScope is in Remote Control, and that no URCap/fieldbus holds the RTDE "
            "input registers (HARDWARE_FACTS §1)"
        ) from e
    return UrRtdeClients(control=control, receive=receive)


class Ur5RtdeDriverSystem(GatedDriver, LeafSystem):
    """Streams ``servoJ`` to a UR5 at the controller rate, guarded, and reports its state.

    .. pydrake_system::

        name: Ur5RtdeDriverSystem
        input_ports:
        - position
        output_ports:
        - position_measured
        - velocity_estimated
        - state_estimated

    ``position`` is the commanded joint position (6, rad). ``position_measured`` and
    ``velocity_estimated`` are ``getActualQ``/``getActualQd`` from the last tick;
    ``state_estimated`` is both stacked (12). Outputs are held in discrete state.

    Every tick (period ``1/frequency``) reads the robot state. Nothing is sent to the
    controller before ``enable()``. Once enabled, each tick checks the link, the protective
    stop and the safety mode, the host watchdog (gap since the last tick) and optionally a
    command that stopped changing; then it rejects a non-finite command, clamps it to the joint
    limits, caps the step at ``max_joint_speed·dt``, checks the flange and TCP against the
    workspace box, and sends ``servoJ(q, 0, 0, dt, lookahead, gain)`` and ``kickWatchdog()``
    (``setWatchdog`` is installed on the first streamed tick). Any failure latches a fault and
    calls ``servoStop``; with ``raise_on_fault`` the tick raises ``UrRtdeFaultError``. Motion
    resumes only after ``reset_fault()`` and ``enable()``, which re-seeds the command from
    ``getActualQ``. The enable/fault state lives on this object, not in the Context, because
    it mirrors the one physical robot.

    The ticks run in whatever thread advances the simulator; ``config.realtime_priority`` is
    the SCHED_FIFO priority the loop should give that thread (the dry run applies it, with
    ``miscgrasp_drake.realtime.realtime_scheduling``): on a loaded host a thread at normal
    scheduling waited up to 111 ms for a core, past the 50 ms host watchdog.

    Args:
        config: driver settings (validated here).
        clients: the control/receive pair, e.g. from ``connect_ur_rtde``.
        clock: monotonic wall clock (s) for the watchdogs; injectable for tests.
    """

    _device_name = "UR5"

    def __init__(
        self,
        *,
        config: Ur5RtdeDriver,
        clients: UrRtdeClients,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        config.validate()
        self._config = config
        self._control = clients.control
        self._receive = clients.receive
        self._gate = SafetyGate()
        self._watchdog = Watchdog(config.watchdog_timeout, clock)
        self._hold = ChangeMonitor(config.command_hold_timeout, clock)
        self._box = WorkspaceBox(tuple(config.workspace_lower), tuple(config.workspace_upper))
        self._lower = np.asarray(config.joint_lower, dtype=float)
        self._upper = np.asarray(config.joint_upper, dtype=float)
        self._q_previous: np.ndarray | None = None
        self._streaming = False
        self._position_port = self.DeclareVectorInputPort("position", 6)
        self._state_index = self.DeclareDiscreteState(12)
        self.DeclareVectorOutputPort(
            "position_measured",
            6,
            lambda c, out: out.SetFromVector(self._x(c)[:6]),
            {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "velocity_estimated",
            6,
            lambda c, out: out.SetFromVector(self._x(c)[6:]),
            {self.xd_ticket()},
        )
        self.DeclareStateOutputPort("state_estimated", self._state_index)
        self.DeclarePeriodicDiscreteUpdateEvent(config.control_dt, 0.0, self._tick)
        self.DeclareInitializationDiscreteUpdateEvent(self._tick)

    def _x(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    # ---- host-side controls

    def enable(self) -> None:
        """Allows streaming from the next tick on; the command restarts at getActualQ."""
        self._refuse_if_faulted()
        if not (self._control.isConnected() and self._receive.isConnected()):
            raise SafetyError("UR5 not connected")
        if self._receive.isProtectiveStopped():
            raise SafetyError("UR5 is protective-stopped; clear it on the pendant first")
        mode = self._receive.getSafetyMode()
        if mode not in SAFE_MODES:
            raise SafetyError(f"UR5 safety mode is {mode}, not normal")
        q = np.asarray(self._receive.getActualQ(), dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise SafetyError(f"bad measured joint state {q}")
        self._q_previous = q
        self._hold.reset()
        self._watchdog.disarm()
        self._streaming = False
        self._gate.enable()
        _log.info("UR5 enabled at q = %s", np.round(q, 4))

    def disable(self) -> None:
        """Stops streaming (servoStop) without latching a fault."""
        was_streaming = self._streaming
        self._gate.disable()
        self._stop_motion(was_streaming)

    # ---- the tick

    def _stop_motion(self, was_streaming: bool) -> None:
        self._streaming = False
        self._watchdog.disarm()
        if not was_streaming:
            return  # nothing was sent, nothing to stop
        try:
            self._control.servoStop()
        except Exception as e:  # link may be gone; the robot-side watchdog stops it then
            _log.error("servoStop failed: %s", e)

    def _fail(self, fault: Fault, detail: str) -> None:
        was_streaming = self._streaming
        newly = self._gate.latch(fault, detail)
        self._stop_motion(was_streaming)
        if newly and self._config.raise_on_fault:
            raise UrRtdeFaultError(f"UR5 stopped: {self._gate.fault_message}")

    def _read(self) -> tuple[np.ndarray, np.ndarray, bool, int]:
        if not self._receive.isConnected():
            raise ConnectionError("RTDE receive interface disconnected")
        q = np.asarray(self._receive.getActualQ(), dtype=float)
        v = np.asarray(self._receive.getActualQd(), dtype=float)
        return q, v, bool(self._receive.isProtectiveStopped()), int(self._receive.getSafetyMode())

    def _tick(self, context: Context, discrete_state) -> None:
        try:
            q, v, protective_stop, mode = self._read()
        except Exception as e:
            self._fail(Fault.DISCONNECTED, str(e) or type(e).__name__)
            return
        if (
            q.shape != (6,)
            or v.shape != (6,)
            or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)))
        ):
            self._fail(Fault.NON_FINITE_STATE, f"q = {q}, v = {v}")
            return
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(np.concatenate([q, v]))
        if not self._gate.enabled:
            return
        if protective_stop:
            self._fail(Fault.PROTECTIVE_STOP, "isProtectiveStopped() is true")
            return
        if mode not in SAFE_MODES:
            self._fail(Fault.SAFETY_MODE, f"getSafetyMode() = {mode}")
            return
        if self._watchdog.expired():
            self._fail(
                Fault.WATCHDOG,
                f"{self._watchdog.age():.3f} s since the last tick (limit {self._watchdog.timeout} s)",
            )
            return
        try:
            q_desired = require_finite(self._position_port.Eval(context), "ur5.position")
        except SafetyError as e:
            self._fail(Fault.NON_FINITE_COMMAND, str(e))
            return
        if self._hold.update(q_desired):
            self._fail(Fault.COMMAND_STALE, f"unchanged for more than {self._hold.timeout} s")
            return
        q_command = limit_step(
            clamp_to_limits(q_desired, self._lower, self._upper),
            self._q_previous,
            self._config.max_joint_speed,
            self._config.control_dt,
        )
        p_flange, p_tcp = ur5_tcp_positions(q_command, self._config.tcp_offset)
        if not (self._box.contains(p_flange) and self._box.contains(p_tcp)):
            self._fail(Fault.WORKSPACE, f"flange {np.round(p_flange, 3)}, TCP {np.round(p_tcp, 3)}")
            return
        self._send(q_command)

    def _send(self, q_command: np.ndarray) -> None:
        cfg = self._config
        pace = cfg.pace_with_wait_period and hasattr(self._control, "initPeriod")
        try:
            if not self._control.isConnected():
                raise ConnectionError("RTDE control interface disconnected")
            t_start = self._control.initPeriod() if pace else None
            if not self._streaming:
                self._control.setWatchdog(cfg.rtde_watchdog_min_frequency)
                self._streaming = True
            # Positional only (ur_rtde); speed/acceleration are unused by servoJ.
            self._control.servoJ(
                [float(x) for x in q_command],
                0.0,
                0.0,
                cfg.servoj_time,
                cfg.servoj_lookahead,
                cfg.servoj_gain,
            )
            self._control.kickWatchdog()
            if pace:
                self._control.waitPeriod(t_start)
        except Exception as e:
            self._fail(Fault.DISCONNECTED, str(e) or type(e).__name__)
            return
        self._q_previous = q_command
        self._watchdog.kick()

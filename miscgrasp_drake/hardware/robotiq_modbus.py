"""Robotiq 2F-85 over Modbus: register map, a register-level client, and a Drake driver system.

The register map and conversions are pure functions (shared with ``robotiq_emulator``). The
client talks to the gripper through a pymodbus client (RTU over RS485, or TCP for the emulator
and gateways); ``RobotiqDriver`` is the Drake system with the station's gripper ports.

Registers (HARDWARE_FACTS §2):

* command 1000–1002, written with FC16: ``1000 = ACTION<<8`` (rACT b0, rGTO b3, rATR b4,
  rARD b5), ``1001 = rPR``, ``1002 = rSP<<8 | rFR``;
* status 2000–2002, read with FC04: ``2000`` high byte gACT b0, gGTO b3, gSTA b4–5, gOBJ b6–7;
  ``2001`` high byte fault (gFLT low nibble), low byte gPR echo; ``2002`` gPO<<8 | gCU.

Opening ↔ position byte: the linear map ``width = 0.085·(230 − gPO)/227`` (gPO 3 = fully open
at 85 mm, 230 = closed; the typical encoder range after activation). ros-industrial's
``0.087·(230 − gPO)/217`` was not used: it reaches 85 mm at gPO ≈ 18, not at the open stop.
Real grippers differ by a few counts; calibrate ``POSITION_OPEN``/``POSITION_CLOSED`` if needed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, LeafSystem

from miscgrasp_drake.driver_configs import RobotiqModbusDriver
from miscgrasp_drake.hardware.safety import Fault, GatedDriver, SafetyError, SafetyGate

_log = logging.getLogger(__name__)

COMMAND_ADDRESS = 1000
STATUS_ADDRESS = 2000
DEFAULT_SLAVE_ID = 9

MAX_OPENING = 0.085  # m
POSITION_OPEN = 3  # gPO at the open stop
POSITION_CLOSED = 230  # gPO with the fingers touching
MIN_FORCE, MAX_FORCE = 20.0, 235.0  # N, the 2F-85's grip force range
MIN_SPEED, MAX_SPEED = 0.020, 0.150  # m/s [U: manual]

#: gFLT codes (HARDWARE_FACTS §2; texts of 10–15 from the Robotiq manual [U]).
FAULT_MESSAGES = {
    0: "no fault",
    5: "action delayed: activation must complete first",
    7: "activation bit (rACT) must be set prior to action",
    8: "maximum operating temperature exceeded, wait for cool-down",
    9: "no communication for at least 1 s",
    10: "under minimum operating voltage",
    11: "automatic release in progress",
    12: "internal processor fault",
    13: "activation fault, check that nothing obstructs the jaws",
    14: "overcurrent triggered",
    15: "automatic release completed",
}
#: Faults after which the gripper must not be commanded until it is re-activated.
MAJOR_FAULTS = frozenset({8, 10, 11, 12, 13, 14, 15})

STA_RESET, STA_ACTIVATING, STA_ACTIVATED = 0, 1, 3
OBJ_MOVING, OBJ_CONTACT_OPENING, OBJ_CONTACT_CLOSING, OBJ_AT_POSITION = 0, 1, 2, 3


def fault_message(code: int) -> str:
    return FAULT_MESSAGES.get(code, f"unknown fault code {code}")


def _byte(x: float) -> int:
    return int(np.clip(round(float(x)), 0, 255))


def opening_to_position(opening: float) -> int:
    """Opening (m) → rPR byte (clamped to 0…255)."""
    scale = (POSITION_CLOSED - POSITION_OPEN) / MAX_OPENING
    return _byte(POSITION_CLOSED - float(np.clip(opening, 0.0, MAX_OPENING)) * scale)


def position_to_opening(position: int) -> float:
    """gPO byte → opening (m), clamped to [0, MAX_OPENING]."""
    width = MAX_OPENING * (POSITION_CLOSED - position) / (POSITION_CLOSED - POSITION_OPEN)
    return float(np.clip(width, 0.0, MAX_OPENING))


def force_to_byte(force: float) -> int:
    """Grip force (N, clamped to 20…235) → rFR byte."""
    f = float(np.clip(force, MIN_FORCE, MAX_FORCE))
    return _byte((f - MIN_FORCE) / (MAX_FORCE - MIN_FORCE) * 255)


def byte_to_force(value: int) -> float:
    return MIN_FORCE + value / 255 * (MAX_FORCE - MIN_FORCE)


def speed_to_byte(speed: float) -> int:
    """Jaw speed (m/s, clamped to 0.02…0.15) → rSP byte."""
    v = float(np.clip(speed, MIN_SPEED, MAX_SPEED))
    return _byte((v - MIN_SPEED) / (MAX_SPEED - MIN_SPEED) * 255)


def byte_to_speed(value: int) -> float:
    return MIN_SPEED + value / 255 * (MAX_SPEED - MIN_SPEED)


@dataclass(frozen=True)
class RobotiqCommand:
    """The three command registers."""

    rACT: int = 0
    rGTO: int = 0
    rATR: int = 0
    rARD: int = 0
    rPR: int = 0
    rSP: int = 0
    rFR: int = 0

    def to_registers(self) -> list[int]:
        action = (
            (self.rACT & 1) | (self.rGTO & 1) << 3 | (self.rATR & 1) << 4 | (self.rARD & 1) << 5
        )
        return [action << 8, self.rPR & 0xFF, (self.rSP & 0xFF) << 8 | (self.rFR & 0xFF)]

    @classmethod
    def from_registers(cls, regs) -> RobotiqCommand:
        action = regs[0] >> 8
        return cls(
            rACT=action & 1,
            rGTO=action >> 3 & 1,
            rATR=action >> 4 & 1,
            rARD=action >> 5 & 1,
            rPR=regs[1] & 0xFF,
            rSP=regs[2] >> 8 & 0xFF,
            rFR=regs[2] & 0xFF,
        )


@dataclass(frozen=True)
class RobotiqStatus:
    """The three status registers, decoded."""

    gACT: int = 0
    gGTO: int = 0
    gSTA: int = 0
    gOBJ: int = 0
    gFLT: int = 0
    gPR: int = 0
    gPO: int = 0
    gCU: int = 0

    @classmethod
    def from_registers(cls, regs) -> RobotiqStatus:
        status = regs[0] >> 8
        return cls(
            gACT=status & 1,
            gGTO=status >> 3 & 1,
            gSTA=status >> 4 & 3,
            gOBJ=status >> 6 & 3,
            gFLT=regs[1] >> 8 & 0x0F,
            gPR=regs[1] & 0xFF,
            gPO=regs[2] >> 8 & 0xFF,
            gCU=regs[2] & 0xFF,
        )

    def to_registers(self) -> list[int]:
        status = (
            (self.gACT & 1) | (self.gGTO & 1) << 3 | (self.gSTA & 3) << 4 | (self.gOBJ & 3) << 6
        )
        return [
            status << 8,
            (self.gFLT & 0x0F) << 8 | (self.gPR & 0xFF),
            (self.gPO & 0xFF) << 8 | (self.gCU & 0xFF),
        ]

    @property
    def is_activated(self) -> bool:
        return self.gSTA == STA_ACTIVATED

    @property
    def opening(self) -> float:
        return position_to_opening(self.gPO)

    @property
    def object_detected(self) -> bool:
        return self.gOBJ in (OBJ_CONTACT_OPENING, OBJ_CONTACT_CLOSING)

    @property
    def fault_message(self) -> str:
        return fault_message(self.gFLT)


# --------------------------------------------------------------------------------------------
# Client


class RobotiqError(RuntimeError):
    """Base class of gripper errors."""


class RobotiqCommunicationError(RobotiqError):
    """No (valid) answer from the gripper within the timeout, or the link is down."""


class RobotiqFaultError(RobotiqError):
    """The gripper reports a fault (gFLT) or lost its activation."""


class RobotiqModbusClient:
    """Register-level access to one 2F-85 through a pymodbus sync client.

    Every call is bounded by the pymodbus client's timeout (build it with ``retries=0``, as
    ``from_config`` does) and raises ``RobotiqCommunicationError`` instead of returning junk.

    Args:
        modbus_client: a connected-or-connectable ``pymodbus.client.ModbusSerialClient`` or
            ``ModbusTcpClient`` (anything with ``connect``, ``close``,
            ``read_input_registers`` and ``write_registers`` in the pymodbus ≥3.10 spelling).
        slave_id: Modbus device id of the gripper (9 by default on the 2F-85).
        description: where it is, for error messages.
    """

    def __init__(self, modbus_client, *, slave_id: int = DEFAULT_SLAVE_ID, description: str = ""):
        self._client = modbus_client
        self._io_lock = threading.Lock()  # the pymodbus sync client is not thread-safe
        self.slave_id = slave_id
        self.description = description or repr(modbus_client)

    @classmethod
    def from_config(cls, config: RobotiqModbusDriver) -> RobotiqModbusClient:
        """Builds (does not connect) a TCP client if ``config.tcp_host`` is set, else RTU."""
        from pymodbus import FramerType
        from pymodbus.client import ModbusSerialClient, ModbusTcpClient

        if config.tcp_host:
            client = ModbusTcpClient(
                config.tcp_host, port=config.tcp_port, timeout=config.timeout, retries=0
            )
            where = f"tcp://{config.tcp_host}:{config.tcp_port}"
        else:
            client = ModbusSerialClient(
                config.serial_port,
                framer=FramerType.RTU,
                baudrate=config.baudrate,
                bytesize=8,
                parity="N",
                stopbits=1,
                timeout=config.timeout,
                retries=0,
            )
            where = f"{config.serial_port} @ {config.baudrate} baud"
        return cls(client, slave_id=config.slave_id, description=f"Robotiq 2F-85 at {where}")

    def connect(self) -> None:
        try:
            ok = self._client.connect()
        except Exception as e:  # pymodbus / pyserial raise various types
            raise RobotiqCommunicationError(f"cannot open {self.description}: {e}") from e
        if not ok:
            raise RobotiqCommunicationError(f"cannot connect to {self.description}")

    def close(self) -> None:
        try:
            self._client.close()
        except Exception as e:
            _log.warning("closing %s: %s", self.description, e)

    def _checked(self, what: str, call: Callable):
        try:
            with self._io_lock:
                response = call()
        except Exception as e:  # ConnectionException, ModbusIOException, OSError, ...
            raise RobotiqCommunicationError(f"{what} failed on {self.description}: {e}") from e
        if response is None or response.isError():
            raise RobotiqCommunicationError(
                f"{what} got an error reply from {self.description}: {response}"
            )
        return response

    def read_status(self) -> RobotiqStatus:
        """Reads 2000–2002 with FC04."""
        response = self._checked(
            "reading status",
            lambda: self._client.read_input_registers(
                STATUS_ADDRESS, count=3, device_id=self.slave_id
            ),
        )
        if len(response.registers) != 3:
            raise RobotiqCommunicationError(
                f"short status reply from {self.description}: {response.registers}"
            )
        return RobotiqStatus.from_registers(response.registers)

    def write_command(self, command: RobotiqCommand) -> None:
        """Writes 1000–1002 with FC16."""
        regs = command.to_registers()
        self._checked(
            "writing command",
            lambda: self._client.write_registers(COMMAND_ADDRESS, regs, device_id=self.slave_id),
        )

    def activate(
        self,
        *,
        timeout: float = 10.0,
        poll_period: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> RobotiqStatus:
        """Resets, then activates (the jaws sweep fully!) and waits until gSTA == 3.

        rGTO stays 0, so the gripper does not start a move by itself afterwards.
        """
        self.write_command(RobotiqCommand())  # rACT 0: clears faults, gives the rising edge
        self.write_command(RobotiqCommand(rACT=1))
        deadline = clock() + timeout
        while True:
            status = self.read_status()
            if status.gFLT in MAJOR_FAULTS:
                raise RobotiqFaultError(
                    f"activation failed: gFLT {status.gFLT} ({status.fault_message})"
                )
            if status.is_activated:
                _log.info("%s activated", self.description)
                return status
            if clock() > deadline:
                raise RobotiqFaultError(
                    f"activation did not finish within {timeout} s (gSTA {status.gSTA})"
                )
            sleep(poll_period)

    def move(self, opening: float, *, speed: float = 0.05, force: float = 50.0) -> None:
        """Starts a move to ``opening`` (m) at ``speed`` (m/s) with at most ``force`` (N)."""
        self.write_command(
            RobotiqCommand(
                rACT=1,
                rGTO=1,
                rPR=opening_to_position(opening),
                rSP=speed_to_byte(speed),
                rFR=force_to_byte(force),
            )
        )


# --------------------------------------------------------------------------------------------
# Drake system


class RobotiqPoller:
    """Polls the gripper on a background thread and writes the pending command when it changes.

    Keeps Modbus I/O (and its timeouts) out of the Drake loop, which may also run the arm at
    125–500 Hz, and keeps traffic flowing between simulator runs (gFLT 9 after 1 s without).

    Args:
        client: the gripper client (its calls are serialized by the client's lock).
        period: poll period (s).
        clock: monotonic clock (s).
    """

    def __init__(
        self,
        client: RobotiqModbusClient,
        *,
        period: float,
        clock: Callable[[], float] = time.monotonic,
    ):
        self._client = client
        self._period = period
        self._clock = clock
        self._lock = threading.Lock()
        self._command: RobotiqCommand | None = None
        self._written: RobotiqCommand | None = None
        self._status: RobotiqStatus | None = None
        self._status_time = -np.inf
        self._error: RobotiqCommunicationError | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="robotiq-poller", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def set_command(self, command: RobotiqCommand | None) -> None:
        """The command to keep written; None writes nothing (and forgets what was written)."""
        with self._lock:
            self._command = command
            if command is None:
                self._written = None

    def latest(self) -> tuple[RobotiqStatus | None, float, RobotiqCommunicationError | None]:
        """(last status, its age in s, the error of the last poll or None)."""
        with self._lock:
            return self._status, self._clock() - self._status_time, self._error

    def poll_once(self) -> None:
        with self._lock:
            command = self._command if self._command != self._written else None
        try:
            if command is not None:
                self._client.write_command(command)
            status = self._client.read_status()
        except RobotiqCommunicationError as e:
            with self._lock:
                self._error = e
            return
        with self._lock:
            if command is not None and self._command == command:
                self._written = command
            self._status, self._status_time, self._error = status, self._clock(), None

    def _run(self) -> None:
        while not self._stop.is_set():
            self.poll_once()
            with self._lock:
                failing = self._error is not None
            # Back off while the link is down: each try may block for the client timeout.
            self._stop.wait(max(self._period, 0.5) if failing else self._period)


class RobotiqDriver(GatedDriver, LeafSystem):
    """Commands a Robotiq 2F-85 and reports its opening; Modbus I/O runs on a poller thread.

    .. pydrake_system::

        name: RobotiqDriver
        input_ports:
        - position
        - force_limit
        output_ports:
        - position_measured
        - object_detected

    ``position`` is the commanded opening (m, 0…0.085), ``force_limit`` the grip force (N,
    clamped to 20…235; ``default_force`` when unconnected). ``position_measured`` is the
    measured opening (m); ``object_detected`` is 1.0 while the jaws are stopped on an object
    (gOBJ 1 or 2), else 0.0. Both are held in discrete state, refreshed each tick (period
    ``1/poll_frequency``) from the poller's latest status.

    The poller (started here, stopped by ``close()``) reads the status continuously and
    writes a command only when it changes. Nothing is written before ``enable()``, which
    activates the gripper if needed (the jaws sweep). A lost link or a status older than
    ``3·timeout + 2/poll_frequency``, a major gFLT or a lost activation latches a fault: no
    more writes until ``reset_fault()`` and ``enable()``; with ``raise_on_fault`` the tick also
    raises ``RobotiqCommunicationError`` / ``RobotiqFaultError``, which stops the simulator.
    The enable/fault state lives on this object, not in the Context, because it mirrors the
    one physical gripper.

    Args:
        config: driver settings.
        client: a ``RobotiqModbusClient``; connected here.
        clock: monotonic wall clock (s) for status ages.
    """

    _device_name = "gripper"

    def __init__(
        self,
        *,
        config: RobotiqModbusDriver,
        client: RobotiqModbusClient,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self._config = config
        self._client = client
        self._gate = SafetyGate()
        self._warned_comm_gap = False
        self._max_age = 3 * config.timeout + 2.0 / config.poll_frequency
        self._client.connect()
        self._poller = RobotiqPoller(client, period=1.0 / config.poll_frequency, clock=clock)
        self._poller.poll_once()  # outputs are real from the first tick on
        self._poller.start()
        self._position_port = self.DeclareVectorInputPort("position", 1)
        self._force_port = self.DeclareVectorInputPort("force_limit", 1)
        # Last polled opening (m) and object flag (0/1).
        self._opening_index = self.DeclareDiscreteState(1)
        self._object_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("position_measured", self._opening_index)
        self.DeclareStateOutputPort("object_detected", self._object_index)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.poll_frequency, 0.0, self._tick)
        self.DeclareInitializationDiscreteUpdateEvent(self._tick)

    # ---- host-side controls

    def enable(self) -> None:
        """Allows commands; activates first if the gripper is not activated or faulted."""
        self._refuse_if_faulted()
        self._poller.set_command(None)
        status = self._client.read_status()
        if not status.is_activated or status.gFLT in MAJOR_FAULTS:
            self._client.activate(timeout=self._config.activation_timeout)
        self._poller.poll_once()  # a fresh status for the next tick's checks
        self._gate.enable()

    def disable(self) -> None:
        """Stops writing commands (the jaws finish their current move)."""
        self._gate.disable()
        self._poller.set_command(None)

    def close(self) -> None:
        """Stops the poller and closes the link."""
        self._poller.stop()
        self._client.close()

    # ---- the tick

    def _command(self, context: Context) -> RobotiqCommand:
        opening = float(self._position_port.Eval(context)[0])
        force = (
            float(self._force_port.Eval(context)[0])
            if self._force_port.HasValue(context)
            else self._config.default_force
        )
        if not (np.isfinite(opening) and np.isfinite(force)):
            raise SafetyError(f"non-finite gripper command: opening {opening}, force {force}")
        return RobotiqCommand(
            rACT=1,
            rGTO=1,
            rPR=opening_to_position(opening),
            rSP=speed_to_byte(self._config.speed),
            rFR=force_to_byte(force),
        )

    def _fail(self, fault: Fault, error: RobotiqError) -> None:
        self._poller.set_command(None)
        newly = self._gate.latch(fault, str(error))
        if newly and self._config.raise_on_fault:
            raise error

    def _tick(self, context: Context, discrete_state) -> None:
        status, age, error = self._poller.latest()
        if error is not None or status is None or age > self._max_age:
            # Outputs keep the last polled values; the latch stops any further writes.
            self._fail(
                Fault.DISCONNECTED,
                error
                or RobotiqCommunicationError(
                    f"no status from {self._client.description} for {age:.2f} s"
                ),
            )
            return
        discrete_state.get_mutable_vector(self._opening_index).SetAtIndex(0, status.opening)
        discrete_state.get_mutable_vector(self._object_index).SetAtIndex(
            0, float(status.object_detected)
        )
        if status.gFLT == 9 and not self._warned_comm_gap:
            self._warned_comm_gap = True  # traffic stopped ≥ 1 s; the next write clears it
            _log.warning("gripper reports gFLT 9: %s", status.fault_message)
        if not self._gate.enabled:
            self._poller.set_command(None)
            return
        if status.gFLT in MAJOR_FAULTS or status.gFLT == 7:
            self._fail(
                Fault.DEVICE,
                RobotiqFaultError(f"gripper fault gFLT {status.gFLT}: {status.fault_message}"),
            )
            return
        if not status.is_activated:
            self._fail(
                Fault.DEVICE, RobotiqFaultError(f"gripper lost its activation (gSTA {status.gSTA})")
            )
            return
        try:
            self._poller.set_command(self._command(context))
        except SafetyError as e:
            self._fail(Fault.NON_FINITE_COMMAND, RobotiqFaultError(str(e)))

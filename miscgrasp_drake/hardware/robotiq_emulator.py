"""A Robotiq 2F-85 emulator: a real pymodbus server with the gripper's register map.

For tests and dry runs without the gripper::

    with RobotiqEmulator(object_opening=0.04) as emu:
        host, port = emu.start_tcp()          # 127.0.0.1, ephemeral port
        # point RobotiqModbusDriver(tcp_host=host, tcp_port=port) at it

or ``emu.start_pty()`` for a serial device path that speaks Modbus RTU (needs pyserial).

The model: activation takes ``activation_time`` (the jaws sweep closed and back open); the jaws
move towards rPR at the speed given by rSP; closing onto the simulated object (at
``object_opening``) stops them with gOBJ 2, reaching the target gives gOBJ 3. gFLT 9 is set
when more than 1 s passes between requests after activation (cleared by the next write);
rGTO without rACT gives gFLT 7; ``inject_fault`` sets any code (8 and ≥ 10 halt the jaws until
an rACT rising edge). ``set_silent(True)`` stops answering, like a pulled RS485 cable.
Emulator choices not taken from the manual are marked [emulator].
"""

from __future__ import annotations

import asyncio
import logging
import os
import threading
import time
from collections.abc import Callable

from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from miscgrasp_drake.hardware.robotiq_modbus import (
    COMMAND_ADDRESS,
    DEFAULT_SLAVE_ID,
    MAJOR_FAULTS,
    OBJ_AT_POSITION,
    OBJ_CONTACT_CLOSING,
    OBJ_MOVING,
    POSITION_CLOSED,
    POSITION_OPEN,
    STA_ACTIVATED,
    STA_ACTIVATING,
    STA_RESET,
    STATUS_ADDRESS,
    RobotiqCommand,
    RobotiqStatus,
    byte_to_speed,
    opening_to_position,
    position_to_opening,
)

_log = logging.getLogger(__name__)

_BYTES_PER_M = (POSITION_CLOSED - POSITION_OPEN) / 0.085
COMM_TIMEOUT = 1.0  # s without traffic → gFLT 9


class GripperModel:
    """The emulated gripper's dynamics, advanced lazily to the clock's time on each access."""

    def __init__(
        self, *, activation_time: float, object_opening: float | None, clock: Callable[[], float]
    ):
        self.activation_time = activation_time
        self.clock = clock
        self.command = RobotiqCommand()
        self.position = float(POSITION_OPEN)
        self.sta = STA_RESET
        self.obj = OBJ_MOVING
        self.flt = 0
        self.halted = False  # after a major fault, until an rACT rising edge
        self._activation_start = 0.0
        self._activation_from = self.position
        self._object_position = (
            None if object_opening is None else opening_to_position(object_opening)
        )
        self._t = clock()
        self._last_request: float | None = None

    def set_object(self, opening: float | None) -> None:
        self._object_position = None if opening is None else opening_to_position(opening)

    def inject_fault(self, code: int) -> None:
        self.flt = code
        if code in MAJOR_FAULTS:
            self.halted = True

    def on_request(self) -> None:
        now = self.clock()
        if (
            self.sta == STA_ACTIVATED
            and self._last_request is not None
            and now - self._last_request > COMM_TIMEOUT
        ):
            self.flt = 9
        self._last_request = now
        self.advance(now)

    def advance(self, now: float) -> None:
        dt, self._t = max(0.0, now - self._t), now
        if self.sta == STA_ACTIVATING:
            # [emulator] sweep to closed in the first half, back to open in the second.
            s = min(1.0, (now - self._activation_start) / self.activation_time)
            if s < 0.5:
                self.position = (
                    self._activation_from + (POSITION_CLOSED - self._activation_from) * 2 * s
                )
            else:
                self.position = POSITION_CLOSED + (POSITION_OPEN - POSITION_CLOSED) * (2 * s - 1)
            if s >= 1.0:
                self.sta, self.position, self.obj = (
                    STA_ACTIVATED,
                    float(POSITION_OPEN),
                    OBJ_AT_POSITION,
                )
                if self.flt == 5:
                    self.flt = 0
            return
        if self.sta != STA_ACTIVATED or not self.command.rGTO or self.halted:
            return
        if self.obj != OBJ_MOVING:
            return
        target = float(min(max(self.command.rPR, POSITION_OPEN), POSITION_CLOSED))
        step = byte_to_speed(self.command.rSP) * _BYTES_PER_M * dt
        obj = self._object_position
        if target > self.position and obj is not None and self.position <= obj < target:
            if self.position + step >= obj:
                self.position, self.obj = float(obj), OBJ_CONTACT_CLOSING
                return
        if abs(target - self.position) <= step:
            self.position, self.obj = target, OBJ_AT_POSITION
        else:
            self.position += step if target > self.position else -step

    def write(self, offset: int, values: list[int]) -> None:
        regs = self.command.to_registers()
        regs[offset : offset + len(values)] = values
        new = RobotiqCommand.from_registers(regs)
        old, self.command = self.command, new
        now = self.clock()
        if self.flt == 9:
            self.flt = 0
        if not new.rACT:
            self.sta, self.obj, self.halted = STA_RESET, OBJ_MOVING, False
            self.flt = 7 if new.rGTO else 0
            return
        if not old.rACT:  # rising edge: (re-)activate, clears every fault
            self.sta, self.flt, self.halted = STA_ACTIVATING, 0, False
            self._activation_start, self._activation_from = now, self.position
            return
        if new.rGTO and self.sta == STA_ACTIVATING:
            self.flt = 5  # action delayed until activation completes
        if new.rGTO and (
            not old.rGTO or new.rPR != old.rPR or new.rSP != old.rSP or new.rFR != old.rFR
        ):
            self.obj = OBJ_MOVING  # a new move

    def status(self) -> RobotiqStatus:
        gripping = self.obj == OBJ_CONTACT_CLOSING
        return RobotiqStatus(
            gACT=int(self.sta != STA_RESET),
            gGTO=self.command.rGTO,
            gSTA=self.sta,
            gOBJ=self.obj if self.sta == STA_ACTIVATED else OBJ_MOVING,
            gFLT=self.flt,
            gPR=self.command.rPR,
            gPO=int(round(self.position)),
            gCU=self.command.rFR // 4 if gripping else 0,  # [emulator] ~ force while gripping
        )


class RobotiqEmulator:
    """Serves the 2F-85 register map over Modbus TCP (127.0.0.1) or RTU on a pseudo-terminal.

    Args:
        slave_id: Modbus device id.
        activation_time: how long activation takes (s).
        object_opening: opening (m) at which closing jaws meet an object; None = no object.
        clock: time source of the dynamics.
    """

    def __init__(
        self,
        *,
        slave_id: int = DEFAULT_SLAVE_ID,
        activation_time: float = 0.5,
        object_opening: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.slave_id = slave_id
        self.model = GripperModel(
            activation_time=activation_time, object_opening=object_opening, clock=clock
        )
        self._lock = threading.Lock()
        self._silent = False
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop_event: asyncio.Event | None = None
        self._address: tuple[str, int] | None = None
        self._pty_fds: list[int] = []
        self._bridge: threading.Thread | None = None
        self._bridge_stop = threading.Event()
        self.requests = 0

    # ---- test hooks (thread-safe)

    def set_object(self, opening: float | None) -> None:
        with self._lock:
            self.model.set_object(opening)

    def inject_fault(self, code: int) -> None:
        with self._lock:
            self.model.inject_fault(code)

    def set_silent(self, silent: bool) -> None:
        self._silent = silent

    @property
    def opening(self) -> float:
        with self._lock:
            self.model.advance(self.model.clock())
            return position_to_opening(self.model.position)

    def status(self) -> RobotiqStatus:
        with self._lock:
            self.model.advance(self.model.clock())
            return self.model.status()

    # ---- Modbus

    async def _action(self, function_code, start_address, address, count, registers, set_values):
        self.requests += 1
        while self._silent and not self._stop_event.is_set():
            await asyncio.sleep(0.02)  # never answers in time: the client's timeout fires
        status_offset = STATUS_ADDRESS - start_address
        with self._lock:
            self.model.on_request()
            if set_values is not None:
                if not COMMAND_ADDRESS <= address <= COMMAND_ADDRESS + 2:
                    return ExcCodes.ILLEGAL_ADDRESS  # status registers are read-only
                self.model.write(address - COMMAND_ADDRESS, list(set_values))
            registers[status_offset : status_offset + 3] = self.model.status().to_registers()
        return None

    def _device(self) -> SimDevice:
        return SimDevice(
            id=self.slave_id,
            simdata=[
                SimData(COMMAND_ADDRESS, count=3, datatype=DataType.REGISTERS),
                SimData(STATUS_ADDRESS, count=3, datatype=DataType.REGISTERS),
            ],
            action=self._action,
        )

    def _serve(
        self, make_server: Callable[[], object], ready: threading.Event, errors: list
    ) -> None:
        async def main():
            self._loop = asyncio.get_running_loop()
            self._stop_event = asyncio.Event()
            server = make_server()
            await server.serve_forever(background=True)
            if hasattr(server.transport, "sockets"):
                self._address = server.transport.sockets[0].getsockname()[:2]
            ready.set()
            await self._stop_event.wait()
            await server.shutdown()

        try:
            asyncio.run(main())
        except Exception as e:  # reported to start_*()
            errors.append(e)
            ready.set()

    def _start(self, make_server: Callable[[], object], timeout: float = 5.0) -> None:
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        ready, errors = threading.Event(), []
        self._thread = threading.Thread(
            target=self._serve,
            args=(make_server, ready, errors),
            name="robotiq-emulator",
            daemon=True,
        )
        self._thread.start()
        if not ready.wait(timeout) or errors:
            self.stop()
            raise RuntimeError(f"Robotiq emulator did not start: {errors or 'timeout'}")

    def start_tcp(self, host: str = "127.0.0.1", port: int = 0) -> tuple[str, int]:
        """Serves Modbus TCP; returns (host, port), the port chosen by the OS when 0."""
        self._start(lambda: ModbusTcpServer(self._device(), address=(host, port)))
        return self._address

    def start_pty(self, baudrate: int = 115200) -> str:
        """Serves Modbus RTU on a pseudo-terminal; returns the device path a client opens.

        Two pty pairs bridged by a thread, because the server and the client both open a
        device by name (HARDWARE_FACTS §3). Needs pyserial.
        """
        import importlib.util

        if importlib.util.find_spec("serial") is None:
            raise RuntimeError("the pty emulator needs pyserial (pip install pyserial)")
        import tty

        server_master, server_slave = os.openpty()
        client_master, client_slave = os.openpty()
        for fd in (server_slave, client_slave):
            tty.setraw(fd)
        self._pty_fds = [server_master, server_slave, client_master, client_slave]
        self._bridge = threading.Thread(
            target=self._bridge_loop,
            args=(server_master, client_master),
            name="robotiq-pty",
            daemon=True,
        )
        self._bridge.start()
        server_port = os.ttyname(server_slave)
        self._start(lambda: ModbusSerialServer(self._device(), port=server_port, baudrate=baudrate))
        return os.ttyname(client_slave)

    def _bridge_loop(self, a: int, b: int) -> None:
        import select

        while not self._bridge_stop.is_set():
            readable, _, _ = select.select([a, b], [], [], 0.05)
            for fd in readable:
                try:
                    data = os.read(fd, 4096)
                    os.write(b if fd == a else a, data)
                except OSError:
                    return

    def stop(self, timeout: float = 5.0) -> None:
        """Shuts the server down (clients see the connection drop) and joins the threads."""
        if self._loop is not None and self._stop_event is not None:
            try:
                self._loop.call_soon_threadsafe(self._stop_event.set)
            except RuntimeError:
                pass  # loop already closed
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                _log.warning("Robotiq emulator thread did not stop within %s s", timeout)
        self._bridge_stop.set()
        if self._bridge is not None:
            self._bridge.join(timeout)
        for fd in self._pty_fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._pty_fds = []
        self._thread, self._loop, self._bridge = None, None, None

    def __enter__(self) -> RobotiqEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def main() -> None:
    """Runs an emulator until Ctrl-C: ``python -m miscgrasp_drake.hardware.robotiq_emulator``."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--port", type=int, default=5020)
    parser.add_argument("--object-opening", type=float, default=None, help="m; none by default")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO)
    with RobotiqEmulator(object_opening=args.object_opening) as emu:
        host, port = emu.start_tcp(port=args.port)
        _log.info("Robotiq 2F-85 emulator on %s:%d (slave id %d)", host, port, emu.slave_id)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()

"""Pure safety checks for streaming joint commands (no Drake, no hardware).

The driver guards the command itself (HARDWARE_FACTS §5): reject NaN/inf, clamp to the joint
limits, cap each step at ``v_max·dt``, keep the flange/TCP in a workspace box, notice stale
ticks, latch faults until an explicit reset, and move nothing before an explicit enable.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

_log = logging.getLogger(__name__)


class SafetyError(RuntimeError):
    """A command or state that the driver refuses; the message says why."""


class Fault(enum.Enum):
    NON_FINITE_COMMAND = "non-finite joint command"
    NON_FINITE_STATE = "non-finite or malformed measured joint state"
    WORKSPACE = "commanded TCP outside the workspace box"
    WATCHDOG = "control loop stalled (host watchdog)"
    COMMAND_STALE = "commanded position unchanged for too long"
    PROTECTIVE_STOP = "robot protective stop"
    SAFETY_MODE = "robot safety mode not normal"
    DISCONNECTED = "lost connection to the robot controller"
    DEVICE = "device reported a fault"


def require_finite(values, name: str = "command") -> np.ndarray:
    """Returns ``values`` as a float array; raises SafetyError if any entry is NaN or inf."""
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise SafetyError(f"{name} contains NaN or inf: {array}")
    return array


def clamp_to_limits(q, lower, upper) -> np.ndarray:
    """Clamps q elementwise into [lower, upper]."""
    return np.clip(np.asarray(q, dtype=float), lower, upper)


def limit_step(q_target, q_previous, v_max, dt: float) -> np.ndarray:
    """Moves from q_previous towards q_target by at most ``v_max·dt`` per joint."""
    q_previous = np.asarray(q_previous, dtype=float)
    max_step = np.broadcast_to(np.asarray(v_max, dtype=float) * dt, q_previous.shape)
    step = np.clip(np.asarray(q_target, dtype=float) - q_previous, -max_step, max_step)
    return q_previous + step


@dataclass(frozen=True)
class WorkspaceBox:
    """An axis-aligned box (m), closed on all faces."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def contains(self, p) -> bool:
        p = np.asarray(p, dtype=float)
        return bool(np.all(np.isfinite(p)) and np.all(p >= self.lower) and np.all(p <= self.upper))


class Watchdog:
    """Host-side staleness check: ``expired(now)`` once ``timeout`` passes without a kick.

    Not armed until the first ``kick`` so that building a diagram never trips it.
    """

    def __init__(self, timeout: float, clock: Callable[[], float]):
        if not timeout > 0:
            raise ValueError(f"watchdog timeout must be positive, got {timeout}")
        self.timeout = timeout
        self._clock = clock
        self._last: float | None = None

    def kick(self) -> None:
        self._last = self._clock()

    def disarm(self) -> None:
        self._last = None

    @property
    def armed(self) -> bool:
        return self._last is not None

    def age(self) -> float:
        return 0.0 if self._last is None else self._clock() - self._last

    def expired(self) -> bool:
        return self._last is not None and self.age() > self.timeout


class ChangeMonitor:
    """Notices a signal that has not changed for ``timeout`` (disabled when timeout ≤ 0)."""

    def __init__(self, timeout: float, clock: Callable[[], float]):
        self.timeout = timeout
        self._clock = clock
        self._value: np.ndarray | None = None
        self._since = 0.0

    def reset(self) -> None:
        self._value = None

    def update(self, value) -> bool:
        """Records ``value``; returns True when it has been unchanged for longer than timeout."""
        if self.timeout <= 0:
            return False
        value = np.asarray(value, dtype=float)
        now = self._clock()
        if self._value is None or not np.array_equal(value, self._value):
            self._value, self._since = value.copy(), now
            return False
        return now - self._since > self.timeout


class SafetyGate:
    """Enable gate and fault latch.

    Nothing may move until ``enable()``; a fault disables and latches until ``reset()``, which
    leaves the gate disabled so that motion needs a fresh ``enable()`` after every fault.
    """

    def __init__(self):
        self._enabled = False
        self._fault: Fault | None = None
        self._detail = ""

    @property
    def enabled(self) -> bool:
        return self._enabled and self._fault is None

    @property
    def fault(self) -> Fault | None:
        return self._fault

    @property
    def fault_message(self) -> str:
        return "" if self._fault is None else f"{self._fault.value}: {self._detail}".rstrip(": ")

    def enable(self) -> None:
        if self._fault is not None:
            raise SafetyError(
                f"cannot enable with a latched fault ({self.fault_message}); reset first"
            )
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    def latch(self, fault: Fault, detail: str = "") -> bool:
        """Latches ``fault`` (the first one wins); returns True if it is newly latched."""
        self._enabled = False
        if self._fault is not None:
            return False
        self._fault, self._detail = fault, detail
        _log.error("fault latched: %s", self.fault_message)
        return True

    def reset(self) -> None:
        if self._fault is not None:
            _log.warning("fault reset: %s", self.fault_message)
        self._fault, self._detail, self._enabled = None, "", False


class GatedDriver:
    """Host-side controls shared by the hardware driver systems, over their ``_gate``.

    A subclass sets ``self._gate = SafetyGate()`` and names its device in ``_device_name``.
    """

    _gate: SafetyGate
    _device_name = "device"

    @property
    def enabled(self) -> bool:
        return self._gate.enabled

    @property
    def fault(self) -> str:
        """The latched fault message, or '' when none."""
        return self._gate.fault_message

    def reset_fault(self) -> None:
        """Clears the latched fault; the device stays disabled until ``enable()``."""
        self._gate.reset()

    def _refuse_if_faulted(self) -> None:
        if self._gate.fault is not None:
            raise SafetyError(
                f"{self._device_name} fault latched ({self.fault}); call reset_fault() first")

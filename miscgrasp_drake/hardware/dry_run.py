"""Stand-ins for the device clients, for dry runs of a hardware scenario without hardware.

``DryRunUr`` answers the ur_rtde calls the UR driver makes (the "robot" tracks every servoJ
target exactly); ``StaticFrameSource`` streams one constant RGB-D frame. With the Modbus
emulator (``robotiq_emulator``) for the gripper, ``make_station(hardware_scenario,
hardware_clients=dry_run_clients(...))`` builds and runs the hardware diagram on a laptop.
"""

from __future__ import annotations

import numpy as np

from miscgrasp_drake.hardware.realsense_driver import Intrinsics, RgbdFrame
from miscgrasp_drake.hardware.ur_rtde_driver import UrRtdeClients


class _DryRunReceive:
    def __init__(self, q):
        self.q = np.asarray(q, float).copy()

    def isConnected(self):  # noqa: N802 (ur_rtde's names)
        return True

    def getActualQ(self):  # noqa: N802
        return list(self.q)

    def getActualQd(self):  # noqa: N802
        return [0.0] * 6

    def isProtectiveStopped(self):  # noqa: N802
        return False

    def getSafetyMode(self):  # noqa: N802
        return 1


class _DryRunControl:
    def __init__(self, receive: _DryRunReceive):
        self._receive = receive
        self.servo_calls = 0

    def isConnected(self):  # noqa: N802
        return True

    def servoJ(self, q, speed, acceleration, time, lookahead, gain):  # noqa: N802
        self._receive.q = np.asarray(q, float).copy()
        self.servo_calls += 1

    def servoStop(self, a=10.0):  # noqa: N802
        pass

    def setWatchdog(self, min_frequency=10.0):  # noqa: N802
        pass

    def kickWatchdog(self):  # noqa: N802
        pass

    def initPeriod(self):  # noqa: N802
        return 0.0

    def waitPeriod(self, t_start):  # noqa: N802
        pass


def dry_run_ur(q0=(np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)) -> UrRtdeClients:
    """A (control, receive) pair that behaves like an obedient UR5 at ``q0``."""
    receive = _DryRunReceive(q0)
    return UrRtdeClients(control=_DryRunControl(receive), receive=receive)


class StaticFrameSource:
    """A camera that always sees a flat surface ``depth`` metres away."""

    def __init__(self, width: int = 640, height: int = 480, fx: float = 386.0,
                 depth: float = 0.5, depth_scale: float = 0.001):
        self.intrinsics = Intrinsics(width=width, height=height, fx=fx, fy=fx,
                                     ppx=(width - 1) / 2, ppy=(height - 1) / 2)
        self._frame = RgbdFrame(
            color=np.full((height, width, 3), 128, np.uint8),
            depth=np.full((height, width), int(round(depth / depth_scale)), np.uint16),
            depth_scale=depth_scale)

    def wait_for_frames(self, timeout_ms: int) -> RgbdFrame:
        return self._frame

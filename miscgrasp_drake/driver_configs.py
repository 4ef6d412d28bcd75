"""Typed configuration of the hardware drivers (UR5 over ur_rtde, Robotiq 2F-85, RealSense D435).

They live beside the scenario (``scenario.py`` holds them in its ``Driver`` union) rather than
in ``hardware/``, so that the scenario, the stations and the closed loop read them without
importing the hardware layer, and the drivers in ``hardware/`` import them downward
(``hardware/config.py`` re-exports them for old imports).

Plain dataclasses with defaults, loadable with ``pydrake.common.yaml.yaml_load_typed`` and
selectable by tag in a scenario's ``model_drivers`` / ``cameras`` maps (``!Ur5RtdeDriver``,
``!RobotiqModbusDriver``, ``!RealSenseDriver``). Defaults are the conservative choice: slow
joint speed, a small workspace box, watchdogs on. Units are SI (m, rad, s, N) unless a field
name says otherwise (``_deg``, ``_hz``, ``_ms``).

Frames: ``B`` is the UR controller's base frame (the DH base, the frame of
``getActualTCPPose``; ``ur5::base_link`` in this project's model, whose link frames are the DH
frames; ROS's ``base``), ``F`` the tool flange (``ur5::tool0``), ``P`` a camera's parent frame,
``C`` the camera optical frame.

No ``from __future__ import annotations`` here: pydrake's yaml reads ``dataclasses.fields``
types as they are, and string annotations would break typed loading.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from miscgrasp_drake.realtime import check_priority

#: servoJ argument ranges enforced by ur_rtde (HARDWARE_FACTS §1): out of range raises.
SERVOJ_LOOKAHEAD_RANGE = (0.03, 0.2)
SERVOJ_GAIN_RANGE = (100.0, 2000.0)


@dataclass
class PoseConfig:
    """A rigid transform written as translation (m) and roll-pitch-yaw (degrees)."""

    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_rigid_transform(self) -> RigidTransform:
        if len(self.translation) != 3 or len(self.rpy_deg) != 3:
            raise ValueError(f"PoseConfig needs 3 translation and 3 rpy values, got {self}")
        rpy = RollPitchYaw(np.deg2rad(np.asarray(self.rpy_deg, dtype=float)))
        return RigidTransform(rpy, np.asarray(self.translation, dtype=float))


def _ur5_lower() -> list[float]:
    # All joints ±360°, elbow ±180° (UR5 joint_limits.yaml, HARDWARE_FACTS §1).
    return [-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi]


def _ur5_upper() -> list[float]:
    return [2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi]


@dataclass
class Ur5RtdeDriver:
    """Streams joint targets to a UR5 with ur_rtde's ``servoJ`` and reads its state back."""

    # Robot controller address (the RTDE server listens on port 30004).
    hostname: str = "192.168.1.102"
    # Control and receive rate (Hz); also the Drake update rate. 125 on CB3, 500 on e-series.
    frequency: float = 125.0
    # servoJ lookahead time (s), ur_rtde accepts [0.03, 0.2]; higher = smoother, more lag.
    servoj_lookahead: float = 0.1
    # servoJ proportional gain, ur_rtde accepts [100, 2000]; high gain vibrates on noisy targets.
    servoj_gain: float = 300.0
    # servoJ blocking time (s); 0 means 1 / frequency (the usual choice).
    servoj_dt: float = 0.0
    # Pace the loop with the controller's initPeriod/waitPeriod (run the simulator with
    # target_realtime_rate 0 then); off when the Drake simulator paces itself.
    pace_with_wait_period: bool = True
    # Joint position limits (rad); the command is clamped into them.
    joint_lower: list[float] = field(default_factory=_ur5_lower)
    joint_upper: list[float] = field(default_factory=_ur5_upper)
    # Per-joint speed cap (rad/s) applied as |Δq| ≤ v·dt per step. Hardware allows π rad/s;
    # the default is deliberately slow for first runs.
    max_joint_speed: float = 0.5
    # Axis-aligned box (m, in the controller base frame B) that the flange and the TCP must
    # stay inside; a command outside latches a fault. Default: a box in front of the robot
    # above the table plane z = 0.
    workspace_lower: list[float] = field(default_factory=lambda: [-0.85, -0.85, 0.02])
    workspace_upper: list[float] = field(default_factory=lambda: [0.85, 0.85, 1.0])
    # TCP offset in the flange frame (m): about the 2F-85 fingertip (coupling + gripper).
    tcp_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.15])
    # Host-side staleness limit (s): a gap between control ticks longer than this latches a
    # fault and calls servoStop (the Drake loop stalled or ran slow).
    watchdog_timeout: float = 0.05
    # Optional: latch a fault if the commanded q has not changed for this long (s); for
    # commands streamed from another process. 0 disables (holding still is legitimate).
    command_hold_timeout: float = 0.0
    # Robot-side watchdog (ur_rtde setWatchdog): the program stops if kicks arrive slower.
    rtde_watchdog_min_frequency: float = 10.0
    # Real-time priority of the thread that runs the diagram (the drivers' ticks), as
    # ur_rtde's rt_priority: 0 leaves the scheduling alone; 1-99 asks for SCHED_FIFO at that
    # priority while the loop runs (miscgrasp_drake.realtime). On a loaded host a normal
    # thread can wait 100+ ms for a core, past watchdog_timeout. Threads and processes it
    # starts (the perception worker) run SCHED_OTHER. Needs CAP_SYS_NICE or an rtprio limit;
    # refused, it warns once and runs at normal scheduling.
    realtime_priority: int = 0
    # Pose of the controller base frame B in the world (for wrist-camera poses).
    X_WB: PoseConfig = field(default_factory=PoseConfig)
    # On a fault: latch, servoStop, then raise from the Drake event (stops the simulator).
    # False keeps the diagram running with the arm stopped until reset_fault() + enable().
    raise_on_fault: bool = True

    @property
    def control_dt(self) -> float:
        return 1.0 / self.frequency

    @property
    def servoj_time(self) -> float:
        return self.servoj_dt if self.servoj_dt > 0 else self.control_dt

    def validate(self) -> None:
        """Raise ValueError for settings ur_rtde would reject or that are unsafe."""
        lo, hi = SERVOJ_LOOKAHEAD_RANGE
        if not lo <= self.servoj_lookahead <= hi:
            raise ValueError(f"servoj_lookahead {self.servoj_lookahead} outside [{lo}, {hi}]")
        lo, hi = SERVOJ_GAIN_RANGE
        if not lo <= self.servoj_gain <= hi:
            raise ValueError(f"servoj_gain {self.servoj_gain} outside [{lo}, {hi}]")
        if not self.frequency > 0:
            raise ValueError(f"frequency must be positive, got {self.frequency}")
        if not 0 < self.max_joint_speed <= math.pi:
            raise ValueError(f"max_joint_speed must be in (0, π] rad/s, got {self.max_joint_speed}")
        lower, upper = np.asarray(self.joint_lower), np.asarray(self.joint_upper)
        if lower.shape != (6,) or upper.shape != (6,) or np.any(lower >= upper):
            raise ValueError("joint_lower/joint_upper must be 6 values each with lower < upper")
        wl, wu = np.asarray(self.workspace_lower), np.asarray(self.workspace_upper)
        if wl.shape != (3,) or wu.shape != (3,) or np.any(wl >= wu):
            raise ValueError("workspace_lower/upper must be 3 values each with lower < upper")
        if not self.watchdog_timeout > 0:
            raise ValueError("watchdog_timeout must be positive")
        check_priority("realtime_priority", self.realtime_priority)


@dataclass
class RobotiqModbusDriver:
    """A Robotiq 2F-85 on Modbus RTU (USB-RS485 adapter) or Modbus TCP (emulator, gateways)."""

    # Serial device of the RS485 adapter; used when tcp_host is empty.
    serial_port: str = "/dev/ttyUSB0"
    # Modbus TCP host and port instead of serial (the emulator, a TCP↔RTU gateway).
    tcp_host: str = ""
    tcp_port: int = 502
    # Serial settings of the 2F-85: 115200 baud 8N1, slave id 9 (HARDWARE_FACTS §2).
    baudrate: int = 115200
    slave_id: int = 9
    # Per-request timeout (s); no retries, so a silent gripper is noticed within this.
    timeout: float = 0.2
    # Poll / command rate (Hz). The gripper faults (gFLT 9) after 1 s without communication.
    poll_frequency: float = 50.0
    # Jaw speed (m/s); the 2F-85 moves at 0.02–0.15 m/s [U: manual]. Slow by default.
    speed: float = 0.05
    # Grip force used when the gripper.force_limit input is not connected (N), 20–235 N.
    default_force: float = 50.0
    # Longest wait for activation (s); the jaws sweep fully while activating.
    activation_timeout: float = 10.0
    # Latch and raise from the Drake event on a fault or lost link (else latch and hold).
    raise_on_fault: bool = True


@dataclass
class RealSenseDriver:
    """A RealSense D435 streaming colour and depth aligned to colour."""

    # Device serial number; empty picks the first camera found.
    serial_number: str = ""
    # Stream size and rate (both streams).
    width: int = 640
    height: int = 480
    fps: int = 30
    # Hand-eye calibration: the optical frame C (z forward, x right, y down) in the parent P.
    X_PC: PoseConfig = field(default_factory=PoseConfig)
    # "world" for a fixed camera, or a frame the station can track, e.g. "ur5::tool0" (the
    # flange of the arm driver named ur5) for a wrist camera.
    parent_frame: str = "world"
    # Longest wait for a frame (ms) before the driver raises.
    timeout_ms: int = 1000
    # librealsense post-processing on the aligned depth (HARDWARE_FACTS §4).
    spatial_filter: bool = False
    temporal_filter: bool = False
    hole_filling_filter: bool = False

    @property
    def is_world_mounted(self) -> bool:
        return self.parent_frame == "world"


#: The driver tags of real devices: a scenario naming any of them builds the hardware station.
HARDWARE_DRIVERS = (Ur5RtdeDriver, RobotiqModbusDriver, RealSenseDriver)

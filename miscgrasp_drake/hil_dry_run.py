"""Hardware-in-the-loop dry run: the whole closed-loop diagram of a *hardware* scenario,
against stand-ins at the device boundary only.

An application module above ``station`` and ``closed_loop`` (it builds both, and a
simulated station for its stand-in camera): the hardware layer (``hardware/``) holds the
drivers and the stand-ins for the devices and imports nothing of the simulation.

::

    with HilDryRun(load_scenario("diagrams/hardware_ur5_robotiq.yaml"), scene, assets) as hil:
        result = hil.run(max_sim_time=60.0)

The drivers (``Ur5RtdeDriverSystem``, ``RobotiqDriver``, ``RealSenseCamera``), their safety
gates and watchdogs, the asynchronous perception and the executive are the real code. The
devices are stand-ins:

* the UR5: ``dry_run.dry_run_ur`` (an obedient robot that tracks every servoJ target, whose
  calls are timed here: the gaps between driver ticks, in wall time);
* the 2F-85: ``robotiq_emulator.RobotiqEmulator``, a Modbus server on 127.0.0.1 whose jaws
  close onto an object of ``object_opening`` (the driver talks Modbus TCP to it);
* the D435: ``RenderedWristCamera``, which renders the simulated scene (the objects where
  the scene put them; there is no physics) from the wrist camera at the robot's *measured*
  joints, so the images move with the arm.

The run is paced at real time (``target_realtime_rate`` 1): the watchdogs measure wall
time. With the arm's ``realtime_priority`` (1–99) the loop's thread runs SCHED_FIFO while the
round runs, as on the cell (``miscgrasp_drake.realtime``; the perception worker and the
stand-ins' threads stay at SCHED_OTHER). A device fault ends the round with a named reason after the arm is stopped
(``servoStop``): ``ARM_FAULT``, ``GRIPPER_FAULT``, ``CAMERA_LOST``.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import logging
import time

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import RenderEngineVtkParams
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.sensors import CameraConfig

from miscgrasp_drake.closed_loop import build_declutter_diagram, workspace_in_world
from miscgrasp_drake.driver_configs import RealSenseDriver, RobotiqModbusDriver, Ur5RtdeDriver
from miscgrasp_drake.grasp_protocol import StopReason
from miscgrasp_drake.hardware.dry_run import dry_run_ur
from miscgrasp_drake.hardware.realsense_driver import Intrinsics, RealSenseTimeoutError, RgbdFrame
from miscgrasp_drake.hardware.robotiq_emulator import RobotiqEmulator
from miscgrasp_drake.hardware.robotiq_modbus import RobotiqError, RobotiqModbusClient
from miscgrasp_drake.hardware.ur_rtde_driver import UrRtdeFaultError
from miscgrasp_drake.realtime import policy_name, realtime_scheduling
from miscgrasp_drake.scenario import SimGripperDriver, SimUr5Driver
from miscgrasp_drake.sim.world import add_scene_objects
from miscgrasp_drake.station import make_station
from miscgrasp_drake.systems.grasp_executive import Mode

logger = logging.getLogger(__name__)

#: Stop reasons of a dry-run round beyond the executive's own (``StopReason`` names).
ARM_FAULT, GRIPPER_FAULT, CAMERA_LOST = "ARM_FAULT", "GRIPPER_FAULT", "CAMERA_LOST"


def _device_names(scenario):
    arm = gripper = camera = None
    for name, d in scenario.model_drivers.items():
        if isinstance(d, Ur5RtdeDriver):
            arm = name
        elif isinstance(d, RobotiqModbusDriver):
            gripper = name
        elif isinstance(d, RealSenseDriver):
            camera = name
    if None in (arm, gripper, camera):
        raise ValueError("a hardware scenario with a !Ur5RtdeDriver, a !RobotiqModbusDriver "
                         "and a !RealSenseDriver is needed")
    return arm, gripper, camera


class RenderedWristCamera:
    """A frame source (``wait_for_frames``, ``intrinsics``) that renders the simulated scene
    from the hardware scenario's wrist camera (its ``parent_frame`` and hand-eye ``X_PC``)
    at the robot's measured joints.

    A frame is rendered once the measured pose (arm joints, gripper opening) has come to
    rest at a pose not rendered yet (the same at two calls in a row); while it moves, the
    last frame is returned (a stand-in's shortcut: rendering every moving frame costs more
    wall time than the dry run's real-time pace allows; the scan fuses only settled frames).
    ``lose_stream()`` makes every later call time out, like an unplugged USB cable.

    The render runs in the diagram's thread and holds the GIL (a thread cannot hide it), so
    it is the stand-in's cost in the UR driver's tick gaps, which a real D435 (frames grabbed
    on its own thread) does not have. By default only depth is rendered (the closed loop fuses
    depth alone) and the colour image is a constant mid-grey: measured here, a 640 × 480 depth
    render takes 15–35 ms and the colour render 75–110 ms on top.

    Args:
        scenario: the hardware scenario.
        scene, assets: the objects (workspace frame), e.g. from
            ``sim.scene_builders.build_scene``.
        measured: () → (arm joints (6), gripper opening (m)), read from the stand-ins.
        render_color: render the colour image too (for a person looking at it).
    """

    def __init__(self, scenario, scene, assets, measured, *, fx: float = 386.0,
                 render_color: bool = False):
        arm, gripper, camera = _device_names(scenario)
        driver: RealSenseDriver = scenario.model_drivers[camera]
        w, h = driver.width, driver.height
        self.intrinsics = Intrinsics(width=w, height=h, fx=fx, fy=fx, ppx=(w - 1) / 2,
                                     ppy=(h - 1) / 2)
        sim = copy.deepcopy(scenario)
        sim.model_drivers = {arm: SimUr5Driver(), gripper: SimGripperDriver()}
        X_PC = driver.X_PC.to_rigid_transform()
        # Drake's VTK renders half a pixel off the OpenCV principal point (tsdf_fusion).
        config = CameraConfig(width=w, height=h, center_x=self.intrinsics.ppx + 0.5,
                              center_y=self.intrinsics.ppy + 0.5, name=camera,
                              clipping_near=0.05, clipping_far=10.0, z_near=0.1, z_far=10.0)
        config.focal = CameraConfig.FocalLength(x=fx, y=fx)
        config.X_PB = Transform(X_PC)
        config.X_PB.base_frame = driver.parent_frame
        config.renderer_class = RenderEngineVtkParams()
        sim.cameras = {camera: config}
        X_WT, _ = workspace_in_world(sim)
        self._station = make_station(sim, extra_models=add_scene_objects(scene, assets, X_WT))
        self._plant = self._station.GetSubsystemByName("plant")
        self._context = self._station.CreateDefaultContext()
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._arm = self._plant.GetModelInstanceByName(arm)
        self._fingers = [self._plant.GetJointByName(n, self._plant.GetModelInstanceByName(
            gripper)) for n in ("left_finger_joint", "right_finger_joint")]
        self._depth = self._station.GetOutputPort(f"{camera}.depth_image")
        self._rgb = self._station.GetOutputPort(f"{camera}.rgb_image")
        self._measured = measured
        self._render_color = render_color
        self._grey = np.full((h, w, 3), 128, np.uint8)
        self._key = self._seen = None
        self._frame: RgbdFrame | None = None
        self._lost = False
        self.renders = 0
        #: (start, end) wall times (``time.perf_counter``) of every render: the stand-in's
        #: own cost in the drivers' tick gaps, which a real camera does not have.
        self.render_intervals: list[tuple[float, float]] = []

    def lose_stream(self) -> None:
        self._lost = True

    def wait_for_frames(self, timeout_ms: int) -> RgbdFrame:
        if self._lost:
            raise TimeoutError("the stream stopped (stand-in: lose_stream())")
        q, opening = self._measured()
        key = (tuple(np.round(q, 5)), round(float(opening), 4))
        moving, self._seen = key != self._seen, key
        if key != self._key and (self._frame is None or not moving):
            start = time.perf_counter()
            self._plant.SetPositions(self._plant_context, self._arm, np.asarray(q, float))
            for joint in self._fingers:
                joint.set_translation(self._plant_context, float(opening) / 2)
            depth = np.array(self._depth.Eval(self._context).data[:, :, 0], np.float32)
            rgb = (np.array(self._rgb.Eval(self._context).data[:, :, :3], np.uint8)
                   if self._render_color else self._grey)
            depth = np.where(np.isfinite(depth) & (depth < 10.0), depth, 0.0)
            self._frame = RgbdFrame(color=rgb, depth=np.round(depth / 0.001).astype(np.uint16),
                                    depth_scale=0.001, timestamp=time.monotonic())
            self._key = key
            self.renders += 1
            self.render_intervals.append((start, time.perf_counter()))
        return self._frame


class _TimedControl:
    """Wraps the dry-run control client: the wall time of every servoJ (= every streamed
    driver tick) and every servoStop."""

    def __init__(self, control, clock=time.perf_counter):
        self._control = control
        self._clock = clock
        self.servo_times: list[float] = []
        self.servo_stops = 0

    def servoJ(self, *args):  # noqa: N802 (ur_rtde's names)
        self.servo_times.append(self._clock())
        return self._control.servoJ(*args)

    def servoStop(self, *args):  # noqa: N802
        self.servo_stops += 1
        return self._control.servoStop(*args)

    def __getattr__(self, name):
        return getattr(self._control, name)


@dc.dataclass
class HilResult:
    """What a dry-run round did."""

    attempts: list[dict]
    stop_reason: str  # the executive's StopReason name, TIME_LIMIT, or a device fault
    fault: str  # the fault message ('' when none)
    sim_time: float
    wall_time: float
    tick_gaps: np.ndarray  # wall seconds between consecutive streamed UR ticks
    driver_faults: dict  # latched fault message per driver ('' when none)
    modbus_requests: int  # requests the gripper emulator answered
    gripper_commands: list  # distinct rPR values the emulator was commanded, in order
    servo_stops: int
    scans: int
    scheduling: str = ""  # the loop thread's policy while it ran, e.g. "SCHED_FIFO 80"

    @property
    def max_tick_gap(self) -> float:
        return float(self.tick_gaps.max()) if len(self.tick_gaps) else 0.0


class HilDryRun:
    """Builds the closed loop of a hardware scenario against the stand-ins (see module doc).

    ``real_cell.RealCellRound`` runs the same round (``run``, the fault stops, ``close``) on
    the real devices.

    Args:
        scenario: a hardware scenario (``diagrams/hardware_ur5_robotiq.yaml``); not modified.
        scene, assets: what the rendered camera shows.
        net, planner: as ``closed_loop.build_declutter_diagram``.
        object_opening: where the emulated jaws meet an object (m); None: nothing to grip.
        q0: the stand-in robot's joints at the start.
        render_color: the stand-in camera renders colour too (``RenderedWristCamera``).
    """

    #: How log lines name the round.
    label = "dry run"

    def __init__(self, scenario, scene, assets, *, net=None, planner=None,
                 object_opening: float | None = 0.04, q0=None, render_color: bool = False):
        self.scenario = copy.deepcopy(scenario)
        arm, gripper, camera = _device_names(self.scenario)
        self._names = arm, gripper, camera
        self.scenario.simulator_config.target_realtime_rate = 1.0
        self.emulator = RobotiqEmulator(object_opening=object_opening)
        self._commands: list[int] = []
        write = self.emulator.model.write

        def record(offset, values, _write=write):
            _write(offset, values)
            rpr = self.emulator.model.command.rPR
            if not self._commands or self._commands[-1] != rpr:
                self._commands.append(rpr)

        self.emulator.model.write = record
        host, port = self.emulator.start_tcp()
        gripper_config = self.scenario.model_drivers[gripper]
        gripper_config.tcp_host, gripper_config.tcp_port = host, port
        ur = dry_run_ur(*(() if q0 is None else (q0,)))
        self._ur_receive = ur.receive
        self.control = _TimedControl(ur.control)
        ur.control = self.control
        self.camera = RenderedWristCamera(
            self.scenario, scene, assets,
            lambda: (self._ur_receive.q, self.emulator.opening), render_color=render_color)
        try:
            self.handles = build_declutter_diagram(
                self.scenario, scene, assets, net=net, planner=planner, hardware_clients={
                    arm: ur, gripper: RobotiqModbusClient.from_config(gripper_config),
                    camera: self.camera})
        except Exception:
            self.emulator.stop()
            raise
        drivers = self.handles.station.GetSubsystemByName("drivers")
        self.arm_driver = drivers.GetSubsystemByName(f"{arm}.driver")
        self.gripper_driver = drivers.GetSubsystemByName(f"{gripper}.driver")
        self.simulator = Simulator(self.handles.diagram)
        ApplySimulatorConfig(self.scenario.simulator_config, self.simulator)

    # ---- the round ------------------------------------------------------------------------

    def _stop_arm(self) -> None:
        for driver in (self.arm_driver, self.gripper_driver):
            try:
                driver.disable()  # servoStop if the arm was streaming; no more gripper writes
            except Exception as e:  # a stop must not raise over the fault it reacts to
                logger.error("%s: stopping %s: %s", self.label, type(driver).__name__, e)

    def run(self, *, max_sim_time: float = 60.0, on_step=None, step: float = 0.1) -> HilResult:
        """Enables the drivers (the gripper activates) and runs the round until the executive
        stops, a device fault, or ``max_sim_time``; the arm is stopped at the end either way.
        The arm driver's ``realtime_priority`` (1–99) runs the loop at SCHED_FIFO meanwhile
        (refused by the OS: one warning, normal scheduling; ``HilResult.scheduling`` says).

        Args:
            on_step: called as ``on_step(self, t)`` between steps (tests inject faults).
        """
        executive = self.handles.executive
        context = self.simulator.get_mutable_context()
        exec_context = executive.GetMyContextFromRoot(context)
        self.gripper_driver.enable()  # activates: the jaws sweep
        self.arm_driver.enable()  # re-seeds the command from getActualQ
        arm = self._names[0]
        # The loop's thread only, and only while the round runs (restored after it): the
        # threads and the child started from it run SCHED_OTHER (miscgrasp_drake.realtime).
        priority = self.scenario.model_drivers[arm].realtime_priority
        start = time.perf_counter()
        with realtime_scheduling(priority, option=f"model_drivers.{arm}.realtime_priority"):
            scheduling = policy_name()
            reason, fault = self._advance(max_sim_time, on_step, step)
        wall = time.perf_counter() - start
        if reason is not None:
            logger.error("%s: %s (%s); arm stopped", self.label, reason, fault)
        state = executive.state(exec_context)
        if reason is None:
            policy = state.policy.stop_reason
            reason = "TIME_LIMIT" if policy is StopReason.RUNNING else policy.name
        times = np.asarray(self.control.servo_times)
        return HilResult(
            attempts=[dict(a) for a in state.attempts_log], stop_reason=reason, fault=fault,
            sim_time=context.get_time(), wall_time=wall, tick_gaps=np.diff(times),
            driver_faults={"arm": self.arm_driver.fault, "gripper": self.gripper_driver.fault},
            modbus_requests=self.emulator.requests, gripper_commands=list(self._commands),
            servo_stops=self.control.servo_stops, scans=state.scans, scheduling=scheduling)

    def _advance(self, max_sim_time: float, on_step, step: float) -> tuple[str | None, str]:
        """The simulator loop of ``run``: (device fault reason or None, its message)."""
        executive = self.handles.executive
        exec_context = executive.GetMyContextFromRoot(self.simulator.get_context())
        reason, fault = None, ""
        try:
            self.simulator.Initialize()
            t = 0.0
            while t < max_sim_time:
                t = min(max_sim_time, t + step)
                self.simulator.AdvanceTo(t)
                if on_step is not None:
                    on_step(self, t)
                if executive.state(exec_context).mode == Mode.DONE:
                    break
        except UrRtdeFaultError as e:
            reason, fault = ARM_FAULT, str(e)
        except RobotiqError as e:
            reason, fault = GRIPPER_FAULT, str(e)
        except RealSenseTimeoutError as e:
            reason, fault = CAMERA_LOST, str(e)
        finally:
            self._stop_arm()
        return reason, fault

    def close(self) -> None:
        """Stops the arm, the gripper's poller, the perception worker and the emulator."""
        self._stop_arm()
        self.gripper_driver.close()
        if self.handles.perception is not None:
            self.handles.perception.close()
        self.emulator.stop()

    def __enter__(self) -> HilDryRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

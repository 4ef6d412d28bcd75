"""``miscgrasp run``: the declutter loop on the real cell (UR5 over ur_rtde, Robotiq 2F-85
over Modbus, RealSense D435 on the wrist), or with ``--dry-run`` against the HIL dry run's
device stand-ins (``hil_dry_run.py``).

::

    miscgrasp run --scenario diagrams/hardware_ur5_robotiq.yaml --dry-run   # no hardware
    miscgrasp run --scenario diagrams/hardware_ur5_robotiq.yaml --check-only
    miscgrasp run --scenario diagrams/hardware_ur5_robotiq.yaml            # the arm moves

Nothing moves before every check has passed and the operator has confirmed (``--yes``, or
``yes`` typed at the prompt): the scenario names the three hardware drivers; ``ur-rtde`` and
``pyrealsense2`` are installed; the checkpoint loads; the workspace, the place position and
the observe pose lie inside the arm driver's workspace box and joint limits; the controller is
connected, not protective-stopped, in normal safety mode, with finite joints inside the
limits; the gripper answers without a major fault; the camera delivers a frame of the
configured size with depth in it; the diagram builds (every wrist-scan view reachable).

The round is the HIL dry run's (``HilDryRun.run``): the drivers enable, the loop runs at
the arm driver's ``realtime_priority``, and a device fault stops the arm (``servoStop``) and
ends the round with its reason. One line per attempt as it ends, then one line on why the
round stopped.

Exit codes: 0 the round ended by its stop rule after at least one attempt; 1 it ended
without an attempt; 2 refused before any motion (a failed check, a bad input, a missing
package, no confirmation); 3 stopped by a device fault or the time limit, the arm stopped;
130 interrupted (the arm stopped).
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import logging
import sys
import time
from dataclasses import dataclass

import numpy as np

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.errors import (
    MissingDependencyError,
    UserError,
    float_between,
    int_at_least,
)

logger = logging.getLogger(__name__)

DEFAULT_SCENARIO = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
#: Exit codes (module doc).
OK, NO_ATTEMPT, REFUSED, FAULT_STOP = 0, 1, 2, 3
#: Stop reasons that mean the round was cut short, the arm stopped.
FAULT_STOPS = ("ARM_FAULT", "GRIPPER_FAULT", "CAMERA_LOST", "TIME_LIMIT")
#: The Python modules the real devices need, by the package that provides them.
HARDWARE_MODULES = {"ur-rtde": ("rtde_control", "rtde_receive"), "pyrealsense2": ("pyrealsense2",)}


class CheckFailedError(UserError, RuntimeError):
    """A check before motion failed; nothing moved."""


@dataclass
class Check:
    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"check {self.name:<12} {'ok' if self.ok else 'FAILED':<6} {self.detail}"


def _report(check: Check, out=None) -> Check:
    print(check.line(), file=out or sys.stdout, flush=True)
    return check


def _require(checks: list[Check]) -> None:
    failed = [c.name for c in checks if not c.ok]
    if failed:
        raise CheckFailedError(f"{len(failed)} check(s) failed ({', '.join(failed)}): nothing "
                               f"moved")


# ---- checks that need no device -------------------------------------------------------------

def device_names(scenario) -> tuple[str, str, str]:
    """(arm, gripper, camera) of a hardware scenario; a UserError for any other."""
    from miscgrasp_drake.driver_configs import RealSenseDriver, RobotiqModbusDriver, Ur5RtdeDriver

    found = {}
    for kind in (Ur5RtdeDriver, RobotiqModbusDriver, RealSenseDriver):
        names = [n for n, d in scenario.model_drivers.items() if isinstance(d, kind)]
        found[kind.__name__] = names
    if any(len(v) != 1 for v in found.values()):
        have = {k: v for k, v in found.items() if v}
        raise UserError("`miscgrasp run` drives the real cell: the scenario needs one "
                        "!Ur5RtdeDriver, one !RobotiqModbusDriver and one !RealSenseDriver "
                        f"in model_drivers (it has {have or 'none'}; see "
                        f"diagrams/hardware_ur5_robotiq.yaml); a simulated round is "
                        f"`miscgrasp demo`")
    arm, gripper, camera = (found[k][0] for k in ("Ur5RtdeDriver", "RobotiqModbusDriver",
                                                   "RealSenseDriver"))
    g = scenario.grasping
    fused = [g.wrist_scan.camera] if g.wrist_scan is not None else list(g.cameras)
    if fused != [camera]:
        raise UserError(f"grasping: the real cell observes with its wrist camera '{camera}' "
                        f"(grasping.wrist_scan.camera), the scenario fuses {fused}")
    return arm, gripper, camera


def check_packages() -> None:
    """ur-rtde and pyrealsense2 are installed, else one MissingDependencyError naming both."""
    missing = [pkg for pkg, modules in HARDWARE_MODULES.items()
               if any(importlib.util.find_spec(m) is None for m in modules)]
    if missing:
        raise MissingDependencyError(
            f"the real cell needs {' and '.join(missing)}, not installed: pip install "
            f"'miscgrasp_drake[hardware]' (or run --dry-run against the stand-ins)")


def check_network(scenario):
    """(Check, network): the scenario's checkpoint loads."""
    from miscgrasp_drake.closed_loop import resolve_checkpoint
    from miscgrasp_drake.learning.checkpoint import load_network

    g = scenario.grasping
    try:
        path = resolve_checkpoint(g.checkpoint)
        net = load_network(path)
    except UserError as e:
        return Check("checkpoint", False, str(e)), None
    detection = "checked" if g.detection.any_check else "paper"
    return Check("checkpoint", True, f"{path.name} ({type(net).__name__}, "
                                     f"{net.config.resolution}³), {detection} detection"), net


def check_reach(scenario, arm: str) -> Check:
    """The workspace cube, the place position and the observe pose's TCP inside the arm
    driver's workspace box (its base frame B); the observe joints inside its limits."""
    from miscgrasp_drake.closed_loop import workspace_in_world
    from miscgrasp_drake.hardware.safety import WorkspaceBox
    from miscgrasp_drake.hardware.ur5_kinematics import ur5_tcp_positions

    config = scenario.model_drivers[arm]
    box = WorkspaceBox(tuple(config.workspace_lower), tuple(config.workspace_upper))
    X_BW = config.X_WB.to_rigid_transform().inverse()
    X_WT, ws = workspace_in_world(scenario)
    corners = [X_WT.translation() + ws.size * np.array(c, float)
               for c in np.ndindex(2, 2, 2)]
    problems = [f"workspace corner {np.round(p, 3)}" for p in corners
                if not box.contains(X_BW @ p)]
    place = np.asarray(scenario.grasping.place_position, float)
    if not box.contains(X_BW @ place):
        problems.append(f"place_position {np.round(place, 3)}")
    q = np.asarray(scenario.grasping.observe_joints, float)
    if q.shape != (6,) or np.any(q < config.joint_lower) or np.any(q > config.joint_upper):
        problems.append(f"observe_joints {np.round(q, 3)} outside the joint limits")
    else:
        _, tcp = ur5_tcp_positions(q, config.tcp_offset)
        if not box.contains(tcp):
            problems.append(f"the observe pose's TCP {np.round(tcp, 3)}")
    if problems:
        return Check("reach", False, "outside model_drivers." + arm + ".workspace_lower/upper "
                     f"{list(box.lower)}..{list(box.upper)}: " + "; ".join(problems))
    return Check("reach", True, f"workspace, place position and observe pose inside the box "
                                f"{list(box.lower)}..{list(box.upper)}")


# ---- checks of the devices (connected, nothing enabled) -------------------------------------

def check_arm(scenario, arm: str, clients) -> Check:
    from miscgrasp_drake.hardware.ur_rtde_driver import SAFE_MODES

    config = scenario.model_drivers[arm]
    try:
        receive, control = clients.receive, clients.control
        if not (receive.isConnected() and control.isConnected()):
            return Check("arm", False, f"{config.hostname}: not connected")
        if receive.isProtectiveStopped():
            return Check("arm", False, "protective stop: clear it on the pendant")
        mode = int(receive.getSafetyMode())
        if mode not in SAFE_MODES:
            return Check("arm", False, f"safety mode {mode}, not normal")
        q = np.asarray(receive.getActualQ(), float)
    except Exception as e:  # a client's own error types
        return Check("arm", False, f"{config.hostname}: {e}")
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        return Check("arm", False, f"bad measured joints {q}")
    if np.any(q < config.joint_lower) or np.any(q > config.joint_upper):
        return Check("arm", False, f"joints {np.round(q, 3)} outside the driver's limits")
    return Check("arm", True, f"{config.hostname}: connected, safety mode {mode}, "
                              f"q = {np.round(q, 3).tolist()}")


def check_gripper(client) -> Check:
    from miscgrasp_drake.hardware.robotiq_modbus import MAJOR_FAULTS, RobotiqError

    try:
        client.connect()
        status = client.read_status()
    except RobotiqError as e:
        return Check("gripper", False, str(e))
    if status.gFLT in MAJOR_FAULTS:
        return Check("gripper", False, f"major fault gFLT {status.gFLT}: {status.fault_message} "
                                       f"(power-cycle the gripper)")
    state = ("activated" if status.is_activated else
             "not activated (the drivers' enable activates it: the jaws sweep)")
    return Check("gripper", True, f"{client.description}: {state}, opening "
                                  f"{1000 * status.opening:.0f} mm")


def check_camera(scenario, camera: str, source) -> Check:
    config = scenario.model_drivers[camera]
    try:
        frame = source.wait_for_frames(max(1000, config.timeout_ms))
    except Exception as e:
        return Check("camera", False, f"no frame: {e}")
    h, w = frame.depth.shape[:2]
    if (w, h) != (config.width, config.height):
        return Check("camera", False, f"frames are {w}×{h}, the scenario says "
                                      f"{config.width}×{config.height}")
    valid = float(np.mean(frame.depth > 0))
    if valid < 0.05:
        return Check("camera", False, f"{w}×{h} frame with depth in {100 * valid:.0f} % of its "
                                      f"pixels (covered lens? too close?)")
    return Check("camera", True, f"{w}×{h} frame, depth in {100 * valid:.0f} % of its pixels")


# ---- the round on the real devices ----------------------------------------------------------

class _NoEmulator:
    """The real cell has no gripper emulator: what ``HilDryRun.run`` and ``close`` read."""

    requests = 0

    def stop(self) -> None:
        pass


def _real_round_class():
    from miscgrasp_drake.hil_dry_run import HilDryRun

    class RealCellRound(HilDryRun):
        """The HIL dry run's round (``run``, its fault stops, ``close``) on the real devices:
        ``clients`` are the connected ones by driver name (``connect_devices``)."""

        label = "real cell"

        def __init__(self, scenario, clients: dict, *, net=None, planner=None):
            from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

            from miscgrasp_drake.closed_loop import build_declutter_diagram
            from miscgrasp_drake.hardware.ur_rtde_driver import UrRtdeClients
            from miscgrasp_drake.hil_dry_run import _TimedControl
            from miscgrasp_drake.sim.scene import SceneDescription

            self.scenario = copy.deepcopy(scenario)
            self._names = device_names(self.scenario)
            arm = self._names[0]
            self.emulator = _NoEmulator()
            self._commands: list[int] = []
            self._clients = clients
            self.control = _TimedControl(clients[arm].control)  # the tick gaps, as the dry run
            timed = {**clients, arm: UrRtdeClients(control=self.control,
                                                   receive=clients[arm].receive)}
            nothing = SceneDescription("pile", 0, [])  # the real table shows what it holds
            self.handles = build_declutter_diagram(self.scenario, nothing, [], net=net,
                                                   planner=planner, hardware_clients=timed)
            drivers = self.handles.station.GetSubsystemByName("drivers")
            self.arm_driver = drivers.GetSubsystemByName(f"{arm}.driver")
            self.gripper_driver = drivers.GetSubsystemByName(f"{self._names[1]}.driver")
            self.simulator = Simulator(self.handles.diagram)
            ApplySimulatorConfig(self.scenario.simulator_config, self.simulator)

        def close(self) -> None:
            try:
                super().close()
            finally:
                close_devices(self._clients, self._names)

    return RealCellRound


def connect_devices(scenario, names) -> dict:
    """The three devices' clients, connected (nothing enabled: nothing moves)."""
    from miscgrasp_drake.hardware.realsense_driver import connect_realsense
    from miscgrasp_drake.hardware.robotiq_modbus import RobotiqModbusClient
    from miscgrasp_drake.hardware.ur_rtde_driver import connect_ur_rtde

    arm, gripper, camera = names
    clients = {}
    try:
        clients[arm] = connect_ur_rtde(scenario.model_drivers[arm])
        clients[gripper] = RobotiqModbusClient.from_config(scenario.model_drivers[gripper])
        clients[camera] = connect_realsense(scenario.model_drivers[camera])
    except UserError:
        close_devices(clients, names)
        raise
    except Exception as e:  # connection refused, no device, ...
        close_devices(clients, names)
        raise CheckFailedError(f"connecting the devices: {' '.join(str(e).split())}; nothing "
                               f"moved") from e
    return clients


def close_devices(clients: dict, names) -> None:
    arm, gripper, camera = names
    for name, method in ((arm, "disconnect"), (gripper, "close"), (camera, "close")):
        client = clients.get(name)
        if name == arm and client is not None:
            client = client.control
        close = getattr(client, method, None)
        if close is not None:
            try:
                close()
            except Exception as e:  # closing must not hide what happened before
                logger.warning("closing %s: %s", name, e)


def _confirm(args, scenario, names) -> None:
    if args.yes:
        return
    arm = scenario.model_drivers[names[0]]
    prompt = (f"the UR5 at {arm.hostname} will move (joint speed ≤ {arm.max_joint_speed} "
              f"rad/s); keep the e-stop at hand. Type yes to start: ")
    if not sys.stdin.isatty():
        raise UserError("the arm would move: confirm with --yes (stdin is not a terminal); "
                        "nothing moved")
    if input(prompt).strip().lower() != "yes":
        raise UserError("not confirmed; nothing moved")


# ---- the command ----------------------------------------------------------------------------

class _AttemptPrinter:
    """Prints each attempt once its outcome is known, in the demo's columns."""

    HEADER = f"{'#':>2}  {'t (s)':>6}  {'quality':>7}  {'grasp position (m)':<26} outcome"

    def __init__(self):
        self.printed = 0

    def __call__(self, hil, t=None, *, final: bool = False) -> None:
        executive = hil.handles.executive
        state = executive.state(executive.GetMyContextFromRoot(hil.simulator.get_context()))
        attempts = state.attempts_log
        for k in range(self.printed, len(attempts)):
            a = attempts[k]
            if a["outcome"] is None and not final:
                break
            print(self.line(k + 1, a), flush=True)
            self.printed = k + 1

    @staticmethod
    def line(k: int, a: dict) -> str:
        q = f"{a['quality']:.3f}" if a.get("quality") is not None else "-"
        p = ("[" + ", ".join(f"{v:.3f}" for v in a["position"]) + "]") if a.get("position") \
            else "-"
        return f"{k:>2}  {a['time']:>6.1f}  {q:>7}  {p:<26} {a['outcome'] or 'cut short'}"


def _summary(result) -> str:
    successes = sum(a["outcome"] == "SUCCESS" for a in result.attempts)
    line = (f"stopped: {result.stop_reason}" + (f" ({result.fault})" if result.fault else "")
            + f"; {len(result.attempts)} attempt{'' if len(result.attempts) == 1 else 's'}, "
            f"{successes} succeeded; "
            f"{result.sim_time:.1f} s in {result.wall_time:.1f} s wall, max tick gap "
            f"{1000 * result.max_tick_gap:.0f} ms, {result.scheduling or 'SCHED_OTHER'}")
    if result.stop_reason in FAULT_STOPS:
        line += "; the arm was stopped"
    return line


def exit_code(result) -> int:
    if result.stop_reason in FAULT_STOPS:
        return FAULT_STOP
    return OK if result.attempts else NO_ATTEMPT


def _run(args) -> int:
    from miscgrasp_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario, scenario_text=args.scenario_text)
    names = device_names(scenario)
    if not args.dry_run:
        check_packages()
    where = ", a dry run against the device stand-ins" if args.dry_run else " on the real cell"
    print(f"run: {args.scenario}{where}", flush=True)
    checks = [_report(check_reach(scenario, names[0]))]
    net_check, net = check_network(scenario)
    checks.append(_report(net_check))
    _require(checks)
    if args.dry_run:
        return _dry_run(args, scenario, names, net)
    clients = connect_devices(scenario, names)
    try:
        checks = [_report(check_arm(scenario, names[0], clients[names[0]])),
                  _report(check_gripper(clients[names[1]])),
                  _report(check_camera(scenario, names[2], clients[names[2]]))]
        _require(checks)
        if args.check_only:
            close_devices(clients, names)
            print("checks passed; nothing moved (--check-only)")
            return OK
        cell = _real_round_class()(scenario, clients, net=net)
    except BaseException:
        close_devices(clients, names)
        raise
    with cell:
        _confirm(args, scenario, names)
        return _round(cell, args)


def _dry_run(args, scenario, names, net) -> int:
    from miscgrasp_drake.hardware.robotiq_modbus import RobotiqModbusClient
    from miscgrasp_drake.hardware.ur_rtde_driver import UrRtdeClients
    from miscgrasp_drake.hil_dry_run import HilDryRun
    from miscgrasp_drake.objects.registry import load_object_set
    from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene_retrying

    scene, assets, used = build_scene_retrying(
        load_object_set(args.objects_set),
        SceneConfig(scene_type="pile", fixed_count=args.objects), args.seed)
    print(f"stand-in scene: a pile of {len(scene.active_objects)} objects from "
          f"'{args.objects_set}' (seed {used}), rendered at the measured joints", flush=True)
    with HilDryRun(scenario, scene, assets, net=net) as hil:
        gripper = RobotiqModbusClient.from_config(hil.scenario.model_drivers[names[1]])
        try:
            checks = [
                _report(check_arm(hil.scenario, names[0],
                                  UrRtdeClients(control=hil.control, receive=hil._ur_receive))),
                _report(check_gripper(gripper)),
                _report(check_camera(hil.scenario, names[2], hil.camera))]
        finally:
            gripper.close()
        _require(checks)
        if args.check_only:
            print("checks passed; nothing moved (--check-only)")
            return OK
        return _round(hil, args)


def _round(hil, args) -> int:
    printer = _AttemptPrinter()
    print(printer.HEADER, flush=True)
    start = time.perf_counter()
    result = hil.run(max_sim_time=args.max_time, on_step=printer)
    printer(hil, final=True)
    logger.debug("round took %.1f s", time.perf_counter() - start)
    print(_summary(result), flush=True)
    return exit_code(result)


def register_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``run`` to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "run", help="the declutter loop on the real cell (or --dry-run against stand-ins)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                   help="a hardware scenario file, or a shipped one's name "
                        "(hardware_ur5_robotiq; default: %(default)s)")
    p.add_argument("--scenario-text", default="", help="YAML applied on top of the file")
    p.add_argument("--dry-run", action="store_true", dest="dry_run",
                   help="the real drivers, gates and watchdogs against the HIL dry run's "
                        "stand-ins (dry-run UR client, Modbus emulator, rendered camera); "
                        "needs no hardware and no hardware packages")
    p.add_argument("--check-only", action="store_true", dest="check_only",
                   help="connect and run the checks, then stop: nothing moves")
    p.add_argument("--yes", action="store_true",
                   help="start the motion without asking (default: ask on the terminal)")
    p.add_argument("--max-time", type=float_between(0, lo_open=True), default=600.0, dest="max_time",
                   help="end the round after this many seconds, the arm stopped")
    p.add_argument("--objects", type=int_at_least(1), default=3,
                   help="--dry-run: objects in the stand-in camera's pile")
    p.add_argument("--seed", type=int_at_least(0), default=0,
                   help="--dry-run: the stand-in pile's scene seed")
    p.add_argument("--objects-set", default="procedural", dest="objects_set",
                   help="--dry-run: object set name or folder of the stand-in pile")
    p.set_defaults(func=_run)
    return p


"""``GraspExecutive``: the declutter state machine for the UR5 + Robotiq 2F-85.

observe → fuse → infer → choose the best reachable grasp (IK; unreachable candidates are
skipped for the next) → the grasp protocol (``grasp_protocol.GraspProtocol``: pre-grasp,
straight-line approach, close, lift, hold, verdict; the same as data generation's and the
benchmark's trial) → carry to the place position → release → observe …, until the
protocol's stop rule (``grasp_protocol.RoundPolicy``) ends the round. The arm senses what a
real 2F-85 reports (opening, object detection); a ``ground_truth`` input (simulation) adds
what the pads really held to each attempt's log.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import enum
import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, LeafSystem

from miscgrasp_drake.geometry import Grasp, GripperSpec
from miscgrasp_drake.grasp_protocol import GraspProtocol, Outcome, RoundPolicy, StopReason
from miscgrasp_drake.learning.grasp_checks import below_table
from miscgrasp_drake.scenario import GraspingConfig
from miscgrasp_drake.systems.tsdf_fusion import IDLE, INTEGRATE, PROCESS, RESET
from miscgrasp_drake.systems.ur5_motion import Ur5Kinematics, joint_trajectory

logger = logging.getLogger(__name__)


class Mode(enum.IntEnum):
    OBSERVE = 0
    FUSE_RESET = 1
    FUSE_INTEGRATE = 2
    INFER = 3
    PREGRASP = 4
    APPROACH = 5
    CLOSE = 6
    LIFT = 7
    PLACE = 8
    RELEASE = 9
    DONE = 10
    SCAN_MOVE = 11  # moving the wrist camera to the scan's next view
    PERCEIVE = 12  # waiting for the asynchronous fusion and inference of the scan


#: A round's defaults, once: the scenario's ``grasping`` section.
_GRASPING = GraspingConfig()


@dc.dataclass
class ExecutiveConfig:
    """Motion and timing of the executive (SI units); the grasp itself is ``protocol``.

    ``observe_joints``, ``place_position``, ``max_attempts`` and ``protocol`` are the
    scenario's ``grasping`` values (``from_grasping``; their defaults are that section's).
    """

    observe_joints: list[float] = dc.field(
        default_factory=lambda: list(_GRASPING.observe_joints))
    place_position: list[float] = dc.field(
        default_factory=lambda: list(_GRASPING.place_position))
    protocol: GraspProtocol = dc.field(default_factory=lambda: dc.replace(_GRASPING.protocol))
    joint_speed: float = 1.2  # rad/s for joint-space moves
    # Cap (m/s) on the straight-line moves: the protocol's approach and lift are slower.
    cartesian_speed: float = 0.25
    # The close lasts the protocol's close_duration and until the gripper reports that
    # its fingers stopped (a slower gripper than the free hand's needs longer), at most this.
    close_timeout: float = 1.5
    release_time: float = 0.6
    settle_time: float = 0.3
    fuse_time: float = 0.15  # each of reset and integrate (≥ 2 TsdfFusion update periods)
    max_opening: float = 0.085
    # Fewer surface points than this above the table: workspace clear. An empty simulated
    # table gives 0; the flattest object of the procedural set (a ring lying flat, 14 mm) gives
    # 20 at 40³, all of them floor crossings (``TsdfFusion``'s point cloud).
    clear_points: int = 10
    clear_height: float = 0.007  # surface points this far above the table count as objects
    table_height: float = 0.0  # world z of the table top
    # Skip grasps whose open fingertips would end below table_height + this (m). None (the
    # default): try them, as the benchmark does. Measured with the VGN release, seeds 0-7:
    # 0.0 turned table-jamming grasps into skips but also rejected a good tilted grasp
    # (seed 1), no net gain.
    table_clearance: float | None = None
    finger_depth: float = 0.04  # palm plane to fingertips (geometry.GripperSpec)
    max_attempts: int = _GRASPING.max_attempts
    max_candidates: int = 8  # detected grasps tried for reachability, best first
    # Candidates this close (m) to a grasp that already failed in this round are skipped:
    # a deterministic detector otherwise proposes the same failing grasp after every scan.
    failed_grasp_radius: float = 0.02

    @classmethod
    def from_grasping(cls, grasping: GraspingConfig, **changes) -> ExecutiveConfig:
        """The executive of a scenario's ``grasping`` section (``changes``: other fields)."""
        return cls(observe_joints=list(grasping.observe_joints),
                   place_position=list(grasping.place_position),
                   protocol=dc.replace(grasping.protocol), max_attempts=grasping.max_attempts,
                   **changes)


@dc.dataclass
class _State:
    mode: Mode
    t_start: float
    trajectory: object | None  # PiecewisePolynomial of arm joints, or None (hold)
    q_hold: np.ndarray
    gripper: float
    tsdf_command: int
    policy: RoundPolicy
    grasp: Grasp | None = None
    q_grasp: np.ndarray | None = None
    attempts_log: list = dc.field(default_factory=list)
    failed_positions: list = dc.field(default_factory=list)
    view: int = 0  # the scan's current view
    scans: int = 0  # scans started (RESET commands sent)


class GraspExecutive(LeafSystem):
    """The declutter state machine.

    .. pydrake_system::

        name: GraspExecutive
        input_ports:
        - ur5.position_measured
        - gripper.position_measured
        - grasps
        - point_cloud
        - gripper.object_detected
        - ground_truth (optional)
        output_ports:
        - ur5.position
        - gripper.position
        - gripper.force_limit
        - tsdf_command
        - mode
        - counters
        - last_outcome
        - done

    ``grasps`` is ``GraspInference``'s ``GraspDetections``; ``point_cloud`` the fused surface
    (``TsdfFusion``) used to tell a clear workspace. ``tsdf_command`` drives ``TsdfFusion``'s
    ``command`` port with its constants (``RESET``, then ``INTEGRATE``, then ``IDLE`` once per
    scan). ``counters`` = [attempts, successes, failures, consecutive failures, stop reason
    (its index in ``grasp_protocol.StopReason``)].
    The attempts log (``state(context).attempts_log``) holds one dict per attempt: ``time``
    (start), ``end_time``, ``quality``, ``position``, ``rotation`` (R_WG), ``width`` and
    ``outcome`` (a ``grasp_protocol.Outcome`` name; None while running), ``sensed`` (the
    opening and object detection at each verdict) and, when ``ground_truth`` is connected,
    ``truth`` (the scene object between the pads at each verdict, -1 for none) and
    ``truth_outcome`` (the protocol's verdict on that ground truth). All state is in the
    Context (abstract state), so Monte Carlo runs and resets are sound.

    The verdicts (``config.protocol``): after closing, an object is held when the gripper
    detects one and the opening is above the protocol's minimum (else MISS); after the
    lift and hold, and again at the place position, it is held while the opening stays
    above that minimum (a lost object lets the fingers shut; else DROPPED). ``ground_truth``
    is [index of the scene object touching both pads, or -1]; the real robot leaves it
    unconnected.

    A scan visits ``scan_joints`` in order (default: ``observe_joints`` alone, for fixed
    cameras): RESET at the first view, then at each view, once the arm has settled,
    INTEGRATE; between views ``SCAN_MOVE`` sends IDLE. With ``wait_for_perception`` (an
    ``AsyncPerception`` upstream) the scan ends with ``PROCESS`` and the executive waits in
    ``PERCEIVE``, the arm held, until ``grasps`` carries this scan's number (its ``scan``
    attribute: the count of RESETs sent); otherwise it reads ``grasps`` at once (``INFER``).
    """

    def __init__(self, kinematics: Ur5Kinematics, config: ExecutiveConfig | None = None, *,
                 period: float = 0.05, q_initial: np.ndarray | None = None,
                 scan_joints: list | None = None, wait_for_perception: bool = False):
        super().__init__()
        self._kin = kinematics
        self._cfg = config or ExecutiveConfig()
        self._period = period
        self._views = [np.asarray(q, float) for q in (scan_joints or [self._cfg.observe_joints])]
        self._wait = wait_for_perception
        q0 = np.asarray(q_initial if q_initial is not None else self._cfg.observe_joints, float)
        self.DeclareVectorInputPort("ur5.position_measured", 6)
        self.DeclareVectorInputPort("gripper.position_measured", 1)
        self.DeclareAbstractInputPort("grasps", AbstractValue.Make(object()))
        self.DeclareAbstractInputPort("point_cloud", AbstractValue.Make(PointCloud()))
        self._detected = self.DeclareVectorInputPort("gripper.object_detected", 1)
        self._truth = self.DeclareVectorInputPort("ground_truth", 1)
        initial = _State(Mode.OBSERVE, 0.0, None, q0, self._cfg.max_opening, IDLE,
                         RoundPolicy.for_protocol(self._cfg.protocol, self._cfg.max_attempts))
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        # Outputs come from the state (and time), never directly from the inputs.
        deps = {self.abstract_state_ticket(self._state), self.time_ticket()}
        for name, size, calc in (
            ("ur5.position", 6, self._calc_arm),
            ("gripper.position", 1, self._calc_gripper),
            ("gripper.force_limit", 1,
             lambda c, o: o.SetAtIndex(0, self._cfg.protocol.force_limit)),
            ("tsdf_command", 1, self._calc_tsdf_command),
            ("mode", 1, lambda c, o: o.SetAtIndex(0, self._s(c).mode)),
            ("counters", 5, self._calc_counters),
            ("last_outcome", 1, self._calc_last_outcome),
            ("done", 1, lambda c, o: o.SetAtIndex(0, float(self._s(c).mode == Mode.DONE))),
        ):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=deps)

    @property
    def period(self) -> float:
        """The state machine's update period (s)."""
        return self._period

    # -- helpers --------------------------------------------------------------------------
    def _s(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def state(self, context) -> _State:
        """The executive's state (mode, policy counters, attempts log) in ``context``."""
        return self._s(context)

    def _joint_move(self, q_from, q_to, t0):
        dq = np.max(np.abs(np.asarray(q_to) - np.asarray(q_from)))
        return joint_trajectory([q_from, q_to], [max(1.0, dq / self._cfg.joint_speed)], t0)

    def _line_move(self, X_from, X_to, q_from, t0, duration: float):
        """A straight line in ``duration`` (s; longer if it would exceed cartesian_speed)."""
        path = self._kin.straight_line(X_from, X_to, q_from, step=0.01)
        if path is None:
            return None
        dist = np.linalg.norm(X_to.translation() - X_from.translation())
        duration = max(duration, dist / self._cfg.cartesian_speed, self._period)
        n = len(path) - 1
        return joint_trajectory(path, [duration / n] * n, t0)

    def _gripper_stopped(self, context, opening: float) -> bool:
        """The fingers stopped: on an object (the gripper's detection) or shut."""
        detected = self.get_input_port(self._detected.get_index()).Eval(context)[0] > 0.5
        return detected or opening <= self._cfg.protocol.min_opening(self._cfg.max_opening)

    def _finished(self, s: _State, t: float, extra: float = 0.0) -> bool:
        end = s.trajectory.end_time() if s.trajectory is not None else s.t_start
        return t >= end + extra

    def _tips_above_table(self, g: Grasp) -> bool:
        """Whether both fingertips stay above the table top: a grasp whose fingers would
        end inside the table can only collide (the protocol's COLLISION_APPROACH)."""
        if self._cfg.table_clearance is None:
            return True
        gripper = GripperSpec(max_opening=self._cfg.max_opening,
                              finger_depth=self._cfg.finger_depth)
        return not bool(below_table([g], self._cfg.table_height, self._cfg.table_clearance,
                                    gripper)[0])

    def _plan_grasp(self, grasps, q_now, failed_positions=()):
        """The best detected grasp with an IK solution (either π-symmetric hand pose), away
        from grasps that already failed."""
        cfg = self._cfg
        fresh = [g for g in grasps if all(np.linalg.norm(g.position - p) > cfg.failed_grasp_radius
                                          for p in failed_positions)
                 and self._tips_above_table(g)]
        for grasp in fresh[: cfg.max_candidates]:
            best = None
            for g in (grasp, grasp.flipped()):
                X = RigidTransform(RotationMatrix(g.rotation), g.position)
                X_pre = RigidTransform(X.rotation(), cfg.protocol.pregrasp_position(
                    g.position, g.approach))
                q_pre = self._kin.solve(X_pre, q_now)
                if q_pre is None:
                    continue
                cost = np.abs(q_pre - q_now).max()
                if best is None or cost < best[0]:
                    best = (cost, g, X_pre, X, q_pre)
            if best is not None:
                return best[1:]
        return None

    # -- the state machine ----------------------------------------------------------------
    def _update(self, context, state):
        s = copy.copy(self._s(context))
        t = context.get_time()
        cfg = self._cfg
        q = np.asarray(self.get_input_port(0).Eval(context))
        opening = float(self.get_input_port(1).Eval(context)[0])
        protocol = cfg.protocol

        def go(mode, trajectory=None, **changes):
            nonlocal s
            s = dc.replace(s, mode=mode, t_start=t, trajectory=trajectory, **changes)

        if s.mode == Mode.OBSERVE:
            if s.trajectory is None:
                go(Mode.OBSERVE, self._joint_move(q, self._views[0], t),
                   gripper=cfg.max_opening)
            elif self._finished(s, t, cfg.settle_time):
                go(Mode.FUSE_RESET, None, q_hold=self._views[0].copy(), tsdf_command=RESET,
                   view=0, scans=s.scans + 1)
        elif s.mode == Mode.FUSE_RESET and t >= s.t_start + cfg.fuse_time:
            go(Mode.FUSE_INTEGRATE, None, tsdf_command=INTEGRATE)
        elif s.mode == Mode.FUSE_INTEGRATE and t >= s.t_start + cfg.fuse_time:
            if s.view + 1 < len(self._views):
                go(Mode.SCAN_MOVE, self._joint_move(q, self._views[s.view + 1], t),
                   tsdf_command=IDLE, view=s.view + 1)
            elif self._wait:
                go(Mode.PERCEIVE, None, tsdf_command=PROCESS)
            else:
                go(Mode.INFER, None, tsdf_command=IDLE)
        elif s.mode == Mode.SCAN_MOVE and self._finished(s, t, cfg.settle_time):
            go(Mode.FUSE_INTEGRATE, None, q_hold=self._views[s.view].copy(),
               tsdf_command=INTEGRATE)
        elif s.mode == Mode.PERCEIVE:
            if getattr(self.get_input_port(2).Eval(context), "scan", None) == s.scans:
                s = self._infer(context, s, q, t)
        elif s.mode == Mode.INFER:
            s = self._infer(context, s, q, t)
        elif s.mode == Mode.PREGRASP and self._finished(s, t, cfg.settle_time):
            X = RigidTransform(RotationMatrix(s.grasp.rotation), s.grasp.position)
            X_pre = self._kin.X_WG(q)
            trajectory = self._line_move(X_pre, X, q, t, protocol.approach_duration)
            if trajectory is None:
                s = self._record(s, Outcome.UNREACHABLE, t, q)
            else:
                go(Mode.APPROACH, trajectory)
        elif s.mode == Mode.APPROACH and self._finished(s, t, cfg.settle_time):
            if logger.isEnabledFor(logging.DEBUG):
                p = self._kin.X_WG(q).translation()
                logger.debug("executive: at grasp, position error %.1f mm",
                             1000 * np.linalg.norm(p - s.grasp.position))
            go(Mode.CLOSE, None, q_hold=np.asarray(s.trajectory.value(
                s.trajectory.end_time())).ravel(), gripper=0.0)
        elif s.mode == Mode.CLOSE and t >= s.t_start + protocol.close_duration and (
                self._gripper_stopped(context, opening) or t >= s.t_start + cfg.close_timeout):
            detected = float(self.get_input_port(self._detected.get_index()).Eval(context)[0])
            s = self._sense(context, s, "close", opening, detected)
            verdict = protocol.judge_closed(opening, cfg.max_opening, detected > 0.5)
            if verdict is not None:
                s = self._record(s, verdict, t, q)
            else:
                X_now = self._kin.X_WG(q)
                X_up = RigidTransform(X_now.rotation(), protocol.lift_position(
                    X_now.translation(), s.grasp.approach))
                trajectory = self._line_move(X_now, X_up, q, t, protocol.lift_duration)
                if trajectory is None:  # cannot lift straight: lift in joint space
                    trajectory = self._joint_move(q, cfg.observe_joints, t)
                go(Mode.LIFT, trajectory)
        elif s.mode == Mode.LIFT and self._finished(s, t, protocol.hold_duration):
            s = self._sense(context, s, "lift", opening)
            verdict = protocol.judge_lifted(opening, cfg.max_opening, True)
            if not verdict.success:
                s = self._record(s, verdict, t, q)
            else:
                q_place = self._kin.solve(
                    RigidTransform(RotationMatrix.MakeXRotation(np.pi), cfg.place_position), q)
                target = q_place if q_place is not None else np.asarray(cfg.observe_joints)
                go(Mode.PLACE, self._joint_move(q, target, t))
        elif s.mode == Mode.PLACE and self._finished(s, t, cfg.settle_time):
            s = self._sense(context, s, "place", opening)
            s = self._record(s, protocol.judge_lifted(opening, cfg.max_opening, True), t, q)
        elif s.mode == Mode.RELEASE and t >= s.t_start + cfg.release_time:
            go(Mode.OBSERVE, self._joint_move(q, self._views[0], t))
        if s.mode != Mode.DONE and s.policy.done and s.mode == Mode.OBSERVE:
            go(Mode.DONE, None, q_hold=q.copy())
        state.get_mutable_abstract_state(self._state).set_value(s)

    def _infer(self, context, s: _State, q, t) -> _State:
        cfg = self._cfg
        detections = self.get_input_port(2).Eval(context)
        cloud = self.get_input_port(3).Eval(context)
        xyz = np.asarray(cloud.xyzs()).T if hasattr(cloud, "xyzs") else np.zeros((0, 3))
        above = int(np.sum(xyz[:, 2] > cfg.table_height + cfg.clear_height)) if len(xyz) else 0
        clear = above < cfg.clear_points
        logger.info("executive: scan sees %d surface points over %.0f mm above the table "
                    "(clear below %d)", above, 1e3 * cfg.clear_height, cfg.clear_points)
        grasps = list(getattr(detections, "grasps", []))
        policy = copy.copy(s.policy)
        if not policy.observe(workspace_clear=clear, grasp_found=bool(grasps)):
            logger.info("executive: stop (%s)", policy.stop_reason.name)
            return dc.replace(s, mode=Mode.DONE, t_start=t, trajectory=None, q_hold=q.copy(),
                              policy=policy)
        plan = self._plan_grasp(grasps, q, s.failed_positions)
        if plan is None:
            return self._record(dc.replace(s, policy=policy), Outcome.UNREACHABLE, t, q)
        grasp, _X_pre, _X, q_pre = plan
        log = s.attempts_log + [{"time": t, "quality": grasp.quality,
                                 "position": grasp.position.tolist(),
                                 "rotation": np.asarray(grasp.rotation).tolist(),
                                 "width": float(grasp.width), "outcome": None,
                                 "end_time": None}]
        return dc.replace(s, mode=Mode.PREGRASP, t_start=t, policy=policy, grasp=grasp,
                          trajectory=self._joint_move(q, q_pre, t), attempts_log=log,
                          gripper=cfg.max_opening)

    def _sense(self, context, s: _State, phase: str, opening: float,
               detected: float | None = None) -> _State:
        """Logs what the gripper reports at a verdict, and the ground truth if connected."""
        log = [dict(entry) for entry in s.attempts_log]
        if not log:
            return s
        entry = log[-1]
        entry["sensed"] = {**entry.get("sensed", {}), phase: {
            "opening": opening, **({} if detected is None else {"detected": bool(detected)})}}
        port = self.get_input_port(self._truth.get_index())
        if port.HasValue(context):
            held = int(round(float(port.Eval(context)[0])))
            entry["truth"] = {**entry.get("truth", {}), phase: held}
        return dc.replace(s, attempts_log=log)

    def _truth_outcome(self, entry: dict) -> str | None:
        """The protocol's verdict on the logged ground truth (None: no truth, or the arm
        stopped before the truth could decide, e.g. a sensed MISS on a held object)."""
        truth, sensed = entry.get("truth"), entry.get("sensed", {})
        if truth is None or "close" not in truth:
            return None
        p, w = self._cfg.protocol, self._cfg.max_opening
        held = truth["close"]
        verdict = p.judge_closed(sensed["close"]["opening"], w, held >= 0)
        if verdict is not None:
            return verdict.name
        for phase in ("lift", "place"):
            if phase not in truth:
                return None
            verdict = p.judge_lifted(sensed[phase]["opening"], w, truth[phase] == held)
            if not verdict.success:
                return verdict.name
        return verdict.name

    def _record(self, s: _State, outcome: Outcome, t: float, q: np.ndarray) -> _State:
        policy = copy.copy(s.policy)
        policy.record(outcome)
        log = [dict(entry) for entry in s.attempts_log]
        if outcome is Outcome.UNREACHABLE:
            log.append({"time": t, "quality": None, "position": None, "rotation": None,
                        "width": None, "outcome": outcome.name, "end_time": t})
        elif log:
            log[-1]["outcome"] = outcome.name
            log[-1]["end_time"] = t
            truth = self._truth_outcome(log[-1])
            if truth is not None:
                log[-1]["truth_outcome"] = truth
        logger.info("executive: attempt %d → %s", policy.attempts, outcome.name)
        failed = list(s.failed_positions)
        if not outcome.success and s.grasp is not None:
            failed.append(np.asarray(s.grasp.position).copy())
        return dc.replace(s, mode=Mode.RELEASE, t_start=t, trajectory=None, q_hold=q.copy(),
                          gripper=self._cfg.max_opening, policy=policy, attempts_log=log,
                          failed_positions=failed)

    # -- outputs --------------------------------------------------------------------------
    def _calc_arm(self, context, output: BasicVector):
        s = self._s(context)
        if s.trajectory is not None:
            t = np.clip(context.get_time(), s.trajectory.start_time(), s.trajectory.end_time())
            output.SetFromVector(s.trajectory.value(t).ravel())
        else:
            output.SetFromVector(s.q_hold)

    def _calc_gripper(self, context, output: BasicVector):
        output.SetAtIndex(0, self._s(context).gripper)

    def _calc_tsdf_command(self, context, output: BasicVector):
        output.SetAtIndex(0, float(self._s(context).tsdf_command))

    def _calc_counters(self, context, output: BasicVector):
        p = self._s(context).policy
        output.SetFromVector([p.attempts, p.successes, p.failures, p.consecutive_failures,
                              list(StopReason).index(p.stop_reason)])

    def _calc_last_outcome(self, context, output: BasicVector):
        """0 before the first attempt, else 1 + the index of the outcome in ``Outcome``."""
        last = self._s(context).policy.last_outcome
        output.SetAtIndex(0, 0 if last is None else 1 + list(Outcome).index(last))

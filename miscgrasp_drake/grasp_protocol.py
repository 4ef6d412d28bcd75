"""The grasp protocol: how one grasp is executed and judged, and when a round stops.

One definition for data generation (``sim.trial.execute_grasp``, the free hand), the
clutter-removal benchmark (``evaluation.clutter_removal.clutter_loop``) and the arm's executive
(``systems.grasp_executive.GraspExecutive``), so a label means what a benchmark success and a
closed-loop success mean (VGN's ``ClutterRemovalSim.execute_grasp``)::

    pre-grasp  pregrasp_distance back along the approach (contact there: COLLISION_PREGRASP)
    approach   straight line to the grasp in approach_duration; contact stops it there, and
               then either fails the grasp (COLLISION_APPROACH; allow_approach_contact off)
               or the gripper closes where the approach stopped (allow_approach_contact on)
    close      at force_limit for close_duration; closed on nothing: MISS
    lift       lift_distance in lift_duration (lift_direction: back along the approach when it
               is within vertical_cone of straight down, else straight up), then hold_duration
    judge      held (opening above min_opening_fraction of the maximum, object between the
               pads): SUCCESS, else DROPPED

Which rule uses which (``allow_approach_contact``), as VGN's ``execute_grasp(allow_contact)``:
data generation labels with the rule of VGN's generator (off: a touched approach is a failed
label), the clutter-removal benchmark under the ``paper`` and ``giga`` protocols with the rule
of VGN's clutter-removal experiment, which the MISCGrasp and GIGA authors ran (on: judged by the
lift); ``evaluate --approach-contact fail`` runs the benchmark with the stricter rule.

A round stops (``RoundPolicy``) when the workspace is clear, after ``max_consecutive_failures``
failed grasps in a row, at its attempt cap, or when the planner finds no grasp — checked in
that order before each grasp.

The free hand peeks at the simulation (which body touches both pads); the arm senses what a
real 2F-85 reports (opening, object detection) and the simulation records the ground truth
beside it (``closed_loop``). Nothing here imports Drake.
"""

import dataclasses as dc
import enum
import math

import numpy as np


class Outcome(enum.Enum):
    """The outcome of one grasp attempt (values are what logs and datasets store)."""

    SUCCESS = "success"
    COLLISION_PREGRASP = "collision_pregrasp"  # the hand touches something at the pre-grasp
    COLLISION_APPROACH = "collision_approach"  # contact stopped the approach
    MISS = "nothing_grasped"  # the fingers closed on nothing
    DROPPED = "slipped"  # held after closing, lost while lifting (or carrying)
    UNREACHABLE = "unreachable"  # no detected grasp could be reached (the arm's IK)

    @property
    def success(self) -> bool:
        return self is Outcome.SUCCESS


class StopReason(enum.Enum):
    """Why a round ended (values are the benchmark's ``end_reason`` strings)."""

    RUNNING = "running"
    WORKSPACE_CLEAR = "cleared"
    FAILURE_LIMIT = "max_failures"
    ATTEMPT_LIMIT = "max_attempts"
    NO_GRASP = "no_grasp"
    # Drake's contact diverged (non-finite poses): the unfinished attempt is not counted.
    SIMULATION_DIVERGED = "simulation_diverged"
    TIME_LIMIT = "time_limit"  # the closed loop's simulated-time cap


#: Messages of the ``RuntimeError`` Drake raises when contact physics blows up: a non-finite
#: pose reaching SceneGraph, or the SAP solver failing to factor its contact problem (seen
#: while a scene settles after a grasp: "Call to Solve() failed: factorization not ready").
_PHYSICS_FAILURE_MARKERS = ("non-finite", "NaN", "Call to Solve() failed")


def is_physics_failure(error: BaseException) -> bool:
    """Whether ``error`` is Drake reporting diverged or unsolvable contact physics (what ends a
    round with ``SIMULATION_DIVERGED``), rather than a bug to raise."""
    return isinstance(error, RuntimeError) and any(m in str(error)
                                                   for m in _PHYSICS_FAILURE_MARKERS)


@dc.dataclass
class GraspProtocol:
    """Distances, timing, force and rules of a grasp trial and of a round (SI units).

    The defaults are VGN's protocol values (data generation and the benchmark use them; the
    scenario's ``grasping.protocol`` sets the closed loop's). A plain dataclass because
    Drake's YAML reader sets fields one by one (and reads the annotations at run time: no
    ``from __future__ import annotations`` here); treat it as a value (``dc.replace``).
    """

    # The pre-grasp stands this far back along the approach (m); pruning checks this sweep.
    pregrasp_distance: float = 0.05
    # Time of the straight-line approach from the pre-grasp to the grasp (s).
    approach_duration: float = 0.3
    # Time the fingers get to close before the grasp is judged (s).
    close_duration: float = 0.5
    # Lift (m) and its duration (s); then hold for hold_duration before the verdict.
    lift_distance: float = 0.10
    lift_duration: float = 0.4
    hold_duration: float = 0.2
    # Grip force per pad (N).
    force_limit: float = 40.0
    # Held only with an opening above this fraction of the maximum (fingers not shut).
    min_opening_fraction: float = 0.1
    # Approaches within this angle (rad) of straight down lift back along the approach.
    vertical_cone: float = math.pi / 3
    # A round ends after this many failed grasps in a row.
    max_consecutive_failures: int = 2
    # Contact during the approach: False fails the grasp (COLLISION_APPROACH, VGN's data
    # generation), True closes the gripper where the approach stopped and judges the lift
    # (VGN's clutter-removal benchmark). Contact at the pre-grasp fails either way.
    allow_approach_contact: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ``ValueError`` naming the field (``protocol.<field>``) of a bad value."""
        for name in ("pregrasp_distance", "approach_duration", "close_duration",
                     "lift_duration", "force_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"protocol.{name} must be > 0, got {value}")
        for name in ("lift_distance", "hold_duration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"protocol.{name} must be ≥ 0, got {value}")
        if not 0 <= self.min_opening_fraction < 1:
            raise ValueError("protocol.min_opening_fraction must be in [0, 1), got "
                             f"{self.min_opening_fraction}")
        if not 0 <= self.vertical_cone <= math.pi:
            raise ValueError(f"protocol.vertical_cone must be in [0, π], got {self.vertical_cone}")
        if int(self.max_consecutive_failures) != self.max_consecutive_failures or \
                self.max_consecutive_failures < 1:
            raise ValueError("protocol.max_consecutive_failures must be an integer ≥ 1, got "
                             f"{self.max_consecutive_failures}")

    def approach_stopped(self) -> Outcome | None:
        """The outcome of an approach that contact stopped: COLLISION_APPROACH, or None to
        close the gripper there (``allow_approach_contact``)."""
        return None if self.allow_approach_contact else Outcome.COLLISION_APPROACH

    def pregrasp_position(self, position, approach) -> np.ndarray:
        """Where the pre-grasp puts the grasp frame's origin."""
        return np.asarray(position, float) - self.pregrasp_distance * np.asarray(approach, float)

    def lift_direction(self, approach) -> np.ndarray:
        """Unit direction of the lift: back along the approach from above, else world +z."""
        a = np.asarray(approach, float)
        angle = np.arccos(np.clip(np.dot(a, [0.0, 0.0, -1.0]), -1.0, 1.0))
        if angle > self.vertical_cone:  # side grasp: lift straight up
            return np.array([0.0, 0.0, 1.0])
        return -a

    def lift_position(self, position, approach) -> np.ndarray:
        """Where the lift ends."""
        return np.asarray(position, float) + self.lift_distance * self.lift_direction(approach)

    def min_opening(self, max_opening: float) -> float:
        """Openings at or below this mean the fingers shut on nothing (m)."""
        return self.min_opening_fraction * max_opening

    def judge_closed(self, opening: float, max_opening: float, object_held: bool) -> Outcome | None:
        """After closing: MISS, or None to go on and lift. ``object_held`` is the pads'
        ground truth (simulation) or the gripper's object detection (a real gripper)."""
        if opening <= self.min_opening(max_opening) or not object_held:
            return Outcome.MISS
        return None

    def judge_lifted(self, opening: float, max_opening: float, object_held: bool) -> Outcome:
        """After lifting and holding: SUCCESS or DROPPED."""
        if opening > self.min_opening(max_opening) and object_held:
            return Outcome.SUCCESS
        return Outcome.DROPPED


@dc.dataclass
class RoundPolicy:
    """The counters and the stop rule of one round (benchmark and closed loop alike).

    Before each grasp: ``check(workspace_clear=...)`` (clear, failure limit, attempt cap, in
    that order), then ``check_grasps(found)``; after it, ``record(outcome)``.
    """

    max_consecutive_failures: int = 2
    max_attempts: int = 20
    attempts: int = 0
    successes: int = 0
    failures: int = 0
    consecutive_failures: int = 0
    last_outcome: Outcome | None = None
    stop_reason: StopReason = StopReason.RUNNING

    @classmethod
    def for_protocol(cls, protocol: GraspProtocol, max_attempts: int) -> "RoundPolicy":
        return cls(protocol.max_consecutive_failures, max_attempts)

    def record(self, outcome: Outcome) -> None:
        self.attempts += 1
        self.last_outcome = outcome
        if outcome.success:
            self.successes += 1
            self.consecutive_failures = 0
        else:
            self.failures += 1
            self.consecutive_failures += 1

    def _stop(self, reason: StopReason) -> bool:
        self.stop_reason = reason
        return False

    def check(self, *, workspace_clear: bool) -> bool:
        """Before observing for the next grasp: True to go on, False to stop (reason kept)."""
        if self.done:
            return False
        if workspace_clear:
            return self._stop(StopReason.WORKSPACE_CLEAR)
        if self.consecutive_failures >= self.max_consecutive_failures:
            return self._stop(StopReason.FAILURE_LIMIT)
        if self.attempts >= self.max_attempts:
            return self._stop(StopReason.ATTEMPT_LIMIT)
        return True

    def check_grasps(self, found: bool) -> bool:
        """After planning: True to execute the grasp, False (NO_GRASP) when none was found."""
        if self.done:
            return False
        return True if found else self._stop(StopReason.NO_GRASP)

    def observe(self, *, workspace_clear: bool, grasp_found: bool) -> bool:
        """Both checks at once (a scan gives both): True to grasp, False to stop."""
        return self.check(workspace_clear=workspace_clear) and self.check_grasps(grasp_found)

    @property
    def failure_limit_reached(self) -> bool:
        """No further grasp will be tried, whatever the next scan shows (but a clear one)."""
        return (self.consecutive_failures >= self.max_consecutive_failures
                or self.attempts >= self.max_attempts)

    @property
    def done(self) -> bool:
        return self.stop_reason is not StopReason.RUNNING


def benchmark_grasp_protocol(allow_approach_contact: bool = True) -> GraspProtocol:
    """The grasp protocol of the clutter-removal benchmark: VGN's ``clutter_removal``
    experiment (which the MISCGrasp and GIGA authors ran) calls ``execute_grasp(grasp,
    allow_contact=True)``: contact at the pre-grasp fails, an approach stopped by contact
    closes there and is judged by the lift. ``False`` is the stricter rule of data
    generation (``evaluate --approach-contact fail``). Defined here, below both, so that data
    generation's relabelling (``datagen.relabel``) and the benchmark share it."""
    return GraspProtocol(allow_approach_contact=allow_approach_contact)

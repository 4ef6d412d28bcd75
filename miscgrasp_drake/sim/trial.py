"""The free-floating grasp trial: VGN's simulated grasp execution, in Drake.

pre-grasp (5 cm back along the approach; contact there → failure) → approach (abort on
contact) → close → lift 10 cm along world z, or retreat along the approach when the approach
is within 60° of straight down → success if an object is still between the pads and the
opening is above 10 % of the maximum.
"""

from __future__ import annotations

import dataclasses as dc
import enum

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from miscgrasp_drake.geometry import Grasp
from miscgrasp_drake.sim.world import GraspWorld


class Outcome(enum.Enum):
    SUCCESS = "success"
    COLLISION_PREGRASP = "collision_pregrasp"
    COLLISION_APPROACH = "collision_approach"
    NOTHING_GRASPED = "nothing_grasped"
    SLIPPED = "slipped"

    @property
    def success(self) -> bool:
        return self is Outcome.SUCCESS


@dc.dataclass
class TrialConfig:
    """Timing and thresholds of one grasp trial (VGN's protocol values by default)."""

    approach_duration: float = 0.3
    close_duration: float = 0.5
    lift_distance: float = 0.10
    lift_duration: float = 0.4
    hold_duration: float = 0.2
    force_limit: float = 40.0
    # Success needs an opening above this fraction of the maximum (fingers not fully shut).
    min_opening_fraction: float = 0.1
    # Approaches within this angle of straight down retreat along the approach axis.
    vertical_cone: float = np.pi / 3


@dc.dataclass
class TrialResult:
    outcome: Outcome
    object_index: int | None  # the object held at the end (success) or after closing
    opening: float  # measured opening after closing (m)

    @property
    def success(self) -> bool:
        return self.outcome.success


def _move_linear(world: GraspWorld, X_from: RigidTransform, X_to: RigidTransform,
                 duration: float, *, abort_on_contact: bool) -> bool:
    """Moves the hand's target along a straight line; False if contact aborted it."""
    steps = max(1, int(round(duration / world.config.time_step)))
    for k in range(1, steps + 1):
        s = k / steps
        p = (1 - s) * X_from.translation() + s * X_to.translation()
        world.set_hand_pose(RigidTransform(X_to.rotation(), p), teleport=False)
        world.advance(world.config.time_step)
        if abort_on_contact and world.hand_in_contact():
            return False
    return True


def execute_grasp(world: GraspWorld, grasp: Grasp, config: TrialConfig | None = None,
                  *, remove_grasped: bool = False) -> TrialResult:
    """Runs one grasp in ``world`` from its current state and reports the outcome.

    The world is left as the trial left it (objects may have moved); callers that need the
    scene back call ``world.set_object_poses(scene)``. With ``remove_grasped`` the held
    object is taken out of the scene after a success (clutter removal).
    """
    c = config or TrialConfig()
    spec = world.config.gripper_spec
    R = RotationMatrix(grasp.rotation)
    X_grasp = RigidTransform(R, grasp.position)
    X_pre = RigidTransform(R, grasp.position - spec.pregrasp_distance * grasp.approach)

    world.set_gripper(opening=spec.max_opening, force=c.force_limit, teleport=True)
    world.set_hand_pose(X_pre, teleport=True)
    if world.hand_in_contact():
        world.park_hand()
        return TrialResult(Outcome.COLLISION_PREGRASP, None, spec.max_opening)
    if not _move_linear(world, X_pre, X_grasp, c.approach_duration, abort_on_contact=True):
        world.park_hand()
        return TrialResult(Outcome.COLLISION_APPROACH, None, spec.max_opening)

    world.set_gripper(opening=0.0, force=c.force_limit)
    world.advance(c.close_duration)
    opening = world.gripper_opening()
    held = world.objects_between_pads()
    if opening <= c.min_opening_fraction * spec.max_opening or not held:
        world.set_gripper(opening=spec.max_opening, teleport=True)
        world.park_hand()
        return TrialResult(Outcome.NOTHING_GRASPED, None, opening)
    target = min(held)

    angle = np.arccos(np.clip(np.dot(grasp.approach, [0.0, 0.0, -1.0]), -1.0, 1.0))
    if angle > c.vertical_cone:  # side grasp: lift straight up
        p_lift = grasp.position + [0.0, 0.0, c.lift_distance]
    else:  # from above: retreat along the approach
        p_lift = grasp.position - c.lift_distance * grasp.approach
    _move_linear(world, X_grasp, RigidTransform(R, p_lift), c.lift_duration,
                 abort_on_contact=False)
    world.advance(c.hold_duration)
    opening_end = world.gripper_opening()
    held_end = world.objects_between_pads()
    success = target in held_end and opening_end > c.min_opening_fraction * spec.max_opening
    if success and remove_grasped:
        world.remove_object(target)
    world.set_gripper(opening=spec.max_opening, teleport=True)
    world.park_hand()
    if success:
        return TrialResult(Outcome.SUCCESS, target, opening)
    return TrialResult(Outcome.SLIPPED, target, opening)

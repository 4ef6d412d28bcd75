"""The free-floating grasp trial: VGN's simulated grasp execution, in Drake.

Runs the grasp protocol (``grasp_protocol.GraspProtocol``: pre-grasp, approach with abort on
contact, close, lift, hold, verdict) with a free-floating hand; it judges by the simulation's
ground truth (which body touches both pads), as VGN does.
"""

from __future__ import annotations

import dataclasses as dc

from pydrake.math import RigidTransform, RotationMatrix

from miscgrasp_drake.geometry import Grasp
from miscgrasp_drake.grasp_protocol import GraspProtocol, Outcome
from miscgrasp_drake.sim.world import GraspWorld

__all__ = ["GraspProtocol", "Outcome", "TrialResult", "execute_grasp"]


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


def execute_grasp(world: GraspWorld, grasp: Grasp, config: GraspProtocol | None = None,
                  *, remove_grasped: bool = False) -> TrialResult:
    """Runs one grasp in ``world`` from its current state and reports the outcome.

    The world is left as the trial left it (objects may have moved); callers that need the
    scene back call ``world.set_object_poses(scene)``. With ``remove_grasped`` the held
    object is taken out of the scene after a success (clutter removal).
    """
    c = config or GraspProtocol()
    max_opening = world.config.gripper_spec.max_opening
    R = RotationMatrix(grasp.rotation)
    X_grasp = RigidTransform(R, grasp.position)
    X_pre = RigidTransform(R, c.pregrasp_position(grasp.position, grasp.approach))

    world.set_gripper(opening=max_opening, force=c.force_limit, teleport=True)
    world.set_hand_pose(X_pre, teleport=True)
    if world.hand_in_contact():
        world.park_hand()
        return TrialResult(Outcome.COLLISION_PREGRASP, None, max_opening)
    if not _move_linear(world, X_pre, X_grasp, c.approach_duration, abort_on_contact=True):
        stopped = c.approach_stopped()
        if stopped is not None:
            world.park_hand()
            return TrialResult(stopped, None, max_opening)
        # Closed where contact stopped the hand; the lift starts from there.
        X_grasp = world.hand_pose()

    world.set_gripper(opening=0.0, force=c.force_limit)
    world.advance(c.close_duration)
    opening = world.gripper_opening()
    held = world.objects_between_pads()
    miss = c.judge_closed(opening, max_opening, bool(held))
    if miss is not None:
        world.set_gripper(opening=max_opening, teleport=True)
        world.park_hand()
        return TrialResult(miss, None, opening)
    target = min(held)

    p_lift = c.lift_position(X_grasp.translation(), grasp.approach)
    _move_linear(world, X_grasp, RigidTransform(R, p_lift), c.lift_duration,
                 abort_on_contact=False)
    world.advance(c.hold_duration)
    outcome = c.judge_lifted(world.gripper_opening(), max_opening,
                             target in world.objects_between_pads())
    if outcome.success and remove_grasped:
        world.remove_object(target)
    world.set_gripper(opening=max_opening, teleport=True)
    world.park_hand()
    return TrialResult(outcome, target, opening)

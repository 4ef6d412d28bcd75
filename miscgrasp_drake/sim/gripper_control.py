"""The simulated Robotiq 2F-85's controller: the gripper driver of the simulation.

Part of the sim layer because both simulated worlds use it: ``sim.world.GraspWorld`` (the
free hand) and the simulated station (``station.py``, through ``systems.sim_drivers``).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class SimGripperController(LeafSystem):
    """Simulated Robotiq 2F-85 controller for two coupled, PD-actuated prismatic fingers.

    .. pydrake_system::

        name: SimGripperController
        input_ports:
        - position
        - force_limit
        - finger_state
        output_ports:
        - desired_state
        - opening
        - object_detected

    ``position`` is the target opening (m), ``force_limit`` the grip force per pad (N),
    ``finger_state`` the plant state of the gripper instance [q_left, q_right, v_left,
    v_right] (each joint value is half the opening). The target moves towards the command at
    the driver's ``max_speed`` (discrete state, updated every plant step), and the PD target
    is kept within ``force_limit / kp`` of the measured fingers so the squeeze never exceeds
    the force limit — the same behaviour as the real gripper's position/force command.
    ``object_detected`` is 1.0 when the fingers have stalled short of a closing target
    (the 2F-85's gOBJ = 2).
    """

    def __init__(self, driver, *, time_step: float):
        super().__init__()
        self._driver = driver
        self._kp = float(driver.kp)
        self._speed = float(driver.max_speed)
        self._dt = float(time_step)
        self.DeclareVectorInputPort("position", 1)
        self.DeclareVectorInputPort("force_limit", 1)
        fingers = self.DeclareVectorInputPort("finger_state", 4)
        self._target = self.DeclareDiscreteState([driver.initial_opening])
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update_target)
        self.DeclareVectorOutputPort("desired_state", 4, self._calc_desired_state)
        # Measurements depend on the fingers (and the target), not on the command: declaring
        # it avoids a false algebraic loop when a controller closes the loop.
        measured = {self.input_port_ticket(fingers.get_index())}
        self.DeclareVectorOutputPort("opening", 1, self._calc_opening,
                                     prerequisites_of_calc=measured)
        self.DeclareVectorOutputPort(
            "object_detected", 1, self._calc_object_detected,
            prerequisites_of_calc=measured | {self.discrete_state_ticket(self._target)})

    def _command(self, context) -> float:
        cmd = float(self.get_input_port(0).Eval(context)[0])
        if not np.isfinite(cmd):
            raise ValueError(f"gripper.position must be finite, got {cmd}")
        return float(np.clip(cmd, 0.0, 0.085))

    def _update_target(self, context, discrete_state):
        target = context.get_discrete_state(self._target).GetAtIndex(0)
        step = self._speed * self._dt
        target += float(np.clip(self._command(context) - target, -step, step))
        discrete_state.get_mutable_vector(self._target).SetAtIndex(0, target)

    def _force_limit(self, context) -> float:
        force = float(self.get_input_port(1).Eval(context)[0])
        if not np.isfinite(force):
            raise ValueError(f"gripper.force_limit must be finite, got {force}")
        return float(np.clip(force, self._driver.min_force, self._driver.max_force))

    def _calc_desired_state(self, context, output: BasicVector):
        target_half = context.get_discrete_state(self._target).GetAtIndex(0) / 2.0
        q = self.get_input_port(2).Eval(context)[:2]
        # Bound the position error so that kp·error (the squeeze) stays under the limit.
        band = self._force_limit(context) / self._kp
        half = float(np.clip(target_half, q.mean() - band, q.mean() + band))
        output.SetFromVector([half, half, 0.0, 0.0])

    def _calc_opening(self, context, output: BasicVector):
        q = self.get_input_port(2).Eval(context)[:2]
        output.SetAtIndex(0, float(q.sum()))

    def _calc_object_detected(self, context, output: BasicVector):
        x = self.get_input_port(2).Eval(context)
        opening, speed = float(x[:2].sum()), float(np.abs(x[2:]).max())
        target = context.get_discrete_state(self._target).GetAtIndex(0)
        closing_stalled = opening > target + 0.002 and speed < 0.005 and opening > 0.001
        output.SetAtIndex(0, 1.0 if closing_stalled else 0.0)

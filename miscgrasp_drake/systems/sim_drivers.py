"""Small systems behind the simulated station's ports: the way in of each input port (it
names the station's port when nothing drives it), gripper controller (defined in
``sim.gripper_control``, re-exported here), gravity compensation of the arm, a fixed-offset
pose (camera body → optical frame) and the ground truth of a grasp (which object the pads
hold)."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.sim.gripper_control import SimGripperController
from miscgrasp_drake.station_ports import STATION_INPUT_PORTS

__all__ = ["FixedOffsetPose", "GravityCompensation", "HeldObjectTruth", "SimGripperController",
           "StationInput", "StationInputError"]


class StationInputError(UserError, RuntimeError):
    """A station input port that nothing drives, named by the station's port."""


class StationInput(LeafSystem):
    """The way in of one station input port (``station_ports.STATION_INPUT_PORTS``): passes
    the command through unchanged, and fails in one line naming the station's port when the
    port is neither connected nor fixed. Without it Drake names the internal system that
    reads the value (``u0`` of the arm controller's ``Multiplexer``), which a user who wired
    the station never saw. A wrong size never gets this far: Drake refuses it at the
    exported port (``Connect``, ``FixValue``), naming the station's port and both sizes.

    .. pydrake_system::

        name: StationInput
        input_ports:
        - <port name>
        output_ports:
        - <port name>
    """

    def __init__(self, name: str):
        super().__init__()
        specs = {spec.name: spec for spec in STATION_INPUT_PORTS}
        if name not in specs:
            raise ValueError(f"{name!r} is not a station input ({', '.join(specs)})")
        self._spec = specs[name]
        self._input = self.DeclareVectorInputPort(name, self._spec.shape)
        self.DeclareVectorOutputPort(name, self._spec.shape, self._calc)

    def _calc(self, context, output):
        try:
            value = self._input.Eval(context)
        except RuntimeError:
            if self._input.HasValue(context):
                raise
            spec = self._spec
            raise StationInputError(
                f'station input "{spec.name}": not connected (expected {spec.shape} '
                f'value{"s" if spec.shape != 1 else ""}, {spec.doc}): connect it or fix its '
                f"value") from None
        output.SetFromVector(value)


class GravityCompensation(LeafSystem):
    """Feed-forward torques that cancel gravity on the arm, from a robot-only plant.

    .. pydrake_system::

        name: GravityCompensation
        input_ports:
        - arm_state
        output_ports:
        - actuation
    """

    def __init__(self, robot_plant: MultibodyPlant, arm):
        super().__init__()
        self._plant = robot_plant
        self._arm = arm
        n = robot_plant.num_positions(arm)
        self._plant_context = robot_plant.CreateDefaultContext()
        self.DeclareVectorInputPort("arm_state", 2 * n)
        self.DeclareVectorOutputPort("actuation", n, self._calc)
        # The robot plant's context is scratch space private to this system; results depend
        # only on the input, so caching by input is sound.

    def _calc(self, context, output: BasicVector):
        x = self.get_input_port().Eval(context)
        n = len(x) // 2
        self._plant.SetPositions(self._plant_context, self._arm, x[:n])
        tau_g = self._plant.CalcGravityGeneralizedForces(self._plant_context)
        tau_arm = self._plant.GetVelocitiesFromArray(self._arm, tau_g)
        output.SetFromVector(-tau_arm)


class FixedOffsetPose(LeafSystem):
    """X_WC = X_WB · X_BC for a fixed X_BC (abstract RigidTransform in and out).

    .. pydrake_system::

        name: FixedOffsetPose
        input_ports:
        - X_WB
        output_ports:
        - X_WC
    """

    def __init__(self, X_BC: RigidTransform):
        super().__init__()
        self._X_BC = RigidTransform(X_BC)
        self.DeclareAbstractInputPort("X_WB", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output):
        output.set_value(self.get_input_port().Eval(context) @ self._X_BC)


class HeldObjectTruth(LeafSystem):
    """Simulation's ground truth of a grasp: which scene object touches both finger pads.

    .. pydrake_system::

        name: HeldObjectTruth
        input_ports:
        - query_object
        output_ports:
        - held_object

    ``held_object`` is [the index of the scene object in contact with both pads, the
    lowest if several; -1 for none] — what a real gripper cannot report; the closed loop
    logs it beside the gripper's own sensing (``GraspExecutive``'s ``ground_truth``).

    Args:
        plant: the station's plant (finalized).
        gripper: the gripper's model instance (bodies ``left_finger``, ``right_finger``).
        objects: scene object index → its body.
    """

    def __init__(self, plant: MultibodyPlant, gripper, objects: dict):
        super().__init__()
        self._pads = [set(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(n, gripper)))
                      for n in ("left_finger", "right_finger")]
        self._objects = {g: i for i, body in objects.items()
                         for g in plant.GetCollisionGeometriesForBody(body)}
        self._query = self.DeclareAbstractInputPort("query_object",
                                                    AbstractValue.Make(QueryObject()))
        self.DeclareVectorOutputPort("held_object", 1, self._calc)

    def _calc(self, context, output: BasicVector):
        query = self._query.Eval(context)
        touching = [set(), set()]
        for pair in query.ComputePointPairPenetration():
            for mine, other in ((pair.id_A, pair.id_B), (pair.id_B, pair.id_A)):
                if other in self._objects:
                    for k, pad in enumerate(self._pads):
                        if mine in pad:
                            touching[k].add(self._objects[other])
        both = touching[0] & touching[1]
        output.SetAtIndex(0, float(min(both)) if both else -1.0)

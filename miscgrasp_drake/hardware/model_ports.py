"""``body_poses`` and ``query_object`` for the hardware station, from a robot-only plant.

On hardware there is no simulated world; the robot's geometry still matters (planning,
display, the same port list as simulation). A plant holding the arm, gripper and fixed
scenery is posed from the *measured* joints and drives a SceneGraph, never simulated.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from miscgrasp_drake.robot_plant import GRIPPER_JOINTS, make_parser


class MeasuredRobotPositions(LeafSystem):
    """Plant positions from the measured arm joints and gripper opening.

    .. pydrake_system::

        name: MeasuredRobotPositions
        input_ports:
        - arm_position
        - gripper_opening
        output_ports:
        - positions
    """

    def __init__(self, plant: MultibodyPlant, arm, gripper):
        super().__init__()
        self._plant = plant
        self._arm, self._gripper = arm, gripper
        self._template = plant.GetPositions(plant.CreateDefaultContext())
        self._arm_index = np.array([plant.get_joint(j).position_start()
                                    for j in plant.GetJointIndices(arm)
                                    if plant.get_joint(j).num_positions() == 1])
        self._finger_index = np.array([plant.GetJointByName(n, gripper).position_start()
                                       for n in GRIPPER_JOINTS])
        self.DeclareVectorInputPort("arm_position", len(self._arm_index))
        self.DeclareVectorInputPort("gripper_opening", 1)
        self.DeclareVectorOutputPort("positions", plant.num_positions(), self._calc)

    def _calc(self, context, output: BasicVector):
        q = self._template.copy()
        q[self._arm_index] = self.get_input_port(0).Eval(context)
        q[self._finger_index] = self.get_input_port(1).Eval(context)[0] / 2.0
        output.SetFromVector(q)


class BodyPosesFromPositions(LeafSystem):
    """``body_poses`` (a list of X_WB, indexed by BodyIndex) for given plant positions.

    .. pydrake_system::

        name: BodyPosesFromPositions
        input_ports:
        - positions
        output_ports:
        - body_poses
    """

    def __init__(self, plant: MultibodyPlant):
        super().__init__()
        self._plant = plant
        self.DeclareVectorInputPort("positions", plant.num_positions())
        self.DeclareAbstractOutputPort(
            "body_poses", lambda: AbstractValue.Make([RigidTransform()] * plant.num_bodies()),
            self._calc)

    def _calc(self, context, output):
        # A fresh plant context per evaluation keeps this system free of hidden state.
        plant_context = self._plant.CreateDefaultContext()
        self._plant.SetPositions(plant_context, self.get_input_port().Eval(context))
        output.set_value([self._plant.EvalBodyPoseInWorld(plant_context, self._plant.get_body(i))
                          for i in range(self._plant.num_bodies())])


def add_robot_model_ports(builder: DiagramBuilder, scenario, arm_name: str, gripper_name: str,
                          arm_position_port, gripper_opening_port) -> tuple[SceneGraph, object]:
    """Adds a robot-only SceneGraph posed from measured joints; returns (scene_graph, systems).

    The returned ``body_poses`` system output and ``scene_graph.get_query_output_port()`` are
    what the caller exports.
    """
    from miscgrasp_drake.robot_plant import _robot_directives  # one definition of "robot"

    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = make_parser(plant)
    fixed = [d.add_model.name for d in scenario.directives
             if d.add_model is not None and d.add_model.name not in (arm_name, gripper_name)]
    directives = _robot_directives(scenario, {arm_name, gripper_name, *fixed})
    ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
    plant.Finalize()
    arm = plant.GetModelInstanceByName(arm_name)
    gripper = plant.GetModelInstanceByName(gripper_name)
    positions = builder.AddNamedSystem("robot_model.positions",
                                       MeasuredRobotPositions(plant, arm, gripper))
    builder.Connect(arm_position_port, positions.GetInputPort("arm_position"))
    builder.Connect(gripper_opening_port, positions.GetInputPort("gripper_opening"))
    to_pose = builder.AddNamedSystem("robot_model.geometry_pose",
                                     MultibodyPositionToGeometryPose(plant))
    builder.Connect(positions.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(
        plant.get_source_id()))
    body_poses = builder.AddNamedSystem("robot_model.body_poses", BodyPosesFromPositions(plant))
    builder.Connect(positions.get_output_port(), body_poses.get_input_port())
    return scene_graph, body_poses

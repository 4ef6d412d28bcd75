"""A robot-only MultibodyPlant (arm, gripper, fixed scenery) built from a scenario.

Used wherever the robot must be reasoned about without the objects: gravity compensation
of the simulated arm, inverse kinematics of the grasp executive, and the hardware station's
body poses (there is no simulated world on hardware).
"""

from __future__ import annotations

import os

from pydrake.multibody.parsing import (
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.scenario import (
    RobotiqModbusDriver,
    Scenario,
    ScenarioError,
    SimGripperDriver,
    SimUr5Driver,
    Ur5RtdeDriver,
)

ARM_DRIVERS = (SimUr5Driver, Ur5RtdeDriver)
GRIPPER_DRIVERS = (SimGripperDriver, RobotiqModbusDriver)
GRIPPER_JOINTS = ("left_finger_joint", "right_finger_joint")
GRASP_FRAME = "grasp_frame"


def make_parser(plant: MultibodyPlant) -> Parser:
    """A parser that resolves ``package://miscgrasp_models/...`` offline."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


def driver_instance_names(scenario: Scenario) -> tuple[str, str]:
    """Names of the arm and gripper model instances, taken from the scenario's drivers."""
    arms = [k for k, v in scenario.model_drivers.items() if isinstance(v, ARM_DRIVERS)]
    grippers = [k for k, v in scenario.model_drivers.items() if isinstance(v, GRIPPER_DRIVERS)]
    if len(arms) != 1 or len(grippers) != 1:
        raise ScenarioError(
            "model_drivers must name exactly one arm (!SimUr5Driver or !Ur5RtdeDriver) and one "
            f"gripper (!SimGripperDriver or !RobotiqModbusDriver); got arms={arms}, "
            f"grippers={grippers}"
        )
    return arms[0], grippers[0]


def check_model_files(scenario: Scenario, parser: Parser) -> None:
    """Fails with the directive's name if a model file does not resolve offline."""
    for d in scenario.directives:
        if d.add_model is None:
            continue
        url = d.add_model.file
        try:
            path = parser.package_map().ResolveUrl(url)
        except Exception as e:
            raise ScenarioError(
                f"directive add_model '{d.add_model.name}': cannot resolve model file '{url}' "
                f"({e})"
            ) from e
        if not os.path.isfile(path):
            raise ScenarioError(
                f"directive add_model '{d.add_model.name}': model file not found: '{url}' "
                f"(resolved to {path})"
            )


def _robot_directives(scenario: Scenario, keep: set[str]):
    """Directives that add or weld only the models in ``keep`` (and the world)."""
    kept = []
    for d in scenario.directives:
        if d.add_model is not None and d.add_model.name in keep:
            kept.append(d)
        elif d.add_weld is not None:
            parent = d.add_weld.parent.split("::")[0]
            child = d.add_weld.child.split("::")[0]
            if child in keep and (parent in keep or parent == "world"):
                kept.append(d)
    return kept


def add_gripper_coupler(plant: MultibodyPlant, gripper: ModelInstanceIndex) -> None:
    """The 2F-85 linkage moves both fingers together: one coupler constraint (needs SAP)."""
    left = plant.GetJointByName(GRIPPER_JOINTS[0], gripper)
    right = plant.GetJointByName(GRIPPER_JOINTS[1], gripper)
    plant.AddCouplerConstraint(joint0=left, joint1=right, gear_ratio=1.0, offset=0.0)


def make_robot_plant(
    scenario: Scenario, *, time_step: float = 0.0, include: tuple[str, ...] = ()
) -> tuple[MultibodyPlant, ModelInstanceIndex, ModelInstanceIndex]:
    """A finalized plant holding the arm, the gripper and the models named in ``include``.

    Returns:
        (plant, arm instance, gripper instance).
    """
    arm_name, gripper_name = driver_instance_names(scenario)
    plant = MultibodyPlant(time_step)
    parser = make_parser(plant)
    keep = {arm_name, gripper_name, *include}
    directives = _robot_directives(scenario, keep)
    ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
    plant.Finalize()
    return plant, plant.GetModelInstanceByName(arm_name), plant.GetModelInstanceByName(gripper_name)


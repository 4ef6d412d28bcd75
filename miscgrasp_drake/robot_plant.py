"""A robot-only MultibodyPlant (arm, gripper, fixed scenery) built from a scenario, and the
facts of the robot's models that the sim layer, the stations and hardware share: the parser,
the gripper's joints, grasp frame and coupler, and the depth cameras' convention.

The plant is used wherever the robot must be reasoned about without the objects: gravity
compensation of the simulated arm, inverse kinematics of the grasp executive, and the
hardware station's body poses (there is no simulated world on hardware).
"""

from __future__ import annotations

import errno
import os

from pydrake.multibody.parsing import (
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.sensors import CameraInfo

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.perception.rigs import CameraIntrinsics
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
    package_xml = MODELS_DIR / "package.xml"
    if not package_xml.is_file():  # else Drake's PackageMap raises a bare RuntimeError
        raise FileNotFoundError(errno.ENOENT, "the robot models of package://miscgrasp_models "
                                "are missing (a broken install: reinstall miscgrasp_drake)",
                                str(package_xml))
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(package_xml))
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


#: Drake 1.51's RenderEngineVtk renders pixel (u, v) along the ray through (u + ½, v + ½)
#: measured against ``CameraInfo``'s principal point, half a pixel off the OpenCV convention
#: (pixel centres at integers) that ``CameraInfo`` documents and ``CameraIntrinsics`` uses
#: (drake PR #10190). Measured: with this offset, unprojected rendered depth lies on the
#: true surface to 1e-7 m; without it, 1–3 mm off at 0.8 m.
DRAKE_VTK_PIXEL_OFFSET = 0.5


def camera_info_from_intrinsics(K: CameraIntrinsics, *,
                                pixel_offset: float = DRAKE_VTK_PIXEL_OFFSET) -> CameraInfo:
    """A Drake ``CameraInfo`` whose VTK renderings match the OpenCV-convention ``K``."""
    return CameraInfo(K.width, K.height, K.fx, K.fy, K.cx + pixel_offset, K.cy + pixel_offset)


def intrinsics_from_camera_info(info: CameraInfo, depth_range: tuple[float, float] = (0.1, 10.0),
                                *, pixel_offset: float = DRAKE_VTK_PIXEL_OFFSET
                                ) -> CameraIntrinsics:
    """OpenCV-convention ``CameraIntrinsics`` from a Drake ``CameraInfo`` and a depth range (m).

    ``pixel_offset`` is subtracted from the principal point: the default undoes the VTK
    renderer's half pixel (see ``DRAKE_VTK_PIXEL_OFFSET``); use 0.0 for a ``CameraInfo`` that
    already holds OpenCV intrinsics of a real camera.
    """
    return CameraIntrinsics(width=info.width(), height=info.height(), fx=info.focal_x(),
                            fy=info.focal_y(), cx=info.center_x() - pixel_offset,
                            cy=info.center_y() - pixel_offset, depth_min=depth_range[0],
                            depth_max=depth_range[1])

"""Wrist-camera scanning: the scan's camera poses around the workspace and the arm joints
that put the wrist camera there.

The paper's real cell has one RealSense D435 on the UR5's wrist; the executive observes by
moving it through ``K`` views on a horizontal circle around the workspace (the evaluation
rig's six-view circle, ``perception.rigs.camera_on_sphere``, closer in so that the arm
reaches it) and fuses each depth frame at the camera pose measured at that frame (the
station's ``<camera>.X_WC``: in simulation the rendered body's pose, on hardware forward
kinematics of the measured joints composed with the hand-eye calibration).

Everything here runs when the diagram is built, so an unreachable view fails before any
motion, with the view named.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.perception.rigs import camera_on_sphere
from miscgrasp_drake.robot_plant import GRASP_FRAME, make_robot_plant
from miscgrasp_drake.scenario import RealSenseDriver, Scenario, ScenarioError, WristScanConfig
from miscgrasp_drake.systems.ur5_motion import Ur5Kinematics

logger = logging.getLogger(__name__)


def scan_camera_poses(workspace: Workspace, config: WristScanConfig) -> list[RigidTransform]:
    """X_WC of the scan's views: ``config.views`` cameras evenly spaced in azimuth on a
    circle around the workspace's vertical centre line, looking at its target point."""
    c = np.asarray(workspace.center, float).copy()
    c[2] = workspace.origin[2] + config.target_height * workspace.size
    poses = []
    for i in range(config.views):
        azimuth = math.radians(config.azimuth_offset_deg) + 2 * math.pi * i / config.views
        poses.append(RigidTransform(camera_on_sphere(c, config.radius,
                                                     math.radians(config.polar_deg), azimuth)))
    return poses


def wrist_camera_mount(scenario: Scenario, camera: str) -> RigidTransform:
    """X_GC: the wrist camera's optical frame C in the gripper's grasp frame G, from the
    scenario's model (a simulated ``CameraConfig`` on a frame of the robot, or a hardware
    ``!RealSenseDriver``'s ``parent_frame`` and hand-eye calibration ``X_PC``)."""
    if camera in scenario.cameras:
        config = scenario.cameras[camera]
        parent = config.X_PB.base_frame or "world"
        X_PC = config.X_PB.GetDeterministicValue() @ config.X_BD.GetDeterministicValue()
    elif isinstance(scenario.model_drivers.get(camera), RealSenseDriver):
        driver = scenario.model_drivers[camera]
        parent, X_PC = driver.parent_frame, driver.X_PC.to_rigid_transform()
    else:
        raise ScenarioError(f"grasping.wrist_scan.camera: no camera '{camera}' (cameras: "
                            f"{sorted(scenario.cameras)}, drivers: "
                            f"{sorted(scenario.model_drivers)})")
    model = parent.split("::")[0]
    if parent == "world" or "::" not in parent:
        raise ScenarioError(f"grasping.wrist_scan.camera: '{camera}' is mounted on "
                            f"'{parent}', not on the robot: a wrist scan needs a wrist camera")
    plant, _, gripper = make_robot_plant(scenario, include=(model,))
    if not plant.HasModelInstanceNamed(model):
        raise ScenarioError(f"grasping.wrist_scan.camera: '{camera}' is mounted on '{parent}', "
                            f"which is not part of the robot")
    frame = plant.GetFrameByName(parent.split("::", 1)[1], plant.GetModelInstanceByName(model))
    context = plant.CreateDefaultContext()
    X_GP = frame.CalcPose(context, plant.GetFrameByName(GRASP_FRAME, gripper))
    return X_GP @ X_PC


def plan_scan_joints(kinematics: Ur5Kinematics, X_GC: RigidTransform,
                     poses: list[RigidTransform], q_start: np.ndarray, *,
                     rolls_deg=(0.0, 90.0, -90.0, 180.0)) -> list[np.ndarray]:
    """Arm joints of each view, in order, each seeded from the previous one.

    The camera may turn about its optical axis (``rolls_deg``): the view of the workspace is
    the same, and of the turns with an IK solution the one needing the least joint motion
    from the previous view is taken.

    Raises:
        ScenarioError: a view no turn reaches (named, with its camera position).
    """
    q_prev = np.asarray(q_start, float)
    joints = []
    X_CG = X_GC.inverse()
    for k, X_WC in enumerate(poses):
        best = None
        for roll in rolls_deg:
            X_WCr = X_WC @ RigidTransform(RotationMatrix.MakeZRotation(math.radians(roll)))
            q = kinematics.solve(X_WCr @ X_CG, q_prev)
            if q is not None:
                cost = float(np.max(np.abs(q - q_prev)))
                if best is None or cost < best[0]:
                    best = (cost, q)
        if best is None:
            p = np.round(X_WC.translation(), 3).tolist()
            raise ScenarioError(f"grasping.wrist_scan: view {k} (camera at {p} m) is out of "
                                f"the arm's reach; lower wrist_scan.radius or polar_deg")
        joints.append(best[1])
        q_prev = best[1]
    logger.info("wrist scan: %d views planned", len(joints))
    return joints


def wrist_scan_joints(scenario: Scenario, kinematics: Ur5Kinematics,
                      workspace: Workspace, q_start) -> list[np.ndarray]:
    """The scan of ``scenario.grasping.wrist_scan``: joints of each view (see above)."""
    config = scenario.grasping.wrist_scan
    X_GC = wrist_camera_mount(scenario, config.camera)
    return plan_scan_joints(kinematics, X_GC, scan_camera_poses(workspace, config), q_start)

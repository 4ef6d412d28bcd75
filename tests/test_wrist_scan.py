"""Wrist-camera scanning: the scan's views, the camera mount, the planned joints, and a
closed-loop round that observes with the wrist camera alone."""

from __future__ import annotations

import numpy as np
import pytest
from test_closed_loop import TOP_DOWN

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import run_declutter_round, workspace_in_world
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.robot_plant import make_robot_plant
from miscgrasp_drake.scenario import ScenarioError, WristScanConfig, load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene
from miscgrasp_drake.systems.ur5_motion import Ur5Kinematics
from miscgrasp_drake.systems.wrist_scan import (
    plan_scan_joints,
    scan_camera_poses,
    wrist_camera_mount,
    wrist_scan_joints,
)

SIM = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"
HARDWARE = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
WRIST = "grasping: {wrist_scan: {}}"


def test_views_circle_the_workspace_and_look_at_its_centre():
    scenario = load_scenario(SIM, scenario_text=WRIST)
    _, ws = workspace_in_world(scenario)
    config = WristScanConfig(views=6, radius=0.45, polar_deg=25.0)
    poses = scan_camera_poses(ws, config)
    target = np.array([*ws.center[:2], ws.origin[2]])
    assert len(poses) == 6
    for X in poses:
        offset = X.translation() - target
        assert np.linalg.norm(offset) == pytest.approx(0.45)
        assert np.degrees(np.arccos(offset[2] / 0.45)) == pytest.approx(25.0)
        np.testing.assert_allclose(X.rotation().col(2), -offset / 0.45, atol=1e-12)
    azimuths = [np.arctan2(*(X.translation() - target)[1::-1]) for X in poses]
    np.testing.assert_allclose(np.diff(np.unwrap(azimuths)), np.pi / 3, atol=1e-9)


def test_hand_eye_calibration_of_the_hardware_scenario_is_the_sim_model_mount():
    """The hardware YAML's X_PC (optical frame in the flange) and the simulated camera's weld
    put the camera at the same place in the grasp frame: scans plan the same on both."""
    sim = wrist_camera_mount(load_scenario(SIM), "wrist_camera")
    hardware = wrist_camera_mount(load_scenario(HARDWARE), "wrist_camera")
    assert sim.IsNearlyEqualTo(hardware, 1e-9)
    with pytest.raises(ScenarioError, match="not on the robot"):
        wrist_camera_mount(load_scenario(SIM), "scene_camera")


def test_planned_joints_put_the_wrist_camera_at_each_view():
    scenario = load_scenario(SIM, scenario_text=WRIST)
    kin = Ur5Kinematics(scenario)
    _, ws = workspace_in_world(scenario)
    joints = wrist_scan_joints(scenario, kin, ws, scenario.grasping.observe_joints)
    poses = scan_camera_poses(ws, scenario.grasping.wrist_scan)
    plant, arm, _ = make_robot_plant(scenario, include=("wrist_camera",))
    optical = plant.GetFrameByName("optical", plant.GetModelInstanceByName("wrist_camera"))
    context = plant.CreateDefaultContext()
    for q, X_WC in zip(joints, poses, strict=True):
        plant.SetPositions(context, arm, q)
        X = optical.CalcPoseInWorld(context)
        assert np.linalg.norm(X.translation() - X_WC.translation()) < 1e-3
        # Same viewing direction (the camera may be turned about it).
        assert X.rotation().col(2) @ X_WC.rotation().col(2) > np.cos(np.radians(1.0))


def test_an_unreachable_view_fails_before_motion_and_is_named():
    scenario = load_scenario(SIM, scenario_text="grasping: {wrist_scan: {radius: 1.2}}")
    kin = Ur5Kinematics(scenario)
    _, ws = workspace_in_world(scenario)
    poses = scan_camera_poses(ws, scenario.grasping.wrist_scan)
    with pytest.raises(ScenarioError, match="view 0 .* out of the arm's reach"):
        plan_scan_joints(kin, wrist_camera_mount(scenario, "wrist_camera"), poses[:1],
                         scenario.grasping.observe_joints)
    with pytest.raises(ScenarioError, match="wrist_scan.views"):
        load_scenario(SIM, scenario_text="grasping: {wrist_scan: {views: 0}}")


def test_wrist_scan_round_with_asynchronous_perception_is_deterministic():
    """The closed loop with the wrist camera alone (six views) and fusion + inference on
    the worker thread at a fixed simulated latency: the same round twice."""
    scenario = load_scenario(SIM, scenario_text="grasping: {wrist_scan: {}, asynchronous: "
                                                "{enabled: true, latency: 0.3}}")
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=2), seed=0)
    rounds = [run_declutter_round(scenario, scene, assets, planner=TOP_DOWN,
                                  max_sim_time=25.0) for _ in range(2)]
    a, b = rounds
    assert a.attempts and a.attempts[0]["outcome"] is not None, a
    # The first attempt starts after the six views and the latency.
    assert a.attempts[0]["time"] > 6 * 0.3 + 0.3
    assert [(x["time"], x["position"], x["outcome"]) for x in a.attempts] == \
        [(x["time"], x["position"], x["outcome"]) for x in b.attempts]
    assert a.sim_time == b.sim_time

"""The station demo: the arm picks a 5 cm box with joint commands only.

Plans joint waypoints with inverse kinematics (pre-grasp above the box, straight-line
descent, close, lift), streams them into ``ur5.position`` / ``gripper.position`` and records
the box, so the result can be checked (tests) and watched (a Meshcat HTML recording).
"""

from __future__ import annotations

import dataclasses as dc
import logging
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.atomic import atomic_write_text
from miscgrasp_drake.scenario import Scenario
from miscgrasp_drake.station import get_plant, make_station
from miscgrasp_drake.systems.ur5_motion import UR5_HOME, Ur5Kinematics, joint_trajectory

logger = logging.getLogger(__name__)

BOX_SDF = MODELS_DIR / "scene" / "box_5cm.sdf"


@dc.dataclass
class PickResult:
    """What happened to the box during the scripted pick."""

    box_rise: float  # final box height minus initial (m)
    max_slip: float  # largest change of the box position in the grasp frame while carried (m)
    final_opening: float  # measured gripper opening at the end (m)
    sim_time: float
    wall_time: float
    box_z: np.ndarray = dc.field(repr=False, default=None)
    times: np.ndarray = dc.field(repr=False, default=None)


def add_box(p_WB: np.ndarray, yaw: float = 0.0):
    """``extra_models`` hook: a free 5 cm box placed at ``p_WB``."""

    def _add(plant, parser):
        (box,) = parser.AddModels(str(BOX_SDF))
        body = plant.GetBodyByName("box", box)
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(RotationMatrix.MakeZRotation(yaw), p_WB))

    return _add


def run_scripted_pick(
    scenario: Scenario,
    *,
    box_position=(0.5, 0.0, 0.025),
    lift: float = 0.10,
    force_limit: float = 40.0,
    meshcat: Meshcat | None = None,
) -> PickResult:
    """Picks the box with open-loop joint commands and reports rise and slip."""
    p_box = np.asarray(box_position, float)
    kin = Ur5Kinematics(scenario)
    R_down = RotationMatrix.MakeXRotation(np.pi)
    # Palm plane at the box top: the 40 mm fingers close on the box's upper 4 cm.
    X_grasp = RigidTransform(R_down, p_box + [0, 0, 0.025])
    X_pre = RigidTransform(R_down, X_grasp.translation() + [0, 0, 0.10])
    X_lift = RigidTransform(R_down, X_grasp.translation() + [0, 0, lift])
    q_pre = kin.solve(X_pre, UR5_HOME)
    if q_pre is None:
        raise RuntimeError(f"no IK solution for the pre-grasp above {p_box}")
    down = kin.straight_line(X_pre, X_grasp, q_pre)
    up = kin.straight_line(X_grasp, X_lift, down[-1])
    if down is None or up is None:
        raise RuntimeError("no straight-line IK path to the box")
    # Schedule: home → pre-grasp (2 s), descend (1.5 s), close (1 s), lift (1.5 s), hold (1 s).
    waypoints = [UR5_HOME, q_pre, *down[1:], down[-1], *up[1:], up[-1]]
    durations = ([2.0] + [1.5 / (len(down) - 1)] * (len(down) - 1) + [1.0]
                 + [1.5 / (len(up) - 1)] * (len(up) - 1) + [1.0])
    t_close = 2.0 + 1.5
    t_lift = t_close + 1.0
    t_end = float(np.sum(durations))
    arm_traj = joint_trajectory(waypoints, durations)
    gripper_traj = PiecewisePolynomial.ZeroOrderHold([0.0, t_close, t_end], [[0.085, 0.0, 0.0]])

    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", make_station(scenario, meshcat, extra_models=add_box(p_box)))
    arm_source = builder.AddNamedSystem("arm_plan", TrajectorySource(arm_traj))
    grip_source = builder.AddNamedSystem("gripper_plan", TrajectorySource(gripper_traj))
    force = builder.AddNamedSystem("force_limit", ConstantVectorSource([force_limit]))
    builder.Connect(arm_source.get_output_port(), station.GetInputPort("ur5.position"))
    builder.Connect(grip_source.get_output_port(), station.GetInputPort("gripper.position"))
    builder.Connect(force.get_output_port(), station.GetInputPort("gripper.force_limit"))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    plant = get_plant(station)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    box_body = plant.GetBodyByName("box")
    frame_G = plant.GetFrameByName("grasp_frame")
    times, box_z, slip_p = [], [], []
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    start = time.perf_counter()
    simulator.Initialize()
    z0 = plant.EvalBodyPoseInWorld(plant_context, box_body).translation()[2]
    for t in np.arange(0.05, t_end + 1e-9, 0.05):
        simulator.AdvanceTo(t)
        X_WB = plant.EvalBodyPoseInWorld(plant_context, box_body)
        times.append(t)
        box_z.append(X_WB.translation()[2])
        if t >= t_lift + 0.25:  # carried: the box should not move in the hand
            X_GB = frame_G.CalcPoseInWorld(plant_context).InvertAndCompose(X_WB)
            slip_p.append(X_GB.translation())
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    slip_p = np.array(slip_p)
    max_slip = float(np.linalg.norm(slip_p - slip_p[0], axis=1).max()) if len(slip_p) else 0.0
    opening = station.GetOutputPort("gripper.position_measured").Eval(
        station.GetMyContextFromRoot(context))[0]
    return PickResult(box_rise=box_z[-1] - z0, max_slip=max_slip, final_opening=float(opening),
                      sim_time=t_end, wall_time=wall, box_z=np.array(box_z),
                      times=np.array(times))


def render_depth_png(scenario: Scenario, camera: str, path: Path) -> np.ndarray:
    """Renders one depth image of the station with the box and writes a viewable PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    station = make_station(scenario, extra_models=add_box(np.array([0.5, 0.0, 0.025])))
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5.position").FixValue(context, UR5_HOME)
    depth = np.array(station.GetOutputPort(f"{camera}.depth_image").Eval(context).data)[..., 0]
    shown = np.where(np.isfinite(depth), depth, np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
    im = ax.imshow(shown, cmap="viridis")
    fig.colorbar(im, ax=ax, label="depth (m)")
    ax.set_title(f"{camera} depth (640×480, 32F)")
    ax.axis("off")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return depth


def run_station_demo(scenario: Scenario, out_dir: Path) -> PickResult:
    """``make demo`` until the closed loop lands: scripted pick, HTML recording, depth PNG."""
    from miscgrasp_drake.viz.meshcat_systems import make_meshcat

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meshcat = make_meshcat()  # localhost unless MISCGRASP_MESHCAT_HOST says
    result = run_scripted_pick(scenario, meshcat=meshcat)
    html = out_dir / "station_demo.html"
    atomic_write_text(html, meshcat.StaticHtml())
    render_depth_png(scenario, "scene_camera", out_dir / "scene_camera_depth.png")
    return result

"""The full closed-loop diagram and the declutter round (``make demo``).

    station (UR5 + 2F-85 + cameras) ──► TsdfFusion ──► GraspInference ──► GraspExecutive
        ▲                                                                      │
        └──────────────── ur5.position, gripper.position, force_limit ◄────────┘

Built from a scenario (``diagrams/sim_ur5_robotiq.yaml``: its ``grasping`` section names
the checkpoint, the cameras and the execution settings).
"""

from __future__ import annotations

import dataclasses as dc
import logging
import os
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.errors import check_device
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.robot_plant import make_parser, make_robot_plant
from miscgrasp_drake.scenario import Scenario, ScenarioError
from miscgrasp_drake.sim.scene import SceneDescription
from miscgrasp_drake.sim.world import add_scene_objects
from miscgrasp_drake.station import find_frame, make_station
from miscgrasp_drake.systems.grasp_executive import (
    ExecutiveConfig,
    GraspExecutive,
    Mode,
    StopReason,
)
from miscgrasp_drake.systems.grasp_inference import GraspInference
from miscgrasp_drake.systems.tsdf_fusion import TsdfFusion
from miscgrasp_drake.systems.ur5_motion import Ur5Kinematics

logger = logging.getLogger(__name__)


def resolve_checkpoint(url: str) -> Path:
    """A checkpoint path from ``package://miscgrasp_models/...``, absolute or relative."""
    if url.startswith("package://"):
        from pydrake.multibody.plant import MultibodyPlant

        path = Path(make_parser(MultibodyPlant(0.0)).package_map().ResolveUrl(url))
    else:
        path = Path(os.path.expanduser(url))
    if not path.is_file():
        raise ScenarioError(f"grasping.checkpoint: checkpoint file not found: '{url}' "
                            f"(resolved to {path}; released checkpoints live in "
                            f"{MODELS_DIR / 'checkpoints'})")
    return path


def workspace_in_world(scenario: Scenario) -> tuple[RigidTransform, Workspace]:
    """X_WT of the workspace frame and the matching ``Workspace`` (axis-aligned, checked)."""
    plant, _, _ = make_robot_plant(scenario, include=(scenario.workspace.frame.split("::")[0],))
    frame = find_frame(plant, scenario.workspace.frame, what="workspace.frame")
    X_WT = frame.CalcPoseInWorld(plant.CreateDefaultContext())
    if not np.allclose(X_WT.rotation().matrix(), np.eye(3), atol=1e-9):
        raise ScenarioError("workspace.frame must be aligned with the world axes (the TSDF "
                            "grid is world-aligned)")
    ws = Workspace(origin=tuple(X_WT.translation()), size=scenario.workspace.size,
                   resolution=scenario.workspace.resolution)
    return X_WT, ws


@dc.dataclass
class DeclutterHandles:
    diagram: object
    station: object
    fusion: TsdfFusion
    inference: GraspInference
    executive: GraspExecutive
    X_WT: RigidTransform
    workspace: Workspace


def build_declutter_diagram(scenario: Scenario, scene: SceneDescription, assets, *,
                            meshcat=None, net=None, planner=None) -> DeclutterHandles:
    """station + cameras → TSDF fusion → inference → executive → station commands.

    Args:
        scene, assets: the objects on the table (workspace frame), e.g. from
            ``sim.scenes.build_scene``.
        net: a grasp network to use instead of loading ``scenario.grasping.checkpoint``.
        planner: a callable (TSDF grid → ranked world-frame grasps) used instead of a network.
    """
    from miscgrasp_drake.learning.checkpoint import load_network

    g = scenario.grasping
    if not g.cameras:
        raise ScenarioError("grasping.cameras is empty: name the cameras to fuse")
    missing = [c for c in g.cameras if c not in scenario.cameras
               and c not in scenario.model_drivers]
    if missing:
        raise ScenarioError(f"grasping.cameras: unknown camera(s) {missing}; cameras: "
                            f"{sorted(scenario.cameras)}")
    if net is None and planner is None:
        net = load_network(resolve_checkpoint(g.checkpoint),
                           device=check_device("grasping.device", g.device))
    X_WT, ws = workspace_in_world(scenario)
    if net is not None and net.config.resolution != ws.resolution:
        raise ScenarioError(f"workspace.resolution {ws.resolution} ≠ the checkpoint's "
                            f"{net.config.resolution}: set workspace.resolution: "
                            f"{net.config.resolution} (or use a {ws.resolution}³ checkpoint)")
    if net is not None and abs(net.config.workspace_size - ws.size) > 1e-9:
        raise ScenarioError(f"checkpoint was trained for a {net.config.workspace_size} m "
                            f"workspace; the scenario's is {ws.size} m")
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", make_station(scenario, meshcat, extra_models=add_scene_objects(
            scene, assets, X_WT)))
    fusion = builder.AddNamedSystem("tsdf_fusion", TsdfFusion(
        num_cameras=len(g.cameras), workspace=ws, backend=g.tsdf_backend,
        truncation_voxels=g.truncation_voxels))
    for i, cam in enumerate(g.cameras):
        builder.Connect(station.GetOutputPort(f"{cam}.depth_image"),
                        fusion.GetInputPort(f"depth_image_{i}"))
        builder.Connect(station.GetOutputPort(f"{cam}.X_WC"), fusion.GetInputPort(f"X_WC_{i}"))
        builder.Connect(station.GetOutputPort(f"{cam}.camera_info"),
                        fusion.GetInputPort(f"camera_info_{i}"))
    inference = builder.AddNamedSystem("grasp_inference", GraspInference(
        net, workspace=ws, threshold=g.quality_threshold, device=g.device, planner=planner,
        geometric_check=g.geometric_grasp_check, truncation_voxels=g.truncation_voxels))
    builder.Connect(fusion.GetOutputPort("tsdf"), inference.GetInputPort("tsdf"))
    config = ExecutiveConfig(observe_joints=list(g.observe_joints),
                             place_position=list(g.place_position), force_limit=g.force_limit,
                             max_consecutive_failures=g.max_consecutive_failures,
                             max_attempts=g.max_attempts, table_height=float(X_WT.translation()[2]))
    executive = builder.AddNamedSystem("grasp_executive", GraspExecutive(
        Ur5Kinematics(scenario), config))
    builder.Connect(station.GetOutputPort("ur5.position_measured"),
                    executive.GetInputPort("ur5.position_measured"))
    builder.Connect(station.GetOutputPort("gripper.position_measured"),
                    executive.GetInputPort("gripper.position_measured"))
    builder.Connect(inference.GetOutputPort("grasps"), executive.GetInputPort("grasps"))
    builder.Connect(fusion.GetOutputPort("point_cloud"), executive.GetInputPort("point_cloud"))
    builder.Connect(executive.GetOutputPort("tsdf_command"), fusion.GetInputPort("command"))
    for port in ("ur5.position", "gripper.position", "gripper.force_limit"):
        builder.Connect(executive.GetOutputPort(port), station.GetInputPort(port))
    if meshcat is not None:
        from miscgrasp_drake.viz.meshcat_systems import GraspVisualizer

        viz = builder.AddNamedSystem("grasp_visualizer", GraspVisualizer(meshcat))
        builder.Connect(fusion.GetOutputPort("point_cloud"), viz.GetInputPort("point_cloud"))
        builder.Connect(inference.GetOutputPort("grasps"), viz.GetInputPort("grasps"))
        builder.Connect(executive.GetOutputPort("mode"), viz.GetInputPort("mode"))
    diagram = builder.Build()
    diagram.set_name("declutter")
    return DeclutterHandles(diagram, station, fusion, inference, executive, X_WT, ws)


@dc.dataclass
class RoundResult:
    """What a declutter round did."""

    attempts: list[dict]
    objects: int
    removed: int
    stop_reason: str
    sim_time: float
    wall_time: float

    @property
    def successes(self) -> int:
        return sum(a["outcome"] == "SUCCESS" for a in self.attempts)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.attempts) if self.attempts else 0.0

    @property
    def declutter_rate(self) -> float:
        return self.removed / self.objects if self.objects else 0.0


def run_declutter_round(scenario: Scenario, scene: SceneDescription, assets, *,
                        meshcat=None, net=None, planner=None,
                        max_sim_time: float = 240.0) -> RoundResult:
    """Simulates the closed loop until the executive stops (or ``max_sim_time``)."""
    h = build_declutter_diagram(scenario, scene, assets, meshcat=meshcat, net=net,
                                planner=planner)
    simulator = Simulator(h.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    exec_context = h.executive.GetMyContextFromRoot(context)
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    start = time.perf_counter()
    simulator.Initialize()
    t = 0.0
    diverged = None
    while t < max_sim_time:
        t += 0.5
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            # Contact can blow up (NaN poses) when a grasp wedges an object; end the round
            # with what it did rather than a traceback from inside Drake.
            if "non-finite" not in str(e) and "NaN" not in str(e):
                raise
            diverged = str(e).splitlines()[0]
            logger.warning("declutter round: the simulation diverged at t=%.1f s (%s); "
                           "ending the round", context.get_time(), diverged)
            break
        if h.executive.state(exec_context).mode == Mode.DONE:
            break
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    state = h.executive.state(exec_context)
    plant = h.station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    removed, total = 0, 0
    lo = np.asarray(h.workspace.origin)
    for i in scene.active_objects:
        total += 1
        if diverged is not None:
            continue  # the state holds NaNs: count only the grasps that succeeded
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(f"object_{i:02d}"))
        p = plant.EvalBodyPoseInWorld(plant_context, body).translation()
        if not (np.all(p[:2] >= lo[:2]) and np.all(p[:2] <= lo[:2] + h.workspace.size)):
            removed += 1
    if diverged is not None:
        removed = sum(a["outcome"] == "SUCCESS" for a in state.attempts_log)
    reason = state.policy.stop_reason
    if diverged is not None:
        reason_name = "SIMULATION_DIVERGED"
    elif reason is StopReason.RUNNING:
        reason_name = "TIME_LIMIT"
    else:
        reason_name = reason.name
    return RoundResult([dict(a) for a in state.attempts_log], total, removed, reason_name,
                       context.get_time(), wall)


def format_round(result: RoundResult, scene: SceneDescription) -> str:
    """A readable table of the round's attempts and its rates."""
    lines = [f"{'#':>2}  {'t (s)':>6}  {'quality':>7}  {'grasp position (m)':<26} outcome"]
    for k, a in enumerate(result.attempts, 1):
        q = f"{a['quality']:.3f}" if a["quality"] is not None else "-"
        p = ("[" + ", ".join(f"{v:.3f}" for v in a["position"]) + "]") if a["position"] else "-"
        lines.append(f"{k:>2}  {a['time']:>6.1f}  {q:>7}  {p:<26} {a['outcome']}")
    lines.append(f"objects {result.objects}, removed {result.removed}; success rate "
                 f"{100 * result.success_rate:.1f} % ({result.successes}/{len(result.attempts)}), "
                 f"declutter rate {100 * result.declutter_rate:.1f} %; stopped: "
                 f"{result.stop_reason}")
    lines.append(f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s wall")
    return "\n".join(lines)


def run_demo(scenario: Scenario, out_dir: Path, *, seed: int = 0, objects: int = 5,
             object_set: str = "procedural") -> RoundResult:
    """``make demo``: one declutter round on a pile from the embedded procedural set."""
    from miscgrasp_drake.objects.registry import load_object_set
    from miscgrasp_drake.sim.scenes import SceneConfig, build_scene
    from miscgrasp_drake.viz.meshcat_systems import make_meshcat

    resolve_checkpoint(scenario.grasping.checkpoint)  # fail before any work
    scene, assets = build_scene(load_object_set(object_set),
                                SceneConfig(scene_type="pile", fixed_count=objects), seed)
    print(f"pile of {len(scene.active_objects)} objects from '{object_set}' (seed {seed}): "
          + ", ".join(scene.objects[i].name for i in scene.active_objects))
    meshcat = make_meshcat()  # localhost unless MISCGRASP_MESHCAT_HOST says
    result = run_declutter_round(scenario, scene, assets, meshcat=meshcat)
    print(format_round(result, scene))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    html = out_dir / "demo.html"
    tmp = html.with_name(".demo.html.tmp")
    tmp.write_text(meshcat.StaticHtml())
    tmp.replace(html)
    print(f"wrote {html} (Meshcat recording: open it in a browser)")
    return result

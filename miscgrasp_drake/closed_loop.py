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
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake import station_ports as ports
from miscgrasp_drake.atomic import atomic_write_text
from miscgrasp_drake.driver_configs import Ur5RtdeDriver
from miscgrasp_drake.errors import check_device
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.grasp_protocol import StopReason, is_physics_failure
from miscgrasp_drake.robot_plant import driver_instance_names, make_robot_plant
from miscgrasp_drake.scenario import Scenario, ScenarioError
from miscgrasp_drake.sim.scene import SceneDescription
from miscgrasp_drake.sim.world import add_scene_objects, object_model_name
from miscgrasp_drake.station import find_frame, make_station
from miscgrasp_drake.systems.async_perception import AsyncPerception
from miscgrasp_drake.systems.grasp_executive import (
    ExecutiveConfig,
    GraspExecutive,
    Mode,
)
from miscgrasp_drake.systems.grasp_inference import GraspInference
from miscgrasp_drake.systems.sim_drivers import HeldObjectTruth
from miscgrasp_drake.systems.tsdf_fusion import DRAKE_VTK_PIXEL_OFFSET, TsdfFusion
from miscgrasp_drake.systems.ur5_motion import Ur5Kinematics
from miscgrasp_drake.systems.wrist_scan import wrist_scan_joints

logger = logging.getLogger(__name__)


def resolve_checkpoint(url: str) -> Path:
    """The checkpoint file of ``grasping.checkpoint``: ``package://miscgrasp_models/...``,
    absolute or relative (``learning.checkpoint.checkpoint_path``, the one resolver, which
    ``load_network`` applies too), checked to be a file."""
    from miscgrasp_drake.learning.checkpoint import CheckpointError, checkpoint_path

    try:
        path = checkpoint_path(url)
    except CheckpointError as e:
        raise ScenarioError(f"grasping.checkpoint: checkpoint file not found: '{url}' ({e}; "
                            f"released checkpoints live in {MODELS_DIR / 'checkpoints'})"
                            ) from None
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
    fusion: TsdfFusion | None  # None with asynchronous perception
    inference: GraspInference  # in the diagram only when perception is synchronous
    executive: GraspExecutive
    X_WT: RigidTransform
    workspace: Workspace
    perception: AsyncPerception | None = None  # with grasping.asynchronous.enabled


def build_declutter_diagram(scenario: Scenario, scene: SceneDescription, assets, *,
                            meshcat=None, net=None, planner=None,
                            hardware_clients=None) -> DeclutterHandles:
    """station + cameras → TSDF fusion → inference → executive → station commands.

    Args:
        scene, assets: the objects on the table (workspace frame), e.g. from
            ``sim.scene_builders.build_scene``.
        net: a grasp network to use instead of loading ``scenario.grasping.checkpoint``.
        planner: a ``planning.Planner`` (observation → ranked world-frame grasps, e.g.
            ``planning.TopDownPlanner``) used instead of a network.
        hardware_clients: for a hardware scenario, device clients by name (stand-ins:
            ``hil_dry_run.py``); the scene is then only what they show.

    ``grasping.wrist_scan`` observes by a wrist-camera scan (``systems/wrist_scan.py``;
    unreachable views fail here), else the fixed ``grasping.cameras``;
    ``grasping.asynchronous`` puts fusion and inference on a worker thread
    (``AsyncPerception``) instead of ``TsdfFusion`` → ``GraspInference`` in the events.
    """
    from miscgrasp_drake.learning.checkpoint import load_network

    g = scenario.grasping
    cameras = [g.wrist_scan.camera] if g.wrist_scan is not None else list(g.cameras)
    if not cameras:
        raise ScenarioError("grasping.cameras is empty: name the cameras to fuse (or set "
                            "grasping.wrist_scan)")
    missing = [c for c in cameras if c not in scenario.cameras
               and c not in scenario.model_drivers]
    if missing:
        raise ScenarioError(f"grasping.cameras: unknown camera(s) {missing}; cameras: "
                            f"{sorted(scenario.cameras)}")
    # Rendered cameras carry Drake VTK's half-pixel principal point; real ones OpenCV's.
    pixel_offset = 0.0 if any(c in scenario.model_drivers for c in cameras) else \
        DRAKE_VTK_PIXEL_OFFSET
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
            scene, assets, X_WT), hardware_clients=hardware_clients))
    inference = GraspInference(
        net, workspace=ws, threshold=g.quality_threshold, device=g.device, planner=planner,
        detection=g.detection, truncation_voxels=g.truncation_voxels, protocol=g.protocol,
        turn_threads=g.turn_threads, runtime=g.runtime)
    inference.set_name("grasp_inference")
    perception = None
    if g.asynchronous.enabled:
        fusion = None
        perception = builder.AddNamedSystem("perception", AsyncPerception(
            num_cameras=len(cameras), workspace=ws, detect=inference.detector,
            backend=g.tsdf_backend, truncation_voxels=g.truncation_voxels,
            latency=g.asynchronous.latency, pixel_offset=pixel_offset,
            worker=g.asynchronous.worker))
        images, grasps_out = perception, perception
    else:
        fusion = builder.AddNamedSystem("tsdf_fusion", TsdfFusion(
            num_cameras=len(cameras), workspace=ws, backend=g.tsdf_backend,
            truncation_voxels=g.truncation_voxels, pixel_offset=pixel_offset))
        builder.AddSystem(inference)
        builder.Connect(fusion.GetOutputPort("tsdf"), inference.GetInputPort("tsdf"))
        images, grasps_out = fusion, inference
    for i, cam in enumerate(cameras):
        for pattern, fusion_port in ((ports.CAMERA_DEPTH_IMAGE, f"depth_image_{i}"),
                                     (ports.CAMERA_X_WC, f"X_WC_{i}"),
                                     (ports.CAMERA_INFO, f"camera_info_{i}")):
            builder.Connect(station.GetOutputPort(ports.camera_port(pattern, cam)),
                            images.GetInputPort(fusion_port))
    config = ExecutiveConfig.from_grasping(g, table_height=float(X_WT.translation()[2]))
    arm_driver = scenario.model_drivers[driver_instance_names(scenario)[0]]
    if isinstance(arm_driver, Ur5RtdeDriver):
        # Plan no faster than the driver streams: its per-tick step cap would make the arm
        # lag the plan, and the executive's timing assumes it does not.
        config = dc.replace(config, joint_speed=min(config.joint_speed,
                                                    arm_driver.max_joint_speed))
    kinematics = Ur5Kinematics(scenario)
    scan_joints = None
    if g.wrist_scan is not None:
        scan_joints = wrist_scan_joints(scenario, kinematics, ws, config.observe_joints)
    executive = builder.AddNamedSystem("grasp_executive", GraspExecutive(
        kinematics, config, scan_joints=scan_joints,
        wait_for_perception=perception is not None))
    for port in (ports.UR5_POSITION_MEASURED, ports.GRIPPER_POSITION_MEASURED,
                 ports.GRIPPER_OBJECT_DETECTED):
        builder.Connect(station.GetOutputPort(port), executive.GetInputPort(port))
    truth = _held_object_truth(station, scene)
    if truth is not None:  # simulation: log what the pads really hold beside the sensing
        truth = builder.AddNamedSystem("held_object_truth", truth)
        builder.Connect(station.GetOutputPort(ports.QUERY_OBJECT),
                        truth.GetInputPort("query_object"))
        builder.Connect(truth.GetOutputPort("held_object"),
                        executive.GetInputPort("ground_truth"))
    builder.Connect(grasps_out.GetOutputPort("grasps"), executive.GetInputPort("grasps"))
    builder.Connect(images.GetOutputPort("point_cloud"), executive.GetInputPort("point_cloud"))
    builder.Connect(executive.GetOutputPort("tsdf_command"), images.GetInputPort("command"))
    for port in (ports.UR5_POSITION, ports.GRIPPER_POSITION, ports.GRIPPER_FORCE_LIMIT):
        builder.Connect(executive.GetOutputPort(port), station.GetInputPort(port))
    if meshcat is not None:
        from miscgrasp_drake.viz.meshcat_systems import GraspVisualizer

        viz = builder.AddNamedSystem("grasp_visualizer", GraspVisualizer(
            meshcat, period=executive.period))
        builder.Connect(images.GetOutputPort("point_cloud"), viz.GetInputPort("point_cloud"))
        builder.Connect(grasps_out.GetOutputPort("grasps"), viz.GetInputPort("grasps"))
        builder.Connect(executive.GetOutputPort("mode"), viz.GetInputPort("mode"))
    diagram = builder.Build()
    diagram.set_name("declutter")
    return DeclutterHandles(diagram, station, fusion, inference, executive, X_WT, ws,
                            perception)


def _held_object_truth(station, scene: SceneDescription) -> HeldObjectTruth | None:
    """The ground-truth system of a simulated station holding ``scene``; None on hardware."""
    if not station.HasSubsystemNamed("plant"):
        return None
    plant = station.GetSubsystemByName("plant")
    names = {i: object_model_name(i) for i in scene.active_objects}
    if not all(plant.HasModelInstanceNamed(n) for n in names.values()) or \
            not plant.HasModelInstanceNamed("gripper"):
        return None
    bodies = {i: plant.GetBodyByName("body", plant.GetModelInstanceByName(n))
              for i, n in names.items()}
    return HeldObjectTruth(plant, plant.GetModelInstanceByName("gripper"), bodies)


@dc.dataclass
class RoundResult:
    """What a declutter round did.

    ``removed`` counts objects removed by successful grasps, as the benchmark counts them
    (VGN's "cleared"); objects that left the workspace any other way (knocked off, dropped
    outside it) are ``fallen`` and never raise the declutter rate. Each attempt's dict (the
    executive's log) also names the objects it ``removed`` and those that ``fell`` while it
    ran (or after its outcome, before the next attempt).
    """

    attempts: list[dict]
    objects: int
    removed: int
    stop_reason: str
    sim_time: float
    wall_time: float
    fallen: int = 0
    removed_objects: list[str] = dc.field(default_factory=list)
    fallen_objects: list[str] = dc.field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(a["outcome"] == "SUCCESS" for a in self.attempts)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.attempts) if self.attempts else 0.0

    @property
    def declutter_rate(self) -> float:
        return self.removed / self.objects if self.objects else 0.0


class _RemovalTracker:
    """Which objects left the workspace, and whether a successful grasp took them.

    Polled between simulator steps. An object first seen outside the workspace's footprint
    belongs to the attempt in progress (or the last one); once that attempt's outcome is
    known, a SUCCESS takes the object the simulation's ground truth saw between the pads at
    the place verdict (``truth["place"]``, ``HeldObjectTruth``), else the one of them nearest
    the place position (the carried object), and every other one fell. The ground truth
    matters for an object whose origin rests just outside the footprint while part of it lies
    inside (a ring at the edge): seen "outside" before any attempt, yet grasped later.
    """

    def __init__(self, plant, plant_context, scene: SceneDescription, workspace: Workspace,
                 place_position):
        self._plant, self._context = plant, plant_context
        self._bodies = {i: plant.GetBodyByName("body", plant.GetModelInstanceByName(
            object_model_name(i))) for i in scene.active_objects}
        self._names = {i: scene.objects[i].name for i in scene.active_objects}
        self._lo = np.asarray(workspace.origin)[:2]
        self._hi = self._lo + workspace.size
        self._place = np.asarray(place_position, float)[:2]
        self.left: dict[int, int | None] = {}  # object → attempt index it left during
        self.removed: dict[int, int] = {}  # object → the successful attempt that took it
        self._resolved: set[int] = set()  # attempts whose objects are attributed

    def _xy(self, i: int) -> np.ndarray:
        return self._plant.EvalBodyPoseInWorld(self._context, self._bodies[i]).translation()[:2]

    def poll(self, attempts: list[dict]) -> None:
        current = len(attempts) - 1 if attempts else None
        for i in self._bodies:
            if i not in self.left:
                p = self._xy(i)
                if np.all(np.isfinite(p)) and not (np.all(p >= self._lo) and
                                                   np.all(p <= self._hi)):
                    self.left[i] = current
        for k, a in enumerate(attempts):
            if k in self._resolved or a["outcome"] is None:
                continue
            self._resolved.add(k)
            if a["outcome"] == "SUCCESS":
                held = a.get("truth", {}).get("place", -1)
                if held in self._bodies and held not in self.removed:
                    self.removed[held] = k
                    self.left[held] = k  # carried out by this attempt, whenever first seen out
                    continue
                gone = [i for i, j in self.left.items() if j == k and i not in self.removed]
                if gone:
                    carried = min(gone, key=lambda i: np.linalg.norm(self._xy(i) - self._place))
                    self.removed[carried] = k

    def annotate(self, attempts: list[dict]) -> tuple[list[str], list[str]]:
        """Adds ``removed`` and ``fell`` name lists to each attempt; returns the round's."""
        for a in attempts:
            a["removed"], a["fell"] = [], []
        removed, fallen = [], []
        for i, k in sorted(self.left.items(), key=lambda item: (item[1] is not None,
                                                                 item[1] or 0, item[0])):
            name = self._names[i]
            if i in self.removed:
                removed.append(name)
                attempts[k]["removed"].append(name)
            else:
                fallen.append(name)
                if k is not None:
                    attempts[k]["fell"].append(name)
        return removed, fallen


def run_declutter_round(scenario: Scenario, scene: SceneDescription, assets, *,
                        meshcat=None, net=None, planner=None,
                        max_sim_time: float = 240.0) -> RoundResult:
    """Simulates the closed loop until the executive stops (or ``max_sim_time``).

    The same scenario, scene and network give the same round, attempt for attempt, whatever
    ran before in the process (``GraspInference`` fixes its PyTorch thread count; nothing
    draws from a global random generator); ``tests/test_determinism.py`` checks it.
    """
    h = build_declutter_diagram(scenario, scene, assets, meshcat=meshcat, net=net,
                                planner=planner)
    simulator = Simulator(h.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    exec_context = h.executive.GetMyContextFromRoot(context)
    plant = h.station.GetSubsystemByName("plant")
    tracker = _RemovalTracker(plant, plant.GetMyContextFromRoot(context), scene, h.workspace,
                              scenario.grasping.place_position)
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
            if not is_physics_failure(e):
                raise
            diverged = str(e).splitlines()[0]
            logger.warning("declutter round: the simulation diverged at t=%.1f s (%s); "
                           "ending the round", context.get_time(), diverged)
        state = h.executive.state(exec_context)
        tracker.poll(state.attempts_log)  # non-finite poses are skipped
        if diverged is not None or state.mode == Mode.DONE:
            break
    wall = time.perf_counter() - start
    state = h.executive.state(exec_context)
    attempts = [dict(a) for a in state.attempts_log]
    removed_objects, fallen_objects = tracker.annotate(attempts)
    removed = len(removed_objects)
    if diverged is not None:
        # The state holds NaNs: a success the tracker had not seen yet still counts.
        removed = sum(a["outcome"] == "SUCCESS" for a in attempts)
    if meshcat is not None:
        from miscgrasp_drake.viz.meshcat_systems import draw_attempts

        draw_attempts(meshcat, attempts, end_time=context.get_time())
        meshcat.StopRecording()
        meshcat.PublishRecording()
    reason = state.policy.stop_reason
    if diverged is not None:
        reason = StopReason.SIMULATION_DIVERGED
    elif reason is StopReason.RUNNING:
        reason = StopReason.TIME_LIMIT
    reason_name = reason.name
    return RoundResult(attempts, len(scene.active_objects), removed, reason_name,
                       context.get_time(), wall, fallen=len(fallen_objects),
                       removed_objects=removed_objects, fallen_objects=fallen_objects)


def rest_drift(scenario: Scenario, scene: SceneDescription, assets, *, start: float = 1.0,
               end: float = 8.0) -> np.ndarray:
    """How far each object of ``scene`` moves (m) between ``start`` and ``end`` of a round in
    the station while nothing touches it (the arm scans first: 8 s ends the wrist scan).

    A settled pile should stay put; where the contact model lets resting objects rock, the
    TSDF fuses a moving scene (``benchmarks/results/rest.md``). ``inf`` for every object when
    the simulation diverges.
    """
    from miscgrasp_drake.planning import TopDownPlanner

    h = build_declutter_diagram(scenario, scene, assets, planner=TopDownPlanner())
    simulator = Simulator(h.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    plant = h.station.GetSubsystemByName("plant")
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    bodies = [plant.GetBodyByName("body", plant.GetModelInstanceByName(object_model_name(i)))
              for i in scene.active_objects]
    simulator.Initialize()
    try:
        simulator.AdvanceTo(start)
        before = [plant.EvalBodyPoseInWorld(context, b).translation().copy() for b in bodies]
        simulator.AdvanceTo(end)
    except RuntimeError:  # diverged: non-finite poses
        return np.full(len(bodies), np.inf)
    return np.array([np.linalg.norm(plant.EvalBodyPoseInWorld(context, b).translation() - p)
                     for b, p in zip(bodies, before, strict=True)])


def format_round(result: RoundResult, scene: SceneDescription | None = None) -> str:
    """A readable table of the round's attempts and its rates (the demo prints it and its
    recording shows it)."""
    lines = [f"{'#':>2}  {'t (s)':>6}  {'quality':>7}  {'grasp position (m)':<26} "
             f"{'outcome':<11} objects"]
    for k, a in enumerate(result.attempts, 1):
        q = f"{a['quality']:.3f}" if a["quality"] is not None else "-"
        p = ("[" + ", ".join(f"{v:.3f}" for v in a["position"]) + "]") if a["position"] else "-"
        what = [f"removed {n}" for n in a.get("removed", [])] + \
            [f"fell {n}" for n in a.get("fell", [])]
        truth = a.get("truth_outcome")
        if truth is not None and truth != a["outcome"]:  # the sensing got it wrong
            what.append(f"ground truth {truth}")
        lines.append(f"{k:>2}  {a['time']:>6.1f}  {q:>7}  {p:<26} {a['outcome'] or '-':<11} "
                     + (", ".join(what) or "-"))
    attributed = sum(len(a.get("fell", [])) for a in result.attempts)
    if result.fallen > attributed:
        lines.append(f"{'':>2}  fell before the first attempt: {result.fallen - attributed}")
    lines.append(f"objects {result.objects}, removed by grasps {result.removed}, fallen "
                 f"{result.fallen}; success rate {100 * result.success_rate:.1f} % "
                 f"({result.successes}/{len(result.attempts)}), declutter rate "
                 f"{100 * result.declutter_rate:.1f} %; stopped: {result.stop_reason}")
    lines.append(f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s wall")
    return "\n".join(lines)


def run_demo(scenario: Scenario, out_dir: Path, *, seed: int = 0, objects: int = 5,
             object_set: str = "procedural", meshcat=None) -> RoundResult:
    """``make demo``: one declutter round on a pile from the embedded procedural set.

    Prints the round's table and writes ``out_dir/demo.html``: the Meshcat recording, its
    camera on the workspace and the arm, each scan's grasp candidates and each attempt's
    chosen grasp (coloured by its outcome), and the same table beside it.
    """
    from miscgrasp_drake.objects.registry import load_object_set
    from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene_retrying
    from miscgrasp_drake.viz.meshcat_systems import (
        frame_workspace,
        make_meshcat,
        with_story_overlay,
    )

    resolve_checkpoint(scenario.grasping.checkpoint)  # fail before any work
    scene, assets, used = build_scene_retrying(
        load_object_set(object_set), SceneConfig(scene_type="pile", fixed_count=objects), seed)
    seed_text = f"seed {seed}" if used == seed else \
        f"seed {seed}: it did not settle, derived seed {used}"
    title = (f"pile of {len(scene.active_objects)} objects from '{object_set}' ({seed_text}): "
             + ", ".join(scene.objects[i].name for i in scene.active_objects))
    print(title)
    if meshcat is None:
        meshcat = make_meshcat()  # localhost unless MISCGRASP_MESHCAT_HOST says
    _, ws = workspace_in_world(scenario)
    frame_workspace(meshcat, ws, place_position=scenario.grasping.place_position)
    result = run_declutter_round(scenario, scene, assets, meshcat=meshcat)
    # Again: the diagram's visualizers re-created their folders (contact forces shown).
    frame_workspace(meshcat, ws, place_position=scenario.grasping.place_position)
    table = format_round(result, scene)
    print(table)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    html = out_dir / "demo.html"
    atomic_write_text(html, with_story_overlay(meshcat.StaticHtml(), title, table))
    print(f"wrote {html} (Meshcat recording: open it in a browser)")
    return result

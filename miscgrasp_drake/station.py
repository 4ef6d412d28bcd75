"""``make_station(scenario)``: the UR5 + Robotiq 2F-85 station of a scenario as a Drake Diagram.

This module builds the simulated station; a scenario whose drivers are hardware tags gets
the hardware station instead (``hardware/station_hw.make_hardware_station_from_scenario``),
so the swap is configuration alone. Both export the ports listed in
``miscgrasp_drake.station_ports``::

    ur5.position ──────────►┌─────────────────────────┐──► ur5.position_measured
    gripper.position ──────►│  station (sim drivers,  │──► ur5.velocity_estimated
    gripper.force_limit ───►│  MultibodyPlant, Scene- │──► ur5.state_estimated
                            │  Graph, RgbdSensors)    │──► gripper.position_measured
                            │                         │──► gripper.object_detected
                            │                         │──► <camera>.rgb_image / .depth_image /
                            │                         │      .label_image / .X_WC / .camera_info
                            └─────────────────────────┘──► body_poses, query_object,

"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    MakeRenderEngineVtk,
    Meshcat,
    RenderEngineVtkParams,
)
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, Demultiplexer
from pydrake.systems.sensors import CameraConfig, RgbdSensor
from pydrake.visualization import ApplyVisualizationConfig

from miscgrasp_drake import station_ports as ports
from miscgrasp_drake.driver_configs import HARDWARE_DRIVERS
from miscgrasp_drake.robot_plant import (
    GRIPPER_JOINTS,
    add_gripper_coupler,
    check_model_files,
    driver_instance_names,
    make_parser,
    make_robot_plant,
)
from miscgrasp_drake.scenario import (
    Scenario,
    ScenarioError,
    SimGripperDriver,
    SimUr5Driver,
)
from miscgrasp_drake.systems.sim_drivers import (
    FixedOffsetPose,
    GravityCompensation,
    SimGripperController,
    StationInput,
)

logger = logging.getLogger(__name__)

ExtraModels = Callable[[MultibodyPlant, Parser], None]


def find_frame(plant: MultibodyPlant, scoped_name: str, *, what: str):
    """The frame ``model::frame`` (or ``world``), with an error that lists what exists."""
    if scoped_name in ("", "world", "WorldModelInstance::world"):
        return plant.world_frame()
    model, _, frame = scoped_name.rpartition("::")
    if not model or not plant.HasModelInstanceNamed(model):
        raise ScenarioError(
            f"{what}: unknown frame '{scoped_name}' (no model instance '{model}'; models: "
            f"{_instance_names(plant)})"
        )
    instance = plant.GetModelInstanceByName(model)
    if not plant.HasFrameNamed(frame, instance):
        names = sorted(
            plant.get_frame(i).name()
            for i in plant.GetFrameIndices(instance)
        )
        raise ScenarioError(f"{what}: unknown frame '{scoped_name}'; frames of '{model}': {names}")
    return plant.GetFrameByName(frame, instance)


def _instance_names(plant: MultibodyPlant) -> list[str]:
    return [plant.GetModelInstanceName(ModelInstanceIndex(i))
            for i in range(plant.num_model_instances())]


def _add_renderer(scene_graph, config: CameraConfig) -> None:
    if scene_graph.HasRenderer(config.renderer_name):
        return
    renderer = config.renderer_class
    if isinstance(renderer, str):
        if renderer not in ("", "RenderEngineVtk"):
            raise ScenarioError(
                f"camera '{config.name}': renderer_class '{renderer}' is not supported headless "
                "here; use RenderEngineVtk (EGL) — RenderEngineGl needs an X display"
            )
        renderer = RenderEngineVtkParams()
    if not isinstance(renderer, RenderEngineVtkParams):
        raise ScenarioError(
            f"camera '{config.name}': only RenderEngineVtkParams renderers are supported "
            f"(got {type(renderer).__name__})"
        )
    scene_graph.AddRenderer(config.renderer_name, MakeRenderEngineVtk(renderer))


def _add_camera(builder, plant, scene_graph, name: str, config: CameraConfig) -> None:
    if config.name and config.name != name:
        raise ScenarioError(f"camera '{name}': its config says name '{config.name}'")
    config.name = name
    parent = find_frame(plant, config.X_PB.base_frame or "world", what=f"camera '{name}'")
    try:
        color_camera, depth_camera = config.MakeCameras()
    except Exception as e:
        raise ScenarioError(f"camera '{name}': invalid camera config ({e})") from e
    _add_renderer(scene_graph, config)
    X_FB = config.X_PB.GetDeterministicValue()
    X_BodyB = parent.GetFixedPoseInBodyFrame() @ X_FB
    body_frame_id = plant.GetBodyFrameIdOrThrow(parent.body().index())
    sensor = builder.AddNamedSystem(
        f"{name}.rgbd_sensor",
        RgbdSensor(parent_id=body_frame_id, X_PB=X_BodyB, color_camera=color_camera,
                   depth_camera=depth_camera),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    # X_WC is the depth camera's optical frame: the sensor body composed with X_BD.
    pose = builder.AddNamedSystem(f"{name}.pose", FixedOffsetPose(config.X_BD.GetDeterministicValue()))
    builder.Connect(sensor.body_pose_in_world_output_port(), pose.get_input_port())
    info = builder.AddNamedSystem(
        f"{name}.info",
        ConstantValueSource(AbstractValue.Make(depth_camera.core().intrinsics())),
    )
    for pattern, port in ((ports.CAMERA_RGB_IMAGE, sensor.color_image_output_port()),
                          (ports.CAMERA_DEPTH_IMAGE, sensor.depth_image_32F_output_port()),
                          (ports.CAMERA_LABEL_IMAGE, sensor.label_image_output_port()),
                          (ports.CAMERA_X_WC, pose.get_output_port()),
                          (ports.CAMERA_INFO, info.get_output_port())):
        builder.ExportOutput(port, ports.camera_port(pattern, name))


def _export_input(builder, port, name: str) -> None:
    """Exports ``port`` as the station input ``name`` through its ``StationInput``, so a
    port left unconnected fails naming ``name``, not the internal system behind it."""
    way_in = builder.AddNamedSystem(f"{name}.input", StationInput(name))
    builder.Connect(way_in.get_output_port(), port)
    builder.ExportInput(way_in.get_input_port(), name)


def _add_sim_arm(builder, plant, scenario, arm, driver: SimUr5Driver) -> None:
    from pydrake.systems.primitives import StateInterpolatorWithDiscreteDerivative

    n = plant.num_positions(arm)
    # Gravity compensation from a robot-only plant, as the UR controller itself does.
    robot_plant, robot_arm, _ = make_robot_plant(scenario)
    comp = builder.AddNamedSystem("ur5.gravity_compensation",
                                  GravityCompensation(robot_plant, robot_arm))
    interp = builder.AddNamedSystem(
        "ur5.controller",
        StateInterpolatorWithDiscreteDerivative(n, plant.time_step(),
                                                suppress_initial_transient=True),
    )
    builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.Connect(plant.get_state_output_port(arm), comp.get_input_port())
    builder.Connect(comp.get_output_port(), plant.get_actuation_input_port(arm))
    _export_input(builder, interp.get_input_port(), ports.UR5_POSITION)
    demux = builder.AddNamedSystem("ur5.state_demux", Demultiplexer([n, n]))
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port())
    builder.ExportOutput(demux.get_output_port(0), ports.UR5_POSITION_MEASURED)
    builder.ExportOutput(demux.get_output_port(1), ports.UR5_VELOCITY_ESTIMATED)
    builder.ExportOutput(plant.get_state_output_port(arm), ports.UR5_STATE_ESTIMATED)


def _add_sim_gripper(builder, plant, gripper, driver: SimGripperDriver) -> None:
    controller = builder.AddNamedSystem(
        "gripper.controller", SimGripperController(driver, time_step=plant.time_step())
    )
    builder.Connect(plant.get_state_output_port(gripper), controller.GetInputPort("finger_state"))
    builder.Connect(controller.GetOutputPort("desired_state"),
                    plant.get_desired_state_input_port(gripper))
    _export_input(builder, controller.GetInputPort("position"), ports.GRIPPER_POSITION)
    _export_input(builder, controller.GetInputPort("force_limit"), ports.GRIPPER_FORCE_LIMIT)
    builder.ExportOutput(controller.GetOutputPort("opening"), ports.GRIPPER_POSITION_MEASURED)
    builder.ExportOutput(controller.GetOutputPort("object_detected"),
                         ports.GRIPPER_OBJECT_DETECTED)


def _add_pd_actuators(plant, instance, kp, kd, effort, what: str) -> None:
    """One PD-controlled actuator per joint (implicit in SAP, clamped to ``effort``)."""
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)
              if plant.get_joint(j).num_velocities() == 1]
    try:
        kp, kd, effort = (np.broadcast_to(np.asarray(v, float), len(joints)) for v in (kp, kd, effort))
    except ValueError as e:
        raise ScenarioError(f"{what}: expected {len(joints)} gains/effort limits ({e})") from e
    if not joints:
        raise ScenarioError(f"{what}: model has no joints to drive")
    for i, joint in enumerate(joints):
        # SDFormat joints come with an actuator (effort from <limit>); URDF ones may not.
        if plant.HasJointActuatorNamed(joint.name(), instance):
            actuator = plant.GetJointActuatorByName(joint.name(), instance)
            actuator.set_effort_limit(effort[i])
        else:
            actuator = plant.AddJointActuator(joint.name(), joint, effort[i])
        actuator.set_controller_gains(PdControllerGains(p=kp[i], d=kd[i]))


def make_station(
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    *,
    extra_models: ExtraModels | None = None,
    hardware_clients: dict | None = None,
) -> Diagram:
    """Builds the simulated station described by ``scenario``.

    Args:
        scenario: the typed scenario (see ``load_scenario``); it is not modified.
        meshcat: draw the scene there (Drake's visualizers, per ``scenario.visualization``);
            None runs headless.
        extra_models: called with (plant, parser) before the plant is finalized, to add
            scene objects (simulation only).
        hardware_clients: for hardware scenarios, already-connected driver clients by name
            (tests inject fakes here); without them the drivers connect to the devices.

    A scenario whose ``model_drivers`` are hardware drivers (``!Ur5RtdeDriver``,
    ``!RobotiqModbusDriver``, ``!RealSenseDriver``) builds the hardware station instead, with
    the same port names.

    Raises:
        ScenarioError: a model file that does not resolve, an unknown frame or camera, a
            driver for a model that does not exist.
    """
    import copy

    scenario = copy.deepcopy(scenario)
    if any(isinstance(d, HARDWARE_DRIVERS) for d in scenario.model_drivers.values()):
        from miscgrasp_drake.hardware.station_hw import make_hardware_station_from_scenario

        return make_hardware_station_from_scenario(scenario, meshcat, clients=hardware_clients)
    if scenario.plant_config.time_step <= 0:
        raise ScenarioError("plant_config.time_step must be > 0 (the station is a discrete plant)")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = make_parser(plant)
    check_model_files(scenario, parser)
    try:
        ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    except Exception as e:
        raise ScenarioError(f"model directives: {e}") from e
    arm_name, gripper_name = driver_instance_names(scenario)
    for name in scenario.model_drivers:
        if not plant.HasModelInstanceNamed(name) and name not in scenario.cameras:
            raise ScenarioError(
                f"model_drivers: '{name}' is neither a model instance nor a camera "
                f"(models: {_instance_names(plant)}, cameras: {sorted(scenario.cameras)})"
            )
    arm = plant.GetModelInstanceByName(arm_name)
    gripper = plant.GetModelInstanceByName(gripper_name)
    arm_driver = scenario.model_drivers[arm_name]
    gripper_driver = scenario.model_drivers[gripper_name]
    if not isinstance(arm_driver, SimUr5Driver) or not isinstance(gripper_driver, SimGripperDriver):
        raise ScenarioError(
            f"model_drivers: mix of simulated and hardware drivers "
            f"({type(arm_driver).__name__}, {type(gripper_driver).__name__})"
        )
    _add_pd_actuators(plant, arm, arm_driver.kp, arm_driver.kd, arm_driver.effort_limits,
                      f"model_drivers.{arm_name}")
    _add_pd_actuators(plant, gripper, gripper_driver.kp, gripper_driver.kd,
                      gripper_driver.max_force, f"model_drivers.{gripper_name}")
    for joint_name in GRIPPER_JOINTS:
        plant.GetJointByName(joint_name, gripper).set_default_positions(
            [gripper_driver.initial_opening / 2])
    add_gripper_coupler(plant, gripper)
    if extra_models is not None:
        extra_models(plant, parser)
    plant.Finalize()

    _add_sim_arm(builder, plant, scenario, arm, arm_driver)
    _add_sim_gripper(builder, plant, gripper, gripper_driver)
    for name, config in scenario.cameras.items():
        _add_camera(builder, plant, scene_graph, name, config)

    builder.ExportOutput(plant.get_body_poses_output_port(), ports.BODY_POSES)
    builder.ExportOutput(scene_graph.get_query_output_port(), ports.QUERY_OBJECT)
    if meshcat is not None:
        ApplyVisualizationConfig(scenario.visualization, builder, meshcat=meshcat)
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def get_plant(station: Diagram) -> MultibodyPlant:
    return station.GetSubsystemByName("plant")

"""The grasping world: a table, the scene's objects and a free-floating Robotiq 2F-85 hand.

One Drake diagram per scene, reused for every grasp trial in it (data generation runs
hundreds). The world frame *is* the workspace frame T: the workspace cube's lower corner on
the table top, z up. The hand hangs from six joints (x, y, z prismatic, then z-y-x revolute)
driven by implicit PD actuators, with gravity switched off on it (a gravity-compensated hand,
as in VGN's PyBullet protocol). Removed objects are parked far away and locked.
"""

from __future__ import annotations

import dataclasses as dc
import logging

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.geometry import GripperSpec
from miscgrasp_drake.robot_plant import (
    GRASP_FRAME,
    GRIPPER_JOINTS,
    add_gripper_coupler,
    camera_info_from_intrinsics,
    make_parser,
)
from miscgrasp_drake.scenario import SimGripperDriver
from miscgrasp_drake.sim.gripper_control import SimGripperController
from miscgrasp_drake.sim.scene import SceneDescription

logger = logging.getLogger(__name__)

HAND_SDF = MODELS_DIR / "robotiq_2f85" / "robotiq_2f85.sdf"
#: Where a hand waits while the scene is rendered or settles (T frame, m).
HAND_PARKED = np.array([0.2, 0.2, 3.0])

_TABLE_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="table">
    <link name="table">
      <visual name="top"><pose>{cx} {cy} -0.025 0 0 0</pose>
        <geometry><box><size>{sx} {sy} 0.05</size></box></geometry>
        <material><diffuse>0.72 0.62 0.5 1</diffuse></material></visual>
      <collision name="top"><pose>{cx} {cy} -0.025 0 0 0</pose>
        <geometry><box><size>{sx} {sy} 0.05</size></box></geometry>
        <drake:proximity_properties>
          <drake:rigid_hydroelastic/>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>0.5</drake:mu_dynamic><drake:mu_static>0.6</drake:mu_static>
        </drake:proximity_properties></collision>
    </link>
  </model>
</sdf>
"""


@dc.dataclass
class WorldConfig:
    """Physics of the grasping world.

    Measured (benchmarks/results/sim.md): lagged contact at 10 ms holds a grasped object
    with sub-millimetre slip at several times real time; 5 ms is kept for the UR5 station.
    """

    time_step: float = 0.01
    discrete_contact_approximation: str = "lagged"
    workspace_size: float = 0.4
    # Hand PD gains (translation N/m, N·s/m; rotation N·m/rad, N·m·s/rad).
    kp_linear: float = 4000.0
    kd_linear: float = 200.0
    kp_angular: float = 400.0
    kd_angular: float = 20.0
    gripper: SimGripperDriver = dc.field(
        default_factory=lambda: SimGripperDriver(max_speed=0.2, kp=2000.0, kd=40.0))
    gripper_spec: GripperSpec = dc.field(default_factory=GripperSpec)


def hand_joint_positions(X_TG: RigidTransform, X_BG: RigidTransform) -> np.ndarray:
    """The six hand-mount joint values that put the grasp frame at ``X_TG``, for the grasp
    frame G at ``X_BG`` in the hand's base frame B (``GraspWorld.X_BG``)."""
    X_TB = X_TG @ X_BG.inverse()
    rpy = RollPitchYaw(X_TB.rotation()).vector()
    # Joint order x, y, z, yaw (about z), pitch (about y), roll (about x).
    return np.concatenate([X_TB.translation(), [rpy[2], rpy[1], rpy[0]]])


class GraspWorld:
    """A simulated scene with a free-floating hand.

    Args:
        scene: the objects to load (their poses are the initial poses).
        assets: one ``ObjectAsset`` per scene object, in order.
        config: physics and hand settings.
        renderer: add a VTK renderer (for depth rendering from arbitrary camera poses).
    """

    def __init__(self, scene: SceneDescription, assets, config: WorldConfig | None = None,
                 *, renderer: bool = True):
        self.config = config or WorldConfig()
        self.scene = scene
        if len(assets) != len(scene.objects):
            raise ValueError(f"{len(assets)} assets for {len(scene.objects)} scene objects")
        c = self.config
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=c.time_step, contact_model="hydroelastic_with_fallback",
                                 discrete_contact_approximation=c.discrete_contact_approximation),
            builder)
        self.plant, self.scene_graph = plant, scene_graph
        if renderer:
            scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        parser = make_parser(plant)
        size = c.workspace_size
        (table,) = parser.AddModelsFromString(
            _TABLE_SDF.format(cx=size / 2, cy=size / 2, sx=3 * size, sy=3 * size), "sdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table", table))
        self.object_bodies = []
        for i, (obj, asset) in enumerate(zip(scene.objects, assets, strict=True)):
            (instance,) = parser.AddModelsFromString(object_sdf(asset, obj.scale, i), "sdf")
            body = plant.GetBodyByName("body", instance)
            plant.SetDefaultFloatingBaseBodyPose(body, _pose(obj.position, obj.quaternion_wxyz))
            self.object_bodies.append(body)
        self._add_hand(plant, parser)
        plant.Finalize()
        #: Grasp frame G in the hand's base frame B, as the gripper model declares it
        #: (``grasp_frame``: the palm plane, 0.10 m from the coupling).
        self.X_BG = plant.GetFrameByName(GRASP_FRAME, self.gripper).GetFixedPoseInBodyFrame()
        controller = builder.AddNamedSystem(
            "gripper.controller", SimGripperController(c.gripper, time_step=c.time_step))
        builder.Connect(plant.get_state_output_port(self.gripper),
                        controller.GetInputPort("finger_state"))
        builder.Connect(controller.GetOutputPort("desired_state"),
                        plant.get_desired_state_input_port(self.gripper))
        self.diagram = builder.Build()
        self.controller = controller
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self._controller_context = controller.GetMyMutableContextFromRoot(self.context)
        self._hand_geometries = self._geometries_of([self.gripper, self.mount])
        self._pad_geometries = {
            name: set(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name, self.gripper)))
            for name in ("left_finger", "right_finger")}
        self._object_geometry = {}
        for i, body in enumerate(self.object_bodies):
            for g in plant.GetCollisionGeometriesForBody(body):
                self._object_geometry[g] = i
        self.set_gripper(opening=c.gripper_spec.max_opening, force=40.0)
        self.park_hand()
        self.simulator.Initialize()

    # -- construction -------------------------------------------------------------------
    def _add_hand(self, plant, parser):
        c = self.config
        self.mount = plant.AddModelInstance("hand_mount")
        (self.gripper,) = parser.AddModels(str(HAND_SDF))
        plant.set_gravity_enabled(self.mount, False)
        plant.set_gravity_enabled(self.gripper, False)
        tiny = SpatialInertia(1e-3, np.zeros(3), UnitInertia.SolidSphere(0.01))
        parent = plant.world_frame()
        self.mount_joints = []
        axes = [("x", PrismaticJoint, [1, 0, 0]), ("y", PrismaticJoint, [0, 1, 0]),
                ("z", PrismaticJoint, [0, 0, 1]), ("yaw", RevoluteJoint, [0, 0, 1]),
                ("pitch", RevoluteJoint, [0, 1, 0]), ("roll", RevoluteJoint, [1, 0, 0])]
        for name, joint_type, axis in axes:
            # Joints belong to their child's instance: keep all six in hand_mount.
            child = plant.AddRigidBody(f"mount_{name}", self.mount, tiny).body_frame()
            joint = plant.AddJoint(joint_type(f"hand_{name}", parent, child, axis))
            linear = joint_type is PrismaticJoint
            actuator = plant.AddJointActuator(f"hand_{name}", joint,
                                              500.0 if linear else 100.0)
            actuator.set_controller_gains(PdControllerGains(
                p=c.kp_linear if linear else c.kp_angular,
                d=c.kd_linear if linear else c.kd_angular))
            self.mount_joints.append(joint)
            parent = child
        plant.WeldFrames(parent, plant.GetFrameByName("base", self.gripper))
        for joint_name in GRIPPER_JOINTS:
            joint = plant.GetJointByName(joint_name, self.gripper)
            joint.set_default_positions([c.gripper_spec.max_opening / 2])
            actuator = plant.GetJointActuatorByName(joint_name, self.gripper)
            actuator.set_controller_gains(PdControllerGains(p=c.gripper.kp, d=c.gripper.kd))
        add_gripper_coupler(plant, self.gripper)

    def _geometries_of(self, instances) -> set:
        ids = set()
        for instance in instances:
            for b in self.plant.GetBodyIndices(instance):
                ids |= set(self.plant.GetCollisionGeometriesForBody(self.plant.get_body(b)))
        return ids

    # -- state ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.context.get_time()

    def object_pose(self, i: int) -> RigidTransform:
        return self.plant.EvalBodyPoseInWorld(self.plant_context, self.object_bodies[i])

    def object_poses(self) -> list[tuple[np.ndarray, np.ndarray]]:
        out = []
        for i in range(len(self.object_bodies)):
            X = self.object_pose(i)
            out.append((X.translation().copy(), X.rotation().ToQuaternion().wxyz().copy()))
        return out

    def set_object_poses(self, scene: SceneDescription) -> None:
        """Puts every object at its pose in ``scene`` (at rest); removed ones are parked."""
        for i, obj in enumerate(scene.objects):
            if obj.removed:
                self.remove_object(i)
                continue
            self.place_object(i, _pose(obj.position, obj.quaternion_wxyz))
        self.scene = scene

    def place_object(self, i: int, X_TO: RigidTransform) -> None:
        """Puts object ``i`` at ``X_TO`` at rest (unparking it if it was removed)."""
        body = self.object_bodies[i]
        if body.is_locked(self.plant_context):
            body.Unlock(self.plant_context)
        self.plant.SetFreeBodyPose(self.plant_context, body, X_TO)
        self.plant.SetFreeBodySpatialVelocity(self.plant_context, body, _zero_velocity())

    def remove_object(self, i: int) -> None:
        """Parks object ``i`` far from the workspace and locks it there."""
        body = self.object_bodies[i]
        self.plant.SetFreeBodyPose(self.plant_context, body,
                                   RigidTransform([50.0 + 2.0 * i, 50.0, 1.0]))
        self.plant.SetFreeBodySpatialVelocity(self.plant_context, body, _zero_velocity())
        body.Lock(self.plant_context)

    def remove_fallen(self) -> list[int]:
        """Removes objects that left the table top (below it or far outside); returns them."""
        size = self.config.workspace_size
        fallen = []
        for i in range(len(self.object_bodies)):
            if self.is_removed(i):
                continue
            p = self.object_pose(i).translation()
            if p[2] < -0.02 or not (-size <= p[0] <= 2 * size and -size <= p[1] <= 2 * size):
                self.remove_object(i)
                fallen.append(i)
        return fallen

    def is_removed(self, i: int) -> bool:
        return self.object_bodies[i].is_locked(self.plant_context)

    def objects_in_workspace(self, margin: float = 0.0) -> list[int]:
        size = self.config.workspace_size
        inside = []
        for i in range(len(self.object_bodies)):
            if self.is_removed(i):
                continue
            p = self.object_pose(i).translation()
            if (margin <= p[0] <= size - margin and margin <= p[1] <= size - margin
                    and -0.01 <= p[2] <= size):
                inside.append(i)
        return inside

    # -- hand -----------------------------------------------------------------------------
    def set_hand_pose(self, X_TG: RigidTransform, *, teleport: bool = True) -> None:
        """Commands the hand's grasp frame to ``X_TG``; ``teleport`` also moves it there."""
        q = hand_joint_positions(X_TG, self.X_BG)
        if teleport:
            self.plant.SetPositions(self.plant_context, self.mount, q)
            self.plant.SetVelocities(self.plant_context, self.mount, np.zeros(6))
        self.plant.get_desired_state_input_port(self.mount).FixValue(
            self.plant_context, np.concatenate([q, np.zeros(6)]))

    def park_hand(self) -> None:
        self.set_hand_pose(RigidTransform(HAND_PARKED), teleport=True)

    def hand_pose(self) -> RigidTransform:
        base = self.plant.GetFrameByName("base", self.gripper)
        return base.CalcPoseInWorld(self.plant_context) @ self.X_BG

    def set_gripper(self, *, opening: float | None = None, force: float | None = None,
                    teleport: bool = False) -> None:
        if opening is not None:
            self.controller.GetInputPort("position").FixValue(self._controller_context, [opening])
            if teleport:
                for name in GRIPPER_JOINTS:
                    joint = self.plant.GetJointByName(name, self.gripper)
                    joint.set_translation(self.plant_context, opening / 2)
                    joint.set_translation_rate(self.plant_context, 0.0)
                state = self._controller_context.get_mutable_discrete_state_vector()
                state.SetAtIndex(0, opening)
        if force is not None:
            self.controller.GetInputPort("force_limit").FixValue(self._controller_context, [force])

    def gripper_opening(self) -> float:
        return float(self.controller.GetOutputPort("opening").Eval(self._controller_context)[0])

    def advance(self, duration: float) -> None:
        self.simulator.AdvanceTo(self.time + duration)

    # -- contact --------------------------------------------------------------------------
    def _penetrations(self):
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        return query.ComputePointPairPenetration()

    def hand_in_contact(self) -> bool:
        """Whether any hand geometry touches anything (table or object)."""
        for pair in self._penetrations():
            a, b = pair.id_A in self._hand_geometries, pair.id_B in self._hand_geometries
            if a != b:
                return True
        return False

    def objects_between_pads(self) -> set[int]:
        """Objects that touch both finger pads (candidates for 'grasped')."""
        touching = {"left_finger": set(), "right_finger": set()}
        for pair in self._penetrations():
            for pad, ids in self._pad_geometries.items():
                for mine, other in ((pair.id_A, pair.id_B), (pair.id_B, pair.id_A)):
                    if mine in ids and other in self._object_geometry:
                        touching[pad].add(self._object_geometry[other])
        return touching["left_finger"] & touching["right_finger"]

    # -- rendering ------------------------------------------------------------------------
    def render_depth(self, X_TC: np.ndarray, intrinsics) -> np.ndarray:
        """A depth image (m, float32, inf where nothing) from a camera at ``X_TC`` (4×4)."""
        # OpenCV-convention intrinsics → the CameraInfo whose VTK render matches them.
        info = camera_info_from_intrinsics(intrinsics)
        camera = DepthRenderCamera(
            RenderCameraCore("vtk", info, ClippingRange(0.01, 10.0), RigidTransform()),
            DepthRange(intrinsics.depth_min, intrinsics.depth_max))
        query = self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context))
        image = query.RenderDepthImage(camera, self.scene_graph.world_frame_id(),
                                       RigidTransform(np.asarray(X_TC)))
        return np.array(image.data, dtype=np.float32)[..., 0]


def object_model_name(i: int) -> str:
    return f"object_{i:02d}"


def object_sdf(asset, scale: float, i: int) -> str:
    """The SDFormat of scene object ``i`` (one free body named ``body``)."""
    return asset.to_sdf(scale, model_name=object_model_name(i))


def add_scene_objects(scene: SceneDescription, assets, X_WT: RigidTransform | None = None):
    """An ``extra_models`` hook for ``make_station``: the scene's objects, posed by X_WT·X_TO.

    Removed objects are not added.
    """
    X_WT = X_WT if X_WT is not None else RigidTransform()

    def _add(plant, parser):
        for i, (obj, asset) in enumerate(zip(scene.objects, assets, strict=True)):
            if obj.removed:
                continue
            (instance,) = parser.AddModelsFromString(object_sdf(asset, obj.scale, i), "sdf")
            plant.SetDefaultFloatingBaseBodyPose(
                plant.GetBodyByName("body", instance),
                X_WT @ _pose(obj.position, obj.quaternion_wxyz))

    return _add


def _pose(position, quaternion_wxyz) -> RigidTransform:
    from pydrake.common.eigen_geometry import Quaternion

    q = np.asarray(quaternion_wxyz, float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(position, float))


def _zero_velocity():
    from pydrake.multibody.math import SpatialVelocity

    return SpatialVelocity(np.zeros(3), np.zeros(3))


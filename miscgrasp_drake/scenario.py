"""The typed scenario: what a station diagram is made of, loaded from ``diagrams/*.yaml``.

A scenario is plain data in the style of Drake's ``examples/hardware_sim``: dataclasses
read with ``pydrake.common.yaml.yaml_load_typed`` (unknown keys raise), Drake's own bound
configs where they exist (``MultibodyPlantConfig``, ``SimulatorConfig``, ``CameraConfig``,
``ModelDirective``, ``VisualizationConfig``), and a ``!Tag`` to pick each model's driver::

    model_drivers:
      ur5: !SimUr5Driver {}
      gripper: !SimGripperDriver {}

The same diagram runs on hardware by swapping these tags for hardware drivers
(``diagrams/hardware_ur5_robotiq.yaml``): port names do not change.
"""


import dataclasses as dc
import re
from pathlib import Path
from typing import Any, Union

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from miscgrasp_drake.hardware.config import RealSenseDriver, RobotiqModbusDriver, Ur5RtdeDriver


class ScenarioError(ValueError):
    """A scenario file or text that cannot become a station; the message names the problem."""


@dc.dataclass
class SimUr5Driver:
    """Simulated UR5 joint-position servo: stiff joint PD (implicit in SAP) on each joint.

    Stands in for servoJ streaming: ``ur5.position`` is the joint target, the plant's
    PD-controlled actuators track it within the published effort limits.
    """

    # Proportional gains per joint (N·m/rad).
    kp: list[float] = dc.field(default_factory=lambda: [4000.0] * 3 + [600.0] * 3)
    # Derivative gains per joint (N·m·s/rad).
    kd: list[float] = dc.field(default_factory=lambda: [400.0] * 3 + [40.0] * 3)
    # Joint torque limits (N·m): the UR5's published 150 / 28 N·m.
    effort_limits: list[float] = dc.field(default_factory=lambda: [150.0] * 3 + [28.0] * 3)


@dc.dataclass
class SimGripperDriver:
    """Simulated Robotiq 2F-85 controller: coupled fingers, rate-limited, force-limited.

    ``gripper.position`` is the target opening (m); the fingers move towards it at most at
    ``max_speed`` (the 2F-85's 20–150 mm/s) and squeeze with at most ``gripper.force_limit``
    newtons per pad (clipped to [min_force, max_force]).
    """

    # Finger PD gains on each prismatic joint (N/m, N·s/m).
    kp: float = 2000.0
    kd: float = 40.0
    # Opening rate limit (m/s of opening).
    max_speed: float = 0.15
    # Grip force range per pad (N): the 2F-85's 20–235 N.
    min_force: float = 20.0
    max_force: float = 235.0
    # Opening used until the first command arrives (m).
    initial_opening: float = 0.085


Driver = Union[SimUr5Driver, SimGripperDriver, Ur5RtdeDriver, RobotiqModbusDriver, RealSenseDriver]


@dc.dataclass
class WorkspaceConfig:
    """Where the grasping workspace cube is: a frame in the scene and a size."""

    # A frame (model::frame) whose origin is the cube's lower corner, z up.
    frame: str = "table::workspace"
    # Side length (m) and TSDF resolution (voxels per side).
    size: float = 0.4
    resolution: int = 40


def _default_plant_config() -> MultibodyPlantConfig:
    # Measured (benchmarks/results/station.md): SAP-family "lagged" at 5 ms with compliant
    # hydroelastic pads holds a carried box with sub-millimetre slip at > 1× real time.
    return MultibodyPlantConfig(
        time_step=0.005,
        contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation="lagged",
    )


def _default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(target_realtime_rate=0.0, publish_every_time_step=False)


@dc.dataclass
class GraspingConfig:
    """The closed loop: which network, which cameras, how to execute (see ``closed_loop``)."""

    # A checkpoint file (package://miscgrasp_models/..., absolute, or relative to the
    # working directory); checked when the diagram is built.
    checkpoint: str = "package://miscgrasp_models/checkpoints/miscgrasp_40.safetensors"
    device: str = "cpu"
    # Cameras fused into the TSDF at each scan.
    cameras: list[str] = dc.field(default_factory=list)
    tsdf_backend: str = "open3d"
    truncation_voxels: float = 4.0
    quality_threshold: float = 0.9
    # Skip detected grasps whose fingers would close on no object voxel of the TSDF or whose
    # gripper would enter one (learning/grasp_checks.py): not part of VGN's detection.
    geometric_grasp_check: bool = False
    max_consecutive_failures: int = 2
    max_attempts: int = 12
    force_limit: float = 40.0
    observe_joints: list[float] = dc.field(
        default_factory=lambda: [3.14159265, -2.6, 2.6, -1.5707963, -1.5707963, 0.0])
    place_position: list[float] = dc.field(default_factory=lambda: [0.45, 0.42, 0.25])


@dc.dataclass
class Scenario:
    """Everything needed to build a station diagram."""

    # Seed for every random choice made while building or running the diagram.
    random_seed: int = 0
    # Default length of `miscgrasp sim` runs (s).
    simulation_duration: float = 5.0
    simulator_config: SimulatorConfig = dc.field(default_factory=_default_simulator_config)
    plant_config: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    # Models and welds, as Drake's model directives (package://miscgrasp_models/... resolves
    # offline through models/package.xml).
    directives: list[ModelDirective] = dc.field(default_factory=list)
    # Cameras by name; each camera's X_PB.base_frame is where it is mounted.
    cameras: dict[str, CameraConfig] = dc.field(default_factory=dict)
    # Driver per model instance (or per camera, for hardware cameras).
    model_drivers: dict[str, Driver] = dc.field(default_factory=dict)
    workspace: WorkspaceConfig = dc.field(default_factory=WorkspaceConfig)
    grasping: GraspingConfig = dc.field(default_factory=GraspingConfig)
    # Drake's visualization options, used when a Meshcat is passed to make_station().
    visualization: VisualizationConfig = dc.field(default_factory=VisualizationConfig)


def _key_paths(node: Any, key: str, prefix: str = "") -> list[str]:
    """Dotted paths of every mapping key named ``key`` in a raw YAML tree."""
    found = []
    if isinstance(node, dict):
        for k, v in node.items():
            path = f"{prefix}.{k}" if prefix else str(k)
            if k == key:
                found.append(path)
            found += _key_paths(v, key, path)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            found += _key_paths(v, key, f"{prefix}[{i}]")
    return found


class _TagTolerantLoader(yaml.SafeLoader):
    """Reads Drake's ``!Tag`` nodes as plain data, only to locate keys for error messages."""


def _construct_any(loader, _suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_TagTolerantLoader.add_multi_constructor("!", _construct_any)


def _explain(error: Exception, text: str, source: str) -> ScenarioError:
    message = str(error)
    match = re.search(r"The fields \['?([^'\]]+)'?\] were unknown", message)
    if match:
        field = match.group(1)
        try:
            raw = yaml.load(text, Loader=_TagTolerantLoader)
        except yaml.YAMLError:
            raw = None
        paths = _key_paths(raw, field) if raw is not None else []
        where = f" at {', '.join(paths)}" if paths else ""
        return ScenarioError(f"{source}: unknown field '{field}'{where} ({message})")
    return ScenarioError(f"{source}: {type(error).__name__}: {message}")


def load_scenario(
    filename: str | Path | None = None, *, scenario_text: str = "", defaults: "Scenario | None" = None
) -> "Scenario":
    """Loads a scenario file, then applies ``scenario_text`` (YAML) on top of it.

    Raises:
        ScenarioError: the file is missing, a field is unknown or of the wrong type; the
            message names the file and the field.
    """
    scenario = defaults if defaults is not None else Scenario()
    sources = []
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        sources.append((path.read_text(), str(path)))
    if scenario_text.strip():
        sources.append((scenario_text, "scenario_text"))
    for text, source in sources:
        try:
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except Exception as e:  # yaml_load_typed raises RuntimeError/ValueError/TypeError
            raise _explain(e, text, source) from e
    return scenario

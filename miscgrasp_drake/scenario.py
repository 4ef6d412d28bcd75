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
import math
import re
from pathlib import Path
from typing import Union

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from miscgrasp_drake import DIAGRAMS_DIR, shipped_scenario
from miscgrasp_drake.driver_configs import RealSenseDriver, RobotiqModbusDriver, Ur5RtdeDriver
from miscgrasp_drake.errors import InputValueError, UserError, check_grid, check_range
from miscgrasp_drake.grasp_protocol import GraspProtocol
from miscgrasp_drake.learning.detection import DetectionOptions
from miscgrasp_drake.learning.runtimes import check_runtime
from miscgrasp_drake.realtime import check_priority


class ScenarioError(UserError, ValueError):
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
    # Measured (benchmarks/results/rest.md, station.md): SAP at 5 ms on the compliant
    # table keeps untouched piles within 1.5 mm during a scan (lagged: 4 of 27 objects
    # drift > 5 mm, one diverges; a rigid table rocks point contacts: cones walk off) and
    # holds a carried box with sub-millimetre slip at > 1× real time.
    return MultibodyPlantConfig(
        time_step=0.005,
        contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation="sap",
    )


def _default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(target_realtime_rate=0.0, publish_every_time_step=False)


@dc.dataclass
class WristScanConfig:
    """Observe with the wrist camera: move it through ``views`` poses on a horizontal circle
    around the workspace (the paper's six-view circle, closer in so the UR5 reaches it) and
    fuse each depth frame at the pose measured at that frame (``systems/wrist_scan.py``)."""

    # The wrist camera (a simulated camera on a robot frame, or a !RealSenseDriver).
    camera: str = "wrist_camera"
    views: int = 6
    # Distance (m) of the camera from the look-at point and its angle from vertical (deg).
    radius: float = 0.45
    polar_deg: float = 25.0
    azimuth_offset_deg: float = 0.0
    # Look-at point on the workspace's vertical centre line, as a fraction of its height.
    target_height: float = 0.0


@dc.dataclass
class AsyncPerceptionConfig:
    """Fusion and inference on a worker thread, off the drivers' tick
    (``systems/async_perception.py``)."""

    enabled: bool = False
    # Simulated seconds after a request at which its result enters the diagram (the
    # diagram waits for the worker if it is not done): the same round for the same seed.
    # null: as soon as the worker is done (real time, on hardware).
    latency: float | None = 0.5
    # "thread" or "process": where the worker runs. A thread shares the interpreter lock,
    # which Open3D's fusion and the network hold for 100-300 ms at a time (the drivers'
    # ticks wait); a child process does not. Hardware: process.
    worker: str = "thread"


#: The grasp network the shipped scenarios (diagrams/*.yaml) name and a scenario without
#: ``grasping.checkpoint`` uses: the best release by the test-seed tables
#: (models/checkpoints/MODEL_CARD.md, "Which one to use").
RELEASED_CHECKPOINT = "package://miscgrasp_models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors"


@dc.dataclass
class GraspingConfig:
    """The closed loop: which network, which cameras, how to execute (see ``closed_loop``)."""

    # A checkpoint file (package://miscgrasp_models/..., absolute, or relative to the
    # working directory); checked when the diagram is built.
    checkpoint: str = RELEASED_CHECKPOINT
    device: str = "cpu"
    # Test-time turns of the detection run this many at once, one thread each (the grasps
    # are the same for every value; two cores detect four turns in 0.55–0.8 of one's time).
    turn_threads: int = 2
    # What runs the network (learning.runtimes.RUNTIMES): torch, or openvino (the network
    # compiled by OpenVINO when the diagram is built: the same grasps up to float32
    # rounding, 1.1–2× faster on two cores; needs miscgrasp_drake[openvino]), or
    # openvino-bf16 (bfloat16 where the CPU has it: ≈ 2× faster again, qualities within
    # ≈ 0.02 of float32's).
    runtime: str = "torch"
    # Cameras fused into the TSDF at each scan.
    cameras: list[str] = dc.field(default_factory=list)
    tsdf_backend: str = "open3d"
    truncation_voxels: float = 4.0
    # Detection threshold; None: the checkpoint's calibrated one (learning.checkpoint
    # .detection_threshold: with checks in ``detection``, the one calibrated on simulated
    # rounds where the checkpoint carries it), else the paper's 0.9.
    quality_threshold: float | None = None
    # How the network's volumes become grasps (learning.detection.DetectionOptions: the
    # geometric checks, the yaw refinement, the table clearance, test-time turns; the
    # defaults are the paper's detection).
    detection: DetectionOptions = dc.field(default_factory=lambda: DetectionOptions(
        max_grasps=32))
    # The grasp protocol (pre-grasp, approach, close, lift, verdicts, grip force, the
    # consecutive-failure rule): the one data generation and the benchmark use
    # (grasp_protocol.GraspProtocol; its defaults are VGN's values).
    protocol: GraspProtocol = dc.field(default_factory=GraspProtocol)
    # A round's safety cap on grasp attempts.
    max_attempts: int = 12
    observe_joints: list[float] = dc.field(
        default_factory=lambda: [3.14159265, -2.6, 2.6, -1.5707963, -1.5707963, 0.0])
    place_position: list[float] = dc.field(default_factory=lambda: [0.45, 0.42, 0.25])
    # Observe by a wrist-camera scan instead of the fixed ``cameras`` (null: fixed cameras).
    wrist_scan: WristScanConfig | None = None
    # Fusion and inference off the drivers' tick (required on hardware).
    asynchronous: AsyncPerceptionConfig = dc.field(default_factory=AsyncPerceptionConfig)


@dc.dataclass
class Scenario:
    """Everything needed to build a station diagram."""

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


def _compose(text: str):
    """The YAML node graph of ``text`` (tags kept as node tags, aliases as shared nodes), or
    None if it does not parse. Composing never expands aliases, so its size is the text's."""
    try:
        return yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError:
        return None


def _node_paths(root) -> list[tuple[str, object]]:
    """(dotted path, node) of every node reachable from ``root``, each node once (at the
    first path that reaches it): linear in the file's size even when nested aliases make the
    expanded tree exponentially large."""
    out, seen, stack = [], set(), [("", root)]
    while stack:
        path, node = stack.pop()
        if node is None or id(node) in seen:
            continue
        seen.add(id(node))
        out.append((path, node))
        if isinstance(node, yaml.MappingNode):
            for k, v in reversed(node.value):
                key = k.value if isinstance(k, yaml.ScalarNode) else "?"
                stack.append((f"{path}.{key}" if path else str(key), v))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in reversed(list(enumerate(node.value))):
                stack.append((f"{path}[{i}]", v))
    return out


def _key_paths(root, key: str) -> list[str]:
    """Dotted paths of the mapping keys named ``key`` in a composed YAML graph."""
    return [p for p, _ in _node_paths(root) if p == key or p.endswith(f".{key}")][:5]


def _value_paths(root, value: str) -> list[str]:
    """Dotted paths of the scalars whose text is ``value``."""
    return [p for p, n in _node_paths(root)
            if isinstance(n, yaml.ScalarNode) and n.value == value and p][:5]


def _explain(error: Exception, text: str, source: str) -> ScenarioError:
    """A one-line ``ScenarioError`` naming the dotted key of what ``yaml_load_typed`` refused
    (its own messages name the schema, not the place in the file)."""
    message = " ".join(str(error).split())
    match = re.search(r"The fields \['?([^'\]]+)'?\] were unknown", message)
    if match:
        field = match.group(1)
        paths = _key_paths(_compose(text), field)
        where = f" at {', '.join(paths)}" if paths else ""
        return ScenarioError(f"{source}: unknown field '{field}'{where} ({message})")
    quoted = re.findall(r"'([^']*)'", message)
    paths = [p for q in quoted for p in _value_paths(_compose(text), q)] if quoted else []
    where = f" at {', '.join(dict.fromkeys(paths))}" if paths else ""
    return ScenarioError(f"{source}{where}: {type(error).__name__}: {message}")


def _defined(path: str, texts: list[tuple[str, str]]) -> list[str]:
    """The sources whose YAML sets the dotted ``path`` (the last one wins)."""
    found = [source for text, source in texts
             if any(p == path for p, _ in _node_paths(_compose(text)))]
    return found[-1:] or [source for _, source in texts]


#: A scenario file or text larger than this is refused before it is parsed (the shipped
#: ones are 5–7 KB; PyYAML composed a 12 MB file for minutes before naming its unknown key).
MAX_SCENARIO_BYTES = 1 << 20
#: Top-level keys refused with a reason of their own.
_REFUSED_KEYS = {
    "random_seed": "nothing reads it (the demo's scene seed is `miscgrasp demo --seed N`); "
                   "remove it",
}


def _check_size(size: int, source: str) -> None:
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{source}: {size / 2**20:.1f} MiB, more than the "
                            f"{MAX_SCENARIO_BYTES / 2**20:g} MiB a scenario may hold (a scenario "
                            f"is a few KB of YAML: see diagrams/sim_ur5_robotiq.yaml)")


def _check_top_level(root, source: str) -> None:
    """Refuses an unknown top-level key before the typed load (which reads the whole text
    first): the common typo, named at once whatever the file's size."""
    if not isinstance(root, yaml.MappingNode):
        return
    fields = {f.name for f in dc.fields(Scenario)}
    for k, _ in root.value:
        key = k.value if isinstance(k, yaml.ScalarNode) else None
        if key in _REFUSED_KEYS:
            raise ScenarioError(f"{source}: {key}: {_REFUSED_KEYS[key]}")
        if key is not None and key not in fields:
            raise ScenarioError(f"{source}: unknown field {key!r} at {key} (a scenario's "
                                f"fields: {', '.join(sorted(fields))})")


def validate_scenario(scenario: "Scenario") -> None:
    """Refuses values no station can use; the message names the dotted field.

    Raises:
        InputValueError: ``field`` is the dotted path (``workspace.size``).
    """
    ws, g = scenario.workspace, scenario.grasping

    def rng(path, value, **kw):
        check_range(path, value, field=path, **kw)

    rng("simulation_duration", scenario.simulation_duration, lo=0)
    rng("workspace.size", ws.size, lo=0, lo_open=True)
    check_grid("workspace.resolution", ws.resolution, field="workspace.resolution")
    if g.quality_threshold is not None:
        rng("grasping.quality_threshold", g.quality_threshold, lo=0, hi=1)
    rng("grasping.truncation_voxels", g.truncation_voxels, lo=0, lo_open=True)
    for part in (g.protocol, g.detection):
        try:
            part.validate()
        except ValueError as e:
            field = str(e).split()[0]
            raise InputValueError(f"grasping.{e}", field=f"grasping.{field}") from None
    rng("grasping.max_attempts", g.max_attempts, lo=1, integer=True)
    rng("grasping.turn_threads", g.turn_threads, lo=1, integer=True)
    check_runtime(g.runtime, "grasping.runtime")
    for name, values, n in (("grasping.observe_joints", g.observe_joints, 6),
                            ("grasping.place_position", g.place_position, 3)):
        if len(values) != n:
            raise InputValueError(f"{name} must have {n} values, got {len(values)}", field=name)
        for i, v in enumerate(values):
            rng(f"{name}[{i}]", v)
    known = set(scenario.cameras) | set(scenario.model_drivers)
    unknown = [c for c in g.cameras if c not in known]
    if unknown:  # refused even while the wrist scan, not these cameras, observes
        raise InputValueError(f"grasping.cameras: unknown camera(s) {unknown} (the "
                              f"scenario's cameras: {sorted(scenario.cameras)})",
                              field="grasping.cameras")
    if g.wrist_scan is not None and g.wrist_scan.camera not in known:
        raise InputValueError(f"grasping.wrist_scan.camera: unknown camera "
                              f"{g.wrist_scan.camera!r} (the scenario's cameras: "
                              f"{sorted(scenario.cameras)})", field="grasping.wrist_scan.camera")
    if g.wrist_scan is not None:
        w = g.wrist_scan
        rng("grasping.wrist_scan.views", w.views, lo=1, integer=True)
        rng("grasping.wrist_scan.radius", w.radius, lo=0, lo_open=True)
        rng("grasping.wrist_scan.polar_deg", w.polar_deg, lo=0, hi=80)
    if g.asynchronous.worker not in ("thread", "process"):
        raise InputValueError(f"grasping.asynchronous.worker must be 'thread' or 'process', "
                              f"not {g.asynchronous.worker!r}")
    if g.asynchronous.latency is not None:
        rng("grasping.asynchronous.latency", g.asynchronous.latency, lo=0, lo_open=True)
    for key, driver in scenario.model_drivers.items():
        if isinstance(driver, Ur5RtdeDriver):
            # At load, not at connect: a bad value must not wait for the cell to be reached.
            check_priority(f"model_drivers.{key}.realtime_priority", driver.realtime_priority)
    lo, hi = 20.0, 235.0  # the 2F-85's range (N per pad)
    for key, driver in scenario.model_drivers.items():
        if isinstance(driver, SimGripperDriver):
            p = f"model_drivers.{key}"
            rng(f"{p}.min_force", driver.min_force, lo=0, lo_open=True)
            rng(f"{p}.max_force", driver.max_force, lo=driver.min_force)
            rng(f"{p}.max_speed", driver.max_speed, lo=0, lo_open=True)
            rng(f"{p}.initial_opening", driver.initial_opening, lo=0, hi=0.085)
            lo, hi = driver.min_force, driver.max_force
    force = g.protocol.force_limit
    if not (math.isfinite(force) and lo <= force <= hi):
        raise InputValueError(f"grasping.protocol.force_limit must be within the gripper's "
                              f"{lo:g}–{hi:g} N per pad, got {force:g} (the driver would clamp "
                              f"it)", field="grasping.protocol.force_limit")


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
        if path.is_dir():
            raise ScenarioError(f"scenario {path}: is a directory, not a file")
        if not path.is_file():
            shipped = shipped_scenario(path)
            if shipped is None:
                names = ", ".join(sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml")))
                raise ScenarioError(f"scenario file not found: {path} (the shipped "
                                    f"scenarios, by name: {names})")
            path = shipped
        try:
            _check_size(path.stat().st_size, f"scenario {path}")
            sources.append((path.read_text(), str(path)))
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError(f"scenario {path}: cannot read it ({e})") from e
        if not sources[-1][0].strip():
            raise ScenarioError(f"scenario {path}: the file is empty (a scenario is a YAML "
                                f"mapping: see diagrams/sim_ur5_robotiq.yaml)")
    if scenario_text.strip():
        _check_size(len(scenario_text.encode()), "scenario_text")
        sources.append((scenario_text, "scenario_text"))
    for text, source in sources:
        root = _compose(text)
        if root is not None and not isinstance(root, yaml.MappingNode):
            raise ScenarioError(f"{source}: a scenario is a YAML mapping (key: value lines), "
                                f"got a {root.id}")
        _check_top_level(root, source)
        try:
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except Exception as e:  # yaml_load_typed raises RuntimeError/ValueError/TypeError
            raise _explain(e, text, source) from e
    try:
        validate_scenario(scenario)
    except InputValueError as e:
        where = ", ".join(_defined(e.field, sources)) if sources else "scenario"
        raise ScenarioError(f"{where}: {e}") from e
    return scenario

"""The station's port contract, shared by the simulated and the hardware station and the tests.

A port is described by its name (``{camera}`` stands for each camera's name), whether it is a
vector or an abstract port, and its size (vector) or value type name (abstract). ``list_ports``
in ``hardware/station_hw.py`` reports diagrams in the same ``(kind, size-or-type)`` form that
``expected_ports`` returns, so two stations compare with ``==``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class PortSpec:
    """One exported port: ``name`` may contain ``{camera}``; ``shape`` is a size or type name."""

    name: str
    shape: int | str
    doc: str = ""

    @property
    def is_vector(self) -> bool:
        return isinstance(self.shape, int)


#: Port names, one constant each: stations, the closed loop and the tests name ports by these.
#: A ``{camera}`` name is filled in by :func:`camera_port`.
UR5_POSITION = "ur5.position"
GRIPPER_POSITION = "gripper.position"
GRIPPER_FORCE_LIMIT = "gripper.force_limit"
UR5_POSITION_MEASURED = "ur5.position_measured"
UR5_VELOCITY_ESTIMATED = "ur5.velocity_estimated"
UR5_STATE_ESTIMATED = "ur5.state_estimated"
GRIPPER_POSITION_MEASURED = "gripper.position_measured"
GRIPPER_OBJECT_DETECTED = "gripper.object_detected"
CAMERA_RGB_IMAGE = "{camera}.rgb_image"
CAMERA_DEPTH_IMAGE = "{camera}.depth_image"
CAMERA_LABEL_IMAGE = "{camera}.label_image"
CAMERA_X_WC = "{camera}.X_WC"
CAMERA_INFO = "{camera}.camera_info"
BODY_POSES = "body_poses"
QUERY_OBJECT = "query_object"


def camera_port(pattern: str, camera: str) -> str:
    """The name of one camera's port: ``camera_port(CAMERA_X_WC, "left") == "left.X_WC"``."""
    return pattern.format(camera=camera)


STATION_INPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec(UR5_POSITION, 6, "commanded joint positions (rad)"),
    PortSpec(GRIPPER_POSITION, 1, "commanded opening (m), 0 to 0.085"),
    PortSpec(GRIPPER_FORCE_LIMIT, 1, "grip force limit (N)"),
)

STATION_OUTPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec(UR5_POSITION_MEASURED, 6, "joint positions (rad)"),
    PortSpec(UR5_VELOCITY_ESTIMATED, 6, "joint velocities (rad/s)"),
    PortSpec(UR5_STATE_ESTIMATED, 12, "q then v"),
    PortSpec(GRIPPER_POSITION_MEASURED, 1, "opening (m)"),
    PortSpec(GRIPPER_OBJECT_DETECTED, 1, "1.0 when the jaws stopped on an object, else 0.0"),
    PortSpec(CAMERA_RGB_IMAGE, "ImageRgba8U"),
    PortSpec(CAMERA_DEPTH_IMAGE, "ImageDepth32F", "metres; 0 or NaN = no data"),
    PortSpec(CAMERA_LABEL_IMAGE, "ImageLabel16I", "hardware: all RenderLabel.kEmpty"),
    PortSpec(CAMERA_X_WC, "RigidTransform", "optical frame (z fwd, x right, y down) in W"),
    PortSpec(CAMERA_INFO, "CameraInfo"),
)

#: Model outputs (from the plant) rather than driver outputs; the hardware station gets them
#: from a robot-only plant posed by the measured joints (``hardware/model_ports.py``).
STATION_MODEL_OUTPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec(BODY_POSES, "list"),
    PortSpec(QUERY_OBJECT, "QueryObject"),
)

INPUT = "input"
OUTPUT = "output"


def port_kind(direction: str, shape: int | str) -> str:
    """The kind string used by ``expected_ports`` and ``list_ports``: e.g. 'input vector'."""
    return f"{direction} {'vector' if isinstance(shape, int) else 'abstract'}"


def expected_ports(
    cameras: Iterable[str], *, include_model_ports: bool = False
) -> dict[str, tuple[str, int | str]]:
    """The contract for the given camera names as ``{name: (kind, size-or-type-name)}``."""
    cameras = list(cameras)
    result: dict[str, tuple[str, int | str]] = {}
    outputs = STATION_OUTPUT_PORTS + (STATION_MODEL_OUTPUT_PORTS if include_model_ports else ())
    for direction, specs in ((INPUT, STATION_INPUT_PORTS), (OUTPUT, outputs)):
        for spec in specs:
            names = (
                [spec.name.format(camera=c) for c in cameras]
                if "{camera}" in spec.name
                else [spec.name]
            )
            for name in names:
                result[name] = (port_kind(direction, spec.shape), spec.shape)
    return result

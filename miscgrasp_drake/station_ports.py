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


STATION_INPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec("ur5.position", 6, "commanded joint positions (rad)"),
    PortSpec("gripper.position", 1, "commanded opening (m), 0 to 0.085"),
    PortSpec("gripper.force_limit", 1, "grip force limit (N)"),
)

STATION_OUTPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec("ur5.position_measured", 6, "joint positions (rad)"),
    PortSpec("ur5.velocity_estimated", 6, "joint velocities (rad/s)"),
    PortSpec("ur5.state_estimated", 12, "q then v"),
    PortSpec("gripper.position_measured", 1, "opening (m)"),
    PortSpec("gripper.object_detected", 1, "1.0 when the jaws stopped on an object, else 0.0"),
    PortSpec("{camera}.rgb_image", "ImageRgba8U"),
    PortSpec("{camera}.depth_image", "ImageDepth32F", "metres; 0 or NaN = no data"),
    PortSpec("{camera}.label_image", "ImageLabel16I", "hardware: all RenderLabel.kEmpty"),
    PortSpec("{camera}.X_WC", "RigidTransform", "optical frame (z fwd, x right, y down) in W"),
    PortSpec("{camera}.camera_info", "CameraInfo"),
)

#: Model outputs (from the plant) rather than driver outputs; the hardware station gets them
#: from a robot-only plant posed by the measured joints (``hardware/model_ports.py``).
STATION_MODEL_OUTPUT_PORTS: tuple[PortSpec, ...] = (
    PortSpec("body_poses", "list"),
    PortSpec("query_object", "QueryObject"),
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

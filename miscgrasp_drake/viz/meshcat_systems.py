"""Meshcat drawing: the fused TSDF surface, grasp candidates coloured by quality, the chosen
grasp. Meshcat is always passed in, never global."""

from __future__ import annotations

import os

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Meshcat, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem

from miscgrasp_drake.geometry import GripperSpec

#: Environment variable naming the interface Meshcat listens on (``miscgrasp demo
#: --meshcat-host`` sets it); unset: the loopback only.
MESHCAT_HOST_ENV = "MISCGRASP_MESHCAT_HOST"


def meshcat_host() -> str:
    """Where Meshcat listens: ``$MISCGRASP_MESHCAT_HOST``, else ``localhost`` (Drake's own
    default, ``*``, would serve every interface)."""
    return os.environ.get(MESHCAT_HOST_ENV) or "localhost"


def make_meshcat() -> Meshcat:
    """A Meshcat server on :func:`meshcat_host`, on the first free port from 7000."""
    from pydrake.geometry import MeshcatParams

    return Meshcat(MeshcatParams(host=meshcat_host(), port=None))


def quality_color(q: float) -> Rgba:
    """Red (0.5) → yellow → green (1.0)."""
    s = float(np.clip((q - 0.5) / 0.5, 0.0, 1.0))
    return Rgba(1.0 - s, 0.3 + 0.7 * s, 0.1, 0.9)


def draw_grasp(meshcat: Meshcat, path: str, grasp, color: Rgba,
               gripper: GripperSpec | None = None) -> None:
    """A two-finger gripper outline at the grasp pose (palm bar and two fingers)."""
    g = gripper or GripperSpec()
    w = max(float(grasp.width), 0.01)
    X = RigidTransform(RotationMatrix(np.asarray(grasp.rotation)), np.asarray(grasp.position))
    t = 0.004
    parts = {
        "palm": (Box(t, w + 2 * t, t), [0, 0, -t / 2]),
        "left": (Box(t, t, g.finger_depth), [0, w / 2 + t / 2, g.finger_depth / 2]),
        "right": (Box(t, t, g.finger_depth), [0, -w / 2 - t / 2, g.finger_depth / 2]),
        "stem": (Box(t, t, 0.03), [0, 0, -0.015 - t]),
    }
    for name, (shape, p) in parts.items():
        meshcat.SetObject(f"{path}/{name}", shape, color)
        meshcat.SetTransform(f"{path}/{name}", X @ RigidTransform(p))


def draw_grasps(meshcat: Meshcat, path: str, grasps, *, max_grasps: int = 12) -> None:
    meshcat.Delete(path)
    for k, grasp in enumerate(list(grasps)[:max_grasps]):
        draw_grasp(meshcat, f"{path}/{k:02d}", grasp, quality_color(grasp.quality))


class GraspVisualizer(LeafSystem):
    """Publishes the TSDF surface and the detected grasps to Meshcat when they change.

    .. pydrake_system::

        name: GraspVisualizer
        input_ports:
        - point_cloud
        - grasps
        - mode
    """

    def __init__(self, meshcat: Meshcat, *, period: float = 0.25, prefix: str = "miscgrasp"):
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self.DeclareAbstractInputPort("point_cloud", AbstractValue.Make(PointCloud()))
        self.DeclareAbstractInputPort("grasps", AbstractValue.Make(object()))
        self.DeclareVectorInputPort("mode", 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self._last = {}  # what was drawn last: only a cache of Meshcat's scene, not state

    def _publish(self, context):
        from miscgrasp_drake.systems.grasp_executive import Mode

        mode = int(self.get_input_port(2).Eval(context)[0])
        if mode != Mode.INFER:  # new volumes exist only right after a scan
            return
        cloud = self.get_input_port(0).Eval(context)
        detections = self.get_input_port(1).Eval(context)
        if self._last.get("cloud") is not cloud and cloud.size() > 0:
            self._meshcat.SetObject(f"{self._prefix}/tsdf_surface", cloud, point_size=0.004,
                                    rgba=Rgba(0.2, 0.5, 0.9, 1.0))
            self._last["cloud"] = cloud
        if self._last.get("grasps") is not detections:
            draw_grasps(self._meshcat, f"{self._prefix}/grasps", detections.grasps)
            self._last["grasps"] = detections

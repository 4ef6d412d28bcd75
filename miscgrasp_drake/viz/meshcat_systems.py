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


#: Seconds a host name may take to resolve before ``make_meshcat`` gives up (a name that
#: does not resolve blocked Drake's Meshcat for good).
RESOLVE_TIMEOUT_S = 5.0


def _where(host: str) -> str:
    return f"Meshcat host {host!r} (--meshcat-host, ${MESHCAT_HOST_ENV})"


def check_meshcat_host(host: str, timeout_s: float | None = None) -> None:
    """Resolves ``host`` (a name, an address, ``*`` for every interface) within
    ``timeout_s`` (default ``RESOLVE_TIMEOUT_S``), on a daemon thread so that a resolver
    that never answers cannot block.

    Raises:
        UserError: one line naming the host and why it cannot be used.
    """
    import socket
    import threading

    from miscgrasp_drake.errors import UserError

    if host in ("*", "", "localhost"):
        return
    timeout_s = RESOLVE_TIMEOUT_S if timeout_s is None else timeout_s
    result: dict = {}

    def resolve() -> None:
        try:
            result["ok"] = socket.getaddrinfo(host, None)
        except (OSError, UnicodeError) as e:
            result["error"] = e

    thread = threading.Thread(target=resolve, name="meshcat-resolve", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise UserError(f"{_where(host)}: did not resolve within {timeout_s:g} s; give an "
                        f"address (e.g. 127.0.0.1) or a name this machine resolves")
    if "error" in result:
        e = result["error"]
        reason = getattr(e, "strerror", None) or str(e)
        raise UserError(f"{_where(host)}: not a host name this machine resolves ({reason})")


def make_meshcat() -> Meshcat:
    """A Meshcat server on :func:`meshcat_host`, on the first free port from 7000; a host
    that does not resolve (within ``RESOLVE_TIMEOUT_S``) or where no port opens is a
    ``UserError``."""
    from pydrake.geometry import MeshcatParams

    from miscgrasp_drake.errors import UserError

    host = meshcat_host()
    check_meshcat_host(host)
    try:
        return Meshcat(MeshcatParams(host=host, port=None))
    except RuntimeError as e:
        raise UserError(f"{_where(host)}: Meshcat could not listen there "
                        f"({' '.join(str(e).split())[:200]})") from None


#: Outcome colours of a chosen grasp (the demo's legend says the same).
OUTCOME_COLORS = {
    "SUCCESS": Rgba(0.1, 0.8, 0.2, 1.0),
    "MISS": Rgba(0.9, 0.1, 0.1, 1.0),
    "DROPPED": Rgba(1.0, 0.55, 0.0, 1.0),
}
CHOSEN_COLOR = Rgba(0.1, 0.6, 1.0, 1.0)  # the grasp being executed, outcome not yet known
CANDIDATE_THICKNESS = 0.006  # m: bars of a candidate's outline (readable at the demo's view)
CHOSEN_THICKNESS = 0.010


def quality_color(q: float) -> Rgba:
    """A candidate's colour: dark violet (quality 0.5) → light lavender (1.0); apart from the
    chosen grasp's blue and the outcome colours."""
    s = float(np.clip((q - 0.5) / 0.5, 0.0, 1.0))
    return Rgba(0.3 + 0.6 * s, 0.1 + 0.65 * s, 0.45 + 0.55 * s, 0.9)


def draw_grasp(meshcat: Meshcat, path: str, grasp, color: Rgba,
               gripper: GripperSpec | None = None, *,
               thickness: float = CANDIDATE_THICKNESS) -> None:
    """A two-finger gripper outline at the grasp pose (palm bar, two fingers and a stem)."""
    g = gripper or GripperSpec()
    w = max(float(grasp.width), 0.01)
    X = RigidTransform(RotationMatrix(np.asarray(grasp.rotation)), np.asarray(grasp.position))
    t = float(thickness)
    parts = {
        "palm": (Box(t, w + 2 * t, t), [0, 0, -t / 2]),
        "left": (Box(t, t, g.finger_depth), [0, w / 2 + t / 2, g.finger_depth / 2]),
        "right": (Box(t, t, g.finger_depth), [0, -w / 2 - t / 2, g.finger_depth / 2]),
        "stem": (Box(t, t, 0.04), [0, 0, -0.02 - t]),
    }
    for name, (shape, p) in parts.items():
        meshcat.SetObject(f"{path}/{name}", shape, color)
        meshcat.SetTransform(f"{path}/{name}", X @ RigidTransform(p))


def draw_grasps(meshcat: Meshcat, path: str, grasps, *, max_grasps: int = 12) -> None:
    meshcat.Delete(path)
    for k, grasp in enumerate(list(grasps)[:max_grasps]):
        draw_grasp(meshcat, f"{path}/{k:02d}", grasp, quality_color(grasp.quality))


def show_between(meshcat: Meshcat, path: str, start: float, end: float | None = None) -> None:
    """``path`` visible from ``start`` to ``end`` (s; None: to the end) of the recording, when
    one is running, and hidden before and after (the live view: as at ``end``)."""
    meshcat.SetProperty(path, "visible", False, 0.0)
    meshcat.SetProperty(path, "visible", True, float(start))
    if end is not None and end > start:
        meshcat.SetProperty(path, "visible", False, float(end))


class _AttemptGrasp:
    def __init__(self, attempt: dict):
        self.rotation = np.asarray(attempt["rotation"], float)
        self.position = np.asarray(attempt["position"], float)
        self.width = float(attempt["width"])


def draw_attempts(meshcat: Meshcat, attempts: list[dict], *, end_time: float,
                  prefix: str = "miscgrasp") -> None:
    """Each attempt's chosen grasp into the recording: blue while it runs, then in its
    outcome's colour (``OUTCOME_COLORS``) until the next attempt starts."""
    meshcat.Delete(f"{prefix}/attempts")
    starts = [a["time"] for a in attempts] + [end_time]
    for k, a in enumerate(attempts):
        if a.get("rotation") is None:  # nothing was tried (UNREACHABLE)
            continue
        grasp, path = _AttemptGrasp(a), f"{prefix}/attempts/{k + 1:02d}"
        done = a.get("end_time")
        draw_grasp(meshcat, f"{path}/running", grasp, CHOSEN_COLOR, thickness=CHOSEN_THICKNESS)
        show_between(meshcat, f"{path}/running", a["time"], done if done is not None else None)
        if done is not None and a["outcome"] in OUTCOME_COLORS:
            draw_grasp(meshcat, f"{path}/outcome", grasp, OUTCOME_COLORS[a["outcome"]],
                       thickness=CHOSEN_THICKNESS)
            last = k + 1 == len(attempts)  # the last outcome stays to the end
            show_between(meshcat, f"{path}/outcome", done,
                         None if last else max(starts[k + 1], done + 0.5))


def frame_workspace(meshcat: Meshcat, workspace, *, robot_base=(0.0, 0.0, 0.0),
                    place_position=None, distance: float = 1.0) -> None:
    """Points Meshcat's camera at the workspace and the arm (instead of the whole ground
    plane): from the front right, above the table, ``distance`` (m) from a target between
    the robot's base, the workspace and the place position."""
    lo = np.asarray(workspace.origin, float)
    centre = lo + np.array([0.5, 0.5, 0.25]) * workspace.size
    points = [centre, np.asarray(robot_base, float)]
    if place_position is not None:
        points.append(np.asarray(place_position, float))
    target = np.mean(points, axis=0)
    direction = np.array([1.0, -0.8, 0.75])
    camera = target + distance * direction / np.linalg.norm(direction)
    meshcat.SetCameraPose(camera, target)
    # Drake's contact-force lines (metres per 10 N) would cross the whole view; the Controls
    # menu can show them again.
    meshcat.SetProperty("/drake/contact_forces", "visible", False)


def with_story_overlay(html: str, title: str, table: str) -> str:
    """Meshcat's static HTML with the round's printed table (and a legend) overlaid, so the
    recording and the terminal tell the same story."""
    import html as html_lib

    legend = ("candidates of a scan: dark violet (quality 0.5) to light lavender (1.0); the "
              "chosen grasp: blue while it runs, then green SUCCESS, red MISS, orange DROPPED")
    box = (
        '<div id="miscgrasp-story" style="position: fixed; left: 8px; bottom: 8px; '
        'z-index: 10; max-width: calc(100vw - 36px); overflow-x: auto; padding: 6px 10px; '
        'background: rgba(255,255,255,0.85);'
        ' font: 12px/1.35 monospace; color: #111; border-radius: 4px; pointer-events: none">'
        f"<b>{html_lib.escape(title)}</b><pre style=\"margin: 4px 0\">{html_lib.escape(table)}"
        f"</pre><i>{html_lib.escape(legend)}</i></div>\n")
    i = html.rfind("</body>")
    return html[:i] + box + html[i:] if i >= 0 else html + box


class GraspVisualizer(LeafSystem):
    """Publishes each scan's TSDF surface and detected grasps to Meshcat.

    .. pydrake_system::

        name: GraspVisualizer
        input_ports:
        - point_cloud
        - grasps
        - mode

    Each scan goes to its own folder (``<prefix>/scans/NN``), shown in a recording from its
    time to the next scan's. ``period`` should be the executive's: the executive is in
    ``INFER`` for one of its periods, and a slower publish would miss scans.
    """

    def __init__(self, meshcat: Meshcat, *, period: float = 0.05, prefix: str = "miscgrasp",
                 max_grasps: int = 12):
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self._max_grasps = max_grasps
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
        if self._last.get("grasps") is detections:
            return
        t = context.get_time()
        scans = self._last.get("scans", 0)
        if scans == 0:
            self._meshcat.Delete(f"{self._prefix}/scans")
        else:
            self._meshcat.SetProperty(f"{self._prefix}/scans/{scans - 1:02d}", "visible",
                                      False, t)
        path = f"{self._prefix}/scans/{scans:02d}"
        if cloud.size() > 0:
            self._meshcat.SetObject(f"{path}/tsdf_surface", cloud, point_size=0.004,
                                    rgba=Rgba(0.2, 0.5, 0.9, 1.0))
        draw_grasps(self._meshcat, f"{path}/grasps", detections.grasps,
                    max_grasps=self._max_grasps)
        show_between(self._meshcat, path, t)
        self._last.update(grasps=detections, scans=scans + 1)

"""``AsyncPerception``: capture depth frames in the tick, fuse and infer on a worker (thread or process).

The synchronous pair ``TsdfFusion`` → ``GraspInference`` integrates and runs the network
inside the diagram's events: 0.2–0.6 s on a CPU, during which no driver ticks (the UR
driver's host watchdog allows 50 ms). Here the tick only copies the frames; the fusion of a
whole scan, its surface points and the planner run on an ``AsyncWorker`` thread, and the
result enters the Context as state when the system decides (see ``latency``).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import logging
import time
from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import CameraInfo

from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.perception.rigs import CameraIntrinsics
from miscgrasp_drake.perception.tsdf import fuse_views, vgn_grid
from miscgrasp_drake.systems.async_worker import AsyncWorker
from miscgrasp_drake.systems.grasp_inference import GraspDetections
from miscgrasp_drake.systems.tsdf_fusion import (
    DRAKE_VTK_PIXEL_OFFSET,
    IDLE,
    INTEGRATE,
    PROCESS,
    RESET,
    declare_camera_inputs,
    read_command,
    read_intrinsics,
    surface_point_cloud,
)

logger = logging.getLogger(__name__)



@dc.dataclass(frozen=True)
class Frame:
    """One captured depth frame: image (m), intrinsics and the camera pose X_WC (4×4) read
    in the same tick."""

    depth: np.ndarray
    intrinsics: CameraIntrinsics
    X_WC: np.ndarray


@dc.dataclass(frozen=True)
class PerceptionResult:
    """What a job computed from one scan's frames."""

    tsdf: np.ndarray
    points: np.ndarray  # (n, 3) surface points, world frame
    normals: np.ndarray  # (n, 3)
    detections: GraspDetections
    fusion_time: float  # wall seconds of the job's fusion
    job_time: float  # wall seconds of the whole job


@dc.dataclass(frozen=True)
class PerceptionState:
    """The system's abstract state."""

    scan: int = 0  # RESET commands seen (the scan being captured)
    frames: tuple = ()  # Frames of this scan
    job: int = 0  # id of the submitted job (0: none pending)
    job_scan: int = 0  # the scan that job belongs to
    requested_at: float = 0.0  # simulated time of the request
    result: PerceptionResult | None = None
    result_scan: int = 0  # the scan ``result`` belongs to
    last_command: int = IDLE

    def __deepcopy__(self, memo) -> PerceptionState:
        # Drake clones every abstract state of the diagram (``copy.deepcopy`` for a Python
        # value) before each unrestricted update, 125 times a second: a scan's six depth
        # frames and its result are ~8 MB, 1.2 ms a clone in the drivers' thread (measured
        # here). The state is immutable (frozen, updated with ``dc.replace``, its arrays
        # read-only), so a clone may share it.
        return self


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array`` made read-only (the state shares it between clones; see PerceptionState)."""
    array.flags.writeable = False
    return array


#: The detector of this process when it is an ``AsyncPerception`` worker process.
_CHILD_DETECT: list = []


def _child_setup(detect) -> None:
    """Runs once in a worker process: keeps the (unpickled) detector for every job.

    Its priority is left alone: a niced child starved on a saturated machine (no scan result
    within 30 s of real time beside four busy processes on two cores), and the executive
    waits for it. Give the drivers' process its own cores instead. Nor does it inherit the
    diagram thread's real-time priority (``Ur5RtdeDriver.realtime_priority``): the worker
    starts at SCHED_OTHER (``AsyncWorker``)."""
    _CHILD_DETECT[:] = [detect]


def _child_job(frames, job_args: dict) -> PerceptionResult:
    return fuse_and_detect(frames, detect=_CHILD_DETECT[0], **job_args)


def fuse_and_detect(frames, *, workspace: Workspace, backend: str, truncation_voxels: float,
                    device, detect: Callable[[np.ndarray], GraspDetections]
                    ) -> PerceptionResult:
    """The job: a TSDF of ``frames``, its surface, and ``detect`` on it (pure)."""
    start = time.perf_counter()
    fuser = fuse_views([f.depth for f in frames], [f.intrinsics for f in frames],
                       [f.X_WC for f in frames], backend=backend, workspace=workspace,
                       truncation_voxels=truncation_voxels, device=device)
    tsdf = vgn_grid(fuser.state())
    points, normals = fuser.point_cloud_with_floor()
    fused = time.perf_counter()
    detections = detect(tsdf)
    return PerceptionResult(tsdf, np.asarray(points), np.asarray(normals), detections,
                            fused - start, time.perf_counter() - start)


class AsyncPerception(LeafSystem):
    """Captures each view's depth frames in the tick; fuses a scan and infers on a worker.

    .. pydrake_system::

        name: AsyncPerception
        input_ports:
        - depth_image_0
        - X_WC_0
        - camera_info_0
        - ...
        - depth_image_{N-1}
        - X_WC_{N-1}
        - camera_info_{N-1}
        - command
        output_ports:
        - tsdf
        - point_cloud
        - grasps
        - status

    The inputs are ``TsdfFusion``'s (an ``ImageDepth32F`` in m, the optical frame's
    ``RigidTransform`` X_WC read in the same tick, the ``CameraInfo``). ``command`` is
    sampled every ``update_period`` and acts when its value changes: ``RESET`` (2) starts a
    new scan (drops its frames), ``INTEGRATE`` (1) copies the current frame of every camera
    with its pose, ``PROCESS`` (3) submits the scan's frames to the worker, ``IDLE`` (0)
    does nothing. The tick does no more than that copy: the fusion, the surface and the
    planner (``detect``) run on the worker (``worker``: a thread, or a child process).

    A result enters the Context (abstract state) at a periodic update: with ``latency`` a
    number, at the first one at least ``latency`` simulated seconds after the request,
    waiting for the worker there if it is not done (the same inputs give the same round,
    however fast the machine: simulation); with ``latency`` None, at the first one after the
    worker is done (real time: hardware, where nothing may wait). The outputs come from that
    state: ``tsdf`` (N³, VGN convention), ``point_cloud`` (surface xyz and normals, world
    frame, with ``TsdfFusion``'s floor crossings), ``grasps`` (a ``GraspDetections`` whose ``scan`` attribute is the number of the
    scan it belongs to: 1 for the first RESET's, 0 before any result) and ``status`` =
    [scan, frames captured, job pending (0/1), scan of the result]. A job's exception is
    raised from the update that applies it (it stops the simulator; on hardware the drivers
    then hold and their robot-side watchdogs stop the arm). The state is immutable and its
    arrays (frames, ``tsdf``, surface) are read-only: Drake's clones of it share them instead
    of copying ~8 MB each tick; copy an output before changing it.

    Args:
        num_cameras: cameras captured at each INTEGRATE (≥ 1).
        workspace: the TSDF's placement, size and resolution.
        detect: TSDF → ``GraspDetections`` (e.g. ``GraspInference.detect``), run on the
            worker.
        backend, truncation_voxels, device, depth_range, pixel_offset, camera_infos: as
            ``TsdfFusion`` (``camera_infos``: intrinsics for unconnected ``camera_info_i``).
        latency: simulated seconds from request to result, or None (see above).
        update_period: how often ``command`` is sampled and results are looked for (s).
        worker: ``"thread"`` or ``"process"``. A thread shares the interpreter lock, which
            Open3D's fusion and the network hold for 100–300 ms at a time, so the drivers'
            ticks wait for it; a child process (``spawn``; ``detect`` must be picklable, e.g.
            ``GraspInference.detector``) does not. The child starts at the first scan.
            Either runs at SCHED_OTHER when the diagram's thread runs SCHED_FIFO
            (``Ur5RtdeDriver.realtime_priority``). A thread still holds the interpreter
            lock against that loop: only the process worker met the 50 ms watchdog at
            SCHED_FIFO on a loaded host (``benchmarks/results/tick_gaps.md``).
    """

    def __init__(self, *, num_cameras: int, workspace: Workspace,
                 detect: Callable[[np.ndarray], GraspDetections], backend: str = "open3d",
                 truncation_voxels: float = 4.0, device=None, latency: float | None = 0.5,
                 update_period: float = 0.05, depth_range: tuple[float, float] = (0.1, 10.0),
                 pixel_offset: float = DRAKE_VTK_PIXEL_OFFSET,
                 camera_infos: list[CameraInfo] | None = None, worker: str = "thread"):
        super().__init__()
        if num_cameras < 1:
            raise ValueError(f"AsyncPerception needs at least one camera, got {num_cameras}")
        if camera_infos is not None and len(camera_infos) != num_cameras:
            raise ValueError(f"camera_infos has {len(camera_infos)} entries for "
                             f"{num_cameras} cameras")
        self._camera_infos = list(camera_infos) if camera_infos is not None else None
        if latency is not None and not latency > 0:
            raise ValueError(f"latency must be positive or None, got {latency}")
        self._n = num_cameras
        self._workspace = workspace
        self._latency = latency
        self._depth_range = (float(depth_range[0]), float(depth_range[1]))
        self._pixel_offset = float(pixel_offset)
        if worker not in ("thread", "process"):
            raise ValueError(f"worker must be 'thread' or 'process', got {worker!r}")
        self._job_args = dict(workspace=workspace, backend=backend,
                              truncation_voxels=truncation_voxels, device=device)
        self._detect = detect
        self._worker = (AsyncWorker("perception", process=True, setup=_child_setup,
                                    setup_args=(detect,))
                        if worker == "process" else AsyncWorker("perception"))
        self._depth, self._pose, self._info = declare_camera_inputs(self, num_cameras)
        self._command = self.DeclareVectorInputPort("command", BasicVector(1))
        self._state = self.DeclareAbstractState(AbstractValue.Make(PerceptionState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(update_period, 0.0, self._update)
        n = workspace.resolution
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "tsdf", lambda: AbstractValue.Make(np.zeros((n, n, n), np.float32)),
            self._calc_tsdf, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "point_cloud",
            lambda: AbstractValue.Make(PointCloud(0, Fields(BaseField.kXYZs | BaseField.kNormals))),
            self._calc_cloud, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "grasps", lambda: AbstractValue.Make(GraspDetections()), self._calc_grasps,
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", 4, self._calc_status, prerequisites_of_calc=deps)

    @property
    def latency(self) -> float | None:
        return self._latency

    @property
    def worker(self) -> str:
        """``"thread"`` or ``"process"``."""
        return "process" if self._worker.process else "thread"

    def state(self, context) -> PerceptionState:
        """The ``PerceptionState`` held in ``context``."""
        return context.get_abstract_state(self._state).get_value()

    def close(self) -> None:
        """Stops the worker thread or process (after its current job)."""
        self._worker.close()

    # ---- the update -----------------------------------------------------------------------

    def _capture(self, context) -> tuple[Frame, ...]:
        frames = []
        for i in range(self._n):
            image = self._depth[i].Eval(context)
            K = read_intrinsics("AsyncPerception", self._info[i], context,
                                self._camera_infos[i] if self._camera_infos else None, i,
                                self._depth_range, self._pixel_offset)
            frames.append(Frame(_read_only(np.array(image.data, np.float32, copy=True)), K,
                                _read_only(self._pose[i].Eval(context).GetAsMatrix4())))
        return tuple(frames)

    def _update(self, context, state) -> None:
        s = self.state(context)
        t = context.get_time()
        changed = {}
        cmd = read_command(self._command, context)
        if cmd != s.last_command:
            changed["last_command"] = cmd
            if cmd == RESET:
                changed.update(scan=s.scan + 1, frames=())
                self._worker.warm_up()  # a child process is ready by the scan's end
            elif cmd == INTEGRATE:
                changed["frames"] = s.frames + self._capture(context)
            elif cmd == PROCESS:
                if s.job:
                    raise RuntimeError("AsyncPerception: PROCESS while a job is pending")
                job = self._submit(s.frames)
                changed.update(job=job, job_scan=s.scan, requested_at=t)
            elif cmd != IDLE:
                logger.warning("AsyncPerception: unknown command %d ignored", cmd)
        job = changed.get("job", s.job)
        if job:
            requested = changed.get("requested_at", s.requested_at)
            if self._latency is None:
                ready = self._worker.done(job)
            else:
                ready = t >= requested + self._latency - 1e-9
            if ready:
                result = self._worker.result(job)  # waits if needed; re-raises its error
                scan = changed.get("job_scan", s.job_scan)
                detections = copy.copy(result.detections)
                detections.scan = scan
                result = dc.replace(result, detections=detections,
                                    tsdf=_read_only(result.tsdf),
                                    points=_read_only(result.points),
                                    normals=_read_only(result.normals))
                logger.info("perception: scan %d fused in %.0f ms, job %.0f ms, applied "
                            "%.2f s after the request", scan, 1000 * result.fusion_time,
                            1000 * result.job_time, t - requested)
                changed.update(job=0, result=result, result_scan=scan)
        if changed:
            state.get_mutable_abstract_state(self._state).set_value(dc.replace(s, **changed))

    def _submit(self, frames) -> int:
        if self._worker.process:
            return self._worker.submit(_child_job, frames, self._job_args)
        return self._worker.submit(
            lambda: fuse_and_detect(frames, detect=self._detect, **self._job_args))

    # ---- outputs --------------------------------------------------------------------------

    def _calc_tsdf(self, context, output) -> None:
        r = self.state(context).result
        n = self._workspace.resolution
        output.set_value(r.tsdf if r is not None else np.zeros((n, n, n), np.float32))

    def _calc_cloud(self, context, output) -> None:
        r = self.state(context).result
        output.set_value(surface_point_cloud(r.points, r.normals) if r is not None
                         else surface_point_cloud(np.zeros((0, 3)), np.zeros((0, 3))))

    def _calc_grasps(self, context, output) -> None:
        r = self.state(context).result
        if r is None:
            output.set_value(GraspDetections(scan=0))
        else:
            output.set_value(r.detections)

    def _calc_status(self, context, output: BasicVector) -> None:
        s = self.state(context)
        output.SetFromVector([s.scan, len(s.frames), float(s.job != 0), s.result_scan])

"""``GraspInference``: a TSDF in, ranked world-frame grasps out, from a planner
(``miscgrasp_drake.planning``: a network's ``NetworkPlanner`` or any other)."""

from __future__ import annotations

import logging
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.grasp_protocol import GraspProtocol
from miscgrasp_drake.learning.detection import DetectionOptions
from miscgrasp_drake.learning.inference import DETECTION_TURN_THREADS, INFERENCE_THREADS
from miscgrasp_drake.planning import NetworkPlanner, observation_from_tsdf

logger = logging.getLogger(__name__)

class GraspDetections:
    """The output value: ranked grasps (best first) and the volumes behind them; ``scan``
    numbers the scan they came from where the producer counts scans (``AsyncPerception``)."""

    def __init__(self, grasps=(), quality=None, planning_time=0.0, scan=None):
        self.grasps = list(grasps)
        self.quality = quality
        self.planning_time = planning_time
        self.scan = scan

    @property
    def best(self):
        return self.grasps[0] if self.grasps else None


class Detector:
    """TSDF → ``GraspDetections`` with a planner: the pure computation of ``GraspInference``.

    Picklable when its planner is (``NetworkPlanner``, ``TopDownPlanner``), so an
    ``AsyncPerception`` worker process can run it.
    """

    def __init__(self, planner, workspace: Workspace):
        self.planner = planner
        self.workspace = workspace

    def __call__(self, tsdf: np.ndarray) -> GraspDetections:
        start = time.perf_counter()
        tsdf = np.asarray(tsdf, np.float32)
        if not np.any(tsdf > 0):
            return GraspDetections([], np.zeros_like(tsdf), 0.0)
        obs = observation_from_tsdf(tsdf, self.workspace)
        if hasattr(self.planner, "detect"):
            grasps, quality = self.planner.detect(obs)
        else:
            grasps, quality = list(self.planner(obs)), None
        elapsed = time.perf_counter() - start
        logger.info("inference: %d grasps in %.0f ms (best q=%.3f)", len(grasps), 1000 * elapsed,
                    grasps[0].quality if grasps else float("nan"))
        return GraspDetections(grasps, quality, elapsed)


class GraspInference(LeafSystem):
    """Runs a planner on the TSDF's observation: by default a grasp network with VGN's
    detection (``planning.NetworkPlanner``, the benchmark's network path).

    .. pydrake_system::

        name: GraspInference
        input_ports:
        - tsdf
        output_ports:
        - grasps
        - quality

    ``tsdf`` is the N³ grid of ``TsdfFusion`` (VGN's [0, 1] convention, the workspace's axes);
    ``grasps`` is a ``GraspDetections`` (world-frame ``Grasp`` list, best first, plus the
    planning time); ``quality`` is the smoothed N³ quality volume (for display; a planner
    without volumes leaves it at zeros). The planner runs only when the TSDF changes (Drake
    caches the output on its input); the network with a fixed number of PyTorch threads
    (``threads``), so the grasps do not depend on what earlier code set the process's thread
    count to. The planner sees ``planning.observation_from_tsdf`` of the input: the grid,
    its surface voxels with gradient normals, and the world-placed workspace.

    Args:
        net: a grasp network (``learning.checkpoint.load_network``); ignored with
            ``planner``.
        workspace: the TSDF's placement in the world (origin = lower corner).
        threshold: detection threshold on quality; None: the calibration ``net`` carries
            for ``detection`` (``learning.checkpoint.detection_threshold``, the rule of the
            benchmark's ``NetworkPlanner``), else the paper's 0.9.
        device: torch device for the network.
        detection: how the volumes become grasps (``learning.detection.DetectionOptions``);
            None: the paper's detection, at most 32 grasps.
        truncation_voxels: the TSDF's truncation, for the valid band's extent.
        threads: PyTorch intra-op threads for the network (``INFERENCE_THREADS``; None: the
            process's current setting, whatever earlier code left it at).
        turn_threads: the detection's test-time turns run this many at once, each on one
            thread (``DETECTION_TURN_THREADS``: two cores detect four turns in 0.55–0.8
            of one's time; the grasps are the same for every value).
        runtime: what runs the network (``learning.runtimes.RUNTIMES``): ``torch``, or
            ``openvino`` (compiled here, when the system is built; the same grasps up to
            float32 rounding, faster on CPUs), or ``openvino-bf16`` (bfloat16 where the
            CPU has it: faster again, qualities within ≈ 0.02).
        planner: a ``planning.Planner`` (observation → ranked grasps) used instead of the
            network: baselines (``planning.TopDownPlanner``), tests. A planner with a
            ``detect(obs) -> (grasps, quality)`` method also fills ``quality``.
        protocol: the grasp protocol the executive runs (the scenario's
            ``grasping.protocol``): the network's detection checks from its pre-grasp
            (``planning.NetworkPlanner.protocol``); None: the protocol's defaults. Ignored
            with ``planner``.
    """

    def __init__(self, net, *, workspace: Workspace, threshold: float | None = None,
                 device: str = "cpu", planner=None, detection: DetectionOptions | None = None,
                 truncation_voxels: float = 4.0, threads: int | None = INFERENCE_THREADS,
                 protocol: GraspProtocol | None = None,
                 turn_threads: int = DETECTION_TURN_THREADS, runtime: str = "torch"):
        super().__init__()
        if planner is None:
            if net.config.resolution != workspace.resolution:
                raise ValueError(f"network resolution {net.config.resolution} ≠ TSDF "
                                 f"resolution {workspace.resolution}")
            planner = NetworkPlanner.from_network(
                net, threshold=threshold, device=device, truncation_voxels=truncation_voxels,
                detection=detection or DetectionOptions(max_grasps=32), threads=threads,
                turn_threads=turn_threads, runtime=runtime,
                protocol=protocol or GraspProtocol())
            # At build time: the diagram's first scan should not wait for the compiler, and
            # a network the runtime cannot compile should fail before anything moves.
            planner.compile_runtime()
        self._detector = Detector(planner, workspace)
        n = workspace.resolution
        self.DeclareAbstractInputPort("tsdf", AbstractValue.Make(np.zeros((n, n, n), np.float32)))
        self.DeclareAbstractOutputPort("grasps", lambda: AbstractValue.Make(GraspDetections()),
                                       self._calc_grasps)
        self.DeclareAbstractOutputPort(
            "quality", lambda: AbstractValue.Make(np.zeros((n, n, n), np.float32)),
            self._calc_quality)

    @property
    def detector(self) -> Detector:
        """The computation behind the ``grasps`` port, as a picklable callable."""
        return self._detector

    def detect(self, tsdf: np.ndarray) -> GraspDetections:
        """The pure computation behind the ``grasps`` port."""
        return self._detector(tsdf)

    def _calc_grasps(self, context, output):
        output.set_value(self.detect(self.get_input_port().Eval(context)))

    def _calc_quality(self, context, output):
        detections = self.GetOutputPort("grasps").Eval(context)
        if detections.quality is not None:
            output.set_value(np.asarray(detections.quality, np.float32))

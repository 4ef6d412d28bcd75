"""``GraspInference``: a TSDF in, ranked world-frame grasps out, from a checkpoint."""

from __future__ import annotations

import logging
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.learning.inference import INFERENCE_THREADS, torch_threads

logger = logging.getLogger(__name__)

class GraspDetections:
    """The output value: ranked grasps (best first) and the volumes behind them."""

    def __init__(self, grasps=(), quality=None, planning_time=0.0):
        self.grasps = list(grasps)
        self.quality = quality
        self.planning_time = planning_time

    @property
    def best(self):
        return self.grasps[0] if self.grasps else None


class GraspInference(LeafSystem):
    """Runs a grasp network on the TSDF and detects grasps (VGN's detection).

    .. pydrake_system::

        name: GraspInference
        input_ports:
        - tsdf
        output_ports:
        - grasps
        - quality

    ``tsdf`` is the N³ grid of ``TsdfFusion`` (VGN's [0, 1] convention, the workspace's axes);
    ``grasps`` is a ``GraspDetections`` (world-frame ``Grasp`` list, best first, plus the
    planning time); ``quality`` is the smoothed N³ quality volume (for display). The network
    runs only when the TSDF changes (Drake caches the output on its input), with a fixed
    number of PyTorch threads (``threads``), so the grasps do not depend on what earlier code
    set the process's thread count to.

    Args:
        net: a grasp network (``learning.checkpoint.load_network``).
        workspace: the TSDF's placement in the world (origin = lower corner).
        threshold: detection threshold on quality (VGN: 0.9).
        device: torch device for the network.
        max_grasps: keep at most this many.
        geometric_check: drop grasps that close on no object voxel of the TSDF or put the
            gripper into one (``learning.grasp_checks``; not part of VGN's detection).
        truncation_voxels: the TSDF's truncation, for the valid band's extent.
        band_dilation: voxels the valid band extends past the outside band; None:
            ``detection.gripper_band_dilation`` (up to one finger depth from the surface).
        threads: PyTorch intra-op threads for the network (``INFERENCE_THREADS``; None: the
            process's current setting, whatever earlier code left it at).
        refine_yaw: turn each grasp about its approach to the nearest closing yaw that
            passes the geometric checks (``grasp_checks.refine_yaw``; not in VGN's detection).
    """

    def __init__(self, net, *, workspace: Workspace, threshold: float = 0.9,
                 device: str = "cpu", max_grasps: int | None = 32, planner=None,
                 geometric_check: bool = False, truncation_voxels: float = 4.0,
                 band_dilation: int | None = None, threads: int | None = INFERENCE_THREADS,
                 refine_yaw: bool = False):
        super().__init__()
        # ``planner`` (tsdf grid → ranked grasps) replaces the network: baselines, tests.
        self._planner = planner
        if planner is None and net.config.resolution != workspace.resolution:
            raise ValueError(f"network resolution {net.config.resolution} ≠ TSDF resolution "
                             f"{workspace.resolution}")
        self._net = net
        self._workspace = workspace
        self._threshold = threshold
        self._device = device
        self._max_grasps = max_grasps
        self._geometric_check = geometric_check
        self._refine_yaw = refine_yaw
        self._truncation_voxels = truncation_voxels
        self._band_dilation = band_dilation
        self._threads = threads
        n = workspace.resolution
        self.DeclareAbstractInputPort("tsdf", AbstractValue.Make(np.zeros((n, n, n), np.float32)))
        self.DeclareAbstractOutputPort("grasps", lambda: AbstractValue.Make(GraspDetections()),
                                       self._calc_grasps)
        self.DeclareAbstractOutputPort(
            "quality", lambda: AbstractValue.Make(np.zeros((n, n, n), np.float32)),
            self._calc_quality)

    def detect(self, tsdf: np.ndarray) -> GraspDetections:
        """The pure computation behind the ``grasps`` port."""
        from miscgrasp_drake.learning.inference import detect_gripper_grasps, predict_volumes

        start = time.perf_counter()
        tsdf = np.asarray(tsdf, np.float32)
        if not np.any(tsdf > 0):
            return GraspDetections([], np.zeros_like(tsdf), 0.0)
        if self._planner is not None:
            grasps = list(self._planner(tsdf))
            return GraspDetections(grasps, None, time.perf_counter() - start)
        with torch_threads(self._threads):
            quality, rotation, width = predict_volumes(self._net, tsdf, device=self._device)
        # The same detection as the benchmark's NetworkPlanner.
        grasps = detect_gripper_grasps(quality, rotation, width, tsdf, self._workspace,
                                       threshold=self._threshold,
                                       truncation_voxels=self._truncation_voxels,
                                       band_dilation=self._band_dilation,
                                       geometric_check=self._geometric_check,
                                       refine_yaw=self._refine_yaw,
                                       max_grasps=self._max_grasps)
        elapsed = time.perf_counter() - start
        logger.info("inference: %d grasps in %.0f ms (best q=%.3f)", len(grasps), 1000 * elapsed,
                    grasps[0].quality if grasps else float("nan"))
        return GraspDetections(grasps, quality, elapsed)

    def _calc_grasps(self, context, output):
        output.set_value(self.detect(self.get_input_port().Eval(context)))

    def _calc_quality(self, context, output):
        detections = self.GetOutputPort("grasps").Eval(context)
        if detections.quality is not None:
            output.set_value(np.asarray(detections.quality, np.float32))

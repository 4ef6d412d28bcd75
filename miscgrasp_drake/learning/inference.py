"""Pure inference: a TSDF grid in, per-voxel grasp volumes out.

The grid convention is the network's ``NetConfig.input_convention`` (``"unit"``: values in
[0, 1], rescaled to ``2·tsdf − 1``; ``"signed"``: already in [−1, 1]); pass
``input_convention`` to override it when the perception backend writes the other one.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
from miscgrasp_drake.learning.base import GraspNetwork
from miscgrasp_drake.learning.config import InputConvention, to_network_input
from miscgrasp_drake.learning.detection import (
    DetectionOptions,
    gripper_band_dilation,
)

#: Intra-op threads the network runs with for detection (the process's setting is restored
#: afterwards). PyTorch's CPU convolutions split their sums by thread count, so the same TSDF
#: gives outputs that differ in the last bits between 1, 2, 3 … threads (measured on the
#: released MISCGrasp: up to 1.8e-7 in quality and quaternions, every count different), and
#: the simulated contact of the executed grasp amplifies that: the next scans and grasps of a
#: round then differ. The thread count is process-global state that other code sets
#: (``torch.set_num_threads`` in the training code, test modules, benchmark workers), so
#: detection fixes its own — in the diagram (``GraspInference``) and in the benchmark
#: (``NetworkPlanner``) alike. One thread also gives the same bits on machines with other core
#: counts (the same CPU kind and PyTorch build assumed) and costs ≈ 0.25 s a scan at 40³.
INFERENCE_THREADS = 1
#: Test-time turns the diagram's detection runs side by side (``predict_volumes``'
#: ``turn_threads``), each on one intra-op thread: the grasps of one thread in 0.55–0.8 of its
#: time on two cores (``benchmarks/bench_detection.py``). The benchmark keeps 1: its worker
#: processes already hold the cores.
DETECTION_TURN_THREADS = 2


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """Runs the block with ``threads`` intra-op PyTorch threads (None: as the process has
    them), restoring the process's setting afterwards."""
    if threads is None:
        yield
        return
    before = torch.get_num_threads()
    if before != threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


def predict_volumes(net: GraspNetwork, tsdf_grid: np.ndarray | torch.Tensor, *,
                    input_convention: InputConvention | None = None,
                    device: str | torch.device | None = None, turns: int = 1,
                    turn_threads: int = 1,
                    forward: Callable[[torch.Tensor], dict] | None = None,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-voxel grasp quality, orientation and width for one TSDF grid.

    Args:
        net: a grasp network (its training mode is restored afterwards).
        tsdf_grid: (N, N, N) grid, ``[i, j, k] = [x, y, z]`` of the workspace frame.
        input_convention: overrides ``net.config.input_convention``.
        device: where to run (default: the network's device).
        turns: 1, 2 or 4: also run the grid turned by k·(360/turns)° about z (the training
            augmentation's turns), turn the outputs back and average the quality; each
            voxel's orientation and width come from the turn that scored it highest
            (test-time augmentation; not in the paper; ``turns``× the network's time).
        turn_threads: how many turns run at once, each on its own Python thread with the
            intra-op threads the caller set (``torch_threads``). Each turn is the same
            computation as alone, so the output has the same bits for every
            ``turn_threads``: with one intra-op thread, two cores detect four turns in 0.55–0.8
            of one core's time with its grasps.
        forward: what runs the network on one turned volume (default ``net`` itself): an
            ``runtimes.OpenVINONetwork`` of ``net``, compiled with ``turn_threads`` streams.

    Returns:
        ``quality`` (N, N, N) in [0, 1], ``rotation`` (N, N, N, 4) unit quaternions xyzw of
        R_TG, ``width`` (N, N, N) in metres.
    """
    cfg = net.config
    grid = torch.as_tensor(np.asarray(tsdf_grid, dtype=np.float32)
                           if not isinstance(tsdf_grid, torch.Tensor) else tsdf_grid)
    grid = grid.float().reshape(1, 1, *grid.shape[-3:])
    if grid.shape[-1] != cfg.resolution:
        raise ValueError(f"grid resolution {tuple(grid.shape[-3:])} ≠ network's {cfg.resolution}")
    if device is None:
        device = next(net.parameters()).device
    if turns not in (1, 2, 4):
        raise ValueError(f"turns must be 1, 2 or 4, got {turns}")
    if turn_threads < 1:
        raise ValueError(f"turn_threads must be ≥ 1, got {turn_threads}")
    x = to_network_input(grid.to(device), input_convention or cfg.input_convention)

    def one_turn(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # no_grad is per thread: each turn sets it where it runs.
        with torch.no_grad():
            out = run(torch.rot90(x, k, dims=(2, 3)))
        # Back to the grid's frame: np.rot90 by −k moves voxel values, and R_z(−k·90°)
        # turns the orientations (dataset.rotate_z90 turned them by +k in training); the
        # orientations are turned back below, only the winning turn's of each voxel.
        return (np.rot90(torch.sigmoid(out["quality"][0, 0]).cpu().numpy(), -k),
                np.rot90(out["rotation"][0].permute(1, 2, 3, 0).cpu().numpy(), -k),
                np.rot90((out["width"][0, 0] * cfg.voxel_size).cpu().numpy(), -k))

    run = net if forward is None else forward
    ks = list(range(0, 4, 4 // turns))
    was_training = net.training
    net.eval()
    try:
        if turn_threads > 1 and len(ks) > 1:
            # Fresh threads each call: PyTorch reads the intra-op thread count into a new
            # thread when it first runs an op there, so they take the caller's setting.
            with ThreadPoolExecutor(min(turn_threads, len(ks))) as pool:
                results = list(pool.map(one_turn, ks))
        else:
            results = [one_turn(k) for k in ks]
    finally:
        net.train(was_training)
    qualities = [r[0] for r in results]
    rotations = [r[1] for r in results]
    widths = [r[2] for r in results]
    if len(qualities) == 1:
        return qualities[0], np.ascontiguousarray(rotations[0]), widths[0]
    q = np.stack(qualities)
    best = np.argmax(q, axis=0)
    rotation = np.take_along_axis(np.stack(rotations), best[None, ..., None],
                                  axis=0)[0].astype(np.float64)
    width = np.take_along_axis(np.stack(widths), best[None], axis=0)[0]
    # R_z(−k·90°) on the voxels turn k won: the same per-voxel product as turning every
    # turn's whole volume, a third of the work (it was ≈ 15 % of a 4-turn detection).
    step = 4 // turns
    for i, k in enumerate(range(0, 4, step)):
        won = best == i
        if k and won.any():
            rotation[won] = (Rotation.from_euler("z", -k * np.pi / 2)
                             * Rotation.from_quat(rotation[won])).as_quat()
    return q.mean(axis=0), np.ascontiguousarray(rotation), np.ascontiguousarray(width)


def detect_gripper_grasps(quality: np.ndarray, rotation: np.ndarray, width: np.ndarray,
                          tsdf: np.ndarray, workspace: Workspace, *, threshold: float,
                          truncation_voxels: float, gripper: GripperSpec | None = None,
                          options: DetectionOptions | None = None,
                          funnel: dict | None = None) -> list[Grasp]:
    """VGN's detection on ``predict_volumes``' output, sized for the gripper, with the
    checks of ``options`` (``DetectionOptions``; default: none of them).

    ``funnel``, when given, receives what happened to the candidates: ``best_quality`` (the
    highest smoothed, masked quality, above the threshold or not), ``proposed`` (grasps at or
    above the threshold after non-maximum suppression), ``checked`` (those the checks saw:
    all of them when fewer than ``max_grasps`` pass), the rejections of each check
    (``rejected_table``: below the table or not liftable clear of it; ``rejected_gripper``:
    refine-yaw / body / geometric / deepen; ``rejected_table_after``) and ``kept``; the
    rejections and ``kept`` add up to ``checked``. It is what a round that ends with no grasp was
    shown (``benchmarks/no_grasp_analysis.py``).
    """
    from miscgrasp_drake.learning import grasp_checks
    from miscgrasp_drake.learning.detection import process, select

    o = options or DetectionOptions()
    o.validate()
    gripper = gripper or GripperSpec()
    band_dilation = o.band_dilation
    if band_dilation is None:
        band_dilation = gripper_band_dilation(workspace.voxel_size, truncation_voxels,
                                              gripper.finger_depth)
    q, r, w = process(quality, np.moveaxis(rotation, -1, 0), width, tsdf=tsdf,
                      max_width=gripper.max_opening if o.max_width is None else o.max_width,
                      band_dilation=band_dilation)
    grasps = select(q, r, w, workspace=workspace, threshold=threshold,
                    max_grasps=None if o.any_check else o.max_grasps)
    table_z = float(workspace.origin[2])  # the workspace's floor is the table top
    counts = {"best_quality": float(q.max()), "proposed": len(grasps), "checked": 0,
              "rejected_table": 0, "rejected_gripper": 0, "rejected_table_after": 0}

    def above_table(grasps: list[Grasp], key: str) -> list[Grasp]:
        if o.table_clearance is None:
            return grasps
        low = grasp_checks.below_table(grasps, table_z, o.table_clearance, gripper)
        counts[key] += int(np.sum(low))
        return [g for g, b in zip(grasps, low, strict=True) if not b]

    def passing(grasps: list[Grasp]) -> list[Grasp]:
        """The grasps that pass every check of ``o``, in their order (each grasp's fate is its
        own: the checks never compare grasps)."""
        counts["checked"] += len(grasps)
        if o.table_lift:  # the lift drops what it cannot raise: the table check's rejections
            n = len(grasps)
            grasps = grasp_checks.lift_above_table(grasps, table_z, o.table_clearance, gripper)
            counts["rejected_table"] += n - len(grasps)
        grasps = above_table(grasps, "rejected_table")
        before = len(grasps)
        if o.refine_yaw:
            grasps = grasp_checks.refine_yaw(grasps, tsdf, workspace, gripper,
                                             select=o.yaw_select, body=o.body_check)
        elif o.geometric_check or o.body_check or o.deepen:
            grasps = grasp_checks.drop_failing_grasps(grasps, tsdf, workspace, gripper,
                                                      body=o.body_check)
        if o.deepen:  # after the checks: it moves the grasps that pass, it drops none of them
            grasps = grasp_checks.deepen(grasps, tsdf, workspace, gripper, body=o.body_check,
                                         table_z=table_z, table_clearance=o.table_clearance)
        counts["rejected_gripper"] += before - len(grasps)
        return above_table(grasps, "rejected_table_after")

    kept = _passing_best_first(grasps, passing, o)
    counts["kept"] = len(kept)
    if funnel is not None:
        funnel.update(counts)
    return kept


def _passing_best_first(grasps: list[Grasp], passing, o: DetectionOptions) -> list[Grasp]:
    """The first ``o.max_grasps`` of ``grasps`` (best first) that ``passing`` keeps."""
    if not o.max_grasps or not o.any_check:
        return passing(grasps)[:o.max_grasps]
    # The yaw and depth searches are the expensive checks: check best-first in chunks of 4×
    # what is kept and stop once enough pass. The first max_grasps that pass are the ones
    # checking every grasp would keep, at the cost of the chunks alone — a low threshold
    # (hundreds of candidates) costs little more than a high one.
    kept: list[Grasp] = []
    step = 4 * o.max_grasps
    for start in range(0, len(grasps), step):
        kept += passing(grasps[start:start + step])
        if len(kept) >= o.max_grasps:
            break
    return kept[:o.max_grasps]

"""Pure inference: a TSDF grid in, per-voxel grasp volumes out.

The grid convention is the network's ``NetConfig.input_convention`` (``"unit"``: values in
[0, 1], rescaled to ``2·tsdf − 1``; ``"signed"``: already in [−1, 1]); pass
``input_convention`` to override it when the perception backend writes the other one.
"""

from __future__ import annotations

import numpy as np
import torch

from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
from miscgrasp_drake.learning.base import GraspNetwork
from miscgrasp_drake.learning.config import InputConvention, to_network_input
from miscgrasp_drake.learning.detection import detect_grasps, gripper_band_dilation


def predict_volumes(net: GraspNetwork, tsdf_grid: np.ndarray | torch.Tensor, *,
                    input_convention: InputConvention | None = None,
                    device: str | torch.device | None = None,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-voxel grasp quality, orientation and width for one TSDF grid.

    Args:
        net: a grasp network (its training mode is restored afterwards).
        tsdf_grid: (N, N, N) grid, ``[i, j, k] = [x, y, z]`` of the workspace frame.
        input_convention: overrides ``net.config.input_convention``.
        device: where to run (default: the network's device).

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
    x = to_network_input(grid.to(device), input_convention or cfg.input_convention)
    was_training = net.training
    net.eval()
    try:
        with torch.no_grad():
            out = net(x)
    finally:
        net.train(was_training)
    quality = torch.sigmoid(out["quality"][0, 0]).cpu().numpy()
    rotation = out["rotation"][0].permute(1, 2, 3, 0).cpu().numpy()
    width = (out["width"][0, 0] * cfg.voxel_size).cpu().numpy()
    return quality, rotation, width


def detect_gripper_grasps(quality: np.ndarray, rotation: np.ndarray, width: np.ndarray,
                          tsdf: np.ndarray, workspace: Workspace, *, threshold: float,
                          truncation_voxels: float, gripper: GripperSpec | None = None,
                          max_width: float | None = None, band_dilation: int | None = None,
                          geometric_check: bool = False,
                          max_grasps: int | None = None) -> list[Grasp]:
    """VGN's detection on ``predict_volumes``' output, sized for the gripper.

    Widths up to ``max_width`` (default the gripper's opening: VGN's 70 mm would mask the
    2F-85's widest grasps); the valid band up to one finger depth from the surface unless
    ``band_dilation`` is given (``detection.gripper_band_dilation``); with
    ``geometric_check``, grasps that close on nothing or collide are dropped
    (``learning.grasp_checks``) before ``max_grasps`` is applied.
    """
    gripper = gripper or GripperSpec()
    if band_dilation is None:
        band_dilation = gripper_band_dilation(workspace.voxel_size, truncation_voxels,
                                              gripper.finger_depth)
    grasps = detect_grasps(quality, np.moveaxis(rotation, -1, 0), width, workspace=workspace,
                           tsdf=tsdf, threshold=threshold,
                           max_width=gripper.max_opening if max_width is None else max_width,
                           band_dilation=band_dilation,
                           max_grasps=None if geometric_check else max_grasps)
    if geometric_check:
        from miscgrasp_drake.learning.grasp_checks import drop_failing_grasps

        grasps = drop_failing_grasps(grasps, tsdf, workspace, gripper)[:max_grasps]
    return grasps

"""Non-learned grasp planners over a TSDF: a baseline and a plumbing check for the loop."""

from __future__ import annotations

import numpy as np

from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace

_R_DOWN = np.diag([1.0, -1.0, -1.0])  # approach straight down, closing along world −y


def top_down_planner(workspace: Workspace, gripper: GripperSpec | None = None, *,
                     clearance: float = 0.005):
    """Grasps the highest observed surface voxel from straight above.

    Returns a callable ``tsdf → [Grasp]`` (VGN grid convention: 0 < value < 0.5 is inside).
    The palm stops 1 cm above that voxel, but never lower than the finger depth plus
    ``clearance`` above the table, so the fingertips do not hit it.
    """
    spec = gripper or GripperSpec()

    def plan(tsdf: np.ndarray) -> list[Grasp]:
        inside = np.argwhere((tsdf > 0) & (tsdf < 0.5))
        if len(inside) == 0:
            return []
        top = inside[np.argmax(inside[:, 2])]
        p = workspace.voxel_to_world(top.astype(float))
        table = workspace.origin[2]
        p[2] = max(p[2] + 0.01, table + spec.finger_depth + clearance)
        return [Grasp(_R_DOWN, p, spec.max_opening, 1.0)]

    return plan

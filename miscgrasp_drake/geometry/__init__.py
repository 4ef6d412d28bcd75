"""Types shared by the diagram path and the learning path: workspace, gripper, grasp.

Pure numpy: nothing here imports Drake or torch.
"""

from miscgrasp_drake.geometry.types import Grasp, GripperSpec, Workspace

__all__ = ["GripperSpec", "Grasp", "Workspace"]

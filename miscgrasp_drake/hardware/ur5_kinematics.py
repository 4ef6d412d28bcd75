"""UR5 forward kinematics from the standard DH parameters (for the workspace check and the
wrist pose on hardware, where no plant is needed).

The result is ``X_BF``: the tool flange F (ROS ``tool0``) in the controller base frame B (the
frame of ``getActualTCPPose``; ROS ``base``, which is ``base_link`` turned by π about z).
"""

from __future__ import annotations

import numpy as np

#: UR5 (CB3) DH parameters, Universal Robots' published values (m, rad).
UR5_D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
UR5_A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
UR5_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def ur5_forward_kinematics(q) -> np.ndarray:
    """Returns the 4×4 homogeneous transform X_BF for joint angles q (6, rad)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (6,):
        raise ValueError(f"expected 6 joint angles, got shape {q.shape}")
    X = np.eye(4)
    for i in range(6):
        X = X @ _dh(q[i], UR5_D[i], UR5_A[i], UR5_ALPHA[i])
    return X


def ur5_tcp_positions(q, tcp_offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Returns (p_BF, p_BT): the flange origin and the TCP point (offset in F) in B (m)."""
    X = ur5_forward_kinematics(q)
    p_BF = X[:3, 3].copy()
    p_BT = X[:3, :3] @ np.asarray(tcp_offset, dtype=float) + p_BF
    return p_BF, p_BT

"""UR5 motion helpers: forward/inverse kinematics of the grasp frame and joint trajectories.

All computation runs on a robot-only plant (``robot_plant.make_robot_plant``), so it works the
same for the simulated and the hardware station.
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve
from pydrake.trajectories import PiecewisePolynomial

from miscgrasp_drake.robot_plant import GRASP_FRAME, make_robot_plant
from miscgrasp_drake.scenario import Scenario

logger = logging.getLogger(__name__)

#: Tool pointing down above the workspace (the scenario's default joint positions).
UR5_HOME = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


class Ur5Kinematics:
    """Kinematics of the grasp frame G of the gripper mounted on the UR5.

    Args:
        scenario: the station scenario (arm, gripper and their welds are read from it).
    """

    def __init__(self, scenario: Scenario, *, elbow_up: bool = True):
        self.plant, self.arm, self.gripper = make_robot_plant(scenario)
        self._context = self.plant.CreateDefaultContext()
        self.frame_G = self.plant.GetFrameByName(GRASP_FRAME, self.gripper)
        self.lower = self.plant.GetPositionLowerLimits()[self._arm_slice()].copy()
        self.upper = self.plant.GetPositionUpperLimits()[self._arm_slice()].copy()
        if elbow_up:
            # Table-top work in the elbow-up family: the upper arm above horizontal and the
            # elbow bent upward. Without it IK happily returns solutions whose upper arm dips
            # through the table (measured: the arm stalled 8 cm short of a grasp).
            self.lower[1], self.upper[1] = -np.pi, -0.15
            self.lower[2], self.upper[2] = 0.15, np.pi - 0.05

    def _arm_slice(self):
        start = self.plant.get_joint(self.plant.GetJointIndices(self.arm)[0]).position_start()
        return slice(start, start + self.plant.num_positions(self.arm))

    def X_WG(self, q_arm: np.ndarray) -> RigidTransform:
        """Pose of the grasp frame for arm joint positions ``q_arm``."""
        self.plant.SetPositions(self._context, self.arm, np.asarray(q_arm, float))
        return self.frame_G.CalcPoseInWorld(self._context)

    def solve(
        self,
        X_WG: RigidTransform,
        q_seed: np.ndarray,
        *,
        position_tolerance: float = 1e-4,
        angle_tolerance: float = np.radians(0.5),
        extra_seeds: int = 4,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray | None:
        """Arm joint positions that put G at ``X_WG``, closest to ``q_seed``; None if none found.

        Tries the seed first, then ``extra_seeds`` perturbed seeds (deterministic with ``rng``).
        From each seed a damped Newton iteration runs first (well under a millisecond when
        the seed is near, as on a straight line or a move from the scan pose); only if it
        does not converge within the joint limits does the nonlinear program (Drake's
        ``InverseKinematics``, ~2–7 ms a solve here) run from the same seed. The executive
        plans inside the UR driver's tick, so this is its budget (``bench_tick_gaps.py``).
        """
        rng = rng if rng is not None else np.random.default_rng(0)
        q_seed = np.asarray(q_seed, float)
        seeds = [q_seed] + [
            np.clip(q_seed + rng.normal(0, 0.5, q_seed.shape), self.lower, self.upper)
            for _ in range(extra_seeds)
        ]
        for seed in seeds:
            q = self._solve_newton(X_WG, seed, position_tolerance, angle_tolerance)
            if q is None:
                q = self._solve_once(X_WG, seed, q_seed, position_tolerance, angle_tolerance)
            if q is not None:
                return q
        return None

    def _solve_newton(self, X_WG, seed, pos_tol, ang_tol, *, iterations: int = 40,
                      damping: float = 1e-3, max_step: float = 0.5):
        """Damped least squares on the grasp frame's spatial error from ``seed``; the
        result must lie within the joint limits (the elbow-up family) or it is None."""
        q = np.asarray(seed, float).copy()
        world = self.plant.world_frame()
        arm = self._arm_slice()
        p_goal, R_goal = X_WG.translation(), X_WG.rotation()
        for _ in range(iterations):
            self.plant.SetPositions(self._context, self.arm, q)
            X = self.frame_G.CalcPoseInWorld(self._context)
            dp = p_goal - X.translation()
            aa = AngleAxis((R_goal @ X.rotation().inverse()).matrix())
            if np.max(np.abs(dp)) < 0.5 * pos_tol and aa.angle() < 0.5 * ang_tol:
                inside = np.all(q >= self.lower) and np.all(q <= self.upper)
                return q if inside else None
            error = np.concatenate([aa.angle() * aa.axis(), dp])  # [ω; v], as J's rows
            J = self.plant.CalcJacobianSpatialVelocity(
                self._context, JacobianWrtVariable.kQDot, self.frame_G, np.zeros(3), world,
                world)[:, arm]
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), error)
            scale = np.max(np.abs(dq)) / max_step
            q = q + (dq / scale if scale > 1 else dq)
        return None

    def _solve_once(self, X_WG, seed, q_nominal, pos_tol, ang_tol):
        ik = InverseKinematics(self.plant, with_joint_limits=True)
        p = X_WG.translation()
        ik.AddPositionConstraint(self.frame_G, np.zeros(3), self.plant.world_frame(),
                                 p - pos_tol, p + pos_tol)
        ik.AddOrientationConstraint(self.frame_G, RotationMatrix(), self.plant.world_frame(),
                                    X_WG.rotation(), ang_tol)
        q_vars = ik.q()[self._arm_slice()]
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(self.lower, self.upper, q_vars)
        prog.AddQuadraticErrorCost(np.eye(len(q_vars)), q_nominal, q_vars)
        # Fingers are not decision variables of interest: pin them.
        others = np.setdiff1d(np.arange(self.plant.num_positions()),
                              np.arange(self.plant.num_positions())[self._arm_slice()])
        q_default = self.plant.GetPositions(self.plant.CreateDefaultContext())
        for i in others:
            prog.AddBoundingBoxConstraint(q_default[i], q_default[i], ik.q()[i])
        guess = q_default.copy()
        guess[self._arm_slice()] = seed
        result = Solve(prog, guess)
        if not result.is_success():
            return None
        return result.GetSolution(ik.q())[self._arm_slice()]

    def straight_line(
        self, X_start: RigidTransform, X_end: RigidTransform, q_start: np.ndarray, *,
        step: float = 0.01,
    ) -> list[np.ndarray] | None:
        """Joint waypoints moving G on a straight line (orientation slerped), or None."""
        distance = np.linalg.norm(X_end.translation() - X_start.translation())
        n = max(2, int(np.ceil(distance / step)) + 1)
        q, path = np.asarray(q_start, float), []
        R0 = X_start.rotation().ToQuaternion()
        R1 = X_end.rotation().ToQuaternion()
        from pydrake.common.eigen_geometry import Quaternion  # noqa: F401 (type of R0/R1)

        for s in np.linspace(0, 1, n):
            p = (1 - s) * X_start.translation() + s * X_end.translation()
            R = RotationMatrix(R0.slerp(s, R1))
            q = self.solve(RigidTransform(R, p), q, extra_seeds=0)
            if q is None:
                return None
            path.append(q)
        return path


def joint_trajectory(waypoints: list[np.ndarray], durations: list[float],
                     t0: float = 0.0) -> PiecewisePolynomial:
    """A C¹, non-overshooting joint trajectory through ``waypoints`` with zero velocity at the ends.

    ``durations[i]`` is the time from waypoint i to i+1.
    """
    if len(durations) != len(waypoints) - 1:
        raise ValueError("need one duration per segment (len(waypoints) - 1)")
    times = t0 + np.concatenate([[0.0], np.cumsum(durations)])
    Q = np.column_stack(waypoints)
    # Shape-preserving cubics do not overshoot between close waypoints (a C² spline through
    # a dense straight-line path rings by centimetres).
    return PiecewisePolynomial.CubicShapePreserving(times, Q, zero_end_point_derivatives=True)

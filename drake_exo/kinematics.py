"""Closed-form kinematics of the 2-link arm in its plane (task space x = [x, z], world frame).

Angles are zero with the arm hanging down and grow with flexion (see models/exoskeleton.urdf):

    x = l1 sin q1 + l2 sin(q1 + q2),    z = -l1 cos q1 - l2 cos(q1 + q2).

The link lengths come from the built plant (``ArmGeometry``), never from copied constants.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["ArmKinematics", "WorkspaceError"]


class WorkspaceError(ValueError):
    """A task-space point the arm cannot reach, or reaches only at the elbow singularity."""


@dataclasses.dataclass(frozen=True)
class ArmKinematics:
    """FK Ω(q), Jacobian J(q), its derivative, and the elbow-flexed inverse (Sec. II)."""

    l1: float
    l2: float
    #: Smallest elbow angle the inverse accepts [rad]; J is singular at q2 = 0.
    min_elbow: float = 1e-3

    def forward(self, q: np.ndarray) -> np.ndarray:
        """x = Ω(q) [m]."""
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array([self.l1 * s1 + self.l2 * s12, -self.l1 * c1 - self.l2 * c12])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = ∂Ω/∂q, so that ẋ = J q̇."""
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array([[self.l1 * c1 + self.l2 * c12, self.l2 * c12],
                         [self.l1 * s1 + self.l2 * s12, self.l2 * s12]])

    def jacobian_dot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """J̇(q, q̇), so that ẍ = J q̈ + J̇ q̇."""
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        w1, w12 = qdot[0], qdot[0] + qdot[1]
        return np.array([[-self.l1 * s1 * w1 - self.l2 * s12 * w12, -self.l2 * s12 * w12],
                         [self.l1 * c1 * w1 + self.l2 * c12 * w12, self.l2 * c12 * w12]])

    def inverse(self, x: np.ndarray) -> np.ndarray:
        """q with Ω(q) = x and the elbow flexed (q2 > 0).

        Raises:
            WorkspaceError: x is out of reach or within ``min_elbow`` of full extension.
        """
        r2 = float(x[0] ** 2 + x[1] ** 2)
        c2 = (r2 - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        if not -1.0 <= c2 <= np.cos(self.min_elbow):
            raise WorkspaceError(
                f"task point x = [{x[0]:.4f}, {x[1]:.4f}] m (distance {np.sqrt(r2):.4f} m from "
                f"the shoulder) is outside the workspace: the arm reaches "
                f"{abs(self.l1 - self.l2):.4f} m to {self.l1 + self.l2:.4f} m with the elbow "
                f"flexed by at least {self.min_elbow} rad")
        q2 = np.arccos(c2)
        # Angle of the shoulder-to-point line measured from straight down, minus the elbow's.
        q1 = np.arctan2(x[0], -x[1]) - np.arctan2(self.l2 * np.sin(q2),
                                                  self.l1 + self.l2 * np.cos(q2))
        return np.array([(q1 + np.pi) % (2.0 * np.pi) - np.pi, q2])  # q1 in [−π, π)

    def joint_reference(self, x: np.ndarray, xdot: np.ndarray, xddot: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task reference (x, ẋ, ẍ) -> joint reference (q_r*, q̇_r*, q̈_r*)."""
        q = self.inverse(x)
        jac = self.jacobian(q)
        qdot = np.linalg.solve(jac, xdot)
        qddot = np.linalg.solve(jac, xddot - self.jacobian_dot(q, qdot) @ qdot)
        return q, qdot, qddot

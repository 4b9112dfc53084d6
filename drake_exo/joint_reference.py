"""Task-to-joint block of Fig. 2: the compliant task reference -> q_r*, q̇_r*, q̈_r* (Sec. IV).

Closed-form inverse kinematics of the 2-link arm (``ArmKinematics``, whose link lengths come
from the built plant). A reference outside the workspace stops the run with a clear error.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_exo.kinematics import ArmKinematics

__all__ = ["JointReference"]


class JointReference(LeafSystem):
    """Inputs ``x_r``, ``xdot_r``, ``xddot_r`` (task: [m], [m/s], [m/s²]); outputs ``q_r``,
    ``qdot_r``, ``qddot_r`` (joint: [rad], [rad/s], [rad/s²]). Stateless; one IK solve per
    context is cached and shared by the three outputs."""

    def __init__(self, kinematics: ArmKinematics):
        super().__init__()
        self._kinematics = kinematics
        self._inputs = [self.DeclareVectorInputPort(name, 2)
                        for name in ("x_r", "xdot_r", "xddot_r")]
        self._solution = self.DeclareCacheEntry(
            "joint_reference",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(6)),
                          calc=self._calc_solution),
            prerequisites_of_calc={port.ticket() for port in self._inputs})
        for i, name in enumerate(("q_r", "qdot_r", "qddot_r")):
            self.DeclareVectorOutputPort(
                name, 2,
                lambda context, out, i=i: out.SetFromVector(
                    self._solution.Eval(context)[2 * i: 2 * i + 2]),
                prerequisites_of_calc={self._solution.ticket()})

    def _calc_solution(self, context, value: AbstractValue) -> None:
        x, xdot, xddot = (port.Eval(context) for port in self._inputs)
        value.set_value(np.concatenate(self._kinematics.joint_reference(x, xdot, xddot)))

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
    """Input ``task_reference`` = [x_r; ẋ_r; ẍ_r] (task: [m], [m/s], [m/s²]); outputs
    ``joint_reference`` = [q_r*; q̇_r*; q̈_r*] (joint: [rad], [rad/s], [rad/s²]) and each part
    alone as ``q_r``, ``qdot_r``, ``qddot_r``. Stateless; one IK solve per context is cached
    and shared by the outputs."""

    def __init__(self, kinematics: ArmKinematics):
        super().__init__()
        self._kinematics = kinematics
        self._input = self.DeclareVectorInputPort("task_reference", 6)
        self._solution = self.DeclareCacheEntry(
            "joint_reference",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(6)),
                          calc=self._calc_solution),
            prerequisites_of_calc={self._input.ticket()})
        solution = {self._solution.ticket()}
        self.DeclareVectorOutputPort(
            "joint_reference", 6,
            lambda context, out: out.SetFromVector(self._solution.Eval(context)),
            prerequisites_of_calc=solution)
        for i, name in enumerate(("q_r", "qdot_r", "qddot_r")):
            self.DeclareVectorOutputPort(
                name, 2,
                lambda context, out, i=i: out.SetFromVector(
                    self._solution.Eval(context)[2 * i: 2 * i + 2]),
                prerequisites_of_calc=solution)

    def _calc_solution(self, context, value: AbstractValue) -> None:
        r = self._input.Eval(context)
        value.set_value(np.concatenate(self._kinematics.joint_reference(r[:2], r[2:4], r[4:])))

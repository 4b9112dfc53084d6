"""Impedance model block of Fig. 2, (8): M(ẍ_r − ẍ_d) + D(ẋ_r − ẋ_d) + K(x_r − x_d) = F_h.

The compliant reference x_r is the state of a mass-spring-damper (diagonal M, D, K per task
axis) driven by the measured human force and anchored to the (reshaped) desired trajectory.
At rest under a constant push it sits at x_d + K⁻¹F_h.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_exo.config_io import ConfigError, check_positive

__all__ = ["ImpedanceConfig", "ImpedanceModel"]


@dataclasses.dataclass
class ImpedanceConfig:
    """Scenario section ``impedance``: diagonal M [kg], D [N s/m], K [N/m] per task axis."""

    enabled: bool = True
    inertia: list[float] = dataclasses.field(default_factory=lambda: [2.0, 2.0])
    damping: list[float] = dataclasses.field(default_factory=lambda: [60.0, 60.0])
    stiffness: list[float] = dataclasses.field(default_factory=lambda: [400.0, 400.0])

    def validate(self, source: str) -> None:
        for name in ("inertia", "damping", "stiffness"):
            value = getattr(self, name)
            if len(value) != 2:
                raise ConfigError(source, f"impedance.{name}",
                                  f"needs 2 entries (x, z), got {value}")
            check_positive(source, f"impedance.{name}", value)


class ImpedanceModel(LeafSystem):
    """Inputs ``desired`` = [x_d; ẋ_d; ẍ_d] (6) and ``F_h`` (2) → outputs ``reference`` =
    [x_r; ẋ_r; ẍ_r] (6) and each part alone, ``x_r``, ``xdot_r``, ``xddot_r`` (2 each), per (8).

    Continuous state [x_r; ẋ_r] (4), starting at ``initial_position`` [m] and at rest.
    x_r and ẋ_r are state outputs; ẍ_r has direct feedthrough from every input. With
    ``enabled = False`` the model is bypassed: the outputs are x_d, ẋ_d, ẍ_d.
    """

    def __init__(self, config: ImpedanceConfig, initial_position: np.ndarray,
                 source: str = "<impedance>"):
        LeafSystem.__init__(self)
        config.validate(source)
        self._enabled = config.enabled
        self._inv_m = 1.0 / np.asarray(config.inertia, dtype=float)
        self._d = np.asarray(config.damping, dtype=float)
        self._k = np.asarray(config.stiffness, dtype=float)
        self._gains = (tuple(self._inv_m.tolist()), tuple(self._d.tolist()),
                       tuple(self._k.tolist()))
        x0 = np.asarray(initial_position, dtype=float)
        if x0.shape != (2,):
            raise ValueError(f"initial_position must have 2 entries, got {initial_position}")
        self.DeclareContinuousState(BasicVector(np.concatenate([x0, np.zeros(2)])), 2, 2, 0)
        #: [x_d; ẋ_d; ẍ_d] in one port: one crossing per evaluation instead of three.
        self._desired = self.DeclareVectorInputPort("desired", 6)
        self._f_h = self.DeclareVectorInputPort("F_h", 2)
        if self._enabled:
            state = {self.xc_ticket()}
            inputs = {self.xc_ticket(), self.all_input_ports_ticket()}
            # [x_r; ẋ_r; ẍ_r] with ẍ_r of (8): computed once per context in this port's
            # cache; the xddot_r output and the time derivatives read it.
            self._reference = self.DeclareVectorOutputPort(
                "reference", 6, self._calc_reference, prerequisites_of_calc=inputs)
            self.DeclareVectorOutputPort(
                "x_r", 2, lambda c, o: o.SetFromVector(self._state(c)[:2]),
                prerequisites_of_calc=state)
            self.DeclareVectorOutputPort(
                "xdot_r", 2, lambda c, o: o.SetFromVector(self._state(c)[2:]),
                prerequisites_of_calc=state)
            self.DeclareVectorOutputPort(
                "xddot_r", 2, lambda c, o: o.SetFromVector(self._reference.Eval(c)[4:]),
                prerequisites_of_calc=inputs)
        else:
            self.DeclareVectorOutputPort(
                "reference", 6, lambda c, o: o.SetFromVector(self._desired.Eval(c)),
                prerequisites_of_calc={self._desired.ticket()})
            for k, name in enumerate(("x_r", "xdot_r", "xddot_r")):
                self.DeclareVectorOutputPort(
                    name, 2, lambda c, o, k=k: o.SetFromVector(
                        self._desired.Eval(c)[2 * k:2 * k + 2]),
                    prerequisites_of_calc={self._desired.ticket()})

    @staticmethod
    def _state(context) -> np.ndarray:
        """[x_r; ẋ_r], a read-only view of the context's state."""
        return context.get_continuous_state_vector().get_value()

    def _acceleration(self, context) -> np.ndarray:
        """ẍ_r = ẍ_d + M⁻¹(F_h − D(ẋ_r − ẋ_d) − K(x_r − x_d)), from (8), per task axis
        (scalar arithmetic: numpy's per-call cost would dominate on 2-vectors)."""
        x_r0, x_r1, v_r0, v_r1 = self._state(context).tolist()
        x_d0, x_d1, v_d0, v_d1, a_d0, a_d1 = self._desired.Eval(context).tolist()
        f0, f1 = self._f_h.Eval(context).tolist()
        (m0, m1), (d0, d1), (k0, k1) = self._gains
        return np.array([a_d0 + m0 * (f0 - d0 * (v_r0 - v_d0) - k0 * (x_r0 - x_d0)),
                         a_d1 + m1 * (f1 - d1 * (v_r1 - v_d1) - k1 * (x_r1 - x_d1))])

    def _calc_reference(self, context, output: BasicVector) -> None:
        out = output.get_mutable_value()
        out[:4] = self._state(context)
        out[4:] = self._acceleration(context)

    def DoCalcTimeDerivatives(self, context, derivatives):
        if not self._enabled:
            derivatives.get_mutable_vector().SetZero()
            return
        out = derivatives.get_mutable_vector().get_mutable_value()
        out[:2] = self._state(context)[2:]
        out[2:] = self._reference.Eval(context)[4:]

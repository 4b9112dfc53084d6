"""A user controller written outside the package, plugged in by ``controller.kind``
(README, "Extending"): PD + gravity compensation with a saturated integral term.

    drake-exo simulate --out results/custom \
        --set controller.kind=analysis/examples/custom_controller.py:PDIntegralGravity
    drake-exo verify results/custom

τ = Ĝ(q) − K_p z1 − K_v ż1 − K_i sat(ζ) − τ_e,  z1 = q − q_r*,  ζ̇ = z1,

with Ĝ the nominal model's gravity (in closed form, ``setup.dynamics``), sat the clip to
±ζ_max and conditional integration: ζ stops growing once |ζ| ≥ ζ_max (anti-windup), so the
integral term never exceeds K_i ζ_max. Gains per joint (shoulder, elbow); by default K_p,
K_v are ``pd_gravity``'s (K2 K1 + 1, K2) and K_i = 60 / 30 N·m/(rad·s), well inside the
Routh bound K_v K_p > M_ii K_i (252 / 640 at mid-range). Each is an option, e.g.
``--set 'controller.options={K_i: [80.0, 40.0], limit: 0.02}'``.
"""

import numpy as np

from drake_exo.blocks.baseline_controllers import pd_gains
from drake_exo.blocks.controller_protocol import ControllerBase, ControllerSetup, Measured


class PDIntegralGravity(ControllerBase):
    """PD + nominal gravity + saturated integral of z1 (module docstring). Its continuous
    state is ζ = ∫z1 dt [rad·s] (logged as ``adaptive_state``)."""

    def __init__(self, setup: ControllerSetup, K_p: list[float] | None = None,
                 K_v: list[float] | None = None, K_i: list[float] = (60.0, 30.0),
                 limit: float = 0.05):
        super().__init__(setup, num_states=2)
        default_K_p, default_K_v = pd_gains(setup.config)
        self.K_p = np.asarray(default_K_p if K_p is None else K_p, dtype=float)
        self.K_v = np.asarray(default_K_v if K_v is None else K_v, dtype=float)
        self.K_i = np.asarray(K_i, dtype=float)
        self.limit = float(limit)  # ζ_max [rad·s]
        if self.limit <= 0 or np.any(self.K_i < 0) or self.K_p.shape != (2,):
            raise ValueError("needs limit > 0, K_i >= 0 and two entries per gain")

    def control(self, t: float, x: np.ndarray, m: Measured) -> np.ndarray:
        gravity = self.setup.dynamics.terms(m.q[0], m.q[1], 0.0, 0.0)[2]
        z1, z1dot = m.q - m.q_r, m.qdot - m.qdot_r
        zeta = np.clip(x, -self.limit, self.limit)
        return gravity - self.K_p * z1 - self.K_v * z1dot - self.K_i * zeta - m.tau_e

    def state_derivative(self, t: float, x: np.ndarray, m: Measured) -> np.ndarray:
        z1 = m.q - m.q_r
        winding_up = (np.abs(x) >= self.limit) & (x * z1 > 0)
        return np.where(winding_up, 0.0, z1)

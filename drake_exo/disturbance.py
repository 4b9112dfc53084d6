"""Disturbance source block of Fig. 2: f_dis of (1), a joint torque [N m].

    f_dis(t) = bias + amplitude · sin(2π f t + phase),   per joint (shoulder, elbow).

Sign convention of the paper's (1): f_dis is on the left-hand side,
M q̈ + C q̇ + G + M_v + f_dis = τ + τ_e, so the plant receives −f_dis as its
``applied_generalized_force``.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_exo.config_io import ConfigError, check_positive

__all__ = ["DisturbanceConfig", "DisturbanceSource", "disturbance_torque"]


@dataclasses.dataclass
class DisturbanceConfig:
    """Scenario section ``disturbance``: f_dis = bias + amplitude sin(2π f t + phase)."""

    #: Per joint [N m].
    amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: f [Hz], shared by both joints.
    frequency: float = 0.5
    #: Per joint [rad].
    phase: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Per joint [N m].
    bias: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])

    def validate(self, source: str) -> None:
        for name in ("amplitude", "phase", "bias"):
            values = getattr(self, name)
            if len(values) != 2:
                raise ConfigError(source, f"disturbance.{name}",
                                  f"needs 2 entries (shoulder, elbow), got {values}")
            if not all(math.isfinite(v) for v in values):
                raise ConfigError(source, f"disturbance.{name}",
                                  f"must be finite, got {values}")
        check_positive(source, "disturbance.frequency", self.frequency)
        if not math.isfinite(self.frequency):
            raise ConfigError(source, "disturbance.frequency", "must be finite")


def disturbance_torque(t: float, config: DisturbanceConfig) -> np.ndarray:
    """f_dis(t) [N m] of (1)."""
    omega = 2.0 * np.pi * config.frequency
    return (np.asarray(config.bias, dtype=float) + np.asarray(config.amplitude, dtype=float)
            * np.sin(omega * t + np.asarray(config.phase, dtype=float)))


class DisturbanceSource(LeafSystem):
    """Output ``f_dis`` (2) [N m]; depends on time only. Apply −f_dis to the plant."""

    def __init__(self, config: DisturbanceConfig, source: str = "<DisturbanceSource>"):
        super().__init__()
        config.validate(source)
        self._omega = 2.0 * math.pi * config.frequency
        self._terms = tuple((float(b), float(a), float(p)) for b, a, p in
                            zip(config.bias, config.amplitude, config.phase, strict=True))
        # A disturbance without a sinusoid is constant: declared so, Drake computes it once.
        constant = all(a == 0.0 for _, a, _ in self._terms)
        self.DeclareVectorOutputPort(
            "f_dis", 2, self._calc,
            prerequisites_of_calc={self.nothing_ticket() if constant else self.time_ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        wt = self._omega * context.get_time()
        for i, (b, a, p) in enumerate(self._terms):
            output.SetAtIndex(i, b + a * math.sin(wt + p))

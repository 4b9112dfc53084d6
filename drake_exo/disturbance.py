"""Disturbance source block of Fig. 2: f_dis of (1), a joint torque [N m]."""

import dataclasses

__all__ = ["DisturbanceConfig"]


@dataclasses.dataclass
class DisturbanceConfig:
    """Scenario section ``disturbance``: f_dis = bias + amplitude sin(2π f t + phase)."""

    amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    frequency: float = 0.5
    phase: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    bias: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])

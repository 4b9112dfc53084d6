"""Impedance model block of Fig. 2, (8): M(ẍ − ẍ_d) + D(ẋ − ẋ_d) + K(x − x_d) = F_h."""

import dataclasses

__all__ = ["ImpedanceConfig"]


@dataclasses.dataclass
class ImpedanceConfig:
    """Scenario section ``impedance``: diagonal M [kg], D [N s/m], K [N/m] per task axis."""

    enabled: bool = True
    inertia: list[float] = dataclasses.field(default_factory=lambda: [2.0, 2.0])
    damping: list[float] = dataclasses.field(default_factory=lambda: [60.0, 60.0])
    stiffness: list[float] = dataclasses.field(default_factory=lambda: [400.0, 400.0])

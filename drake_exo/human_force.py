"""Human force source block of Fig. 2: F_h at the handle [N], task axes (x, z)."""

import dataclasses

__all__ = ["HumanForceConfig", "ForcePulse"]


@dataclasses.dataclass
class ForcePulse:
    """A smooth pulse: ``amplitude`` [N] per task axis, from ``onset`` for ``duration`` [s]."""

    onset: float = 0.0
    duration: float = 1.0
    amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])


@dataclasses.dataclass
class HumanForceConfig:
    """Scenario section ``human_force``."""

    #: "none", "pulses", "virtual_human" or "csv".
    kind: str = "pulses"
    pulses: list[ForcePulse] = dataclasses.field(default_factory=list)

"""BLF adaptive neural-network controller block of Fig. 2: (30)-(48)."""

import dataclasses

__all__ = ["ControllerConfig"]


@dataclasses.dataclass
class ControllerConfig:
    """Scenario section ``controller`` (Table II per joint: shoulder, elbow)."""

    #: k_d, the barrier on ‖z1‖ [rad] (32).
    k_d: float = 0.3
    K1: list[float] = dataclasses.field(default_factory=lambda: [10.0, 10.0])
    K2: list[float] = dataclasses.field(default_factory=lambda: [3.3, 2.1])
    Kr: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.5])
    #: K_d, the disturbance observer gain (44); Theorem 4 needs K_d − 2I > 0.
    K_d: list[float] = dataclasses.field(default_factory=lambda: [10.0, 10.0])

"""Trajectory reshaper block of Fig. 2: QP (19)-(21) solved online by the LVI-PDNN (27)."""

import dataclasses

__all__ = ["ReshapingConfig"]


@dataclasses.dataclass
class ReshapingConfig:
    """Scenario section ``reshaping`` (Sec. III)."""

    #: False passes x_d* through unchanged (the "reshaping off" comparison).
    enabled: bool = True
    #: N, waypoints per window (11 in the paper).
    num_waypoints: int = 11
    #: δ, waypoint spacing [s]; the window lasts Δt = (N − 1) δ.
    delta: float = 0.1
    #: ‖F_h‖ above which an interaction latches a window [N].
    force_threshold: float = 2.0

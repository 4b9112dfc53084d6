"""The human force of a live session (``human_force.kind: live``): a person at a browser.

``LiveHumanForce`` turns a commanded force (input ``command`` (2) [N]: what the keys, the
sliders and a gamepad of ``drake-exo interact`` ask for) into F_h at the handle (output
``F_h`` (2) [N]), the same port every other source has, so the force sensor, the reshaper
and the impedance model see it exactly as they see a scripted push.

The command is sampled every ``period`` by a periodic discrete update at t_k = k · period,
and the output is piecewise linear between knots (t_k, F_k):

    F_h(t) = F_k + (F_{k+1} − F_k) (t − t_k) / (t_{k+1} − t_k),   t_k <= t <= t_{k+1}

where F_{k+1}, set at t_k, is the command clipped to ``max_force`` (norm) and rate-limited to
``slew_rate`` from F_k. The two knots of the current segment live in the Context's discrete
state, never on the system. Two reasons for the ramp: the integrator sees a continuous force
(a key press is a push that rises, not a step), and a recording of the knots replayed by
``kind: csv`` is the same function of time, to the bit: the segment is evaluated by
``np.interp``, as ``ReplayedHumanForce`` evaluates a recording, and t_{k+1} is computed as
Drake computes the next sample time, so a replay reproduces the session.

An unconnected, unfixed ``command`` reads as zero (a scenario of kind ``live`` simulated
without a session is a run with no push).
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, InputPort, LeafSystem

from drake_exo.config_io import ConfigError, check_positive

__all__ = ["LiveForceConfig", "LiveHumanForce"]


@dataclasses.dataclass
class LiveForceConfig:
    """Scenario section ``human_force.live`` (``kind: live``). The block reads ``period``,
    ``max_force`` and ``slew_rate``; the session's controls (``drake_exo.live``) read
    ``key_force`` and ``key_hold`` and size the sliders by ``max_force``."""

    #: Sampling period of the command [s]; the knots of F_h lie on this grid.
    period: float = 0.01
    #: Largest ‖F_h‖ the user can apply [N] (the sliders span ±max_force).
    max_force: float = 20.0
    #: Largest rate of change of F_h [N/s]: a 10 N key push rises in 0.1 s at 100 N/s.
    slew_rate: float = 100.0
    #: Force of one push key along its axis [N] (above the reshaper's 2 N threshold).
    key_force: float = 10.0
    #: How long one key press keeps pushing [s of simulated time]; a held key's auto-repeat
    #: presses again and so keeps the push on.
    key_hold: float = 0.4

    def validate(self, source: str, prefix: str = "human_force.live") -> None:
        check_positive(source, f"{prefix}.period", self.period, minimum=1e-3, maximum=0.1,
                       unit=" s")
        check_positive(source, f"{prefix}.max_force", self.max_force, maximum=1e3, unit=" N")
        check_positive(source, f"{prefix}.slew_rate", self.slew_rate, maximum=1e6,
                       unit=" N/s")
        check_positive(source, f"{prefix}.key_force", self.key_force, maximum=1e3, unit=" N")
        check_positive(source, f"{prefix}.key_hold", self.key_hold, maximum=60.0, unit=" s")
        if self.key_force > self.max_force:
            raise ConfigError(source, f"{prefix}.key_force",
                              f"must be <= max_force = {self.max_force} N, got "
                              f"{self.key_force} N")


def clip_norm(force: np.ndarray, limit: float) -> np.ndarray:
    """``force`` scaled down to norm ``limit`` if it is longer (a copy)."""
    force = np.array(force, dtype=float)
    norm = math.hypot(force[0], force[1])
    if norm > limit:
        force *= limit / norm
    return force


class LiveHumanForce(LeafSystem):
    """Input ``command`` (2) [N] -> output ``F_h`` (2) [N]; see the module docstring.

    Discrete state (6): [t_k, F_k (2), t_{k+1}, F_{k+1} (2)]. ``F_h`` depends on time and
    that state only (no feedthrough from ``command``).
    """

    def __init__(self, config: LiveForceConfig):
        super().__init__()
        self._period = float(config.period)
        self._max = float(config.max_force)
        self._step = float(config.slew_rate) * self._period
        self._command = self.DeclareVectorInputPort("command", 2)
        initial = np.zeros(6)
        initial[3] = self._period  # F_h = 0 until the first sample sets a target
        self._knots = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareVectorOutputPort(
            "F_h", 2, self._calc,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})

    @property
    def period(self) -> float:
        """The sampling period of the command [s]."""
        return self._period

    @property
    def command_input(self) -> InputPort:
        """The ``command`` input port (fix its value in the session's context)."""
        return self._command

    def knot(self, context) -> tuple[float, np.ndarray]:
        """(t_k [s], F_k [N]) of the last sample in this system's ``context``: the value of
        F_h at t_k, which a linear interpolation through the knots reproduces."""
        x = context.get_discrete_state(self._knots).value()
        return float(x[0]), x[1:3].copy()

    @staticmethod
    def _force(t: float, x: np.ndarray) -> np.ndarray:
        """F_h at t on the segment of the knots x (held outside it)."""
        times = (x[0], x[3])
        return np.array([np.interp(t, times, (x[1], x[4])), np.interp(t, times, (x[2], x[5]))])

    def _sample(self, context, discrete_state) -> EventStatus:
        t = context.get_time()
        x = context.get_discrete_state(self._knots).value()
        now = self._force(t, x)
        if self._command.HasValue(context):
            target = clip_norm(self._command.Eval(context), self._max)
        else:
            target = np.zeros(2)
        target = now + clip_norm(target - now, self._step)
        # The next sample time as Drake's LeafSystem computes it: offset + k · period.
        following = (math.floor(t / self._period + 0.5) + 1.0) * self._period
        discrete_state.get_mutable_vector(self._knots).SetFromVector(
            np.concatenate([[t], now, [following], target]))
        return EventStatus.Succeeded()

    def _calc(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._knots).value()
        output.SetFromVector(self._force(context.get_time(), x))

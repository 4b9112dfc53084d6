"""The actuators between the controller's τ command and the plant [N·m]:

    τ_sat    = clip(τ_command, −τ_max, τ_max)           the URDF's effort limits (always)
    T τ̇_a    = τ_sat − τ_a                              first-order torque lag, T = torque_lag
    τ        = 0 on [loss_start, loss_start + loss_duration), τ_a elsewhere   (loss of actuation)

A lag much shorter than anything the loop resolves is algebraic (τ_a = τ_sat): below
``effective_torque_lag``'s threshold, ``LAG_ALGEBRAIC_FRACTION`` (5 %) of the loop's fastest
time scale (the shortest sample period of its sampled devices, or the controller's filter
T_f; 5 ms by default, so 0.25 ms), or ``algebraic_lag_below`` when set. Integrated, a lag T
is an eigenvalue −1/T: an explicit runge_kutta3 crosses it in steps of ≈ 2.5 T, so its
cost grows as 1/T as it shrinks (0.3 s of the default scenario with T = 4.4 µs took 26,889
steps and 39.6 s, against 155 steps and 0.22 s without it), while its effect on the motion
shrinks as T (it shifts τ by T in time: q moved by 0.39 rad/s · T on subject1, e.g.
9.8·10⁻⁵ rad at 0.25 ms over 1.5 s with a push; README, "Speed under faults").

All Drake C++ systems: ``Saturation``, then (only when configured) a
``FirstOrderLowPassFilter`` for the lag alone, or a ``SymbolicVectorSystem`` for a loss
interval (with the lag as its state, if any), so the default costs no more than before. A
stateless time-varying ``SymbolicVectorSystem`` aborts in Drake 1.51 when a continuous
integrator asks it for derivatives, so a loss without a lag carries one constant dummy state.
The lag's state starts at τ_a(0) = 0 (drives switched on at t = 0). The controller keeps
using its own command τ (what it can know); the plant gets τ.
"""

import dataclasses

import numpy as np
from pydrake.symbolic import MakeVectorVariable, Variable, if_then_else, logical_and
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import FirstOrderLowPassFilter, Saturation, SymbolicVectorSystem

from drake_exo.config_io import ConfigError, check_nonnegative
from drake_exo.laws.law_set import PAPER_LAWS, Laws

__all__ = ["LAG_ALGEBRAIC_FRACTION", "ActuatorConfig", "AddActuators", "effective_torque_lag"]

#: A torque lag below this fraction of the loop's fastest time scale is algebraic.
LAG_ALGEBRAIC_FRACTION = 0.05


@dataclasses.dataclass
class ActuatorConfig:
    """Scenario section ``actuators``: faults of the drives, off by default (saturation at
    the URDF's effort limits is always on)."""

    #: Time constant T of the first-order torque lag [s]; 0: none.
    torque_lag: float = 0.0
    #: Start of the loss-of-actuation interval [s].
    loss_start: float = 0.0
    #: Length of the interval during which τ = 0 [s]; 0: no loss.
    loss_duration: float = 0.0
    #: A ``torque_lag`` below this [s] is algebraic (τ_a = τ_sat); None: 5 % of the loop's
    #: fastest time scale (module docstring); 0: every lag is integrated, at its cost.
    algebraic_lag_below: float | None = None

    def validate(self, source: str, prefix: str = "actuators") -> None:
        for name in ("torque_lag", "loss_start", "loss_duration"):
            value = getattr(self, name)
            check_nonnegative(source, f"{prefix}.{name}", value)
            if not np.isfinite(value):
                raise ConfigError(source, f"{prefix}.{name}", "must be finite")
        if self.algebraic_lag_below is not None:
            check_nonnegative(source, f"{prefix}.algebraic_lag_below",
                              self.algebraic_lag_below, maximum=1.0, unit=" s")


def effective_torque_lag(config: ActuatorConfig, loop_time_scale: float) -> float:
    """The lag T [s] the actuators integrate: ``torque_lag``, or 0 (algebraic) when it is
    below ``algebraic_lag_below`` or, by default, LAG_ALGEBRAIC_FRACTION of
    ``loop_time_scale`` [s] (``Scenario.loop_time_scale``)."""
    threshold = (LAG_ALGEBRAIC_FRACTION * loop_time_scale if config.algebraic_lag_below is None
                 else config.algebraic_lag_below)
    T = float(config.torque_lag)
    return T if T >= threshold else 0.0


def AddActuators(builder: DiagramBuilder, config: ActuatorConfig,
                 effort_limits: np.ndarray, laws: Laws = PAPER_LAWS,
                 loop_time_scale: float = 0.0) -> tuple[InputPort, OutputPort]:
    """Adds saturation ("actuators", at ``laws.saturation_limits`` of the effort limits),
    then the lag and/or loss ("actuator_faults") when configured; returns (τ_command
    input, applied τ output). The lag is ``effective_torque_lag`` of ``loop_time_scale``
    [s] (0: every lag integrated)."""
    limits = laws.saturation_limits(effort_limits)
    saturation = builder.AddNamedSystem("actuators", Saturation(-limits, limits))
    T = effective_torque_lag(config, loop_time_scale)
    lag, loss = T > 0, config.loss_duration > 0
    if not (lag or loss):
        return saturation.get_input_port(), saturation.get_output_port()
    if not loss:
        faults = FirstOrderLowPassFilter(T, len(limits))
    else:
        t = Variable("t")
        u = MakeVectorVariable(len(limits), "tau_sat")
        t0, t1 = config.loss_start, config.loss_start + config.loss_duration
        on = if_then_else(logical_and(t >= t0, t < t1), 0.0, 1.0)
        if lag:  # T τ̇_a = τ_sat − τ_a, τ = on(t) τ_a
            x = MakeVectorVariable(len(limits), "tau_a")
            rates = [(ui - xi) / T for ui, xi in zip(u, x, strict=True)]  # not numpy's ufunc
            faults = SymbolicVectorSystem(time=t, state=x, input=u, dynamics=rates,
                                          output=[on * v for v in x])
        else:  # τ = on(t) τ_sat, one dummy state (module docstring)
            x = MakeVectorVariable(1, "dummy")
            faults = SymbolicVectorSystem(time=t, state=x, input=u, dynamics=[0.0 * x[0]],
                                          output=[on * v for v in u])
    faults = builder.AddNamedSystem("actuator_faults", faults)
    builder.Connect(saturation.get_output_port(), faults.get_input_port())
    return saturation.get_input_port(), faults.get_output_port()

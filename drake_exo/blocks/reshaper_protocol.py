"""The trajectory reshaper's protocol, and ``ReshaperBase``, which wires it for a user class.

A reshaper (``reshaping.kind``: ``pdnn``, ``exact_qp``, ``closed_form``, ``none``, or a user
class, ``blocks.plugins``) is a Drake system with

- input ``F_h`` (2: the measured handle force [N], the sensor's sample the latch decides on,
  ``reshaping.latch_sample``);
- outputs ``desired`` (6: [x_d; ẋ_d; ẍ_d], the reshaped reference [m, m/s, m/s²] the
  impedance model (8) follows) and its parts ``x_d``, ``xdot_d``, ``xddot_d`` (2 each), none
  of them depending directly on ``F_h`` (the force enters through update events, as in
  (11): that keeps the loop human → sensor → reshaper → plant free of algebraic loops);
- optional outputs, logged and verified when present (otherwise the diagram logs the
  defaults of ``RESHAPER_DEFAULTS``): ``control_points`` (6N: the live window's Bezier
  control points [P; Ṗ; P̈] per axis, zero without one), ``latched_force`` (2: F̂_h of the
  last window), ``latch_time`` (1: its t_i, −1 before the first), ``gap`` and ``residual``
  (1 each: the PDNN's relative gap to the exact optimum and its LVI residual (25)).

``ReshaperBase`` declares the ports, an abstract state ``memory`` (any Python object; Drake
copies it at each update, so keep it small or immutable with a ``__deepcopy__`` returning
itself) and a periodic check every ``reshaping.check_period``; a subclass writes

    class MyReshaper(ReshaperBase):
        def __init__(self, setup, gain=1.0):
            super().__init__(setup, initial_memory=...)
        def update(self, t, F_h, memory):   # every check: a new memory, or None
            ...
        def reference(self, t, memory):     # (3, 2): rows x_d, ẋ_d, ẍ_d; columns x, z
            ...

constructed as ``MyReshaper(setup, **reshaping.options)`` with a ``ReshaperSetup``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.laws.law_set import PAPER_LAWS, Laws

__all__ = ["RESHAPER_DEFAULTS", "RESHAPER_INPUTS", "RESHAPER_OUTPUTS", "ReshaperBase",
           "ReshaperSetup", "optional_reshaper_outputs"]

#: Input ports every reshaper has, and their sizes.
RESHAPER_INPUTS = {"F_h": 2}
#: Output ports every reshaper has.
RESHAPER_OUTPUTS = {"desired": 6, "x_d": 2, "xdot_d": 2, "xddot_d": 2}
#: The value the diagram logs for an optional output a reshaper does not have.
RESHAPER_DEFAULTS = {"control_points": 0.0, "latched_force": 0.0, "latch_time": -1.0,
                     "gap": 0.0, "residual": 0.0}


def optional_reshaper_outputs(num_waypoints: int) -> dict[str, int]:
    """The optional outputs and their sizes for N = ``num_waypoints``."""
    return {"control_points": 6 * num_waypoints, "latched_force": 2, "latch_time": 1,
            "gap": 1, "residual": 1}


@dataclasses.dataclass(frozen=True)
class ReshaperSetup:
    """What a reshaper is built from (``ReshaperBase``; the first argument of a user class)."""

    #: The scenario's ``reshaping`` section (N, δ, α, the box (21), the latch policy,
    #: ``check_period``, ``options``).
    config: ReshapingConfig
    #: x_d*(t), the desired trajectory: ``desired.values(t)`` is (3, 2), rows value, d/dt,
    #: d²/dt² [m, m/s, m/s²].
    desired: DesiredTrajectory
    #: The run's duration [s] (a window may not end after it: ``past_end_policy``).
    duration: float
    #: The equations of the built-in blocks (``laws.law_set.Laws``).
    laws: Laws = PAPER_LAWS


class ReshaperBase(LeafSystem):
    """A reshaper of the protocol (module docstring) whose subclass writes ``update`` and
    ``reference``.

    Args:
        setup: what the reshaper is built from (``ReshaperSetup``).
        initial_memory: the abstract state at t = 0 (any Python object).
        check_period: period of ``update`` [s] (default ``reshaping.check_period``; its
            first call is at t = 0).
    """

    def __init__(self, setup: ReshaperSetup, initial_memory: object = (),
                 check_period: float | None = None):
        LeafSystem.__init__(self)
        self.setup = setup
        self._desired_star = setup.desired
        self._memory = self.DeclareAbstractState(AbstractValue.Make(initial_memory))
        self._force = self.DeclareVectorInputPort("F_h", 2)
        period = setup.config.check_period if check_period is None else float(check_period)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._on_check)
        #: What every output depends on: time and the memory, never F_h.
        self.depends = {self.time_ticket(), self.abstract_state_ticket(self._memory)}
        self._desired_port = self.DeclareVectorOutputPort(
            "desired", 6, self._calc_desired, prerequisites_of_calc=self.depends)
        for k, name in enumerate(("x_d", "xdot_d", "xddot_d")):
            self.DeclareVectorOutputPort(
                name, 2, lambda context, out, k=k: out.SetFromVector(
                    self._desired_port.Eval(context)[2 * k:2 * k + 2]),
                prerequisites_of_calc=self.depends)

    # -- what a subclass writes -----------------------------------------------------------

    def update(self, t: float, F_h: np.ndarray, memory: object) -> object | None:
        """At every check (time t [s], measured force F_h (2,) [N]): the new memory, or None
        to keep it. Default: never changes it."""
        return None

    def reference(self, t: float, memory: object) -> np.ndarray:
        """[x_d; ẋ_d; ẍ_d] at time t as (3, 2) (rows value, d/dt, d²/dt²; columns x, z).
        Default: x_d* itself (no reshaping)."""
        return self.desired_star(t)

    # -- helpers and wiring ---------------------------------------------------------------

    def desired_star(self, t: float) -> np.ndarray:
        """x_d*(t) and its derivatives, (3, 2) [m, m/s, m/s²] (a new array)."""
        return np.array(self._desired_star.values(t), dtype=float)

    def memory(self, context) -> object:
        """The memory in ``context``."""
        return context.get_abstract_state(self._memory).get_value()

    def _on_check(self, context, state) -> EventStatus:
        new = self.update(context.get_time(), self._force.Eval(context).copy(),
                          self.memory(context))
        if new is None:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._memory).set_value(new)
        return EventStatus.Succeeded()

    def _calc_desired(self, context, output: BasicVector) -> None:
        out = np.asarray(self.reference(context.get_time(), self.memory(context)), dtype=float)
        output.SetFromVector(out.reshape(6))

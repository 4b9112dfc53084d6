"""The inner-loop controller's protocol, and ``ControllerBase``, which wires it for a user class.

A controller (``controller.kind``: a built-in, or a user class, ``blocks.plugins``) is a Drake
system with

- inputs ``state`` (4: measured [q; q̇] [rad, rad/s]), ``reference`` (6: the joint reference
  [q_r*; q̇_r*; q̈_r*]) and ``tau_e`` (2: the measured interaction torque Jᵀ F_h [N·m]), and
  optionally ``f_dis`` (2: the simulated disturbance; analysis only, not measurable);
- output ``tau`` (2: the commanded joint torque [N·m], saturated by the actuators after it);
- optional outputs ``diagnostics`` (``controller_config.DIAGNOSTICS``) and
  ``adaptive_state`` (any size: what a run logs of its state). Without them the diagram
  computes the diagnostics from q, q̇ and the reference (``tracking_diagnostics``) and logs
  an empty adaptive state.

``ControllerBase`` declares those ports, a cache entry shared by ``tau`` and the diagnostics,
and optional continuous state; a subclass writes its equations only:

    class MyController(ControllerBase):
        def __init__(self, setup, gain=1.0):
            super().__init__(setup, num_states=2)
        def control(self, t, x, m):             # τ [N·m] from the Measured m
            ...
        def state_derivative(self, t, x, m):    # ẋ (only with num_states > 0)
            ...

The class is constructed as ``MyController(setup, **controller.options)`` with a
``ControllerSetup``: the scenario's controller section, the nominal subject's plant (the
model the controller may assume; the true subject may be heavier, ``subject.mass_scale``)
and its closed-form dynamics.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from drake_exo.blocks.controller_config import DIAGNOSTICS, ControllerConfig
from drake_exo.laws import blf
from drake_exo.laws.kinematics import ArmDynamics
from drake_exo.laws.law_set import PAPER_LAWS, Laws

__all__ = ["CONTROLLER_INPUTS", "CONTROLLER_OPTIONAL_INPUTS", "CONTROLLER_OUTPUTS",
           "ControllerBase", "ControllerSetup", "Measured", "optional_controller_outputs",
           "tracking_diagnostics"]

_N = 2
#: Input ports every controller has, and their sizes.
CONTROLLER_INPUTS = {"state": 2 * _N, "reference": 3 * _N, "tau_e": _N}
#: An input a controller may have: the simulated f_dis (``observer_error: oracle``).
CONTROLLER_OPTIONAL_INPUTS = {"f_dis": _N}
#: Output ports every controller has.
CONTROLLER_OUTPUTS = {"tau": _N}


def optional_controller_outputs() -> dict[str, int | None]:
    """Outputs a controller may have: ``diagnostics`` (layout ``DIAGNOSTICS``) and
    ``adaptive_state`` (any size)."""
    return {"diagnostics": len(DIAGNOSTICS), "adaptive_state": None}


class Measured(NamedTuple):
    """What the controller receives at one instant (each (2,), shoulder and elbow)."""

    q: np.ndarray        # measured joint angles [rad]
    qdot: np.ndarray     # measured joint rates [rad/s]
    q_r: np.ndarray      # joint reference q_r* [rad]
    qdot_r: np.ndarray   # q̇_r* [rad/s]
    qddot_r: np.ndarray  # q̈_r* [rad/s²]
    tau_e: np.ndarray    # measured interaction torque Jᵀ F_h [N·m]


@dataclasses.dataclass(frozen=True)
class ControllerSetup:
    """What a controller is built from (``ControllerBase``; the first argument of a user
    class)."""

    #: The scenario's ``controller`` section (k_d, the BLF's gains, ``options``).
    config: ControllerConfig
    #: The nominal subject's ``ExoskeletonPlant`` (``subject.mass_scale`` = 1): the model a
    #: controller may assume (its ``plant``, ``geometry``: joint limits, effort limits).
    nominal: object
    #: The same nominal model in closed form: ``dynamics.terms(q1, q2, q̇1, q̇2)`` gives
    #: (M, C q̇, G) [kg·m², N·m, N·m] of (1), ``dynamics.damping`` the joints' M_v.
    dynamics: ArmDynamics
    #: The equations of the built-in blocks (``laws.law_set.Laws``).
    laws: Laws = PAPER_LAWS

    @property
    def k_d(self) -> float:
        """The barrier bound k_d of (32) [rad] (the loop-level output constraint)."""
        return float(self.config.k_d)


def tracking_diagnostics(m: Measured, k_d: float) -> np.ndarray:
    """The ``diagnostics`` vector of a controller without BLF internals: z1 = q − q_r* (30),
    z2 = ż1 = q̇ − q̇_r* (α1 = q̇_r*), V1 (32), ‖z1‖/k_d, zeros for the weight norms, f̂,
    the torque residual and q̈_f, α1 = q̇_r*."""
    z1, z2 = m.q - m.q_r, m.qdot - m.qdot_r
    zeros = np.zeros(_N)
    return np.r_[z1, z2, blf.blf_value(z1, k_d), blf.barrier_ratio(z1, k_d), np.zeros(4),
                 zeros, zeros, zeros, m.qdot_r]


class _Values:
    """The cache entry's value: τ and the diagnostics of one context."""

    __slots__ = ("diagnostics", "tau")


class ControllerBase(LeafSystem):
    """A controller of the protocol (module docstring) whose subclass writes ``control``
    (and, with ``num_states`` > 0, ``state_derivative``).

    Args:
        setup: what the controller is built from (``ControllerSetup``).
        num_states: size of its continuous state x (0: none); logged as ``adaptive_state``.
        initial_state: x(0) (default zeros).
    """

    def __init__(self, setup: ControllerSetup, num_states: int = 0,
                 initial_state: np.ndarray | None = None):
        LeafSystem.__init__(self)
        self.setup = setup
        self.k_d = setup.k_d
        self.num_states = int(num_states)
        x0 = np.zeros(self.num_states) if initial_state is None else np.asarray(
            initial_state, dtype=float).ravel()
        if x0.size != self.num_states:
            raise ValueError(f"initial_state has {x0.size} entries, num_states is "
                             f"{self.num_states}")
        self._state = self.DeclareVectorInputPort("state", 2 * _N)
        self._reference = self.DeclareVectorInputPort("reference", 3 * _N)
        self._tau_e = self.DeclareVectorInputPort("tau_e", _N)
        depends = {self.time_ticket(), *(p.ticket() for p in (self._state, self._reference,
                                                              self._tau_e))}
        if self.num_states:
            index = self.DeclareContinuousState(BasicVector(x0))
            depends.add(self.xc_ticket())
            self.DeclareStateOutputPort("adaptive_state", index)
        else:
            empty = BasicVector(np.zeros(0))
            self.DeclareVectorOutputPort("adaptive_state", 0,
                                         lambda context, output: output.SetFrom(empty),
                                         prerequisites_of_calc={self.nothing_ticket()})
        self._cache = self.DeclareCacheEntry(
            description="control and diagnostics",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(_Values()),
                                         calc=self._calc_values),
            prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("tau", _N, self._calc_tau,
                                     prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("diagnostics", len(DIAGNOSTICS), self._calc_diagnostics,
                                     prerequisites_of_calc={self._cache.ticket()})

    # -- what a subclass writes -----------------------------------------------------------

    def control(self, t: float, x: np.ndarray, m: Measured) -> np.ndarray:
        """τ (2,) [N·m] at time t [s] from the state x and the measured signals ``m``."""
        raise NotImplementedError(f"{type(self).__name__} must define control(t, x, m)")

    def state_derivative(self, t: float, x: np.ndarray, m: Measured) -> np.ndarray:
        """ẋ (num_states,) at time t [s]."""
        raise NotImplementedError(f"{type(self).__name__} has {self.num_states} states and "
                                  "must define state_derivative(t, x, m)")

    def diagnostics(self, t: float, x: np.ndarray, m: Measured) -> np.ndarray:
        """The ``diagnostics`` vector (default ``tracking_diagnostics``)."""
        return tracking_diagnostics(m, self.k_d)

    # -- the wiring -------------------------------------------------------------------------

    def measured(self, context) -> Measured:
        """The inputs at ``context`` as a ``Measured``."""
        y, r = self._state.Eval(context), self._reference.Eval(context)
        return Measured(y[:_N], y[_N:], r[:_N], r[_N:2 * _N], r[2 * _N:],
                        self._tau_e.Eval(context))

    def _x(self, context) -> np.ndarray:
        if not self.num_states:
            return np.zeros(0)
        return context.get_continuous_state_vector().CopyToVector()

    def _calc_values(self, context, abstract_value) -> None:
        t, x, m = context.get_time(), self._x(context), self.measured(context)
        v = abstract_value.get_mutable_value()
        v.tau = np.asarray(self.control(t, x, m), dtype=float).reshape(_N)
        v.diagnostics = np.asarray(self.diagnostics(t, x, m), dtype=float).reshape(
            len(DIAGNOSTICS))

    def _calc_tau(self, context, output) -> None:
        output.SetFromVector(self._cache.Eval(context).tau)

    def _calc_diagnostics(self, context, output) -> None:
        output.SetFromVector(self._cache.Eval(context).diagnostics)

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:
        if not self.num_states:
            return
        xdot = self.state_derivative(context.get_time(), self._x(context),
                                     self.measured(context))
        derivatives.get_mutable_vector().SetFromVector(
            np.asarray(xdot, dtype=float).reshape(self.num_states))

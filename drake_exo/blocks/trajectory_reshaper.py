"""Trajectory reshaper block of Fig. 2: QP (19)-(21) solved online by the LVI-PDNN (27).

The network (27) is the ``blocks.pdnn_network.PdnnNetwork`` system. How it is integrated is
``ReshapingConfig.pdnn_integration``:

- ``per_window`` (default): inside a window nothing enters the network (F̂_h, μ and the bounds
  are latched at t_i by (11)), so at the latch the reshaper simulates it through the whole
  window in a `Simulator` of its own (`WindowIntegrator`, radau3 by default) and keeps its
  trajectory, a continuous interpolant, in the window. The reshaper then has no continuous
  state and the closed loop's integrator does not pay the network's stiffness.
- ``inline``: v is continuous state of the reshaper, 2 × (N + 4) stored × ``STATE_SCALE``,
  integrated by the closed loop's own integrator (the cross-check of ``per_window``; it pins
  an explicit integrator's step at the network's stability limit while a window is live).

Abstract state: a `ReshapingWindow` — the latched t_i, the segment x_d of the current desired
trajectory at the N waypoints, F̂_h = 1·f_h(t_i) (11), the PDNN's μ and bounds, the exact
optimum (KKT, or OSQP when a bound is active), earlier, frozen deformations and, per window,
the network's trajectory.

Events: every ``check_period`` an unrestricted update samples F_h. If ‖F_h‖ > force_threshold
(with ``latch_on: onset``, only if it was not at the previous check) and no window is active
(or one is, but was latched at least ``relatch_interval`` ago) it latches a window at the
current time t_i: the live deformation (if any) is frozen into the base trajectory, the new
segment is sampled from that base, and v starts at 0 (zero deformation, zero duals), so the
reference is continuous. The first check at or after t_f ends the window. Inline only, the
same check holds the network still once its relative gap to the window's exact optimum is at
most ``freeze_tolerance`` (v̇ = 0 until the next latch): a simulation device that spares the
explicit integrator, not part of the network. Windows that would end after ``duration``
follow ``past_end_policy``.

Output: x_d = base + Φ(t) on [t_i, t_f], where base = x_d* + frozen deformations and Φ(t) is
the degree N−1 Bezier curve whose control points P(t) are the PDNN's primal waypoints, clipped
to the bounds and with the four pinned points of (15) set to their value 0, so Φ and Φ̇
vanish at t_i and t_f. The curve is bounded by (21) only at the waypoints: base moves between
them, so x_d may leave the box slightly between waypoints (the paper bounds waypoints only).
ẋ_d and ẍ_d are the time derivatives of that reference itself, control points moving:
ẋ_d = B'(t)P + B(t)Ṗ, ẍ_d = B''(t)P + 2B'(t)Ṗ + B(t)P̈, with Ṗ the network's rate. ẍ_d
jumps at t_f (the curve is C¹ there: (15) pins two waypoints at each end, not three). All
outputs depend on time and state only, never on F_h.
"""

import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from drake_exo.blocks.pdnn_network import (
    STATE_SCALE,
    PdnnTrajectory,
    WindowIntegrator,
    pdnn_field_rate_rows,
    pdnn_field_rows,
)
from drake_exo.blocks.plugins import check_kind
from drake_exo.config_io import ConfigError, check_finite, check_nonnegative, check_positive
from drake_exo.laws.bezier import BezierBasis, deformation_points
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.laws.latch import EPS, LatchPolicy, decide
from drake_exo.laws.law_set import PAPER_LAWS, Laws
from drake_exo.laws.pdnn import LinearTrajectory
from drake_exo.laws.reshaping_qp import QpSolver, ScaledReshapingQp, lvi_residual

__all__ = ["LATCH_ON", "LATCH_SAMPLES", "PAST_END_POLICIES", "PDNN_INTEGRATION",
           "PDNN_INTEGRATORS", "RESHAPER_KINDS", "STATE_SCALE", "ReshapingConfig",
           "ReshapingWindow", "TrajectoryReshaper"]

#: What to do with a window that would end after the run's duration.
PAST_END_POLICIES = ("skip", "run_past")
#: When a push latches a window (``ReshapingConfig.latch_on``).
LATCH_ON = ("push", "onset")
#: Which force sample a check decides on (``ReshapingConfig.latch_sample``).
LATCH_SAMPLES = ("previous", "current")
#: How the network (27) is integrated (``ReshapingConfig.pdnn_integration``).
PDNN_INTEGRATION = ("per_window", "inline")
#: Integrators a window's network may use: implicit ones (it is stiff), and runge_kutta3 for
#: comparison (113k steps per window at the default settling time).
PDNN_INTEGRATORS = ("radau3", "radau1", "implicit_euler", "runge_kutta3")


#: Built-in values of ``reshaping.kind`` (README, "Extending"; a user class is
#: "package.module:ClassName" or "path/to/file.py:ClassName", ``blocks.plugins``).
RESHAPER_KINDS = ("pdnn", "exact_qp", "closed_form", "none")
#: A value of ``options``: a number, a list of numbers, a string or a boolean.
OptionValue = list[float] | float | int | bool | str


@dataclasses.dataclass
class ReshapingConfig:
    """Scenario section ``reshaping`` (Sec. III)."""

    #: Which reshaper runs: "pdnn" (the paper's: the QP (19)-(21) by the LVI-PDNN (27), this
    #: module), "exact_qp" (the QP solved exactly at each latch, no network dynamics),
    #: "closed_form" (Losey & O'Malley's minimum-jerk deformation, no box (21)), "none"
    #: (x_d* unchanged, the impedance model only; the same as ``enabled: false``), or a
    #: user class ("package.module:ClassName", "path/to/file.py:ClassName").
    kind: str = "pdnn"
    #: Keyword arguments of a user class (``ClassName(setup, **options)``); built-in kinds
    #: take none.
    options: dict[str, OptionValue] = dataclasses.field(default_factory=dict)
    #: False passes x_d* through unchanged (the "reshaping off" comparison): ``kind: none``.
    enabled: bool = True
    #: N, waypoints per window (11 in the paper); at least 5 so one waypoint is free of (15).
    num_waypoints: int = 11
    #: δ, waypoint spacing [s]; the window lasts Δt = (N − 1) δ.
    delta: float = 0.1
    #: ‖F_h‖ above which an interaction latches a window [N].
    force_threshold: float = 2.0
    #: α of (10), deformation compliance [m/N]: with N = 11 the largest waypoint deformation
    #: is 20 α f_h, so the default turns a 10 N push into 3.0 cm (2.3 cm on the Bezier).
    alpha: float = 1.5e-4
    #: PDNN settling time [s]: primal relative error below 2 % for good (sets λ of (27)).
    #: The default 0.02 s is the paper's speed (it reports convergence in 0.018 s); the gap
    #: is below 1e-4 after 0.044 s, long before the first free waypoint at t_i + 2δ.
    settling_time: float = 0.02
    #: "per_window": the network is integrated through each window at its latch, in its own
    #: Simulator (module docstring); "inline": as continuous state of the closed loop.
    pdnn_integration: str = "per_window"
    #: Integrator and accuracy of a window's own Simulator (``per_window``); radau3 at 1e-4
    #: was the fastest measured (README, "Performance", B3).
    pdnn_integrator: str = "radau3"
    pdnn_accuracy: float = 1e-4
    #: ξ⁻, ξ⁺ of (21): task-space box [m] (x, z) the reshaped waypoints must stay in.
    lower_bound: list[float] = dataclasses.field(default_factory=lambda: [0.10, -0.50])
    upper_bound: list[float] = dataclasses.field(default_factory=lambda: [0.50, -0.10])
    #: Period at which F_h is sampled for latching [s]; t_i lies on this grid.
    check_period: float = 0.01
    #: While the push lasts, a new window is latched at most this often [s] (composing with
    #: the previous one); a value >= Δt re-latches only after the window ends.
    relatch_interval: float = 0.5
    #: "push": latch whenever ‖F_h‖ > force_threshold at a check (subject to
    #: ``relatch_interval``); "onset": only at an interaction onset, a check where
    #: ‖F_h‖ > force_threshold follows one where it was not (one window per push).
    latch_on: str = "push"
    #: A window ending after the run: "skip" does not latch it, "run_past" latches it anyway
    #: (the reference stays defined past the end).
    past_end_policy: str = "skip"
    #: Which force sample a check decides on when it falls on a sensor sample instant (every
    #: check does by default: 0.01 s is two sensor periods): "current", the sample the sensor
    #: takes at that instant (sample, then decide: the sensor's ``F_sample`` output), or
    #: "previous", the one held from a sensor period before (what Drake's event order gives
    #: a reshaper reading the held output: its unrestricted update runs before the sensor's
    #: discrete update at a shared instant). Between sensor samples both read the held one.
    #: README, "Design".
    latch_sample: str = "current"
    #: ``inline`` only: the PDNN is held still (v̇ = 0) once its relative gap to the window's
    #: exact optimum is at most this (checked every ``check_period``; module docstring); 0
    #: never holds it.
    #: The default is the steady-state gap of the settling criterion, 1e-4.
    freeze_tolerance: float = 1e-4

    @property
    def window(self) -> float:
        """Δt = (N − 1) δ [s]."""
        return (self.num_waypoints - 1) * self.delta

    @property
    def active_kind(self) -> str:
        """The reshaper that runs: ``kind``, or "none" when ``enabled`` is false."""
        return self.kind if self.enabled else "none"

    def validate(self, source: str) -> None:
        if check_kind(source, "reshaping.kind", self.kind, RESHAPER_KINDS):
            pass  # a user class: imported and checked when the diagram is built
        elif self.options:
            raise ConfigError(source, "reshaping.options", f"the built-in kind {self.kind!r} "
                              f"takes no options, got {self.options!r}")
        if not self.enabled and self.kind not in ("pdnn", "none"):
            raise ConfigError(source, "reshaping.enabled", f"false means kind: none, which "
                              f"contradicts kind: {self.kind!r} (set one of the two)")
        if not self.num_waypoints >= 5:
            raise ConfigError(source, "reshaping.num_waypoints",
                              f"must be >= 5 (B of (15) pins 4 waypoints), "
                              f"got {self.num_waypoints}")
        if self.num_waypoints > 101:  # the QP and the network grow as N²; 11 in the paper
            raise ConfigError(source, "reshaping.num_waypoints",
                              f"must be <= 101, got {self.num_waypoints}")
        # check_positive/check_nonnegative refuse NaN and inf; the minima keep λ of (27) and
        # the check grid from stalling a run (a 1e-6 s settling time did).
        check_positive(source, "reshaping.delta", self.delta, minimum=1e-3, unit=" s")
        check_nonnegative(source, "reshaping.force_threshold", self.force_threshold)
        check_positive(source, "reshaping.alpha", self.alpha)
        check_positive(source, "reshaping.settling_time", self.settling_time, minimum=1e-3,
                       unit=" s")
        check_positive(source, "reshaping.check_period", self.check_period, minimum=1e-4,
                       unit=" s")
        check_positive(source, "reshaping.relatch_interval", self.relatch_interval)
        check_nonnegative(source, "reshaping.freeze_tolerance", self.freeze_tolerance)
        for name in ("lower_bound", "upper_bound"):
            if len(getattr(self, name)) != 2:
                raise ConfigError(source, f"reshaping.{name}",
                                  f"needs 2 entries (x, z), got {getattr(self, name)}")
            check_finite(source, f"reshaping.{name}", getattr(self, name))
        for axis, (lo, hi) in enumerate(zip(self.lower_bound, self.upper_bound, strict=True)):
            if not lo <= hi:
                raise ConfigError(source, "reshaping.lower_bound",
                                  f"ξ⁻ must not exceed ξ⁺ (upper_bound), axis {axis}: "
                                  f"{lo} > {hi}")
        if self.latch_sample not in LATCH_SAMPLES:
            raise ConfigError(source, "reshaping.latch_sample",
                              f"must be one of {LATCH_SAMPLES}, got {self.latch_sample!r}")
        if self.latch_on not in LATCH_ON:
            raise ConfigError(source, "reshaping.latch_on",
                              f"must be one of {LATCH_ON}, got {self.latch_on!r}")
        if self.pdnn_integration not in PDNN_INTEGRATION:
            raise ConfigError(source, "reshaping.pdnn_integration",
                              f"must be one of {PDNN_INTEGRATION}, "
                              f"got {self.pdnn_integration!r}")
        if self.pdnn_integrator not in PDNN_INTEGRATORS:
            raise ConfigError(source, "reshaping.pdnn_integrator",
                              f"must be one of {PDNN_INTEGRATORS}, got {self.pdnn_integrator!r}")
        if not 0 < self.pdnn_accuracy <= 1e-2:
            raise ConfigError(source, "reshaping.pdnn_accuracy",
                              f"must be in (0, 1e-2], got {self.pdnn_accuracy!r}")
        if self.past_end_policy not in PAST_END_POLICIES:
            raise ConfigError(source, "reshaping.past_end_policy",
                              f"must state what to do with a window running past the end "
                              f"of the run: one of {PAST_END_POLICIES}, "
                              f"got {self.past_end_policy!r}")


@dataclasses.dataclass(frozen=True)
class ReshapingWindow:
    """A latched window (abstract state). Arrays are per axis: shape (2, N) or (2, N + 4)."""

    active: bool = False
    t_i: float = -np.inf
    t_f: float = -np.inf
    #: Times of the N waypoints [s].
    times: np.ndarray | None = None
    #: The segment x_d of the current desired trajectory at the waypoints [m].
    x_d: np.ndarray | None = None
    #: f_h(t_i) [N]; F̂_h = 1·f_h (11).
    f_h: np.ndarray | None = None
    mu: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    #: The exact optimum x̃_d* [m] and the PDNN's equilibrium v* (scaled).
    x_opt: np.ndarray | None = None
    v_opt: np.ndarray | None = None
    #: 1/‖x̃* − x_d‖ over both axes [1/m] (0 if the optimum is no deformation).
    gap_scale: float = 0.0
    #: Earlier windows' deformations, frozen at a re-latch: (t0, t1, control points (2, N)).
    frozen: tuple = ()
    #: ``per_window``: the network's trajectory through the window, in time since t_i (its
    #: closed form, or a spline through an integrator's steps where a bound binds).
    trajectory: LinearTrajectory | PdnnTrajectory | None = None
    #: ``inline``: the PDNN has converged (``freeze_tolerance``) and is held still; when.
    settled: bool = False
    settled_at: float = np.nan
    #: ‖F_h‖ > force_threshold at the last check (tracked with ``latch_on: onset``).
    pushing: bool = False

    def __deepcopy__(self, memo) -> "ReshapingWindow":
        """The window itself. A window is never changed in place (it is frozen, its arrays
        are never written after the latch; a change is a new window by
        ``dataclasses.replace``), so sharing is a copy. Drake copies the reshaper's abstract
        state before every periodic check (``check_period``), and a deep copy of the window
        and its network trajectory would cost at every check."""
        return self


class TrajectoryReshaper(LeafSystem):
    """F_h → reshaped [x_d; ẋ_d; ẍ_d] (``desired``, 6) and each part (2 each), PDNN residual
    (1), gap to the window's optimum (1), the window's ``control_points`` [P; Ṗ; P̈] (6 N),
    its ``latched_force`` F̂_h (2), ``latch_time`` (1: t_i of the last latched window [s], −1
    before the first)."""

    def __init__(self, config: ReshapingConfig, desired: DesiredTrajectory, duration: float,
                 laws: Laws = PAPER_LAWS):
        LeafSystem.__init__(self)
        self._config, self._desired, self._duration = config, desired, duration
        n_way = config.num_waypoints
        self._qp = ScaledReshapingQp(n_way, config.alpha, endpoint_matrix=laws.endpoint_matrix)
        self._lam = laws.pdnn_lambda(self._qp, config.settling_time)
        self._n = n_way + 4
        row_matrices = laws.pdnn_row_matrices(self._qp.H, self._lam)
        self._I_minus_Ht, self._lam_I_plus_H = row_matrices
        self._bezier = BezierBasis(n_way)
        self._deformation = laws.moving_bezier_deformation
        self._add_frozen = laws.add_frozen_deformations
        self._offsets = config.delta * np.arange(n_way)
        self._free = laws.free_waypoints(self._qp.pinned, n_way)
        self._lower = np.asarray(config.lower_bound, dtype=float)
        self._upper = np.asarray(config.upper_bound, dtype=float)
        self._bounded_solver = QpSolver(n_way, config.alpha, "osqp",
                                        endpoint_matrix=laws.endpoint_matrix)
        #: κ = ‖H⁻¹‖₂ of the residual bound (``gap_bound``).
        self._kappa = float(np.linalg.norm(self._qp.H_inverse, 2))
        self._policy = LatchPolicy(
            force_threshold=config.force_threshold, latch_on=config.latch_on,
            relatch_interval=config.relatch_interval, window=config.window,
            past_end_policy=config.past_end_policy, duration=duration)
        self._inline = config.pdnn_integration == "inline"
        #: Windows latched and the wall time [s] spent computing them (``latch_statistics``).
        self._stats = {"windows": 0, "wall_s": 0.0}
        self._window_integrator = None if self._inline else WindowIntegrator(
            self._qp, self._lam, config.pdnn_integrator, config.pdnn_accuracy, row_matrices)

        if self._inline:
            self.DeclareContinuousState(2 * self._n)
        self._window_index = self.DeclareAbstractState(AbstractValue.Make(ReshapingWindow()))
        self.DeclareVectorInputPort("F_h", 2)
        if config.enabled:
            self.DeclarePeriodicUnrestrictedUpdateEvent(config.check_period, 0.0, self._latch)
        depends = {self.time_ticket(), self.abstract_state_ticket(self._window_index)}
        if self._inline:
            depends.add(self.xc_ticket())
        #: The network's (v, v̇, v̈) at the context's time, shared by every output.
        self._network_cache = self.DeclareCacheEntry(
            description="network (v, v̇, v̈)",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make((None, None, None)),
                                         calc=self._calc_network),
            prerequisites_of_calc=depends)
        #: [x_d; ẋ_d; ẍ_d] in one port, for the impedance model (one crossing, not three);
        #: the x_d, xdot_d, xddot_d outputs read its (cached) value.
        self._desired_port = self.DeclareVectorOutputPort(
            "desired", 6, self._calc_desired, prerequisites_of_calc=depends)
        for k, name in enumerate(("x_d", "xdot_d", "xddot_d")):
            self.DeclareVectorOutputPort(
                name, 2, lambda context, out, k=k: out.SetFromVector(
                    self._desired_port.Eval(context)[2 * k:2 * k + 2]),
                prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("residual", 1, self._calc_residual,
                                     prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("gap", 1, self._calc_gap,
                                     prerequisites_of_calc=depends)
        #: The window's Bezier control points and their rates [P; Ṗ; P̈] (3 × 2 × N, per
        #: axis rows, zero without a window) and the latched force F̂_h (2; zero before the
        #: first window): what verification re-derives the reference and the network from.
        self.DeclareVectorOutputPort("control_points", 6 * n_way, self._calc_control_points,
                                     prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort(
            "latched_force", 2, self._calc_latched_force,
            prerequisites_of_calc={self.abstract_state_ticket(self._window_index)})
        self.DeclareVectorOutputPort(
            "latch_time", 1, self._calc_latch_time,
            prerequisites_of_calc={self.abstract_state_ticket(self._window_index)})

    # --- Public helpers -------------------------------------------------------------------

    @property
    def lam(self) -> float:
        """λ of (27) [1/s], from ``settling_time`` and the scaling."""
        return self._lam

    @property
    def qp(self) -> ScaledReshapingQp:
        return self._qp

    @property
    def window_integrator(self) -> WindowIntegrator | None:
        """The per-window network integrator (None inline), for its statistics."""
        return self._window_integrator

    def latch_statistics(self) -> dict:
        """Windows latched so far and the wall time [s] spent computing them (the exact
        optimum, the network's trajectory), over all contexts of this system."""
        return dict(self._stats)

    def latched_window(self, context) -> ReshapingWindow:
        """The window in ``context`` (with its exact optimum ``x_opt``), for verification."""
        return context.get_abstract_state(self._window_index).get_value()

    def pdnn_state(self, context) -> np.ndarray:
        """v at the context's time, shape (2, N + 4) (a copy; zeros without a window)."""
        v = self._network(context)[0]
        return np.zeros((2, self._n)) if v is None else v.copy()

    def pdnn_primal(self, context) -> np.ndarray:
        """x̃_d(t) = x_d + Φ(t) [m] of the live window, shape (2, N)."""
        window = self.latched_window(context)
        return window.x_d + self.pdnn_state(context)[:, :self._config.num_waypoints]

    def gap_bound(self, context) -> float:
        """The residual bound κ‖r‖ / (‖Φ‖ − κ‖r‖) on the live window's relative gap (inf if
        ‖Φ‖ <= κ‖r‖, 0 without a window), with r the LVI residual (25) and κ = ‖H⁻¹‖₂: a true
        bound without an active bound."""
        window = self.latched_window(context)
        if not window.active:
            return 0.0
        v = self.pdnn_state(context)
        bound = self._kappa * float(np.linalg.norm(self._residuals(v, window)))
        size = float(np.linalg.norm(v[:, :self._config.num_waypoints]))
        return bound / (size - bound) if size > bound else np.inf

    # --- The network --------------------------------------------------------------------------

    def _network(self, context) -> tuple:
        return self._network_cache.Eval(context)

    def _calc_network(self, context, value: AbstractValue) -> None:
        """(v, v̇, v̈) of the live window at the context's time, or Nones without one."""
        window = context.get_abstract_state(self._window_index).get_value()
        if not window.active:
            value.set_value((None, None, None))
        elif self._inline:
            v = context.get_continuous_state_vector().get_value().reshape(2, self._n) * (
                1.0 / STATE_SCALE)
            if window.settled:
                zero = np.zeros_like(v)
                value.set_value((v, zero, zero))
                return
            vdot = pdnn_field_rows(v, self._I_minus_Ht, self._lam_I_plus_H, window.mu,
                                   window.lower, window.upper)
            vddot = pdnn_field_rate_rows(v, vdot, self._I_minus_Ht, self._lam_I_plus_H,
                                         window.mu, window.lower, window.upper)
            value.set_value((v, vdot, vddot))
        else:
            value.set_value(window.trajectory.evaluate(context.get_time() - window.t_i))

    def DoCalcTimeDerivatives(self, context, derivatives):
        if not self._inline:
            return
        vdot = self._network(context)[1]
        out = derivatives.get_mutable_vector()
        if vdot is None:
            out.SetZero()
        else:
            out.SetFromVector(STATE_SCALE * vdot.ravel())

    def _residuals(self, v: np.ndarray, window: ReshapingWindow) -> np.ndarray:
        """The LVI residual (25) per axis, ‖P_Ω(v − (Hv + μ)) − v‖, shape (2,)."""
        return np.array([lvi_residual(v[a], self._qp.H, window.mu[a], window.lower[a],
                                      window.upper[a]) for a in range(2)])

    def _gap(self, v: np.ndarray, window: ReshapingWindow) -> float:
        """‖x̃ − x̃*‖ / ‖x̃* − x_d‖ of the live window (the ``gap`` output)."""
        phi_err = v[:, :self._config.num_waypoints] - (window.x_opt - window.x_d)
        return float(np.linalg.norm(phi_err)) * window.gap_scale

    # --- Events -----------------------------------------------------------------------------

    def _deformation_points(self, v: np.ndarray, window: ReshapingWindow) -> np.ndarray:
        """Bezier control points P of Φ (``reshaping_qp.deformation_points``)."""
        return deformation_points(v, window.lower, window.upper, self._free)

    def _base(self, t: float, frozen: tuple) -> np.ndarray:
        """x_d* plus frozen deformations: rows value, d/dt, d²/dt², shape (3, 2)."""
        return self._add_frozen(self._desired.values(t), self._bezier, t, frozen)

    def _latch(self, context, state):
        cfg = self._config
        t = context.get_time()
        window = context.get_abstract_state(self._window_index).get_value()
        force = self.get_input_port(0).Eval(context)
        decision = decide(self._policy, t, float(np.linalg.norm(force)), window.active,
                          window.t_i, window.t_f, window.pushing)  # (11)
        onset = cfg.latch_on == "onset"
        pushing, ended = decision.pushing, decision.ended
        abstract = state.get_mutable_abstract_state(self._window_index)
        if decision.latch:
            start = time.perf_counter()
            new = self._new_window(t, force, window, self.pdnn_state(context))
            self._stats["windows"] += 1
            self._stats["wall_s"] += time.perf_counter() - start
            abstract.set_value(dataclasses.replace(new, pushing=pushing) if onset else new)
            if self._inline:
                state.get_mutable_continuous_state().SetFromVector(np.zeros(2 * self._n))
            return EventStatus.Succeeded()
        changes = {}
        if onset and pushing != window.pushing:
            changes["pushing"] = pushing
        if ended:
            changes["active"] = False
        elif (self._inline and window.active and not window.settled
                and cfg.freeze_tolerance > 0
                and self._gap(self.pdnn_state(context), window) <= cfg.freeze_tolerance):
            changes.update(settled=True, settled_at=t)
        if changes:
            abstract.set_value(dataclasses.replace(window, **changes))
            return EventStatus.Succeeded()
        return EventStatus.DidNothing()

    def _new_window(self, t: float, force: np.ndarray, old: ReshapingWindow,
                    v_old: np.ndarray) -> ReshapingWindow:
        cfg, qp, n = self._config, self._qp, self._config.num_waypoints
        frozen = tuple(piece for piece in old.frozen if piece[1] > t)
        if old.active and t < old.t_f:
            frozen += ((old.t_i, old.t_f, self._deformation_points(v_old, old)),)
        times = t + self._offsets
        x_d = np.array([self._base(tk, frozen)[0] for tk in times]).T
        mu = np.empty((2, self._n))
        lower = np.empty((2, self._n))
        upper = np.empty((2, self._n))
        x_opt = np.empty((2, n))
        v_opt = np.empty((2, self._n))
        for axis in range(2):
            mu[axis] = qp.mu(force[axis])
            lower[axis], upper[axis] = qp.bounds(x_d[axis], self._lower[axis],
                                                 self._upper[axis])
            v_star = qp.kkt_solve(mu[axis])
            phi = v_star[:n]
            if np.any(phi < lower[axis, :n] - EPS) or np.any(phi > upper[axis, :n] + EPS):
                self._bounded_solver.update(x_d[axis], force[axis], x_d[axis] + lower[axis, :n],
                                            x_d[axis] + upper[axis, :n])
                phi = self._bounded_solver.solve() - x_d[axis]
                v_star = np.concatenate([phi, qp.dual_from_primal(phi, mu[axis])])
            x_opt[axis], v_opt[axis] = x_d[axis] + phi, v_star
        size = float(np.linalg.norm(x_opt - x_d))
        trajectory = None if self._inline else self._window_integrator.integrate(
            cfg.window, mu, lower, upper)
        return ReshapingWindow(
            active=True, t_i=t, t_f=t + cfg.window, times=times, x_d=x_d,
            f_h=np.array(force, dtype=float), mu=mu, lower=lower, upper=upper, x_opt=x_opt,
            v_opt=v_opt, gap_scale=1.0 / size if size > 0 else 0.0, frozen=frozen,
            trajectory=trajectory)

    # --- Outputs ----------------------------------------------------------------------------

    def _calc_desired(self, context, output: BasicVector):
        t = context.get_time()
        window = context.get_abstract_state(self._window_index).get_value()
        out = self._base(t, window.frozen)
        if window.active and window.t_i <= t <= window.t_f:
            n = self._config.num_waypoints
            v, vdot, vddot = self._network(context)
            out += self._deformation(t, window.t_i, window.t_f - window.t_i, v[:, :n],
                                     vdot[:, :n], vddot[:, :n], window.lower[:, :n],
                                     window.upper[:, :n], self._free, self._bezier.G)
        output.SetFromVector(out.ravel())

    def _calc_residual(self, context, output: BasicVector):
        window = context.get_abstract_state(self._window_index).get_value()
        if not window.active:
            output.SetAtIndex(0, 0.0)
            return
        output.SetAtIndex(0, float(np.linalg.norm(self._residuals(self._network(context)[0],
                                                                  window))))

    def _calc_gap(self, context, output: BasicVector):
        window = context.get_abstract_state(self._window_index).get_value()
        if not window.active:
            output.SetAtIndex(0, 0.0)
            return
        output.SetAtIndex(0, self._gap(self._network(context)[0], window))

    def _calc_control_points(self, context, output: BasicVector):
        window = context.get_abstract_state(self._window_index).get_value()
        t = context.get_time()
        if not (window.active and window.t_i <= t <= window.t_f):
            output.SetZero()
            return
        n = self._config.num_waypoints
        v, vdot, vddot = (x[:, :n] for x in self._network(context))
        lower, upper = window.lower[:, :n], window.upper[:, :n]
        # As the curve uses them (laws.bezier.moving_bezier_deformation): clipped to (21),
        # pinned points 0, rates 0 where clipped.
        moving = ((v > lower) & (v < upper)) * self._free
        points = deformation_points(v, window.lower, window.upper, self._free)
        output.SetFromVector(np.concatenate([points.ravel(), (moving * vdot).ravel(),
                                             (moving * vddot).ravel()]))

    def _calc_latched_force(self, context, output: BasicVector):
        f_h = context.get_abstract_state(self._window_index).get_value().f_h
        output.SetFromVector(np.zeros(2) if f_h is None else f_h)

    def _calc_latch_time(self, context, output: BasicVector):
        t_i = context.get_abstract_state(self._window_index).get_value().t_i
        output.SetAtIndex(0, t_i if np.isfinite(t_i) else -1.0)

"""The reshaping baselines (``reshaping.kind``: ``exact_qp``, ``closed_form``): a window's
deformation computed once at its latch and held, with no network dynamics.

Everything but the deformation is the PDNN reshaper's (``trajectory_reshaper``): the latch
policy (11) (``laws.latch``), the window [t_i, t_i + Δt] and its N waypoints, F̂_h = 1·f_h(t_i),
re-latching every ``relatch_interval`` while the push lasts (the live window's deformation
is frozen into the base and the new segment sampled from it), and the reference

    x_d(t) = x_d*(t) + Σ frozen B(t)P_k + B(t)P    on [t_i, t_i + Δt],

B the degree N − 1 Bernstein basis and P the window's control points: the deformation of
``laws.deformation`` with the four waypoints pinned by (15) set to 0, so x_d is C¹ at t_i
and t_i + Δt (ẍ_d steps there by ±B''P, as with the PDNN). P is constant through the window:
``control_points`` logs [P; 0; 0], ``gap`` and ``residual`` are 0.

- ``exact_qp``: P = Φ* of the QP (19)-(21) (``deformation.exact_deformation``).
- ``closed_form``: P = α H F̂_h, H = √N R⁻¹/‖R⁻¹‖₂ (``deformation.closed_form_deformation``;
  Losey & O'Malley), no box (21).

``latch_statistics`` counts the windows and the wall time spent computing them.
"""

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import BasicVector

from drake_exo.blocks.reshaper_protocol import ReshaperBase, ReshaperSetup
from drake_exo.laws.bezier import BezierBasis
from drake_exo.laws.latch import LatchPolicy, decide
from drake_exo.laws.reshaping_qp import QpSolver, ScaledReshapingQp

__all__ = ["LATCHED_KINDS", "LatchedReshaper", "LatchedWindow"]

#: The reshaping kinds this block implements.
LATCHED_KINDS = ("exact_qp", "closed_form")


@dataclasses.dataclass(frozen=True)
class LatchedWindow:
    """The reshaper's memory: the live window (if ``active``) and earlier, frozen pieces."""

    active: bool = False
    t_i: float = -np.inf
    t_f: float = -np.inf
    #: f_h(t_i) [N] (F̂_h = 1·f_h, (11)).
    f_h: np.ndarray | None = None
    #: The segment the window deforms: x_d* plus the frozen pieces at the waypoints (2, N).
    x_d: np.ndarray | None = None
    #: Control points P (2, N) [m], pinned waypoints 0.
    points: np.ndarray | None = None
    #: Earlier windows' pieces, frozen at a re-latch: (t0, t1, control points (2, N)).
    frozen: tuple = ()
    #: ‖F_h‖ > force_threshold at the last check (``latch_on: onset``).
    pushing: bool = False

    def __deepcopy__(self, memo) -> "LatchedWindow":
        """Itself: never changed in place (see ``ReshapingWindow.__deepcopy__``)."""
        return self


class LatchedReshaper(ReshaperBase):
    """F_h → reshaped [x_d; ẋ_d; ẍ_d] with a deformation fixed at each latch (module
    docstring); ``kind`` is "exact_qp" or "closed_form"."""

    def __init__(self, setup: ReshaperSetup, kind: str):
        if kind not in LATCHED_KINDS:
            raise ValueError(f"kind must be one of {LATCHED_KINDS}, got {kind!r}")
        super().__init__(setup, initial_memory=LatchedWindow())
        cfg, laws, n = setup.config, setup.laws, setup.config.num_waypoints
        self.kind = kind
        self._bezier = BezierBasis(n)
        self._free = laws.free_waypoints(np.array([0, 1, n - 2, n - 1]), n)
        self._offsets = cfg.delta * np.arange(n)
        self._policy = LatchPolicy(
            force_threshold=cfg.force_threshold, latch_on=cfg.latch_on,
            relatch_interval=cfg.relatch_interval, window=cfg.window,
            past_end_policy=cfg.past_end_policy, duration=setup.duration)
        self._deformation = self._exact(setup) if kind == "exact_qp" else self._closed(setup)
        self._stats = {"windows": 0, "wall_s": 0.0}
        depends = self.depends
        self.DeclareVectorOutputPort("control_points", 6 * n, self._calc_control_points,
                                     prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("latched_force", 2, self._calc_latched_force,
                                     prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("latch_time", 1, self._calc_latch_time,
                                     prerequisites_of_calc=depends)
        for name in ("gap", "residual"):
            self.DeclareVectorOutputPort(name, 1, lambda context, out: out.SetZero(),
                                         prerequisites_of_calc={self.nothing_ticket()})

    @staticmethod
    def _exact(setup: ReshaperSetup) -> Callable:
        cfg, laws = setup.config, setup.laws
        n = cfg.num_waypoints
        qp = ScaledReshapingQp(n, cfg.alpha, endpoint_matrix=laws.endpoint_matrix)
        solver = QpSolver(n, cfg.alpha, "osqp", endpoint_matrix=laws.endpoint_matrix)
        lower = np.asarray(cfg.lower_bound, dtype=float)
        upper = np.asarray(cfg.upper_bound, dtype=float)
        return lambda x_d, f_h: laws.exact_deformation(qp, solver, x_d, f_h, lower, upper)

    @staticmethod
    def _closed(setup: ReshaperSetup) -> Callable:
        cfg, laws = setup.config, setup.laws
        shape = laws.closed_form_shape(cfg.num_waypoints)
        return lambda x_d, f_h: laws.closed_form_deformation(shape, cfg.alpha, f_h)

    def latch_statistics(self) -> dict:
        """Windows latched so far and the wall time [s] spent computing them (all contexts
        of this system)."""
        return dict(self._stats)

    # -- the reshaper's equations ---------------------------------------------------------

    def _pieces(self, t: float, window: LatchedWindow) -> tuple:
        live = ((window.t_i, window.t_f, window.points),) if window.active else ()
        return window.frozen + live

    def _base(self, t: float, frozen: tuple) -> np.ndarray:
        """x_d* plus the frozen deformations at t, (3, 2)."""
        return self.setup.laws.add_frozen_deformations(self.desired_star(t), self._bezier, t,
                                                       frozen)

    def update(self, t: float, F_h: np.ndarray, memory: LatchedWindow) -> LatchedWindow | None:
        window = memory
        decision = decide(self._policy, t, float(np.linalg.norm(F_h)), window.active,
                          window.t_i, window.t_f, window.pushing)  # (11)
        onset = self._policy.latch_on == "onset"
        if decision.latch:
            start = time.perf_counter()
            frozen = tuple(piece for piece in window.frozen if piece[1] > t)
            if window.active and t < window.t_f:
                frozen += ((window.t_i, window.t_f, window.points),)
            times = t + self._offsets
            x_d = np.array([self._base(tk, frozen)[0] for tk in times]).T  # (2, N)
            points = self._deformation(x_d, F_h) * self._free
            self._stats["windows"] += 1
            self._stats["wall_s"] += time.perf_counter() - start
            return LatchedWindow(active=True, t_i=t, t_f=t + self.setup.config.window,
                                 f_h=np.array(F_h, dtype=float), x_d=x_d, points=points,
                                 frozen=frozen,
                                 pushing=decision.pushing if onset else False)
        changes = {}
        if onset and decision.pushing != window.pushing:
            changes["pushing"] = decision.pushing
        if decision.ended:
            changes["active"] = False
        return dataclasses.replace(window, **changes) if changes else None

    def reference(self, t: float, memory: LatchedWindow) -> np.ndarray:
        return self._base(t, self._pieces(t, memory))

    # -- the window's outputs -------------------------------------------------------------

    def _calc_control_points(self, context, output: BasicVector) -> None:
        window, t = self.memory(context), context.get_time()
        if not (window.active and window.t_i <= t <= window.t_f):
            output.SetZero()
            return
        n = self.setup.config.num_waypoints
        output.SetFromVector(np.concatenate([window.points.ravel(), np.zeros(4 * n)]))

    def _calc_latched_force(self, context, output: BasicVector) -> None:
        f_h = self.memory(context).f_h
        output.SetFromVector(np.zeros(2) if f_h is None else f_h)

    def _calc_latch_time(self, context, output: BasicVector) -> None:
        t_i = self.memory(context).t_i
        output.SetAtIndex(0, t_i if np.isfinite(t_i) else -1.0)

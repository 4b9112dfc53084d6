"""Deformations fixed at the latch: the reshaping baselines beside the PDNN (27).

A window's deformation Φ = x̃_d − x_d (per task axis, at the N waypoints; ``reshaping_qp``'s
coordinates) computed once, at the latch, from the latched segment x_d and force F̂_h = 1·f_h
(11), and then held for the whole window (no network dynamics):

- ``exact_deformation``: the optimum of the QP (19)-(21) itself. Where no bound of (21) binds,
  the KKT solve of the equality-only problem (stationarity and (20): machine precision);
  where one binds, the bounded solver (OSQP) gives the active set and the KKT system of that
  active set is solved again (``polish``), so the result is exact there too.
- ``closed_form_deformation``: the minimum-jerk deformation of Losey & O'Malley ("Trajectory
  Deformations from Physical Human-Robot Interaction", IEEE T-RO 2018), Φ = α H F̂_h with the
  shape H = √N R⁻¹/‖R⁻¹‖₂ (R = AᵀA of (12), A zero-padded, so no endpoint constraint (15)
  and no box (21)). For N = 11 the entries of H·1 run 0.40, 1.23, 2.31, 3.37, 4.12, 4.40, …
  (symmetric): with the same α its peak is 4.40 α f_h against the QP's 20.0 α f_h, since H
  is normalized (‖H‖₂ = √N) and the QP's R_ff⁻¹ is not.
"""

import numpy as np

from drake_exo.laws.latch import EPS
from drake_exo.laws.reshaping_qp import QpSolver, ScaledReshapingQp, energy_matrix

__all__ = ["closed_form_deformation", "closed_form_shape", "exact_deformation", "polish"]


def closed_form_shape(n: int) -> np.ndarray:
    """H·1 = √N R⁻¹1 / ‖R⁻¹‖₂ (n,): the deformation of a unit force on every waypoint."""
    R_inv = np.linalg.inv(energy_matrix(n))
    return np.sqrt(n) * (R_inv @ np.ones(n)) / np.linalg.norm(R_inv, 2)


def closed_form_deformation(shape: np.ndarray, alpha: float, f_h: np.ndarray) -> np.ndarray:
    """Φ = α H F̂_h per axis, (2, N) [m], for ``shape`` = ``closed_form_shape(N)``, α [m/N]
    and the latched f_h (2,) [N] (F̂_h = 1·f_h, (11))."""
    return alpha * np.outer(np.asarray(f_h, dtype=float), shape)


def polish(qp: ScaledReshapingQp, phi: np.ndarray, mu: np.ndarray, lower: np.ndarray,
           upper: np.ndarray, tolerance: float = 1e-9) -> np.ndarray | None:
    """The exact minimizer of one axis' scaled QP for the active set that ``phi`` (an
    approximate solution, (N,)) shows: the waypoints within ``tolerance`` [m] of a bound of
    (21) (``lower``, ``upper``: Φ±, (N,)) are fixed there, the pinned ones of (15) at 0, and
    the rest solve W_FF Φ_F = −c_F − W_FA Φ_A. None if that point is not optimal (a free
    waypoint outside its bounds, or a multiplier of the wrong sign)."""
    n = qp.n
    c = mu[:n]
    fixed = np.zeros(n)
    at_lower = np.abs(phi - lower) <= tolerance
    at_upper = np.abs(phi - upper) <= tolerance
    fixed[at_lower], fixed[at_upper] = lower[at_lower], upper[at_upper]
    active = at_lower | at_upper
    active[qp.pinned] = True
    fixed[qp.pinned] = 0.0
    free = ~active
    out = fixed.copy()
    if free.any():
        rhs = -c[free] - qp.W[np.ix_(free, active)] @ fixed[active]
        out[free] = np.linalg.solve(qp.W[np.ix_(free, free)], rhs)
    grad = qp.W @ out + c
    bounded = active.copy()
    bounded[qp.pinned] = False
    feasible = np.all(out[free] >= lower[free] - EPS) and np.all(out[free] <= upper[free] + EPS)
    scale = max(float(np.max(np.abs(c))), 1e-300)
    signs = (np.all(grad[at_lower & bounded] >= -1e-9 * scale)
             and np.all(grad[at_upper & bounded] <= 1e-9 * scale))
    return out if feasible and signs else None


def exact_deformation(qp: ScaledReshapingQp, solver: QpSolver, x_d: np.ndarray,
                      f_h: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Φ* of (19)-(21) per axis, (2, N) [m]: the segment ``x_d`` (2, N) [m], the latched f_h
    (2,) [N], the box ξ⁻, ξ⁺ (2,) [m] (widened at the pinned waypoints as ``qp.bounds``
    does). KKT where no bound binds, else OSQP polished on its active set (module
    docstring)."""
    n = qp.n
    out = np.empty((2, n))
    for axis in range(2):
        mu = qp.mu(f_h[axis])
        lo, hi = (b[:n] for b in qp.bounds(x_d[axis], lower[axis], upper[axis]))
        phi = qp.kkt_solve(mu)[:n]
        if np.any(phi < lo - EPS) or np.any(phi > hi + EPS):
            solver.update(x_d[axis], f_h[axis], x_d[axis] + lo, x_d[axis] + hi)
            phi = solver.solve() - x_d[axis]
            polished = polish(qp, phi, mu, lo, hi)
            if polished is not None:
                phi = polished
        out[axis] = phi
    return out

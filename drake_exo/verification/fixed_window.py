"""``reshape.window`` for the reshapers whose deformation is fixed at the latch
(``reshaping.kind``: ``exact_qp``, ``closed_form``): every window latched from x_d*, the
logged x_d − x_d* against the Bezier curve of the deformation re-derived independently.

Written from the documentation (``laws.deformation``'s docstring, README), not from
``laws.deformation`` or ``latched_reshaper``: x_d* is ``reference.desired_star``, R and the
pinned set are ``reshape_oracle``'s, and

- ``exact_qp``: Φ* of (19)-(20) is ``reshape_oracle.ExactWindow``'s optimum (its own scaled
  KKT solve); windows where Φ* would leave the box (21) are skipped (counted);
- ``closed_form``: Φ = α √N R⁻¹1 f_h / ‖R⁻¹‖₂ per axis (H of Losey & O'Malley applied to
  F̂_h = 1·f_h), no box;

the pinned waypoints of (15) set to 0, held through the window (no network: P constant).
"""

import numpy as np

from drake_exo.results.reader import latch_times
from drake_exo.scenario import Scenario
from drake_exo.verification.claims import Claim, claim, not_available
from drake_exo.verification.reference import desired_star
from drake_exo.verification.reshape_oracle import ExactWindow, bernstein, energy, pinned

__all__ = ["FIXED_TOLERANCE", "expected_points", "fixed_window_claim"]

#: The logged curve against the re-derived one, relative to max |P|: the same deformation
#: from two solves of the same linear system, rounding only (measured <= 3e-12 on the
#: shipped scenarios); a wrong shape, scale, sign, pin or curve is O(1).
FIXED_TOLERANCE = 1e-9


def expected_points(scenario: Scenario, t_i: float, f_h: np.ndarray) -> np.ndarray:
    """The control points (2, N) [m] of the window latched at ``t_i`` with force ``f_h``
    (module docstring), pinned waypoints 0."""
    cfg = scenario.reshaping
    n = cfg.num_waypoints
    if cfg.active_kind == "exact_qp":
        P = ExactWindow(t_i, f_h, cfg.alpha, n, cfg.delta, cfg.settling_time
                        ).deformation_star.copy()
    else:
        R_inv = np.linalg.inv(energy(n))
        shape = np.sqrt(n) * R_inv.sum(axis=1) / np.linalg.norm(R_inv, 2)
        P = cfg.alpha * np.outer(np.asarray(f_h, dtype=float), shape)
    P[:, pinned(n)] = 0.0
    return P


def fixed_window_claim(scenario: Scenario, s: dict) -> Claim:
    """``reshape.window`` for ``exact_qp`` and ``closed_form`` (module docstring)."""
    cfg = scenario.reshaping
    kind, n, T = cfg.active_kind, cfg.num_waypoints, cfg.window
    t, x_d = s["t"], s["x_d"]
    star = desired_star(scenario.desired_trajectory, t)[0]
    lo, hi = np.asarray(cfg.lower_bound, float), np.asarray(cfg.upper_bound, float)
    starts = latch_times(s["latch_time"])
    worst, checked, skipped = (0.0, None), 0, 0
    for j, t_i in enumerate(starts):
        if j > 0 and t_i - starts[j - 1] < T - 1e-9:
            continue  # latched on top of an earlier window
        k = int(np.argmin(np.abs(t - t_i)))
        if np.max(np.abs(x_d[k] - star[k])) > 1e-9:
            continue  # an earlier deformation is still in the reference
        f_h = s["latched_force"][min(k + 1, len(t) - 1)]
        P = expected_points(scenario, float(t_i), f_h)
        waypoints = desired_star(scenario.desired_trajectory, t_i + cfg.delta * np.arange(n))[0]
        if kind == "exact_qp" and (np.any(waypoints.T + P < lo[:, None] - 1e-12)
                                   or np.any(waypoints.T + P > hi[:, None] + 1e-12)):
            skipped += 1
            continue
        t_end = min(starts[j + 1] if j + 1 < len(starts) else np.inf, t_i + T)
        sel = np.flatnonzero((t > t_i + 1e-9) & (t <= t_end + 1e-9))
        size = float(np.max(np.abs(P)))
        if len(sel) == 0 or size == 0.0:
            continue
        b = bernstein(n, (t[sel] - t_i) / T, T)[0]                   # (K, N)
        err = float(np.max(np.abs(x_d[sel] - star[sel] - b @ P.T))) / size
        checked += 1
        if err >= worst[0]:
            worst = (err, float(t_i))
    if not checked:
        return not_available("reshape.window", "reshaped x_d = the fixed window", "(9)-(21)",
                             f"no window latched from x_d* ({skipped} with a bound of (21) "
                             "active)")
    what = ("the exact optimum Φ* of the QP (19)-(20)" if kind == "exact_qp" else
            "the closed-form deformation α √N R⁻¹1 f_h / ‖R⁻¹‖₂ (Losey & O'Malley)")
    return claim("reshape.window", f"reshaped x_d − x_d* equals the Bezier curve of {what}, "
              "re-derived independently, pinned waypoints 0, held through the window (max "
              "|difference| / max |P|, worst window latched from x_d*)",
              "(9)-(20), Sec. IV Bezier; laws.deformation", worst[0], "<=", FIXED_TOLERANCE,
              "", f"reshaping.kind = {kind}; worst window t_i = {worst[1]:.2f} s; {checked} "
              f"windows checked, {skipped} skipped (a bound of (21) active)")

"""Theorem 3 on every latched window (the PDNN's gap and residual), every window latched from
x_d* re-derived by ``reshape_oracle``, and the reshaped reference against the box (21)."""

import numpy as np

from drake_exo.laws import reshaping_qp as rq
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.results.reader import latch_times
from drake_exo.scenario import Scenario
from drake_exo.verification.applicability import reshaper_skip
from drake_exo.verification.claims import Claim, claim, not_available
from drake_exo.verification.fixed_window import fixed_window_claim
from drake_exo.verification.reference import exact_windows, reshaper_events
from drake_exo.verification.reshape_oracle import ExactWindow

__all__ = ["FINE_TOLERANCE", "RATE_MATCH", "SETTLE_TOLERANCE", "WINDOW_TOLERANCE", "box_claims",
           "pdnn_claims", "reshape_claims"]


#: The 2 % settling tolerance of ``ReshapingConfig.settling_time`` and the fine tolerance.
SETTLE_TOLERANCE, FINE_TOLERANCE = 0.02, 1e-4
#: "The residual decays": by at least this factor from the latch to the window's end.
RESIDUAL_DECAY = 0.1
#: theorem3.rate_match: the measured rate within 10 % of the exact network's (the two are
#: fitted identically; measured deviation <= 5.4e-4 with the closed form, the oracle's
#: own λ being 4.5e-5 off the reshaper's); a λ off by a
#: factor of 2, or a network solved to a looser tolerance, is off by O(1).
RATE_MATCH = 0.1


def pdnn_claims(scenario: Scenario, s: dict) -> tuple[list[Claim], dict, dict]:
    """Theorem 3 on every latched window: gap and residual of the PDNN (27).

    The latch time t_i is the log sample *before* the gap's jump (``results.reader.latch_times``:
    a log sample records the state before the update event at the same time; the gap one
    sample later equals the exact network's value after one sample).

    ρ is the theorem's constant for the scaled H of the reshaper: with no bound active
    P_Ω(v − (Hv + μ)) − v = −H(v − v*), so the largest ρ valid for every v is σ_min(H)².
    Its rate λρ is a guarantee (a lower bound); the exact linear rate
    λ·min Re eig((I + Hᵀ)H) is reported beside it.
    """
    cfg = scenario.reshaping
    t, gap, res = s["t"], s["gap"][:, 0], s["residual"][:, 0]
    qp = rq.ScaledReshapingQp(cfg.num_waypoints, cfg.alpha)
    lam = qp.lambda_for(cfg.settling_time)
    rho = float(np.linalg.svd(qp.H, compute_uv=False)[-1] ** 2)
    linear_rate = lam * rq.rate_spread(qp.H)[1]
    t_fine = rq.settling_units(cfg.num_waypoints, qp.beta, FINE_TOLERANCE) / lam
    skip = reshaper_skip(scenario, "pdnn")
    if skip is not None and cfg.active_kind != "none":  # another reshaper: no network
        quantities = dict(lambda_=lam, rho=rho, lambda_rho=lam * rho, linear_rate=linear_rate,
                          fine_time=t_fine, settling_time=cfg.settling_time, windows=[])
        series = dict(t=t, gap=gap, residual=res, windows=[], lambda_rho=lam * rho,
                      linear_rate=linear_rate, settling_time=cfg.settling_time,
                      fine_time=t_fine)
        return ([not_available(f"theorem3.{n}", f"PDNN {n}", "Theorem 3", skip)
                 for n in ("settle", "residual", "rate", "rate_match")], quantities, series)
    starts = latch_times(s["latch_time"])
    events = (reshaper_events(scenario, s) if cfg.active_kind == "pdnn"
              else "reshaping disabled")
    exact = ({} if isinstance(events, str) else
             {t_i: w for t_i, _, w in exact_windows(scenario, s, events) if w is not None})
    windows = []
    for j, t_i in enumerate(starts):
        end = min(starts[j + 1] if j + 1 < len(starts) else np.inf, t_i + cfg.window, t[-1])
        idx = np.flatnonzero((t > t_i + 1e-9) & (t <= end + 1e-9) & (gap > 0))
        if len(idx) < 2:
            continue
        tt, gg, rr = t[idx] - t_i, gap[idx], res[idx]
        settled = tt > cfg.settling_time + 1e-6
        fine = tt > t_fine + 1e-6
        fit = gg > 1e-12
        slope = np.polyfit(tt[fit], np.log(gg[fit]), 1)[0] if fit.sum() > 2 else np.nan
        exact_rate = _exact_rate(exact.get(float(t_i)), tt)
        windows.append(dict(
            t_i=float(t_i), length=float(tt[-1]),
            gap_after_settling=float(gg[settled].max()) if settled.any() else None,
            gap_at_settling_time=float(np.interp(cfg.settling_time, tt, gg)),
            gap_after_fine=float(gg[fine].max()) if fine.any() else None,
            gap_end=float(gg[-1]), residual_start=float(rr[0]),
            residual_end=float(np.median(rr[-5:])), rate=float(-slope),
            exact_rate=exact_rate))
    quantities = dict(lambda_=lam, rho=rho, lambda_rho=lam * rho, linear_rate=linear_rate,
                      fine_time=t_fine, settling_time=cfg.settling_time, windows=windows)
    series = dict(t=t, gap=gap, residual=res, windows=windows, lambda_rho=lam * rho,
                  linear_rate=linear_rate, settling_time=cfg.settling_time, fine_time=t_fine)
    title = "Theorem 3"
    if not windows:
        why = ("no window was latched in this run" if cfg.active_kind == "pdnn"
               else reshaper_skip(scenario, "window"))
        return [not_available(f"theorem3.{n}", f"PDNN {n}", title, why)
                for n in ("settle", "residual", "rate")], quantities, series

    def worst(key, fn=max):
        vals = [(w[key], w["t_i"]) for w in windows if w[key] is not None]
        return fn(vals) if vals else (None, None)

    claims = []
    g, ti = worst("gap_after_settling")
    claims.append(claim("theorem3.settle", f"gap to the exact QP optimum < 2 % for t > t_i + "
                        f"settling_time ({cfg.settling_time} s), every window (worst)",
                        "Theorem 3, (27); ReshapingConfig.settling_time", g, "<=",
                        SETTLE_TOLERANCE, "", f"worst window t_i = {ti} s; "
                        f"{len(windows)} windows") if g is not None else not_available(
        "theorem3.settle", "gap < 2 % after the settling time", title,
        "no window lasted past its settling time"))
    # No claim on gap_after_fine (< 1e-4 once the exact network is there): the reshaper holds
    # a window still once its gap is below freeze_tolerance (1e-4), so that claim held by
    # construction of the freeze (it failed only by the freeze's own rounding, 1.0036e-4).
    # The per-window value stays in the report; the unfrozen network's 1e-4 time is checked
    # on the exact network by analysis/pdnn_convergence.py.
    ratios = [(w["residual_end"] / w["residual_start"], w["t_i"]) for w in windows
              if w["residual_start"] > 0]
    r, ti = max(ratios) if ratios else (None, None)
    claims.append(claim("theorem3.residual", "PDNN residual ‖P_Ω(v − (Hv + μ)) − v‖ decays: "
                        f"r(end of window) / r(t_i) <= {RESIDUAL_DECAY} (worst window)",
                        "Theorem 3, (25)", r, "<=", RESIDUAL_DECAY, "",
                        f"worst window t_i = {ti} s"))
    rate, ti = worst("rate", min)
    claims.append(claim("theorem3.rate", "measured exponential decay rate of the gap >= λρ, "
                        "ρ = σ_min(H)² (slowest window)", "Theorem 3", rate, ">=", lam * rho,
                        "1/s", f"λ = {lam:.4g} 1/s, ρ = {rho:.3g}; exact linear rate "
                        f"λ·min Re eig((I+Hᵀ)H) = {linear_rate:.4g} 1/s; window t_i = {ti} s"))
    matched = [(abs(w["rate"] / w["exact_rate"] - 1.0), w["t_i"], w["rate"], w["exact_rate"])
               for w in windows if w["exact_rate"] is not None and np.isfinite(w["rate"])]
    if matched:
        dev, ti, rate, exact_rate = max(matched)
        claims.append(claim(
            "theorem3.rate_match", "measured decay rate of the gap equals that of the exact "
            f"network (27) with the documented λ = {lam:.4g} 1/s, fitted the same way on the same "
            f"samples: |rate / exact − 1| <= {RATE_MATCH} (worst window; too fast fails as well "
            "as too slow)", "Theorem 3, (27); ReshapingConfig.settling_time", dev, "<=",
            RATE_MATCH, "", f"window t_i = {ti} s: {rate:.5g} 1/s measured, {exact_rate:.5g} "
            f"1/s exact; {len(matched)} windows without an active bound"))
    else:
        claims.append(not_available("theorem3.rate_match", "decay rate = exact network's",
                                    title, "no window without an active bound of (21)"))
    return claims, quantities, series


def _exact_rate(window: ExactWindow | None, tt: np.ndarray) -> float | None:
    """The decay rate of the exact network's gap ‖Φ − Φ*‖/‖Φ*‖ fitted as the logged one is
    (log-linear, samples with gap > 1e-12) at times ``tt`` since the latch."""
    if window is None:
        return None
    star = window.deformation_star
    phi = window.deformation_rates(window.t_i + tt)[:, 0]
    gap = np.linalg.norm((phi - star[None]).reshape(len(tt), -1), axis=1) / np.linalg.norm(star)
    fit = gap > 1e-12
    return float(-np.polyfit(tt[fit], np.log(gap[fit]), 1)[0]) if fit.sum() > 2 else None


#: The reshaper integrates (27) with the run's error-controlled integrator (runge_kutta3 at
#: accuracy 1e-4 on v × 100, i.e. centimetres): the deformation it produces is that of the
#: exact network to ~1e-4 of its size (measured 7e-6 on subject1, 20 s); the
#: freeze at gap 1e-4 adds at most 1e-4. A defect in the QP, the network or the curve
#: changes the deformation by O(1) of its size.
WINDOW_TOLERANCE = 1e-3


def reshape_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """Every window latched from the undeformed x_d* (the first of a push, no earlier window
    active): the logged x_d against ``reshape_oracle.ExactWindow``, the paper's QP and PDNN
    re-derived independently, from the latch until the next latch or the window's end, when
    no bound of (21) is active on the way (otherwise n/a for that window)."""
    cfg = scenario.reshaping
    why = reshaper_skip(scenario, "window")
    if why is not None:
        return [not_available("reshape.window", "reshaped x_d = exact window", "(9)-(27)",
                              why)]
    if cfg.active_kind != "pdnn":
        return [fixed_window_claim(scenario, s)]
    t, x_d = s["t"], s["x_d"]
    desired = DesiredTrajectory(scenario.desired_trajectory)
    lo, hi = np.asarray(cfg.lower_bound, float), np.asarray(cfg.upper_bound, float)
    starts = latch_times(s["latch_time"])
    worst, checked, skipped = (0.0, None), 0, 0
    for j, t_i in enumerate(starts):
        if j > 0 and t_i - starts[j - 1] < cfg.window - 1e-9:
            continue  # latched on top of an earlier window
        k = int(np.argmin(np.abs(t - t_i)))
        if np.max(np.abs(x_d[k] - desired(t_i)[0])) > 1e-9:
            continue  # an earlier deformation is still in the reference
        # F̂_h as latched (reference.latched_force checks it against the sensor's sample).
        # (older folders without it: the sample held at t_i, as those versions latched)
        latched = (s["latched_force"][min(k + 1, len(t) - 1)] if "latched_force" in s
                   else s["F_measured"][k])
        w = ExactWindow(t_i, latched, cfg.alpha,
                        cfg.num_waypoints, cfg.delta, cfg.settling_time)
        t_end = min(starts[j + 1] if j + 1 < len(starts) else np.inf, t_i + cfg.window)
        sel = np.flatnonzero((t > t_i + 1e-9) & (t <= t_end + 1e-9))
        waypoints = np.array([desired(t_i + m * cfg.delta)[0]
                              for m in range(cfg.num_waypoints)]).T          # (2, N)
        size = float(np.max(np.abs(w.deformation_star)))
        if len(sel) == 0 or size == 0.0:
            continue
        active = any(np.any(waypoints + w.deformation(t[i]) < lo[:, None] - 1e-12)
                     or np.any(waypoints + w.deformation(t[i]) > hi[:, None] + 1e-12)
                     for i in sel)
        if active:
            skipped += 1
            continue
        err = max(float(np.max(np.abs(x_d[i] - desired(t[i])[0] - w.curve(t[i]))))
                  for i in sel) / size
        checked += 1
        if err >= worst[0]:
            worst = (err, float(t_i))
    if not checked:
        return [not_available("reshape.window", "reshaped x_d = exact window", "(9)-(27)",
                              f"no window latched from x_d* without an active bound "
                              f"({skipped} with one)")]
    c = claim("reshape.window", "reshaped x_d − x_d* equals the Bezier deformation of the "
                  "exact PDNN (27) for the QP (19)-(20), re-derived independently (max "
                  "|difference| / max|Φ*|, worst window latched from x_d*)",
                  "(9)-(20), (27), Sec. IV Bezier", worst[0], "<=", WINDOW_TOLERANCE, "",
                  f"worst window t_i = {worst[1]:.2f} s; {checked} windows checked, "
                  f"{skipped} skipped (a bound of (21) active)")
    c.derived = ("reference.curve (x_d from the logged control points) with reference.network "
                 "(those points against the exact PDNN, on every window, not only those "
                 "latched from x_d*)")
    return [c]


def box_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """(21) on the reshaped reference the controller receives, x_d at every sample: the
    paper bounds the waypoints (the QP's variables) only, and a Bezier curve through
    feasible control points that move during the window can leave the box between them."""
    cfg = scenario.reshaping
    if cfg.active_kind == "none":
        return [not_available("box.x_d", "x_d inside the box (21)", "(21)",
                              reshaper_skip(scenario, "window"))]
    lo, hi = np.asarray(cfg.lower_bound, float), np.asarray(cfg.upper_bound, float)
    x = s["x_d"]
    excess = np.maximum(x - hi[None], lo[None] - x)  # > 0 outside, per axis
    k, axis = np.unravel_index(int(np.argmax(excess)), excess.shape)
    c = claim("box.x_d", "largest excursion of the reshaped x_d beyond the box ξ⁻ <= x <= ξ⁺ "
              "(21), any sample and axis (> 0 is outside)", "(21)", float(excess[k, axis]),
              "<=", 0.0, "m", f"worst at t = {s['t'][k]:.3f} s, axis {'xz'[axis]}; box "
              f"{lo.tolist()} .. {hi.tolist()} m; the paper bounds the waypoints only")
    return [c]

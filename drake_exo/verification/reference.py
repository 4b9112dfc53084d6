"""The reference chain of Fig. 2 re-derived from what a run logged: the reshaped x_d and its
derivatives from the window's logged control points, the network's control points from the
exact PDNN, the latched force from the sensor's samples, and the continuity of x_d at every
event of the reshaper (latch, re-latch, end of a live or frozen window).

Independent of ``laws.bezier``, ``laws.desired_trajectory`` and the reshaper: x_d* is the
documented formula (``desired_star``), the curve the Bernstein polynomials of
``reshape_oracle.bernstein``, the network ``reshape_oracle.ExactWindow``.

What is logged (``simulation.LOGGED_PORTS``): ``desired`` = [x_d; ẋ_d; ẍ_d] and
``control_points`` = [P; Ṗ; P̈] of the live window (zero without one) every 0.01 s,
``latch_time`` (t_i of the last window), ``latched_force`` (its F̂_h); ``desired_sensor`` at
every sensor sample. A sample at t holds the values *before* the update events at t (a
latch at t appears in the next sample), so the sample at a re-latch holds the control points
the reshaper freezes there.
"""

import dataclasses
import itertools

import numpy as np

from drake_exo.results.reader import latch_times
from drake_exo.scenario import Scenario
from drake_exo.verification.applicability import reshaper_skip
from drake_exo.verification.claims import Claim, claim, not_available
from drake_exo.verification.reshape_oracle import ExactWindow, bernstein, pinned

__all__ = ["Events", "desired_star", "exact_windows", "reconstruct", "reference_claims",
           "reshaper_events"]

#: Same instant on two logging grids (k·0.01 and k·0.005 differ by ulps) [s].
_SAME = 1e-9


def desired_star(config, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x_d*, ẋ_d*, ẍ_d* (K, 2) at times ``t`` (K,) of ``desired_trajectory`` as documented:
    start + s(t)·A·(sin(ωt + φ) − sin φ), s the quintic ramp 10u³ − 15u⁴ + 6u⁵, u = t/T_r."""
    t = np.asarray(t, dtype=float)[:, None]
    start, amp = np.asarray(config.start, float), np.asarray(config.amplitude, float)
    phase, w = np.asarray(config.phase, float), 2.0 * np.pi / float(config.period)
    T = float(config.ramp_time)
    if T > 0.0:
        u = np.clip(t / T, 0.0, 1.0)
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
        ds = 30.0 * u**2 * (1.0 - u) ** 2 / T
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
    else:
        s, ds, dds = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    arg = w * t + phase
    f = amp * (np.sin(arg) - np.sin(phase))
    df = amp * w * np.cos(arg)
    ddf = -amp * w * w * np.sin(arg)
    return start + s * f, s * df + ds * f, s * ddf + 2.0 * ds * df + dds * f


@dataclasses.dataclass(frozen=True)
class Events:
    """The reshaper's windows as the log shows them: latch times t_i, their ends t_i + Δt,
    and the frozen pieces (t0, t1, control points (2, N)) of windows re-latched before their
    end (frozen at the re-latch, applied after it)."""

    latches: np.ndarray
    ends: np.ndarray
    frozen: tuple
    #: The re-latch time at which each frozen piece was frozen.
    frozen_at: np.ndarray

    @property
    def all(self) -> np.ndarray:
        """Every instant where x_d may change its piece: latches and window ends."""
        return np.unique(np.concatenate([self.latches, self.ends]))


def reshaper_events(scenario: Scenario, s: dict) -> Events | str:
    """The windows of the run (``Events``), or why they cannot be read from the log."""
    cfg = scenario.reshaping
    if "control_points" not in s:
        return "the run did not log the reshaper's control points"
    n, T = cfg.num_waypoints, cfg.window
    t, points = s["t"], s["control_points"]
    latches = latch_times(s["latch_time"])
    frozen, frozen_at = [], []
    for t_i, t_next in itertools.pairwise(latches):
        if t_next < t_i + T - _SAME:
            k = np.flatnonzero(np.abs(t - t_next) < _SAME)
            if len(k) == 0:
                return (f"no logged sample at the re-latch t = {t_next:.6g} s (log period "
                        f"{t[1] - t[0]:.3g} s, check period {cfg.check_period:.3g} s)")
            frozen.append((float(t_i), float(t_i + T), points[k[0], :2 * n].reshape(2, n)))
            frozen_at.append(float(t_next))
    return Events(latches, latches + T, tuple(frozen), np.array(frozen_at))


def _add_curve(out: tuple, b: tuple, P: np.ndarray, Pd=None, Pdd=None) -> None:
    """out (x, ẋ, ẍ) (K, 2) += the Bezier of control points P (K, 2, N) or (2, N), moving
    with rates Pd, Pdd (None: fixed points); b the basis and its time derivatives (K, N)."""
    x, xd, xdd = out
    b0, b1, b2 = b
    P = np.broadcast_to(P, (len(b0), *P.shape[-2:]))
    x += np.einsum("kn,kan->ka", b0, P)
    xd += np.einsum("kn,kan->ka", b1, P)
    xdd += np.einsum("kn,kan->ka", b2, P)
    if Pd is not None:
        xd += np.einsum("kn,kan->ka", b0, Pd)
        xdd += 2.0 * np.einsum("kn,kan->ka", b1, Pd) + np.einsum("kn,kan->ka", b0, Pdd)


def reconstruct(scenario: Scenario, s: dict, events: Events) -> tuple[np.ndarray, ...]:
    """x_d, ẋ_d, ẍ_d (K, 2) at the 100 Hz samples from x_d* (documented formula), the
    frozen pieces and the live window's logged P, Ṗ, P̈: x_d = x_d* + Σ B(t)P_frozen + B(t)P(t),
    ẋ_d = … + B'P + BṖ, ẍ_d = … + B''P + 2B'Ṗ + BP̈ (Sec. IV)."""
    cfg = scenario.reshaping
    n, T = cfg.num_waypoints, cfg.window
    t = s["t"]
    out = desired_star(scenario.desired_trajectory, t)
    cp = s["control_points"].reshape(len(t), 3, 2, n)
    t_i = s["latch_time"][:, 0]
    # Exact comparisons, as the reshaper makes them: log times are the contexts' times.
    live = np.flatnonzero((t_i >= 0.0) & (t > t_i) & (t <= t_i + T))
    if len(live):
        b = bernstein(n, np.clip((t[live] - t_i[live]) / T, 0.0, 1.0), T)
        part = tuple(np.zeros((len(live), 2)) for _ in range(3))
        _add_curve(part, b, cp[live, 0], cp[live, 1], cp[live, 2])
        for full, p in zip(out, part, strict=True):
            full[live] += p
    for (t0, t1, P), at in zip(events.frozen, events.frozen_at, strict=True):
        on = np.flatnonzero((t > at) & (t >= t0) & (t <= t1))
        if len(on):
            b = bernstein(n, np.clip((t[on] - t0) / T, 0.0, 1.0), T)
            part = tuple(np.zeros((len(on), 2)) for _ in range(3))
            _add_curve(part, b, P)
            for full, p in zip(out, part, strict=True):
                full[on] += p
    return out


#: reference.curve, reference.rates: the logged x_d, ẋ_d, ẍ_d against the curve rebuilt from
#: the logged control points at the same sample: rounding only (measured <= 2e-12, relative).
CURVE_TOLERANCE = 1e-9
#: reference.differences: Simpson's rule on the sensor-rate samples of one smooth piece,
#: x(t+h) − x(t−h) = (h/3)(ẋ(t−h) + 4ẋ(t) + ẋ(t+h)) + O(h⁵ x⁽⁵⁾), and the same for ẋ and ẍ
#: [m, m/s]. Measured <= 1.3e-10 m and 1.3e-8 m/s at 200 Hz on the shipped scenarios, once
#: the network's transient (2 settling times after a latch) and the instants where x_d is not
#: C³ (the reshaper's events, the ends of the ramp of x_d*) are left out; a rate that is not
#: the derivative of the reference (a frozen piece's B'P dropped, a wrong B'') is O(1e-3).
DIFFERENCE_TOLERANCE = (1e-7, 1e-5)
#: reference.network: the logged P, Ṗ, P̈ against ``ExactWindow``, relative to the largest
#: exact value of each in the window. The oracle finds β and the settling λt by its own
#: searches (λ within 5e-5 of the reshaper's): measured <= 4.9e-5 with the closed form; the
#: natural spline through radau3's steps put P̈ off by 5e-2; ``inline`` integrates the network
#: at the closed loop's accuracy and holds it once its gap is below ``freeze_tolerance``.
NETWORK_TOLERANCE = {"per_window": 1e-3, "inline": 5e-2}
#: reference.latched_force: F̂_h against the sensor's sample [N] (copies: rounding only).
FORCE_TOLERANCE = 1e-12
#: reference.end_steps: the step of ẍ_d at a window's end against −B''(1)P: the right limit
#: is extrapolated linearly from the next two sensor samples (O(h² x⁽⁴⁾), measured <= 2.5e-4
#: m/s² at 200 Hz); absolute [m/s²] plus relative to the predicted step.
STEP_TOLERANCE = (1e-2, 2e-2)

#: The signals these claims read.
LOGGED = ("desired", "control_points", "latch_time", "latched_force", "t_sensor",
          "desired_sensor", "F_measured_sensor")

_IDS = ("reference.curve", "reference.rates", "reference.differences.velocity",
        "reference.differences.acceleration", "reference.network", "reference.latched_force",
        "reference.continuity.position", "reference.continuity.velocity",
        "reference.end_steps")


def reference_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The claims of the module docstring (``reference.*``)."""
    why = reshaper_skip(scenario, "window")
    if why is not None:
        return [not_available(i, "reshaped reference", "Sec. IV", why) for i in _IDS]
    missing = [k for k in LOGGED if k not in s]
    if missing:
        return [not_available(i, "reshaped reference", "Sec. IV", f"the run did not log "
                              f"{', '.join(missing)} (a results folder of an older version)")
                for i in _IDS]
    events = reshaper_events(scenario, s)
    if isinstance(events, str):
        return [not_available(i, "reshaped reference", "Sec. IV", events) for i in _IDS]
    claims = _curve_claims(scenario, s, events)
    claims += _difference_claims(scenario, s, events)
    claims.append(_network_claim(scenario, s, events))
    claims.append(_latched_force_claim(scenario, s, events))
    claims += _event_claims(scenario, s, events)
    return claims


def _curve_claims(scenario: Scenario, s: dict, events: Events) -> list[Claim]:
    rebuilt = reconstruct(scenario, s, events)
    d = s["desired"]

    def rel(j: int) -> tuple[float, float]:
        logged = d[:, 2 * j:2 * j + 2]
        scale = float(np.max(np.abs(logged)))
        return float(np.max(np.abs(logged - rebuilt[j]))) / max(scale, 1e-300), scale

    (e0, s0), (e1, s1), (e2, s2) = rel(0), rel(1), rel(2)
    text = ("x_d* (the documented formula) plus the Bezier curves of the frozen pieces and of "
            "the live window's logged control points P")
    return [
        claim("reference.curve", f"logged x_d equals {text} (max |difference| / max |x_d|, "
              "every sample)", "Sec. IV, (13)", e0, "<=", CURVE_TOLERANCE, "",
              f"max |x_d| = {s0:.4g} m; {len(events.latches)} windows, "
              f"{len(events.frozen)} frozen"),
        claim("reference.rates", "logged ẋ_d, ẍ_d equal the time derivatives of that curve, "
              "B'P + BṖ and B''P + 2B'Ṗ + BP̈ with the logged Ṗ, P̈ (max |difference| / max "
              "|logged|, worse of the two)", "Sec. IV", max(e1, e2), "<=", CURVE_TOLERANCE, "",
              f"ẋ_d {e1:.2e} (max {s1:.4g} m/s), ẍ_d {e2:.2e} (max {s2:.4g} m/s²)"),
    ]


def _sensor_index(s: dict, times: np.ndarray) -> np.ndarray:
    """Index of each of ``times`` in the sensor-rate log (−1 where it has no sample)."""
    ts = s["t_sensor"]
    k = np.clip(np.searchsorted(ts, times - _SAME), 0, len(ts) - 1)
    return np.where(np.abs(ts[k] - times) < _SAME, k, -1)


def _difference_claims(scenario: Scenario, s: dict, events: Events) -> list[Claim]:
    """Simpson's rule over every pair of sensor intervals inside one smooth piece of x_d."""
    ts, ds = s["t_sensor"], s["desired_sensor"]
    x, v, a = ds[:, :2], ds[:, 2:4], ds[:, 4:]
    ramp = float(scenario.desired_trajectory.ramp_time)
    kinks = np.concatenate([events.all, [0.0, ramp] if ramp > 0 else [0.0]])
    # A pair [t_{k−1}, t_{k+1}] is smooth if no kink lies in it and the network's transient
    # is over.
    lo, hi = ts[:-2], ts[2:]
    smooth = np.ones(len(lo), bool)
    for kink in kinks:  # conservatively: an event an ulp off a sample is on either side
        smooth &= ~((lo <= kink + _SAME) & (hi >= kink - _SAME))
    settle = 2.0 * scenario.reshaping.settling_time
    for t_i in events.latches:
        smooth &= ~((hi > t_i + _SAME) & (lo < t_i + settle - _SAME))
    k = np.flatnonzero(smooth) + 1
    out = []
    for name, (f, df), bound, unit in (("velocity", (x, v), DIFFERENCE_TOLERANCE[0], "m"),
                                       ("acceleration", (v, a), DIFFERENCE_TOLERANCE[1],
                                        "m/s")):
        if len(k) == 0:
            out.append(not_available(f"reference.differences.{name}", "Simpson", "Sec. IV",
                                     "no smooth pair of sensor intervals"))
            continue
        H = (ts[k + 1] - ts[k - 1])[:, None]
        r = np.max(np.abs(f[k + 1] - f[k - 1] - H / 6.0 * (df[k - 1] + 4 * df[k]
                                                           + df[k + 1])), axis=1)
        j = int(np.argmax(r))
        what = ("x_d against ẋ_d" if name == "velocity" else "ẋ_d against ẍ_d")
        out.append(claim(f"reference.differences.{name}", f"differences of the logged {what}: "
                         "Simpson's rule over two sensor intervals of one smooth piece (max "
                         "|residual|)", "Sec. IV", float(r[j]), "<=", bound, unit,
                         f"worst at t = {ts[k[j]]:.4f} s; {len(k)} pairs"))
    return out


def _waypoint_base(scenario: Scenario, events: Events, t_i: float) -> np.ndarray:
    """x_d* plus the pieces frozen by t_i at the waypoints of the window latched at t_i,
    (2, N): the segment its QP deforms."""
    cfg = scenario.reshaping
    n, T = cfg.num_waypoints, cfg.window
    times = t_i + cfg.delta * np.arange(n)
    base = desired_star(scenario.desired_trajectory, times)[0]
    for (t0, t1, P), at in zip(events.frozen, events.frozen_at, strict=True):
        on = (at <= t_i + _SAME) & (times >= t0 - _SAME) & (times <= t1 + _SAME)
        if on.any():
            b = bernstein(n, np.clip((times[on] - t0) / T, 0.0, 1.0), T)[0]
            base[on] += b @ P.T
    return base.T


def exact_windows(scenario: Scenario, s: dict, events: Events
                  ) -> list[tuple[float, np.ndarray, ExactWindow | None]]:
    """(t_i, indices of its 100 Hz samples strictly inside the window, its ``ExactWindow`` for
    the logged F̂_h) of every latched window with samples (the sample at the window's end
    holds what the past-end policy made of it: ``reference.end_steps`` checks it); the
    window is None where the exact network takes a free waypoint out of the box (21) at a
    sample (a bound binds: (27) is not linear there)."""
    cfg = scenario.reshaping
    n, T = cfg.num_waypoints, cfg.window
    t, lt = s["t"], s["latch_time"][:, 0]
    lo, hi = np.asarray(cfg.lower_bound, float), np.asarray(cfg.upper_bound, float)
    free = np.setdiff1d(np.arange(n), pinned(n))
    out = []
    for t_i in events.latches:
        sel = np.flatnonzero((np.abs(lt - t_i) < _SAME) & (t > t_i + _SAME)
                             & (t < t_i + T - _SAME))  # the end's sample is after its event
        if len(sel) == 0:
            continue
        window = ExactWindow(t_i, s["latched_force"][sel[0]], cfg.alpha, n, cfg.delta,
                             cfg.settling_time)
        base = _waypoint_base(scenario, events, t_i)[:, free]
        phi = window.deformation_rates(t[sel])[:, 0][..., free]
        bounded = np.any(base + phi <= lo[:, None]) or np.any(base + phi >= hi[:, None])
        out.append((float(t_i), sel, None if bounded else window))
    return out


def _network_claim(scenario: Scenario, s: dict, events: Events) -> Claim:
    """Every window whose waypoints stay inside (21): logged P, Ṗ, P̈ against the exact
    network from v = 0 for the logged F̂_h."""
    cfg = scenario.reshaping
    why = reshaper_skip(scenario, "pdnn")
    if why is not None:
        return not_available("reference.network", "network against the exact PDNN", "(27)",
                             why)
    n = cfg.num_waypoints
    t = s["t"]
    cp = s["control_points"].reshape(len(t), 3, 2, n)
    worst, checked, bounded = (0.0, None, ""), 0, 0
    for t_i, sel, window in exact_windows(scenario, s, events):
        if window is None:
            bounded += 1
            continue
        exact = window.deformation_rates(t[sel])                               # (K, 3, 2, N)
        exact[..., pinned(n)] = 0.0
        checked += 1
        for m, name in enumerate(("P", "Ṗ", "P̈")):
            scale = float(np.max(np.abs(exact[:, m])))
            if scale == 0.0:
                continue
            err = float(np.max(np.abs(cp[sel, m] - exact[:, m]))) / scale
            if err > worst[0]:
                worst = (err, t_i, name)
    if not checked:
        return not_available("reference.network", "network against the exact PDNN", "(27)",
                             f"no window without an active bound ({bounded} with one)")
    mode = cfg.pdnn_integration
    return claim("reference.network", "the window's logged control points P and their rates "
                 "Ṗ, P̈ equal the exact PDNN (27) from v = 0 for the logged F̂_h (max "
                 "|difference| / max |exact|, worst of P, Ṗ, P̈ and windows)", "(27), Theorem 3",
                 worst[0], "<=", NETWORK_TOLERANCE[mode], "",
                 f"worst: {worst[2]} of the window latched at {worst[1]} s; {checked} windows "
                 f"checked, {bounded} with a bound of (21) active skipped; {mode}")


def _latched_force_claim(scenario: Scenario, s: dict, events: Events) -> Claim:
    """F̂_h of each window against the force sample the check decided on
    (``reshaping.latch_sample``). A sensor-rate sample holds the value from before the
    updates at its instant: ``previous`` (the sample held at t_i) is the first one at or
    after t_i, ``current`` (at a sample instant t_i, the sample taken there) the first one
    after t_i; between sensor samples both are the held sample."""
    cfg = scenario.reshaping
    t, lt, ts = s["t"], s["latch_time"][:, 0], s["t_sensor"]
    current = cfg.latch_sample == "current"
    worst, at = 0.0, None
    for t_i in events.latches:
        after = np.flatnonzero((lt == t_i) & (t > t_i))
        k = np.flatnonzero(ts > t_i + _SAME if current else ts >= t_i - _SAME)
        if len(after) == 0 or len(k) == 0:
            continue
        err = float(np.max(np.abs(s["latched_force"][after[0]] - s["F_measured_sensor"][k[0]])))
        if err >= worst:
            worst, at = err, float(t_i)
    if at is None:
        return not_available("reference.latched_force", "latched force", "(11)",
                             "no window with a sensor sample after its latch")
    sample = "taken at t_i (sample, then decide)" if current else "held at t_i"
    return claim("reference.latched_force", f"F̂_h of every window equals the sensor's sample "
                 f"{sample} (latch_sample: {cfg.latch_sample}; max |difference|)", "(11)",
                 worst, "<=", FORCE_TOLERANCE, "N", f"worst window t_i = {at} s")


def _extrapolate(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """(x, ẋ, ẍ) at the time of sample ``a`` + dt from samples ``a`` and ``b`` = a one sample
    further from it (rows [x, ẋ, ẍ] of 6), by a cubic Taylor step with the jerk from ẍ."""
    jerk = (a[4:] - b[4:]) / dt
    x = a[:2] + dt * a[2:4] + dt * dt / 2 * a[4:] + dt**3 / 6 * jerk
    v = a[2:4] + dt * a[4:] + dt * dt / 2 * jerk
    return x, v, a[4:] + dt * jerk


def _limits(ts: np.ndarray, ds: np.ndarray, k: int, te: float, h: float) -> tuple:
    """Left value, right limit (x, ẋ, ẍ) and the two samples the right limit comes from, at
    an event ``te`` at sensor sample k. A sample records the state before the updates at
    its instant: at or before te it is the left limit and the right one is extrapolated
    back from the next two; an ulp after te (t_i + Δt is a sum, not a grid time) it is
    already the right limit and the left one is extrapolated forward from the two before."""
    if ts[k] <= te:
        one, two = ds[k + 1], ds[k + 2]
        return ds[k], _extrapolate(one, two, -h), one, two
    left = np.concatenate(_extrapolate(ds[k - 1], ds[k - 2], h))
    return left, (ds[k, :2], ds[k, 2:4], ds[k, 4:]), ds[k], ds[k + 1]


def _predicted_step(s: dict, events: Events, te: float, cp: np.ndarray,
                    b2_end: np.ndarray) -> np.ndarray:
    """The step of ẍ_d at ``te`` from the pieces ending there, −B''(1)P each (2,): a live
    window's P at its last sample (converged long before its end), a frozen piece's P."""
    t, lt = s["t"], s["latch_time"][:, 0]
    predicted = np.zeros(2)
    T = events.ends[0] - events.latches[0]
    frozen_starts = np.array([piece[0] for piece in events.frozen])
    for t_i in events.latches[np.abs(events.latches + T - te) < _SAME]:
        last = np.flatnonzero((lt == t_i) & (t > t_i) & (t <= t_i + T))
        if last.size and not np.any(frozen_starts == t_i):  # not re-latched: live to its end
            predicted -= cp[last[-1], 0] @ b2_end  # a live window ends
    for (_t0, t1, P), at in zip(events.frozen, events.frozen_at, strict=True):
        if abs(t1 - te) < _SAME and at < te:
            predicted -= P @ b2_end  # a frozen piece ends
    return predicted


def _event_claims(scenario: Scenario, s: dict, events: Events) -> list[Claim]:
    """x_d at every event on the sensor-rate log: the sample at the event holds the left
    limit; the right limit is extrapolated from the next two samples, x ≈ x₁ − hẋ₁ + h²ẍ₁/2
    − h³j/6, ẋ ≈ ẋ₁ − hẍ₁ + h²j/2, ẍ ≈ ẍ₁ − hj (j = (ẍ₂ − ẍ₁)/h) (``_limits``: the other way
    round when the sample falls an ulp after the event). Right after a latch the
    new window's network rises within about one sensor period, so the extrapolation's error
    is bounded by how much ẍ_d changes there, A: the largest of its changes over the first
    two intervals and of the step of the pieces ending at the event; |Δx| <= h²A/2 (C⁰),
    |Δẋ| <= hA (C¹), plus 1e-12 for rounding; the claims report the worst jump / its bound.
    ẍ_d steps at every window's end (live or frozen) by −B''(1)P (the curve is C¹ there:
    (15) pins two waypoints per end): ``reference.end_steps`` checks the step against it at
    the ends that are not also a latch."""
    cfg = scenario.reshaping
    n, T = cfg.num_waypoints, cfg.window
    ts, ds = s["t_sensor"], s["desired_sensor"]
    h = float(ts[1] - ts[0]) if len(ts) > 1 else 0.0
    instants = events.all
    idx = _sensor_index(s, instants)
    usable = (idx >= 2) & (idx + 2 < len(ts))
    ids = ("reference.continuity.position", "reference.continuity.velocity",
           "reference.end_steps")
    if not usable.any():
        return [not_available(i, "continuity of x_d", "Sec. IV", "no event on the sensor-rate "
                              "log's grid with two samples after it") for i in ids]
    cp = s["control_points"].reshape(len(s["t"]), 3, 2, n)
    b2_end = bernstein(n, 1.0, T)[2]
    ratios = {"position": (0.0, None, 0.0), "velocity": (0.0, None, 0.0)}
    step_err, step_at, step_max, steps = 0.0, None, 0.0, 0
    for te, k in zip(instants[usable], idx[usable], strict=True):
        left, (right_x, right_v, right_a), one, two = _limits(ts, ds, k, te, h)
        predicted = _predicted_step(s, events, te, cp, b2_end)
        A = float(np.max(np.maximum.reduce([np.abs(one[4:] - left[4:]),
                                            np.abs(two[4:] - one[4:]), np.abs(predicted)])))
        for name, jump, bound in (("position", right_x - left[:2], h * h * A / 2 + 1e-12),
                                  ("velocity", right_v - left[2:4], h * A + 1e-12)):
            r = float(np.max(np.abs(jump))) / bound
            if r > ratios[name][0]:
                ratios[name] = (r, float(te), float(np.max(np.abs(jump))))
        if np.any(np.abs(events.latches - te) < _SAME):
            continue  # the new window's transient confounds the step
        err = float(np.max(np.abs(right_a - left[4:] - predicted)))
        tol = STEP_TOLERANCE[0] + STEP_TOLERANCE[1] * float(np.max(np.abs(predicted)))
        steps += 1
        step_max = max(step_max, float(np.max(np.abs(predicted))))
        if err / tol > step_err:
            step_err, step_at = err / tol, float(te)
    out = []
    for name, c in (("position", "C⁰"), ("velocity", "C¹")):
        r, te, jump = ratios[name]
        unit = "m" if name == "position" else "m/s"
        out.append(claim(f"reference.continuity.{name}", f"x_d is {c} at every latch, re-latch "
                         "and window end: the jump / the extrapolation's bound (worst event)",
                         "Sec. IV, (15)", r, "<=", 1.0, "",
                         f"worst at t = {te} s, |jump| {jump:.3g} {unit}; "
                         f"{int(usable.sum())} events"))
    out.append(claim("reference.end_steps", "ẍ_d steps at every window end by −B''(1)P of the "
                     "ending piece (documented; C¹ there): |measured − predicted| / (0.01 "
                     "m/s² + 2 % of the step), worst end", "Sec. IV, (15)",
                     step_err if steps else None, "<=", 1.0, "",
                     f"worst at t = {step_at} s; largest step {step_max:.3g} m/s²; "
                     f"{steps} ends not shared with a latch"))
    return out

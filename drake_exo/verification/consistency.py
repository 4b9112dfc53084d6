"""Consistency of a results folder with itself: the controller's own diagnostics against
(30), (32) recomputed from the signals, and ``summary.json`` against the signals and the
scenario of the same folder (a summary that was edited or belongs to another run fails)."""

import numpy as np

from drake_exo.config_io import ConfigError
from drake_exo.results.reader import latch_times
from drake_exo.scenario import Scenario
from drake_exo.verification import law_oracle as oracle
from drake_exo.verification.claims import Claim, claim, diagnostic

__all__ = ["consistency_claims", "summary_claims"]


def consistency_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The controller's own diagnostics against (30), (32) recomputed from the signals: from
    the q it sees, which is the encoders' ``measured_state`` when they are faulty."""
    k_d = float(scenario.controller.k_d)
    seen = s["measured_state"] if "measured_state" in s else s["state"]
    z1 = seen[:, :2] - s["q_r"]
    err_z1 = float(np.max(np.abs(diagnostic(s, "z1") - z1)))
    V1 = oracle.blf_values(z1, k_d)
    finite = np.isfinite(V1)
    err_V1 = float(np.max(np.abs(diagnostic(s, "V1")[finite] - V1[finite])
                          / np.maximum(1.0, np.abs(V1[finite])))) if finite.any() else np.nan
    return [
        claim("consistency.z1", "controller's logged z1 equals q − q_r* of the signals "
              "(q as measured)",
              "(30)", err_z1, "<=", 1e-9, "rad"),
        claim("consistency.V1", "controller's logged V1 equals (32) recomputed", "(32)",
              err_V1 if finite.all() else np.inf, "<=", 1e-9, "rad²"),
    ]


def _recorded_gap(scenario: Scenario, s: dict) -> float:
    """The largest PDNN gap once each window has had its settling time, as ``summary.json``
    documents ``pdnn_max_gap`` (0 without a window)."""
    cfg = scenario.reshaping
    t, gap = s["t"], s["gap"][:, 0]
    starts = latch_times(s["latch_time"])
    settled = np.zeros(len(t), dtype=bool)
    for j, start in enumerate(starts):
        end = min(starts[j + 1] if j + 1 < len(starts) else np.inf, start + cfg.window)
        settled |= (t > start + cfg.settling_time + 1e-9) & (t < end)
    return float(np.max(gap[settled])) if settled.any() else 0.0


def _sampling_slack(s: dict) -> float:
    """How far max ‖z1‖ over every integrator step may exceed its largest logged sample [rad]:
    ‖z1‖ moves by at most h·max ‖ż1‖ over a log interval h (ż1 = q̇ − q̇_r*, from the log)."""
    t = s["t"]
    if len(t) < 2 or "qdot_r" not in s:
        return np.inf
    z1dot = s["state"][:, 2:] - s["qdot_r"]
    return float(np.max(np.diff(t)) * np.max(np.linalg.norm(z1dot, axis=1)))


def summary_claims(scenario: Scenario, s: dict, summary: dict,
                   source: str = "summary.json") -> list[Claim]:
    """summary.json against the signals and the scenario of the same folder, two-sided: a
    summary that was edited (a NaN, a barrier violation hidden or invented) or belongs to
    another run fails here."""
    t = s["t"]
    z1 = s["state"][:, :2] - s["q_r"]

    def number(key, value):
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(source, key, f"expected numbers, got {value!r}") from None
        return a

    def rel(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        if a.shape != b.shape:
            return np.inf
        d = np.abs(a - b) / np.maximum(1e-12, np.abs(b))
        return float(np.inf if not np.all(np.isfinite(d)) else np.max(d, initial=0.0))

    recorded = summary.get("scenario") if isinstance(summary.get("scenario"), dict) else {}
    integrator = summary.get("integrator") if isinstance(summary.get("integrator"), dict) else {}
    sim = scenario.simulator
    # (section, key, scenario.yaml's value); a key the summary lacks (an older folder) is not
    # a field both hold, and is named in the detail.
    shared = ((recorded, "scenario.subject", scenario.subject.name),
              (recorded, "scenario.description", scenario.description),
              (recorded, "scenario.duration", scenario.duration),
              (recorded, "scenario.seed", scenario.seed),
              (recorded, "scenario.controller_kind", scenario.controller.kind),
              (recorded, "scenario.reshaping_kind", scenario.reshaping.active_kind),
              (integrator, "integrator.name", sim.integration_scheme),
              (integrator, "integrator.accuracy", sim.accuracy),
              (integrator, "integrator.max_step_size", sim.max_step_size))
    mismatched = [k for section, k, theirs in shared
                  if k.split(".")[1] in section and section[k.split(".")[1]] != theirs]
    absent = [k for section, k, _ in shared if k.split(".")[1] not in section]
    sampled_max = float(np.max(np.linalg.norm(z1, axis=1)))
    max_z1 = float(number("max_z1_norm", summary["max_z1_norm"]))
    slack = _sampling_slack(s)
    wall = float(number("wall_time_s", summary["wall_time_s"]))
    below = sampled_max - max_z1 if np.isfinite(max_z1) else np.inf
    above = max_z1 - sampled_max - slack if np.isfinite(max_z1) else np.inf
    checks = [
        ("sim_time", "summary's sim_time_s equals the last sample time",
         rel(number("sim_time_s", summary["sim_time_s"]), t[-1]), 1e-9, ""),
        ("real_time_factor", "summary's real_time_factor equals its sim_time_s / wall_time_s",
         rel(number("real_time_factor", summary["real_time_factor"]), t[-1] / wall)
         if wall > 0 else np.inf, 1e-9, ""),
        ("k_d", "summary's k_d equals scenario.yaml's controller.k_d",
         rel(number("k_d", summary["k_d"]), scenario.controller.k_d), 0.0, ""),
        ("scenario", "summary.json and scenario.yaml agree on every field both hold (subject, "
         "description, duration, seed, controller and reshaping kinds, integrator name, "
         "accuracy, max step)",
         float(len(mismatched)), 0.0, "; ".join(
             ([f"mismatched: {mismatched}"] if mismatched else [])
             + ([f"not in summary.json: {absent}"] if absent else []))),
        ("rms_error", "summary's rms_error_rad equals the RMS of z1 = q − q_r* of the signals",
         rel(number("rms_error_rad", summary["rms_error_rad"]),
             np.sqrt(np.mean(z1**2, axis=0))), 1e-9, ""),
        ("max_abs_torque", "summary's max_abs_torque equals max |τ| of the signals",
         rel(number("max_abs_torque", summary["max_abs_torque"]),
             np.max(np.abs(s["tau"]), axis=0)), 1e-9, ""),
        ("human_effort", "summary's human_effort equals ∫‖F_h‖² dt of the signals",
         rel(number("human_effort", summary["human_effort"]),
             np.trapezoid(np.sum(s["F_h"] ** 2, axis=1), t)), 1e-9, ""),
        ("pdnn_max_gap", "summary's pdnn_max_gap equals the largest gap after each window's "
         "settling time in the signals",
         rel(number("pdnn_max_gap", summary["pdnn_max_gap"]), _recorded_gap(scenario, s))
         if _recorded_gap(scenario, s) > 0 else abs(float(summary["pdnn_max_gap"])), 1e-9,
         ""),
        ("max_z1_norm", "summary's max ‖z1‖ (every step) is at least the sampled max ‖z1‖ "
         "(it may not hide a violation)", below, 1e-12,
         f"summary {max_z1:.6g} rad, samples {sampled_max:.6g} rad"),
        ("max_z1_norm_above", "summary's max ‖z1‖ exceeds the sampled max by at most what z1 "
         "can move between samples, h·max ‖ż1‖ (it may not invent a violation)", above, 0.0,
         f"summary {max_z1:.6g} rad, samples {sampled_max:.6g} rad, slack {slack:.3g} rad"),
    ]
    return [claim(f"consistency.summary.{cid}", text, "summary.json", measured, "<=", bound,
                  "", detail) for cid, text, measured, bound, detail in checks]

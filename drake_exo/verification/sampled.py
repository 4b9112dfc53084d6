"""Verification of a sampled controller (``controller.update: sampled``,
``blocks.sampled_controller``): which claims hold as stated, which are re-derived per sample,
which do not apply.

- **Re-derived per sample** (the laws in their discrete form, from what the controller
  recorded at its latest sample — ``controller_sample``: t_k, y_k, τ_k — and the state it
  used, ``sample_adaptive_state``): τ_k = (43)(x_k, y_k) (``laws.tau``), f̂ and the residual
  (``laws.f_hat``, ``laws.residual``), the rate f_k = (44)-(48), filters (x_k, y_k)
  (``laws.W_*``, ``laws.observer``, ``laws.filters``), all by ``law_oracle`` as in the
  continuous mode; then the step itself, x_{k+1} − x_k = T_s f_k (forward Euler) or
  T_s(3f_k − f_{k−1})/2 (``laws.discrete_step``); the sample instants (``sampling.instants``:
  t_k on the grid k T_s, at most one period before the logged instant); the hold
  (``sampling.hold``: the drives apply τ_k once the compute delay has passed); and the
  controller's own z1, V1 against its sample (``consistency.z1``, ``consistency.V1``).
- **n/a**: the steps of the proofs (``proof.*``): the identities (33)-(60) are those of the
  continuous closed loop (τ a function of the present state, the weights' rates equal to
  the laws at every instant); with τ held between samples and the weights stepped, the
  closed loop is another system, so they are not claimed.
- **As stated**: every other claim (Theorem 5's barrier at every accepted step, (62), (66),
  the compact sets, the fits and (61).Kr on the logged signals, Theorem 3, the reshaper,
  impedance, joint reference, τ_e, actuators, sensor, box, joint limits, summary): they are
  statements about the signals, whatever computed τ; whether they hold under sampling is
  what the run measures.
"""

import numpy as np

from drake_exo.blocks.sampled_controller import sample_layout
from drake_exo.scenario import Scenario
from drake_exo.verification.claims import Claim, claim, diagnostic, not_available
from drake_exo.verification.law_claims import (
    LAW_IDS,
    LAW_TOLERANCE,
    law_blocks,
    oracle_for,
    relative_error,
)
from drake_exo.verification.law_oracle import blf_values
from drake_exo.verification.proofs import PROOF_IDS

__all__ = ["PER_SAMPLE_IDS", "STEP_TOLERANCE", "is_sampled", "sampled_consistency_claims",
           "sampled_law_claims", "sampled_proof_claims", "sampling_summary"]

#: Claims re-derived per sample in sampled mode (the rest hold as stated, or are n/a).
PER_SAMPLE_IDS = (*LAW_IDS, "laws.discrete_step", "sampling.instants", "sampling.hold",
                  "consistency.z1", "consistency.V1")
#: ``laws.discrete_step``: x_{k+1} − x_k against the scheme's increment, relative to the
#: largest increment. Rounding only: x_{k+1} = x_k + Δ loses ulp(x) (≈ 1e-16 |x|) of Δ.
STEP_TOLERANCE = 1e-8
_EPS = 1e-9


def is_sampled(scenario: Scenario) -> bool:
    return getattr(scenario.controller, "update", "continuous") == "sampled"


def _records(s: dict):
    """(record rows, layout, mask of rows after the first sample) of ``controller_sample``."""
    rec = s["controller_sample"]
    lay = sample_layout()
    return rec, lay, rec[:, lay["count"]][:, 0] > 0


def sampled_law_claims(scenario: Scenario, s: dict, plant) -> list[Claim]:
    """(43)-(48) in discrete form at every logged sample (module docstring)."""
    ids = (*LAW_IDS, "laws.discrete_step")
    needed = ("controller_sample", "sample_adaptive_state", "adaptive_state_derivative")
    if any(k not in s for k in needed):
        return [not_available(i, "re-derived law per sample", "(43)-(48)", "the run did not "
                              "log the controller's samples (controller_sample, "
                              "sample_adaptive_state)") for i in ids]
    oracle = oracle_for(scenario, plant)
    n = oracle.layout.size
    X, F, used = s["adaptive_state"], s["adaptive_state_derivative"], s["sample_adaptive_state"]
    rec, lay, stepped = _records(s)
    if X.shape[1] != n or not stepped.any():
        why = (f"adaptive state layout {X.shape[1]} != documented {n}" if X.shape[1] != n
               else "no sample was logged after the first")
        return [not_available(i, "re-derived law per sample", "(43)-(48)", why) for i in ids]
    rows = np.flatnonzero(stepped)
    tau, f_hat, res, der = [], [], [], []
    for j in rows:
        r, x = rec[j], used[j, :n]
        y, ref = r[lay["state"]], r[lay["reference"]]
        v = oracle.evaluate(x, y[:2], y[2:], ref[:2], ref[2:4], ref[4:], r[lay["tau_e"]],
                            r[lay["f_dis"]], X[0])
        tau.append(v.tau)
        f_hat.append(v.f_hat)
        res.append(v.residual)
        der.append(v.derivative)
    tau, f_hat, res, der = map(np.array, (tau, f_hat, res, der))

    c = scenario.controller
    where = (f"per sample: {len(rows)} logged samples of the controller at T_s = "
             f"{c.sample_period:g} s ({c.discretization})")
    out = []
    for id_, mine, logged, eq, text in (
            ("laws.tau", tau, rec[rows][:, lay["tau"]], "(43)", "τ_k (before saturation)"),
            ("laws.f_hat", f_hat, diagnostic(s, "f_hat", "diagnostics_adaptive")[rows], "(44)",
             "f̂_k = ẑ_k − K_d x2,k"),
            ("laws.residual", res, diagnostic(s, "f_residual", "diagnostics_adaptive")[rows],
             "(48), README", "torque residual r_k of the f̃ surrogate")):
        e, scale = relative_error(mine, logged)
        out.append(claim(id_, f"{text} re-derived from the controller's sample (x_k, y_k) "
                         "equals the one it computed (max |difference| / max |computed|)", eq,
                         e, "<=", LAW_TOLERANCE, "", f"{where}; max |computed| = {scale:.4g}"))
    for id_, keys, eq, text in law_blocks():
        cols = np.concatenate([np.arange(n)[oracle.sl[k]] for k in keys])
        e, scale = relative_error(der[:, cols], F[rows][:, cols])
        out.append(claim(id_, f"{text}: the rate f_k the controller stepped with equals the "
                         "law re-derived at its sample (max |difference| / max |rate|)", eq, e,
                         "<=", LAW_TOLERANCE, "", f"{where}; max |rate| = {scale:.4g}"))
    h = float(c.sample_period)
    increment = h * F[rows]
    if c.discretization == "adams_bashforth2":
        increment = h * (1.5 * F[rows] - 0.5 * used[rows, n:])
    step = X[rows] - used[rows, :n]
    e, scale = relative_error(step, increment)
    formula = ("x_{k+1} − x_k = T_s(3f_k − f_{k−1})/2" if c.discretization == "adams_bashforth2"
               else "x_{k+1} − x_k = T_s f_k")
    out.append(claim("laws.discrete_step", f"the controller's states advance by "
                     f"{c.discretization}: {formula} (max |difference| / max |increment|)",
                     "controller.discretization", e, "<=", STEP_TOLERANCE, "",
                     f"{where}; max |increment| = {scale:.4g}"))
    return out


def sampled_proof_claims() -> list[Claim]:
    """The proofs' steps: n/a under sampling (module docstring)."""
    reason = ("controller.update: sampled: the proofs' identities (33)-(60) are those of the "
              "continuous closed loop (τ a function of the present state, Ŵ̇ equal to the "
              "laws at every instant); with τ held between samples and the states stepped "
              "they do not describe this loop. The laws are re-derived per sample instead "
              "(laws.*, laws.discrete_step)")
    return [not_available(i, "proof step", "Theorem 4", reason) for i in PROOF_IDS]


def sampled_consistency_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The instants and the hold of the samples, and the controller's z1, V1 against the
    sample it was computed from (every controller kind)."""
    c = scenario.controller
    h, d = float(c.sample_period), float(c.compute_delay)
    if "controller_sample" not in s:
        return [not_available(i, "sampled controller", "controller.update", "the run did not "
                              "log controller_sample") for i in
                ("sampling.instants", "sampling.hold", "consistency.z1", "consistency.V1")]
    rec, lay, stepped = _records(s)
    t_log, t_k = s["t_adaptive"], rec[:, lay["t"]][:, 0]
    rows = np.flatnonzero(stepped)
    out = []
    # Instants: t_k on the grid and at most one period before the logged instant.
    age = (t_log[rows] - t_k[rows]) / h
    off_grid = np.abs(t_k[rows] / h - np.round(t_k[rows] / h))
    worst = float(max(np.max(np.abs(age - 0.5)) * 2.0 if len(rows) else 0.0,
                      np.max(off_grid, initial=0.0) + 1.0 if np.any(off_grid > 1e-6) else 0.0))
    out.append(claim("sampling.instants", "every logged sample was taken on the grid k T_s, at "
                     "most one period before the logged instant (worst |2 age/T_s − 1|)",
                     "controller.sample_period", worst, "<=", 1.0 + 1e-6, "",
                     f"{len(rows)} samples; largest age {np.max(age, initial=0.0):.6g} T_s"))
    # Hold: once d has passed, the drives apply τ_k (exactly).
    if d >= h * (1 - 1e-9):
        out.append(not_available("sampling.hold", "held command", "controller.compute_delay",
                                 "compute_delay = sample_period: the logged instants never "
                                 "see the latest sample's own command applied"))
    elif "tau_command_adaptive" in s:
        applied = rows[(t_log[rows] - t_k[rows]) >= d - _EPS]
        err = (float(np.max(np.abs(s["tau_command_adaptive"][applied]
                                   - rec[applied][:, lay["tau"]]), initial=0.0))
               if len(applied) else None)
        out.append(claim("sampling.hold", "the drives receive τ_k once the compute delay has "
                         "passed and hold it (max |τ_command − τ_k| at logged instants at "
                         "least d after their sample)", "controller.compute_delay", err, "<=",
                         0.0, "N·m", f"{len(applied)} logged instants, d = {d:g} s"))
    k_d = float(c.k_d)
    y, ref = rec[rows][:, lay["state"]], rec[rows][:, lay["reference"]]
    z1 = y[:, :2] - ref[:, :2]
    logged = s["diagnostics_adaptive"][rows] if "diagnostics_adaptive" in s else None
    if logged is None or not len(rows):
        out += [not_available(i, "controller's own z1, V1", "(30), (32)", "no logged sample")
                for i in ("consistency.z1", "consistency.V1")]
        return out
    err_z1 = float(np.max(np.abs(diagnostic(s, "z1", "diagnostics_adaptive")[rows] - z1)))
    V1 = blf_values(z1, k_d)
    logged_V1 = diagnostic(s, "V1", "diagnostics_adaptive")[rows]
    err_V1 = float(np.max(np.abs(logged_V1 - V1) / np.maximum(1.0, np.abs(V1))))
    out.append(claim("consistency.z1", "controller's z1 equals q − q_r* of the sample it was "
                     "computed from (per sample)", "(30)", err_z1, "<=", 1e-9, "rad"))
    out.append(claim("consistency.V1", "controller's V1 equals (32) of that sample", "(32)",
                     err_V1 if np.isfinite(err_V1) else np.inf, "<=", 1e-9, "rad²"))
    return out


def sampling_summary(scenario: Scenario, claims: list[Claim]) -> dict:
    """For verification.json: the sampling and which claims were re-derived per sample,
    which are n/a for it, which hold as stated (every other claim evaluated)."""
    c = scenario.controller
    per_sample = [x.id for x in claims if x.id in PER_SAMPLE_IDS]
    na = [x.id for x in claims if x.id in PROOF_IDS]
    stated = [x.id for x in claims if x.id not in PER_SAMPLE_IDS and x.id not in PROOF_IDS]
    return dict(update=c.update, sample_period=c.sample_period,
                compute_delay=c.compute_delay, discretization=c.discretization,
                re_derived_per_sample=per_sample, not_applicable=na, as_stated=stated)

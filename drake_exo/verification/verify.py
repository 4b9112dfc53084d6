"""All the claims ``drake-exo verify`` checks on one run: ``verify(scenario, signals)``.

Each claim is a measured value, a bound, the relation between them and the equation it
comes from (``claims.Claim``); ``report.run_verification`` writes ``verification.json``,
``verification.md`` and plots and returns 1 if any claim fails. The claim families, one
module each:

- Theorem 5 / Lemma 2: ‖z1(t)‖ < k_d at every sample; |x1,i| <= k_a,i = k_d + Y0,i with
  Y0 = max_t |q_r*| (Assumption 1).
- Theorem 4's gain conditions, read from ``scenario.yaml`` without the scenario's own
  validation: K1 > 0, K_d − 2I > 0, K2 − 0.5I > 0, Γ > 0, θ > 0; κ of (63) > 0.
- V1 (32), V2 (38), V3 (54) along the run; (62) V̇3 <= −κV3 + Z with V̇3 the derivative of
  the logged V3 (not the formula under test), its integrated form (66), and Theorem 4's
  compact sets for z1, z2 and the weights; (61) Kr covering the NN errors.
- Theorem 3 for every latched window: the PDNN gap settles below 2 % by the settling time,
  its residual decays, and the measured decay rate against λρ (the gap once the 1e-4 time
  has passed is reported, not claimed: the reshaper's freeze makes it hold by construction).
- The laws re-derived (``law_oracle``, independent of ``laws.blf``): τ (43), f̂ (44), the
  f̃ surrogate and the logged rate of every adaptive state against (44)-(48) (``laws.*``);
  the prior Ŵ(0) against an independent refit (``prior.*``).
- The proofs' steps (``proofs``): the identities (33)-(37), (39)-(41) = (53), the W̃
  cancellation of (55)-(58) per network, (59); the slacks of (61) and of (62)'s V1 step.
- The reshaping window re-derived (``reshape_oracle``): QP (19)-(20), PDNN (27), Bezier;
  Theorem 3's rate two-sided, against the exact network's for the documented λ.
- Every other block of Fig. 2 re-derived from its logged inputs: the reference chain
  (``reference``: x_d and its rates from the logged control points, the network against
  the exact PDNN, F̂_h against the sensor's sample, C⁰/C¹ at every event and the
  documented ẍ_d steps), the impedance model (8) (``impedance``), the joint reference, τ_e
  and the actuators (``joints``), the force sensor (``sensor``).
- x_d inside the box (21) (which the paper imposes on the waypoints only), q inside the
  joint range up to the mechanical stops' compliance.
- Consistency of the controller's diagnostics with the signals, and (``report``) of
  ``summary.json`` and ``scenario.yaml`` with the signals, two-sided.
- With ``controller.update: sampled`` (``sampled``): the laws in their discrete form per
  sample, the discretization step, the sample instants and the hold; the proofs' identities
  n/a; ``quantities["sampling"]`` lists which claims were re-derived per sample, which are
  n/a and which hold as stated.

Claims that follow from others, or hold by construction on runs of ``simulate``, say so in
their ``derived`` field (README, "What each claim can and cannot detect").

Ground truth (analysis only): M, C, G of the simulated plant (with ``subject.mass_scale``),
the simulated f_dis and the true F_h. The controller's documented deviations are kept:
f̂ = ẑ − K_d q̇ is the algebraic observer output (``laws.blf`` docstring) and V3 uses the
true observer error f̃ = f̂ − f_dis, not the controller's measurable surrogate.
"""

from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.scenario import Scenario
from drake_exo.verification.applicability import controller_skip
from drake_exo.verification.barrier import barrier_claims, gain_claims, joint_limit_claims
from drake_exo.verification.claims import Verification, not_available
from drake_exo.verification.consistency import consistency_claims
from drake_exo.verification.impedance import impedance_claims
from drake_exo.verification.joints import (
    actuator_claims,
    interaction_claims,
    joint_reference_claims,
)
from drake_exo.verification.law_claims import LAW_IDS, PRIOR_IDS, law_claims, prior_claims
from drake_exo.verification.lyapunov import baseline_lyapunov_claims, lyapunov_claims
from drake_exo.verification.proofs import PROOF_IDS, proof_claims
from drake_exo.verification.reference import reference_claims
from drake_exo.verification.reshaping import box_claims, pdnn_claims, reshape_claims
from drake_exo.verification.sampled import (
    is_sampled,
    sampled_consistency_claims,
    sampled_law_claims,
    sampled_proof_claims,
    sampling_summary,
)
from drake_exo.verification.sensor import sensor_claims

__all__ = ["BLF_CLAIM_IDS", "verify"]

#: The claims that re-derive the BLF adaptive controller (its laws, prior and proof steps):
#: n/a, with the reason, for any other controller (``applicability.controller_skip``).
BLF_CLAIM_IDS = (*LAW_IDS, *PRIOR_IDS, *PROOF_IDS)


def verify(scenario: Scenario, signals: dict) -> Verification:
    """All claims on one run's scenario and signals (see the module docstring)."""
    claims, series = [], {}
    barrier, b = barrier_claims(scenario, signals)
    claims += barrier
    gains = gain_claims(scenario)
    why = controller_skip(scenario, "gains")
    if why is not None:  # a user's controller: Theorem 4's gains are the BLF's
        gains = [not_available(c.id, c.statement, c.equation, why) for c in gains]
    claims += gains
    gains_ok = all(c.status == "pass" for c in gains)
    shared: dict = {}
    why = controller_skip(scenario, "blf")
    if why is None:
        lyap, quantities, series["lyapunov"] = lyapunov_claims(scenario, signals, gains_ok,
                                                               shared)
    else:  # a baseline or a user's controller: Theorem 4 is about (45)-(48)
        lyap, quantities, series["lyapunov"] = baseline_lyapunov_claims(scenario, signals)
        shared["plant"] = PlantModel.of_subject(scenario.subject)
    claims += lyap
    sampled = is_sampled(scenario)  # controller.update: sampled (``verification.sampled``)
    if why is None:  # the re-derived laws and the proof's steps are those of (43)-(48)
        if sampled:  # the laws in discrete form, per sample; the proofs' identities n/a
            claims += sampled_law_claims(scenario, signals, shared["plant"])
        else:
            claims += law_claims(scenario, signals, shared["plant"])
        claims += prior_claims(scenario, signals, shared["plant"])
        if sampled:
            claims += sampled_proof_claims()
        else:
            proof, quantities["proof"] = proof_claims(scenario, signals, shared)
            claims += proof
    else:
        claims += [not_available(i, "needs the BLF adaptive controller", "(43)-(68)", why)
                   for i in BLF_CLAIM_IDS]
    pdnn, quantities["pdnn"], series["pdnn"] = pdnn_claims(scenario, signals)
    claims += pdnn
    claims += reshape_claims(scenario, signals)
    claims += reference_claims(scenario, signals)
    claims += impedance_claims(scenario, signals)
    claims += joint_reference_claims(scenario, signals)
    claims += interaction_claims(scenario, signals)
    claims += actuator_claims(scenario, signals)
    claims += sensor_claims(scenario, signals)
    claims += box_claims(scenario, signals)
    claims += joint_limit_claims(scenario, signals, shared["plant"])
    if sampled:
        claims += sampled_consistency_claims(scenario, signals)
        quantities["sampling"] = sampling_summary(scenario, claims)
    else:
        claims += consistency_claims(scenario, signals)
    quantities["barrier"] = {k: v for k, v in b.items() if k in ("k_d", "Y0", "k_a")}
    series["barrier"] = dict(t=signals["t"], z1_norm=b["z1_norm"], k_d=b["k_d"])
    return Verification(claims=claims, quantities=quantities, series=series)

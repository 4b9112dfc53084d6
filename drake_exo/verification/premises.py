"""Which claims are a theorem's premises and which are its conclusions or checks of the
implementation, so that a failed claim under faults is read for what it is.

- **Premises** (hypotheses the paper assumes): the initial error inside the barrier
  (Theorem 5, Ω0), the gain conditions of Theorem 4, and the neural approximation the
  robust term must cover: the best fit of W* to the true plant on the visited states
  (``fit.*``, relative RMS of ε) and Kr against that fit's error ((61)). A premise that
  fails is not a broken guarantee: the theorem then promises nothing.
- **Everything else** is a conclusion of a theorem (the barrier, (62), (66), the compact
  sets, Theorem 3) or a re-derivation of a block from its logged inputs (the laws, the
  proofs' identities, the reference chain, (8), τ_e, the actuators, the sensor, the
  summary): its failure with every premise met is a violation.
"""

__all__ = ["PREMISE_PREFIXES", "is_premise", "run_reading"]

#: Claim ids (or their prefixes) that are premises.
PREMISE_PREFIXES = ("theorem5.initial", "theorem4.", "fit.", "(61).")

READINGS = ("holds", "premise not met, conclusions hold", "premise not met, a conclusion fails",
            "violation")


def is_premise(claim_id: str) -> bool:
    """True for a claim that states a premise of the paper's theorems (module docstring)."""
    return claim_id.startswith(PREMISE_PREFIXES)


def run_reading(statuses: dict[str, str]) -> str:
    """One of ``READINGS`` for a run's claim statuses (id → "pass", "fail" or "n/a"): a
    failed conclusion counts as a violation only when every premise held."""
    failed = [cid for cid, status in statuses.items() if status == "fail"]
    premise = any(is_premise(cid) for cid in failed)
    conclusion = any(not is_premise(cid) for cid in failed)
    if not failed:
        return READINGS[0]
    if premise:
        return READINGS[2] if conclusion else READINGS[1]
    return READINGS[3]

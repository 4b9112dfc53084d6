"""Which claims apply to the run's controller and reshaper (``controller.kind``,
``reshaping.kind``), and why the others are n/a.

The loop-level claims (Theorem 5's barrier and output constraint, V1 (32), the impedance
model (8), the joint reference, τ_e, the actuators, the sensor, the box (21) on x_d, the joint
limits, the consistency of the diagnostics and the summary) hold for any controller and
reshaper and are always checked. The others need the structure they re-derive:

- "blf": the laws (43)-(48), the prior Ŵ(0), the proofs' identities and Theorem 4's V2, V3
  need the BLF adaptive controller (``blf_nn``); the gain conditions of Theorem 4 are the
  BLF's gains, which the built-in baselines derive their own from, and a user's controller
  need not use.
- "window": the reference rebuilt from the logged window (its control points, F̂_h, the
  events) needs a built-in window reshaper (``pdnn``, ``exact_qp``, ``closed_form``).
- "pdnn": Theorem 3 and the network against the exact PDNN need the PDNN itself.
"""

from drake_exo.blocks.controller_config import CONTROLLER_KINDS
from drake_exo.blocks.trajectory_reshaper import RESHAPER_KINDS
from drake_exo.scenario import Scenario

__all__ = ["controller_skip", "is_user_controller", "reshaper_skip"]

#: What each built-in reshaper does instead of the network (27).
_WITHOUT_NETWORK = {
    "exact_qp": "the QP (19)-(21) is solved exactly at each latch (no network)",
    "closed_form": "the closed-form deformation α H F̂_h is applied at each latch (no QP, "
                   "no network)",
}


def is_user_controller(scenario: Scenario) -> bool:
    """True when ``controller.kind`` names a user class."""
    return scenario.controller.kind not in CONTROLLER_KINDS


def controller_skip(scenario: Scenario, needs: str) -> str | None:
    """Why claims that need ``needs`` ("blf": the adaptive laws; "gains": Theorem 4's gain
    conditions) are n/a for this run's controller, or None when they apply."""
    kind = scenario.controller.kind
    if needs == "gains":
        if not is_user_controller(scenario):
            return None
        return (f"controller.kind = {kind}: a user controller; Theorem 4's conditions are on "
                "the BLF controller's gains (controller.K1, K2, K_d, Γ, θ), which it need not "
                "use")
    if kind == "blf_nn":
        return None
    who = "a user controller" if is_user_controller(scenario) else "a baseline"
    return (f"controller.kind = {kind}: {who}; this claim re-derives the BLF adaptive "
            "controller's laws (43)-(48), prior or proof steps, which it does not run")


def reshaper_skip(scenario: Scenario, needs: str) -> str | None:
    """Why claims that need ``needs`` ("window": the window a built-in reshaper logs;
    "pdnn": the PDNN (27)) are n/a for this run's reshaper, or None when they apply."""
    cfg = scenario.reshaping
    kind = cfg.active_kind
    if kind == "none":
        return "reshaping disabled" if not cfg.enabled else "reshaping.kind = none: x_d* unchanged"
    if kind not in RESHAPER_KINDS:
        return (f"reshaping.kind = {kind}: a user reshaper; this claim re-derives the window a "
                "built-in reshaper logs (control points, latched force, the PDNN), which it "
                "need not expose")
    if needs == "pdnn" and kind != "pdnn":
        return (f"reshaping.kind = {kind}: {_WITHOUT_NETWORK[kind]}; this claim is about the "
                "PDNN (27)")
    return None

"""The control laws (43)-(48) re-derived from a run's logged signals by ``law_oracle``
(independent of ``laws.blf``), and the prior Ŵ(0) against an independent refit."""

import dataclasses

import numpy as np
from pydrake.autodiffutils import InitializeAutoDiff
from pydrake.systems.framework import DiagramBuilder

from drake_exo.blocks.exoskeleton import JOINTS, AddExoskeletonPlant, PlantModel
from drake_exo.scenario import Scenario
from drake_exo.verification.claims import Claim, claim, diagnostic, not_available
from drake_exo.verification.law_oracle import LawOracle

__all__ = ["IDENTITY_TOLERANCE", "LAW_IDS", "LAW_TOLERANCE", "PRIOR_IDS", "PRIOR_TOLERANCE",
           "law_blocks", "law_claims", "oracle_for", "prior_claims", "relative_error"]


#: Tolerance of the re-derived laws (relative to each signal's largest value over the run).
#: Oracle and controller evaluate the same logged instant (state, inputs and logged rate of
#: one context), so the integrator's error does not enter: only floating-point rounding of
#: O(10³) operations on O(1) numbers (measured <= 3e-13 on the shipped scenarios).
LAW_TOLERANCE = 1e-8
#: Algebraic identities of the proofs evaluated at one instant: rounding only, as above.
IDENTITY_TOLERANCE = 1e-8


def relative_error(mine: np.ndarray, logged: np.ndarray) -> tuple[float, float]:
    """(max |mine − logged| / max |logged| (absolute when the logged values are all 0),
    max |logged|)."""
    scale = float(np.max(np.abs(logged)))
    err = float(np.max(np.abs(mine - logged)))
    return (err / scale if scale > 0 else err), scale


def oracle_for(scenario: Scenario, plant: PlantModel) -> LawOracle:
    """The oracle of ``scenario``'s controller on ``plant``'s joint and effort ranges."""
    g = plant.exo.geometry
    return LawOracle(scenario.controller, g.position_lower, g.position_upper, g.effort_limits)


_LAW_BLOCKS = (("laws.W_D", ("W_D",), "(45)", "Ŵ̇_D, D-network law"),
               ("laws.W_C", ("W_C",), "(46)", "Ŵ̇_C, C-network law"),
               ("laws.W_G", ("W_G",), "(47)", "Ŵ̇_G, G-network law"),
               ("laws.W_d", ("W_d",), "(48)", "Ŵ̇_d, d-network law (f̃ as documented)"),
               ("laws.observer", ("z_hat",), "(44)", "ẑ̇, observer state"),
               ("laws.filters", ("v_f", "u_f"), "Sec. V, README", "q̈ and τ filter rates"))
LAW_IDS = ("laws.tau", "laws.f_hat", "laws.residual", *(b[0] for b in _LAW_BLOCKS))
#: The claims of ``prior_claims``.
PRIOR_IDS = ("prior.D", "prior.C", "prior.G")


def law_blocks() -> tuple:
    """(claim id, state blocks, equation, text) of each adaptive-state rate claim."""
    return _LAW_BLOCKS


def law_claims(scenario: Scenario, s: dict, plant) -> list[Claim]:
    """τ (43), f̂ (44), r and the adaptive state's rate (44)-(48) re-derived by
    ``law_oracle`` from the signals logged at the adaptive samples, against what the run
    logged (``tau_command``, diagnostics, ``adaptive_state_derivative``)."""
    needed = ("adaptive_state_derivative", "joint_reference_adaptive", "state_adaptive")
    if any(k not in s for k in needed):
        return [not_available(i, "re-derived law", "(43)-(48)", "the run did not log "
                              "adaptive_state_derivative and the inputs at its samples")
                for i in LAW_IDS]
    oracle = oracle_for(scenario, plant)
    X, Xd = s["adaptive_state"], s["adaptive_state_derivative"]
    if X.shape[1] != oracle.layout.size:
        return [not_available(i, "re-derived law", "(43)-(48)", "adaptive state layout "
                              f"{X.shape[1]} != documented {oracle.layout.size}")
                for i in LAW_IDS]
    a = {n: s[f"{n}_adaptive"] for n in ("state", "joint_reference", "tau_e", "tau_command",
                                         "f_dis")}
    if "measured_state_adaptive" in s:  # faulty encoders: the q, q̇ the controller saw
        a["state"] = s["measured_state_adaptive"]
    tau, f_hat, res, der = [], [], [], []
    for j in range(len(X)):
        y, r = a["state"][j], a["joint_reference"][j]
        v = oracle.evaluate(X[j], y[:2], y[2:], r[:2], r[2:4], r[4:], a["tau_e"][j],
                            a["f_dis"][j], X[0])
        tau.append(v.tau)
        f_hat.append(v.f_hat)
        res.append(v.residual)
        der.append(v.derivative)
    tau, f_hat, res, der = map(np.array, (tau, f_hat, res, der))

    out = []
    logged_f_hat = diagnostic(s, "f_hat", "diagnostics_adaptive")
    logged_residual = diagnostic(s, "f_residual", "diagnostics_adaptive")
    for id_, mine, logged, eq, text in (
            ("laws.tau", tau, a["tau_command"], "(43)", "τ (before saturation)"),
            ("laws.f_hat", f_hat, logged_f_hat, "(44)", "f̂ = ẑ − K_d x2"),
            ("laws.residual", res, logged_residual, "(48), README",
             "torque residual r of the f̃ surrogate")):
        e, scale = relative_error(mine, logged)
        out.append(claim(id_, f"{text} re-derived from the logged signals equals the logged "
                         "one (max |difference| / max |logged|)", eq, e, "<=", LAW_TOLERANCE,
                         "", f"max |logged| = {scale:.4g}; {len(X)} samples"))
    for id_, keys, eq, text in _LAW_BLOCKS:
        cols = np.concatenate([np.arange(X.shape[1])[oracle.sl[k]] for k in keys])
        e, scale = relative_error(der[:, cols], Xd[:, cols])
        out.append(claim(id_, f"{text}: the logged rate equals the law re-derived from the "
                         "logged signals (max |difference| / max |logged rate|)", eq, e, "<=",
                         LAW_TOLERANCE, "", f"max |logged rate| = {scale:.4g}"))
    return out


class _RigidBodyOracle:
    """M(q), the Christoffel-form C(q, q̇) and G(q, q̇) = −τ_g(q) + diag(b) q̇ of (1) from a
    MultibodyPlant of the nominal subject: M and τ_g from Drake, ∂M/∂q exact by automatic
    differentiation (not the finite differences of ``PlantModel``), the damping b read from
    the plant's joints."""

    def __init__(self, subject):
        plant = AddExoskeletonPlant(DiagramBuilder(), subject).plant
        self._plant, self._context = plant, plant.CreateDefaultContext()
        self._ad = plant.ToAutoDiffXd()
        self._ad_context = self._ad.CreateDefaultContext()
        self.damping = np.array([plant.GetJointByName(j).default_damping() for j in JOINTS])

    def mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n, n)."""
        self._plant.SetPositions(self._context, q)
        return self._plant.CalcMassMatrix(self._context)

    def mass_derivative(self, q: np.ndarray) -> np.ndarray:
        """∂M/∂q (n [k], n, n), by automatic differentiation."""
        self._ad.SetPositions(self._ad_context, InitializeAutoDiff(q))
        M = self._ad.CalcMassMatrix(self._ad_context)
        return np.moveaxis(np.array([[m.derivatives() for m in row] for row in M]), 2, 0)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k (Property 1)."""
        dM = self.mass_derivative(q)                                          # dM[k, i, j]
        c = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM) - dM)
        return c @ qd

    def gravity_damping(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        self._plant.SetPositions(self._context, q)
        return -self._plant.CalcGravityGeneralizedForces(self._context) + self.damping * qd


#: prior.*: Ŵ(0)'s predictions against the documented fit redone with the oracle's model,
#: features and ridge solve, relative RMS over the fit's samples. The two differ by rounding
#: and by the FD ∂M/∂q of the implementation (measured <= 1e-9); a model 10 % heavier, a
#: gravity or damping of the wrong sign moves them by >= 1e-2.
PRIOR_TOLERANCE = 1e-6


def _all_features(lattice, eta: float, Z: np.ndarray) -> np.ndarray:
    """``law_oracle.features`` of every row of Z: (samples, l)."""
    mid, half, centres = lattice
    d = centres[None] - ((Z - mid) / half)[:, None]
    return np.exp(-np.sum(d * d, axis=2) / eta**2)


def _ridge(A: np.ndarray, Y: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
    """(AᵀA + ridge·mean diag(AᵀA)·I) W = AᵀY, as ``ControllerConfig.initial_weights``
    documents it."""
    AtA = A.T @ A
    return np.linalg.solve(AtA + ridge * np.trace(AtA) / len(AtA) * np.eye(len(AtA)), A.T @ Y)


def prior_claims(scenario: Scenario, s: dict, plant) -> list[Claim]:
    """``initial_weights: nominal_fit``: Ŵ(0) is the documented fit (README, "What the paper
    leaves implicit") of the *nominal* subject's plant: ``fit_samples`` uniform samples of
    each lattice box from ``numpy.random.default_rng(0)`` (Z_DG first, then Z_C), targets M(q),
    the Christoffel C(q, q̇) and G = −τ_g(q) + diag(b) q̇, a ridge least-squares fit of the
    lattice features. Redone here with ``_RigidBodyOracle`` and ``law_oracle``'s features:
    the predictions S Ŵ(0) against S W_oracle on the fit's samples (relative RMS, per
    network). A fit to a wrong model (mass, gravity's or damping's sign) fails."""
    c = scenario.controller
    ids = PRIOR_IDS
    if c.initial_weights != "nominal_fit" or "adaptive_state" not in s:
        return [not_available(i, "prior fit", "ControllerConfig.initial_weights",
                              "initial_weights is not nominal_fit") for i in ids]
    oracle = oracle_for(scenario, plant)
    model = _RigidBodyOracle(dataclasses.replace(scenario.subject, mass_scale=1.0))
    W0 = oracle.weights(s["adaptive_state"][0])
    rng = np.random.default_rng(0)
    draws = []
    for lattice in (oracle.lat_DG, oracle.lat_C):
        mid, half, _ = lattice
        draws.append((mid - half) + 2.0 * half * rng.random((int(c.fit_samples), mid.size)))
    Z_DG, Z_C = draws
    S_DG = _all_features(oracle.lat_DG, oracle.eta, Z_DG)
    S_C = _all_features(oracle.lat_C, oracle.eta, Z_C)
    M = np.array([model.mass(z[:2]).ravel() for z in Z_DG])
    G = np.array([model.gravity_damping(z[:2], z[2:4]) for z in Z_DG])
    C = np.array([model.coriolis(z[:2], z[2:4]).ravel() for z in Z_C])
    W_DG, W_C = _ridge(S_DG, np.hstack([M, G])), _ridge(S_C, C)
    fits = {"D": (S_DG, W_DG[:, :M.shape[1]], M), "G": (S_DG, W_DG[:, M.shape[1]:], G),
            "C": (S_C, W_C, C)}
    out = []
    for n, (S, W, Y) in sorted(fits.items()):
        refit = S @ W
        err = float(np.sqrt(np.mean((S @ W0[f"W_{n}"] - refit) ** 2))
                    / np.sqrt(np.mean(refit**2)))
        label = {"D": "M", "C": "C", "G": "G"}[n]
        out.append(claim(f"prior.{n}", f"Ŵ_{n}(0) is the documented fit of the nominal {label}: "
                         "its predictions on the fit's samples against the fit redone "
                         "independently (relative RMS difference)", "ControllerConfig."
                         "initial_weights, (49)-(51)", err, "<=", PRIOR_TOLERANCE, "",
                         f"{len(S)} samples; fit error of the refit "
                         f"{np.sqrt(np.mean((refit - Y) ** 2) / np.mean(Y**2)):.3g} relative"))
    return out

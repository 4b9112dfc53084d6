"""Theorem 4 on a run's signals: the Lyapunov functions (32), (38), (54), the constants
(63)-(64), (62) and (66), the compact sets, and the fits W* behind them.

This is *analysis*, not control: it may use ground truth the controller never sees — the
true plant (including ``subject.mass_scale``), the simulated disturbance f_dis and the true
handle force F_h. Every function takes arrays with one row per logged sample.

W* of (49)-(52) is not given by the paper (it exists by (5)-(6)). ``fit_optimal_weights``
obtains it as the regularized least-squares fit of each network, with the controller's own
lattices, to the true plant's M, C, G and to the d-network's target of (52) on the visited
states; the fit residuals are the ε of (49)-(52).
"""

import dataclasses

import numpy as np

from drake_exo.blocks.controller_config import CONTROLLER_KINDS
from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.laws.controller_parameters import controller_layout, fit_ridge
from drake_exo.laws.rbf import RBFLattice
from drake_exo.scenario import Scenario
from drake_exo.verification import law_oracle as oracle
from drake_exo.verification.claims import Claim, claim, diagnostic, not_available

__all__ = [
    "FIT_TOLERANCE",
    "NETWORKS",
    "Trajectory",
    "WeightFit",
    "baseline_lyapunov_claims",
    "block_norms",
    "fit_optimal_weights",
    "kappa_terms",
    "lyapunov_claims",
    "v3_terms",
    "z_terms",
]

#: (5): the networks approximate M, C, G "to any degree"; we ask 1 % relative RMS.
FIT_TOLERANCE = 0.01

_N = 2
#: The four networks: name -> (weight layout key, columns per joint block).
NETWORKS = {"D": ("W_D", _N), "C": ("W_C", _N), "G": ("W_G", 1), "d": ("W_d", 1)}


@dataclasses.dataclass
class Trajectory:
    """The true model along a run (one row per sample)."""

    M: np.ndarray      # (N, n, n)
    C: np.ndarray      # (N, n, n), Christoffel form
    Cqd: np.ndarray    # (N, n), Drake's bias term
    G: np.ndarray      # (N, n)
    tau_e: np.ndarray  # (N, n), true interaction torque J(q)ᵀ F_h

    @classmethod
    def along(cls, plant: PlantModel, q: np.ndarray, qd: np.ndarray, F_h: np.ndarray
              ) -> "Trajectory":
        M = np.array([plant.mass(x) for x in q])
        C = np.array([plant.coriolis_matrix(x, v) for x, v in zip(q, qd, strict=True)])
        Cqd = np.array([plant.bias(x, v) for x, v in zip(q, qd, strict=True)])
        G = np.array([plant.gravity_damping(x, v) for x, v in zip(q, qd, strict=True)])
        tau_e = np.array([plant.kinematics.jacobian(x).T @ f
                          for x, f in zip(q, F_h, strict=True)])
        return cls(M=M, C=C, Cqd=Cqd, G=G, tau_e=tau_e)


@dataclasses.dataclass
class WeightFit:
    """W* of one network, its features on the samples and the residual ε = W*ᵀS − target."""

    W: np.ndarray        # (l, columns)
    S: np.ndarray        # (N, l)
    target: np.ndarray   # (N, columns)
    error: np.ndarray    # (N, columns): W*ᵀS − target (ε_D, ε_C, ε_G of (49)-(51); −ε_d (52))

    def stats(self) -> dict:
        """RMS and max |ε|, and RMS of ε relative to the RMS of the target."""
        rms_target = float(np.sqrt(np.mean(self.target**2)))
        rms = float(np.sqrt(np.mean(self.error**2)))
        return dict(rms=rms, max_abs=float(np.max(np.abs(self.error))),
                    relative_rms=rms / rms_target if rms_target > 0 else 0.0,
                    samples=int(self.S.shape[0]), nodes=int(self.S.shape[1]),
                    norm_W=float(np.linalg.norm(self.W)))


def fit_optimal_weights(lattices: dict[str, RBFLattice], inputs: dict[str, np.ndarray],
                        targets: dict[str, np.ndarray], ridge: float = 1e-6
                        ) -> dict[str, WeightFit]:
    """W* of (49)-(52) by least squares on the visited states, per network "D", "C", "G", "d".

    ``lattices`` the controller's own lattices, ``inputs`` Z per sample (N, g), ``targets``
    the true function per sample (N, columns) in the controller's column layout (row-major
    entries of M and C, G per joint, the (52) target per joint). ``ridge`` scales a Tikhonov
    term (times the mean diagonal of SᵀS) as in the controller's own prior fit: the lattice
    features overlap strongly, and among near-equal fits (6) the small-norm one keeps Z of
    (64) from being inflated by cancelling weights.
    """
    out = {}
    for name, lattice in lattices.items():
        S = np.array([lattice.features(z) for z in inputs[name]])
        W = fit_ridge(S, targets[name], ridge)
        out[name] = WeightFit(W=W, S=S, target=targets[name], error=S @ W - targets[name])
    return out


def _blocks(name: str, W: np.ndarray) -> list[np.ndarray]:
    """The per-joint blocks W_i of a weight matrix (columns i·k .. i·k + k − 1)."""
    k = NETWORKS[name][1]
    return [W[..., i * k:(i + 1) * k] for i in range(_N)]


def v3_terms(V2: np.ndarray, W_hat: dict[str, np.ndarray], W_star: dict[str, np.ndarray],
             Gamma: dict[str, np.ndarray], f_tilde: np.ndarray) -> dict[str, np.ndarray]:
    """The terms of V3 (54) per sample: V2, ½Σ_i W̃_iᵀΓ_i⁻¹W̃_i per network, ½f̃ᵀf̃, and V3.

    ``W_hat[name]`` is (N, l, columns), ``W_star[name]`` (l, columns), ``Gamma[name]`` (n,).
    """
    terms = {"V2": V2}
    total = V2.copy()
    for name, W in W_hat.items():
        W_tilde = W - W_star[name][None]
        term = sum(0.5 / g * np.sum(b * b, axis=(1, 2))
                   for g, b in zip(Gamma[name], _blocks(name, W_tilde), strict=True))
        terms[f"W_{name}"] = term
        total = total + term
    terms["f_tilde"] = 0.5 * np.sum(f_tilde * f_tilde, axis=1)
    terms["V3"] = total + terms["f_tilde"]
    return terms


def block_norms(name: str, W: np.ndarray) -> np.ndarray:
    """‖W_i‖ (Frobenius) per joint block i; W is (..., l, columns) -> (..., n)."""
    return np.stack([np.sqrt(np.sum(b * b, axis=(-2, -1))) for b in _blocks(name, W)],
                    axis=-1)


def kappa_terms(K1, K2, K_d, Gamma: dict, theta: dict, lambda_max_M: float) -> dict:
    """The entries of κ (63) (diagonal gains: λ_min/λ_max of a diagonal are its min/max;
    λ_max(Γ_i⁻¹) = 1/Γ_i), and κ itself as their minimum. Any entry <= 0 gives κ <= 0."""
    K1, K2, K_d = (np.asarray(v, dtype=float) for v in (K1, K2, K_d))
    terms = {"2 λmin(K1)": 2.0 * K1.min(),
             "2 λmin(K_d − 2I)": 2.0 * (K_d - 2.0).min(),
             "2 λmin(K2 − 0.5I)/λmax(M)": 2.0 * (K2 - 0.5).min() / lambda_max_M}
    for name in ("D", "C", "G", "d"):
        g, th = np.asarray(Gamma[name], float), np.asarray(theta[name], float)
        with np.errstate(divide="ignore"):
            terms[f"min θ_{name}/λmax(Γ_{name}⁻¹)"] = float(np.min(
                np.where(g > 0, th * g, -np.inf)))
    terms = {k: float(v) for k, v in terms.items()}
    terms["kappa"] = min(terms.values())
    return terms


def z_terms(W_star: dict[str, np.ndarray], W_ref: dict[str, np.ndarray | None],
            theta: dict, f_star: float, f_M_star: float, eps_d_star: float,
            norm_K_a: float, norm_K_d: float) -> dict:
    """Z of (64): ½Σθ_i‖W*_i − W_ref,i‖² per network (W_ref = 0 for the paper's leakage,
    Ŵ(0) for ``leakage_target: initial``) and ½(f*² + ‖K_a‖²f_M*² + ‖K_d‖²ε_d*²)."""
    terms = {}
    for name, W in W_star.items():
        ref = W_ref.get(name)
        D = W if ref is None else W - ref
        terms[f"θ W*_{name}"] = 0.5 * float(sum(
            th * np.sum(b * b) for th, b in zip(theta[name], _blocks(name, D), strict=True)))
    terms["f*"] = 0.5 * f_star**2
    terms["K_a f_M*"] = 0.5 * norm_K_a**2 * f_M_star**2
    terms["K_d ε_d*"] = 0.5 * norm_K_d**2 * eps_d_star**2
    terms["Z"] = float(sum(terms.values()))
    return terms


def _interpolate_weights(s: dict, layout) -> dict[str, np.ndarray]:
    """Ŵ at the 100 Hz samples, linear between the logged ``weights_log_period`` samples."""
    t, ta, X = s["t"], s["t_adaptive"], s["adaptive_state"]
    out = {}
    for key in ("W_D", "W_C", "W_G", "W_d"):
        cols = X[:, layout.state_slices[key]]
        W = np.stack([np.interp(t, ta, cols[:, j]) for j in range(cols.shape[1])], axis=1)
        out[key[2:]] = W.reshape(len(t), *layout.state_shapes[key])
    return out


def lyapunov_claims(scenario: Scenario, s: dict, gains_ok: bool, shared: dict | None = None
                    ) -> tuple[list[Claim], dict, dict]:
    """(62)-(68) and the fits; ``shared`` (if given) receives the true plant, the model
    along the run, W* and the leakage targets for ``proof_claims``."""
    c = scenario.controller
    t = s["t"]
    q, qd = s["state"][:, :2], s["state"][:, 2:]
    plant = PlantModel.of_subject(scenario.subject)
    traj = Trajectory.along(plant, q, qd, s["F_h"])
    k_d, K1 = float(c.k_d), np.asarray(c.K1, float)
    z1 = q - s["q_r"]
    alpha1 = oracle.virtual_control(s["qdot_r"], z1, k_d, K1)
    z2 = qd - alpha1
    V1 = oracle.blf_values(z1, k_d)
    V2 = V1 + 0.5 * np.einsum("ni,nij,nj->n", z2, traj.M, z2)
    layout = controller_layout(scenario.controller, plant.exo.geometry)
    lattices = {"D": layout.lattice_DG, "C": layout.lattice_C, "G": layout.lattice_DG,
                "d": layout.lattice_d}
    qdd_f, tau_a = diagnostic(s, "qddot_filtered"), s["tau"]
    inputs = {"D": np.c_[q, qd, z1], "C": np.c_[q, qd, qdd_f, z1], "G": np.c_[q, qd, z1],
              "d": np.c_[q, qd, tau_a]}
    Minv = np.linalg.inv(traj.M)
    d_target = np.einsum("nij,nj->ni", Minv, tau_a + traj.tau_e - traj.Cqd - traj.G)  # (52)
    targets = {"D": traj.M.reshape(-1, 4), "C": traj.C.reshape(-1, 4), "G": traj.G,
               "d": d_target}
    fits = fit_optimal_weights(lattices, inputs, targets)
    W_star = {k: f.W for k, f in fits.items()}
    W_hat = _interpolate_weights(s, layout)
    f_tilde = diagnostic(s, "f_hat") - s["f_dis"]
    Gamma = {n: np.asarray(getattr(c, f"Gamma_{n}"), float) for n in "DCGd"}
    theta = {n: np.asarray(getattr(c, f"theta_{n}"), float) for n in "DCGd"}
    terms = v3_terms(V2, W_hat, W_star, {n: np.where(g > 0, g, np.nan)
                                            for n, g in Gamma.items()}, f_tilde)
    V3 = terms["V3"]
    eig = np.linalg.eigvalsh(traj.M)
    lam_min_M, lam_max_M = float(eig[:, 0].min()), float(eig[:, -1].max())
    kappa = kappa_terms(c.K1, c.K2, c.K_d, Gamma, theta, lam_max_M)
    # Unknown bounds of (64), estimated from the signals (ground truth):
    f_dis = s["f_dis"]
    f_star = float(np.max(np.linalg.norm(np.gradient(f_dis, t, axis=0), axis=1)))  # ‖ḟ_dis‖
    f_M_star = float(np.max(np.linalg.norm(f_dis, axis=1)))  # ‖f_dis‖
    eps_d_star = float(np.max(np.linalg.norm(fits["d"].error, axis=1)))  # ‖ε_d‖ of (52)
    K_d = np.asarray(c.K_d, float)
    K_a = K_d[None, :, None] * (np.eye(2)[None] - Minv)  # K_a = K_d(I − M⁻¹) of (59)
    norm_K_a = float(np.max(np.linalg.norm(K_a, ord=2, axis=(1, 2))))
    W_ref = ({n: s["adaptive_state"][0, layout.state_slices[f"W_{n}"]].reshape(
        layout.state_shapes[f"W_{n}"]) for n in "DCGd"}
        if c.leakage_target == "initial" else {})
    if shared is not None:
        shared.update(plant=plant, traj=traj, W_star=W_star, W_ref=W_ref)
    Z = z_terms(W_star, W_ref, theta, f_star, f_M_star, eps_d_star, norm_K_a,
                   float(np.max(np.abs(K_d))))
    k, Zv = kappa["kappa"], Z["Z"]
    with np.errstate(invalid="ignore"):  # inf V3 beyond a broken barrier
        V3dot = np.gradient(V3, t)
    alpha1dot = np.gradient(alpha1, t, axis=0)
    eps = (np.einsum("nij,nj->ni", fits["D"].error.reshape(-1, 2, 2), alpha1dot)
           + np.einsum("nij,nj->ni", fits["C"].error.reshape(-1, 2, 2), alpha1)
           + fits["G"].error)  # ε of (53)
    Kr = np.asarray(c.Kr, float)
    quantities = dict(
        lambda_min_M=lam_min_M, lambda_max_M=lam_max_M, kappa=kappa, Z=Z,
        bounds_estimated=dict(
            f_star=f_star, f_M_star=f_M_star, eps_d_star=eps_d_star, norm_K_a=norm_K_a,
            how=("f* = max‖ḟ_dis‖ (central differences of the logged f_dis), "
                 "f_M* = max‖f_dis‖, ε_d* = max‖ε_d‖ of the least-squares fit of (52), "
                 "‖K_a‖ = max over the run of ‖K_d(I − M⁻¹(q))‖₂ with the true M")),
        fits={n: f.stats() for n, f in fits.items()},
        V1_max=float(np.max(V1)), V2_max=float(np.max(V2)), V3_0=float(V3[0]),
        V3_max=float(np.max(V3)), V3_terms_max={n: float(np.max(v)) for n, v in terms.items()},
        saturated_fraction=float(np.mean(np.any(
            np.abs(s["tau_command"] - s["tau"]) > 1e-9, axis=1))))
    claims = []
    claims.append(claim("theorem4.kappa", "κ of (63) > 0", "(63)", k, ">", 0.0, "1/s",
                        "; ".join(f"{n} = {v:.4g}" for n, v in kappa.items() if n != "kappa")))
    # Fit quality: the W* exist (5), (49)-(52); the residuals are the ε's.
    # C(q, q̇) ~ (∂M/∂q)q̇ vanishes at rest: on a short run near rest RMS(C) is tiny and a
    # ratio to it flags a fit whose absolute error is negligible (17 of 50 campaign runs).
    # Its error is taken relative to the size C has over the C network's input range,
    # max(RMS(C), RMS(M)·max qdot_max) (∂M/∂q is of the size of M for this arm, O(1)/rad).
    C_scale = max(float(np.sqrt(np.mean(traj.C**2))),
                  float(np.sqrt(np.mean(traj.M**2))) * float(np.max(c.qdot_max)))
    for n, label in (("D", "M"), ("C", "C"), ("G", "G")):
        st = quantities["fits"][n]
        rel = st["relative_rms"] if n != "C" else st["rms"] / C_scale if C_scale > 0 else 0.0
        claims.append(claim(f"fit.{n}", f"W*_{n}ᵀS_{n} reproduces {label} of the true plant on "
                            f"the visited states (relative RMS of ε_{n}" + (
                                ", relative to max(RMS(C), RMS(M)·qdot_max))" if n == "C"
                                else ")"), "(49)-(51), (5)",
                            rel, "<", FIT_TOLERANCE, "",
                            f"RMS ε = {st['rms']:.3g}, max |ε| = {st['max_abs']:.3g}, "
                            f"‖W*‖ = {st['norm_W']:.3g}, {st['samples']} samples"))
    claims.append(claim("(61).Kr", "Kr,i >= |ε_i(t)| with ε = ε_D α̇1 + ε_C α1 + ε_G "
                        "(worst joint of max_t |ε_i| / Kr,i)", "(61)",
                        float(np.max(np.max(np.abs(eps), axis=0) / np.where(Kr > 0, Kr, np.nan)
                                     )), "<=", 1.0, "",
                        f"max_t |ε| = {np.round(np.max(np.abs(eps), axis=0), 4).tolist()} N·m, "
                        f"Kr = {Kr.tolist()} N·m"))
    if not (np.all(np.isfinite(V3)) and k > 0 and gains_ok):
        why = ("V3 is undefined (‖z1‖ reached k_d)" if not np.all(np.isfinite(V3))
               else "κ <= 0 or Theorem 4's gain conditions fail: (62) gives no bound")
        for id_, eq in (("(62)", "(62)"), ("(66)", "(65)-(66)"), ("omega.z1", "Theorem 4"),
                        ("omega.z2", "Theorem 4"), ("omega.W", "Theorem 4")):
            claims.append(not_available(id_, f"{id_} along the run", eq, why))
        series = dict(t=t, V1=V1, V2=V2, V3=V3, V3dot=V3dot, kappa=k, Z=Zv)
        return claims, quantities, series
    # (62), derivative of the logged V3 against the bound.
    excess = V3dot + k * V3 - Zv
    worst = int(np.argmax(excess))
    claims.append(claim("(62)", "V̇3 <= −κV3 + Z at every sample (V̇3 from the logged V3; "
                        "worst V̇3 + κV3 − Z)", "(62), (63), (64)", excess[worst], "<=", 0.0,
                        "1/s·rad²", f"worst at t = {t[worst]:.3f} s: V̇3 = {V3dot[worst]:.4g}, "
                        f"−κV3 + Z = {Zv - k * V3[worst]:.4g}"))
    comparison = (V3[0] - Zv / k) * np.exp(-k * (t - t[0])) + Zv / k
    ratio = V3[1:] / comparison[1:]  # = 1 at t = 0 by construction
    claims.append(claim("(66)", "V3(t) <= (V3(0) − Z/κ)e^{−κt} + Z/κ <= V3(0) + Z/κ "
                        "(worst V3 / comparison bound)", "(65)-(66)", float(np.max(ratio)),
                        "<=", 1.0, "", f"V3(0) = {V3[0]:.4g}, Z/κ = {Zv / k:.4g}"))
    D1 = 2.0 * (V3[0] + Zv / k)
    quantities["D1"] = float(D1)
    claims.append(claim("omega.z1", "‖z1(t)‖ <= √D1, D1 = 2(V3(0) + Z/κ)", "(67), Theorem 4",
                        float(np.max(np.linalg.norm(z1, axis=1))), "<=", np.sqrt(D1), "rad"))
    claims[-1].derived = "follows from (66): ½‖z1‖² <= V1 <= V3 <= V3(0) + Z/κ = D1/2"
    claims.append(claim("omega.z2", "|z2,i(t)| <= √(D1/λmin(M))", "(68), Theorem 4",
                        float(np.max(np.abs(z2))), "<=", np.sqrt(D1 / lam_min_M), "rad/s"))
    claims[-1].derived = "follows from (66): ½λmin(M)‖z2‖² <= V2 − V1 <= V3 <= D1/2"
    worst_W, worst_tilde, text = 0.0, 0.0, []
    for n in "DCGd":
        bound = np.sqrt(D1 * Gamma[n])  # √(D1/λmin(Γ_i⁻¹)), Γ_i⁻¹ = I/Γ_i
        hat = np.max(block_norms(n, W_hat[n]), axis=0) / bound
        tilde = np.max(block_norms(n, W_hat[n] - W_star[n][None]), axis=0) / bound
        worst_W, worst_tilde = max(worst_W, hat.max()), max(worst_tilde, tilde.max())
        text.append(f"{n}: ‖Ŵ‖/bound {hat.max():.3g}, ‖W̃‖/bound {tilde.max():.3g}")
    claims.append(claim("omega.W", "‖Ŵ_i(t)‖ <= √(D1/λmin(Γ_i⁻¹)) for every network and "
                        "joint (worst ratio; as printed in Theorem 4)", "Theorem 4",
                        worst_W, "<=", 1.0, "", "; ".join(text)))
    claims.append(claim("omega.W_tilde", "‖W̃_i(t)‖ <= √(D1/λmin(Γ_i⁻¹)) (what (54), (66) "
                        "bound; worst ratio)", "(54), (66)", worst_tilde, "<=", 1.0, ""))
    claims[-1].derived = "follows from (66): ½W̃_iᵀΓ_i⁻¹W̃_i <= V3 <= D1/2"
    series = dict(t=t, V1=V1, V2=V2, V3=V3, V3dot=V3dot, kappa=k, Z=Zv, comparison=comparison)
    return claims, quantities, series


def baseline_lyapunov_claims(scenario: Scenario, s: dict
                             ) -> tuple[list[Claim], dict, dict]:
    """For a baseline controller: V1 (32) of its z1 only; Theorem 4's claims are n/a."""
    kind = scenario.controller.kind
    t = s["t"]
    V1 = oracle.blf_values(s["state"][:, :2] - s["q_r"], float(scenario.controller.k_d))
    nan = np.full_like(t, np.nan)
    series = dict(t=t, V1=V1, V2=nan, V3=nan, V3dot=nan, kappa=np.nan, Z=np.nan)
    who = ("a user controller" if kind not in CONTROLLER_KINDS else "a baseline")
    reason = (f"controller.kind = {kind}: {who}; Theorem 4 (V2, V3, (62), (66), the compact "
              f"sets) is about the adaptive laws (45)-(48), which it does not run")
    return [not_available("theorem4.lyapunov", "V3 analysis of Theorem 4", "(54)-(68)",
                          reason)], {}, series

"""The steps of the proofs of Theorems 4 and 5, evaluated on a run's signals (analysis only).

Each identity is evaluated with its two sides computed from different signals, so that a law
implemented with the wrong sign breaks it even where (62) still holds; each inequality gets
its slack. Ground truth (M, C, G of the simulated plant, f_dis, the true F_h) and the fitted
W* of ``lyapunov.fit_optimal_weights`` are used as in ``verification``; z1, α1, α̇1, z2 and
the laws come from ``law_oracle`` (independent of the controller's code). All functions
evaluate at the samples of the adaptive state (``t_adaptive``), where Ŵ and its logged rate
are known exactly; derivatives of 100 Hz signals are central differences over ±h (h = 0.01 s).

Identities (residual ≈ 0):

- (33)-(37): V̇1 of (33), csc²(u) z1ᵀż1 with ż1 = q̇ − q̇_r*, equals (37),
  −z1ᵀK1z1 + csc²(u) z1ᵀz2, with the *controller's logged* z2 (so its α1 is (35)).
- (39)-(41), (53): V̇2 measured (central difference of V2 = V1 + ½z2ᵀMz2 on the logged
  signals) equals (53) evaluated with Ŵ, W*, f̂, f_dis and ε = ε_Dα̇1 + ε_Cα1 + ε_G, plus the
  three terms (53) leaves out: z2ᵀ(τ_a − τ) (saturation), z2ᵀ(τ_e − τ_e,measured) (sensor)
  and z2ᵀτ_stop (mechanical stops; zero inside the joint range).
- (55)-(58) with (45)-(48): Σ_i W̃_iᵀΓ_i⁻¹Ŵ̇_i (logged rate) + the cross term of V̇2 or V̇f̃
  + Σ_i θ_iW̃_iᵀ(Ŵ_i − Ŵ_ref) = 0, per network; for Ŵ_d the cross term uses the law's own f̃
  (the measurable surrogate): the part the surrogate does not cancel,
  K_d(f̃ − f̃_surrogate)ᵀW̃_dᵀS_d, is reported separately.
- (59) (with f̂ = ẑ − K_d x2, consistent form): f̃̇ measured (central difference of
  f̂ − f_dis) equals −K_d f̃ − K_a f_dis + K_d W̃_dᵀS_d − K_d ε_d − ḟ_dis,
  K_a = K_d(I − M⁻¹), ε_d = M⁻¹(τ_a + τ_e − Cx2 − G) − W*_dᵀS_d from (52). (The paper prints
  +K_dε_d; with (52)'s sign it is −K_dε_d. The bound squares it, so nothing else changes.)
  The mechanical stops add −K_d M⁻¹τ_stop.

Inequalities (slack >= 0): (61) −z2ᵀK_r sgn(z2) + z2ᵀε <= 0 with the exact sign; Young's
inequalities of (60) -> (62); the last step of (62) term by term, including
−z1ᵀK1z1 <= −2λmin(K1)V1, which needs V1 <= ½‖z1‖² but this BLF has V1 >= ½‖z1‖².
"""

import numpy as np

__all__ = ["adaptive_samples", "proof_terms"]

_N = 2


def adaptive_samples(t: np.ndarray, t_adaptive: np.ndarray) -> np.ndarray:
    """Index into ``t`` of each adaptive sample (the loggers share a publish grid)."""
    idx = np.clip(np.searchsorted(t, t_adaptive - 1e-9), 0, len(t) - 1)
    if not np.all(np.abs(t[idx] - t_adaptive) < 1e-9):
        raise ValueError("the adaptive state's samples are not on the signals' time grid")
    return idx


def _central(y: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    return (y[k + 1] - y[k - 1]) / (t[k + 1] - t[k - 1])


def _fd_error(y: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """Estimated truncation error of the central difference at k, h²/6·|y'''|, with y''' by
    the third difference over k−2 .. k+2 (h = the local step)."""
    h = 0.5 * (t[k + 1] - t[k - 1])
    if k < 2 or k + 2 >= len(t):
        return np.full(np.shape(y[k]), np.inf)
    third = (y[k + 2] - 2 * y[k + 1] + 2 * y[k - 1] - y[k - 2]) / (2 * h**3)
    return h**2 / 6.0 * np.abs(third)


def proof_terms(scenario, s: dict, oracle, traj, traj_a, W_star: dict,
                W_ref: dict | None = None, stops=None) -> dict:
    """Per adaptive sample (interior ones, where central differences exist): the residuals
    of the identities, their scales and finite-difference error estimates, and the slacks of
    the inequalities. ``oracle`` a ``LawOracle``; ``traj`` and ``traj_a`` the true model
    (``lyapunov.Trajectory``) along the 100 Hz samples and along the adaptive samples (the
    ``<name>_adaptive`` signals); ``W_star`` the fitted W* per network, ``W_ref`` the
    leakage targets (None: zero); ``stops`` a function [q; q̇] -> the mechanical stops'
    generalized force (``exoskeleton.JointStops.torque``; None: no stops). Returns arrays
    keyed by name (module docstring)."""
    c = scenario.controller
    t, ta = s["t"], s["t_adaptive"]
    idx = adaptive_samples(t, ta)
    X, Xd = s["adaptive_state"], s["adaptive_state_derivative"]
    q, qd = s["state"][:, :2], s["state"][:, 2:]
    ref = s["joint_reference"]
    k_d = float(c.k_d)
    K1, K2, Kr, K_d = (np.asarray(getattr(c, k), float) for k in ("K1", "K2", "Kr", "K_d"))
    Gamma = {n: np.asarray(getattr(c, f"Gamma_{n}"), float) for n in "DCGd"}
    theta = {n: np.asarray(getattr(c, f"theta_{n}"), float) for n in "DCGd"}
    from drake_exo.blf_adaptive_controller import DIAGNOSTICS

    diag = {n: s["diagnostics"][:, [DIAGNOSTICS.index(f"{n}_shoulder"),
                                    DIAGNOSTICS.index(f"{n}_elbow")]]
            for n in ("z2", "f_hat", "f_residual")}
    # V2 along the 100 Hz samples (true M), from the oracle's z2 at every sample.
    z1_all = q - ref[:, :2]
    sq = np.sum(z1_all**2, axis=1) / k_d**2
    u_all = 0.5 * np.pi * (1.0 - np.minimum(sq, 1.0))
    alpha1_all = ref[:, 2:4] - (np.sin(u_all) ** 2)[:, None] * K1 * z1_all
    z2_all = qd - alpha1_all
    V1_all = k_d**2 / np.pi / np.tan(u_all)
    V2_all = V1_all + 0.5 * np.einsum("ni,nij,nj->n", z2_all, traj.M, z2_all)
    f_tilde_all = diag["f_hat"] - s["f_dis"]
    a = {n: s[f"{n}_adaptive"] for n in ("state", "joint_reference", "tau_e", "tau",
                                          "tau_command", "f_dis")}
    a_diag = {n: s["diagnostics_adaptive"][:, [DIAGNOSTICS.index(f"{n}_shoulder"),
                                                DIAGNOSTICS.index(f"{n}_elbow")]]
              for n in ("z2", "f_hat", "f_residual")}
    keys = ("V1_residual", "V1_scale", "V2_residual", "V2_scale", "V2_fd", "f59_residual",
            "f59_scale", "f59_fd", "slack61", "young", "step_K1", "V1_over_half_z1sq",
            "surrogate_gap", "z1K1z1", "V1", "tanh_excess", "norm_I_minus_Minv", "t")
    out = {k: [] for k in keys}
    for n in "DCGd":
        out[f"cancel_{n}"], out[f"cancel_{n}_scale"] = [], []
    x0 = X[0]
    for j, k in enumerate(idx):
        if k < 1 or k + 1 >= len(t):
            continue
        x, xdot = X[j], Xd[j]
        qj, qdj = a["state"][j, :2], a["state"][j, 2:]
        rj = a["joint_reference"][j]
        f_dis = a["f_dis"][j]
        v = oracle.evaluate(x, qj, qdj, rj[:2], rj[2:4], rj[4:], a["tau_e"][j], f_dis, x0)
        z1 = qj - rj[:2]
        u = 0.5 * np.pi * (1.0 - min(float(z1 @ z1) / k_d**2, 1.0))
        csc2 = 1.0 / np.sin(u) ** 2
        z1dot = qdj - rj[2:4]
        V1dot_33 = csc2 * (z1 @ z1dot)                                   # (33)
        z2_log = a_diag["z2"][j]
        V1dot_37 = -(z1 * K1) @ z1 + csc2 * (z1 @ z2_log)                # (37)
        out["V1_residual"].append(V1dot_33 - V1dot_37)
        out["V1_scale"].append(abs(V1dot_33) + abs((z1 * K1) @ z1) + abs(csc2 * (z1 @ z2_log)))
        # (53) with W̃ = Ŵ − W*, ε = W*ᵀS − true (ε_D α̇1 + ε_C α1 + ε_G).
        z2, a1, a1d = v.z2, v.alpha1, v.alpha1dot
        W = oracle.weights(x)
        M_hat = (W["W_D"].T @ v.S["DG"]).reshape(_N, _N)
        C_hat = (W["W_C"].T @ v.S["C"]).reshape(_N, _N)
        G_hat = W["W_G"].T @ v.S["DG"]
        M_st = (W_star["D"].T @ v.S["DG"]).reshape(_N, _N)
        C_st = (W_star["C"].T @ v.S["C"]).reshape(_N, _N)
        G_st = W_star["G"].T @ v.S["DG"]
        M, C, G = traj_a.M[j], traj_a.C[j], traj_a.G[j]
        eps = (M_st - M) @ a1d + (C_st - C) @ a1 + (G_st - G)
        cross = (M_hat - M_st) @ a1d + (C_hat - C_st) @ a1 + (G_hat - G_st)
        w = float(c.sign_width)
        sgn = np.tanh(z2 / w) if w > 0 else np.sign(z2)
        tau_a, tau_cmd = a["tau"][j], a["tau_command"][j]
        f_hat = a_diag["f_hat"][j]
        tau_s = np.zeros(_N) if stops is None else stops(a["state"][j])
        terms53 = [-(z1 * K1) @ z1, -(z2 * K2) @ z2, -(z2 * Kr) @ sgn, -z2 @ f_dis,
                   z2 @ f_hat, z2 @ cross, z2 @ eps, z2 @ (tau_a - tau_cmd),
                   z2 @ (traj_a.tau_e[j] - a["tau_e"][j]), z2 @ tau_s]
        V2dot_fd = _central(V2_all, t, k)
        out["V2_residual"].append(V2dot_fd - sum(terms53))
        out["V2_scale"].append(sum(abs(x_) for x_ in terms53))
        out["V2_fd"].append(float(_fd_error(V2_all, t, k)))
        # (55)-(58): per network, Σ W̃ᵀΓ⁻¹Ŵ̇ + cross + Σ θ W̃ᵀ(Ŵ − Ŵ_ref) = 0.
        Wd = {kk: xdot[oracle.sl[kk]].reshape(oracle.shapes[kk]) for kk in oracle.shapes}
        f_tilde_law = f_hat - (f_dis if c.observer_error == "oracle"
                               else a_diag["f_residual"][j])
        cross_terms = {"D": z2 @ ((W["W_D"] - W_star["D"]).T @ v.S["DG"]).reshape(_N, _N) @ a1d,
                       "C": z2 @ ((W["W_C"] - W_star["C"]).T @ v.S["C"]).reshape(_N, _N) @ a1,
                       "G": z2 @ ((W["W_G"] - W_star["G"]).T @ v.S["DG"]),
                       "d": (K_d * f_tilde_law) @ ((W["W_d"] - W_star["d"]).T @ v.S["d"])}
        for n in "DCGd":
            Wn, Wdn, Ws = W[f"W_{n}"], Wd[f"W_{n}"], W_star[n]
            Wr = (W_ref or {}).get(n)
            width = Wn.shape[1] // _N
            adapt = leak = 0.0
            for i in range(_N):
                cols = slice(i * width, (i + 1) * width)
                Wt = Wn[:, cols] - Ws[:, cols]
                adapt += np.sum(Wt * Wdn[:, cols]) / Gamma[n][i]
                leak += theta[n][i] * np.sum(Wt * (Wn[:, cols] - (
                    0.0 if Wr is None else Wr[:, cols])))
            if n == "d" and not c.observer:
                adapt = cross_terms[n] = leak = 0.0
            out[f"cancel_{n}"].append(adapt + cross_terms[n] + leak)
            out[f"cancel_{n}_scale"].append(abs(adapt) + abs(cross_terms[n]) + abs(leak))
        out["surrogate_gap"].append(
            (K_d * (f_hat - f_dis - f_tilde_law)) @ ((W["W_d"] - W_star["d"]).T @ v.S["d"]))
        # (59) with the true model.
        Minv = np.linalg.inv(M)
        eps_d = (Minv @ (tau_a + traj_a.tau_e[j] - traj_a.Cqd[j] - G)
                 - W_star["d"].T @ v.S["d"])
        K_a = K_d[:, None] * (np.eye(_N) - Minv)
        fdis_dot = _central(s["f_dis"], t, k)
        ft = f_hat - f_dis
        rhs = (-K_d * ft - K_a @ f_dis + K_d * ((W["W_d"] - W_star["d"]).T @ v.S["d"])
               - K_d * eps_d - fdis_dot - K_d * (Minv @ tau_s))
        lhs = _central(f_tilde_all, t, k)
        out["f59_residual"].append(np.abs(lhs - rhs).max() if c.observer else 0.0)
        out["f59_scale"].append(np.abs(K_d * ft).max() + np.abs(K_a @ f_dis).max()
                                + np.abs(K_d * eps_d).max() + np.abs(lhs).max())
        out["f59_fd"].append(float(np.max(_fd_error(f_tilde_all, t, k))))
        # (61) with the exact sign, per sample.
        out["slack61"].append(-(-(z2 * Kr) @ np.sign(z2) + z2 @ eps))
        # Young's inequalities of (60) -> (62): each slack >= 0 by construction.
        nK_a = np.linalg.norm(K_a, 2)
        young = [0.5 * z2 @ z2 + 0.5 * ft @ ft - z2 @ ft,
                 0.5 * ft @ ft + 0.5 * fdis_dot @ fdis_dot - ft @ fdis_dot,
                 0.5 * ft @ ft + 0.5 * nK_a**2 * f_dis @ f_dis + ft @ (K_a @ f_dis),
                 0.5 * ft @ ft + 0.5 * np.max(np.abs(K_d))**2 * eps_d @ eps_d
                 - ft @ (K_d * eps_d)]
        out["young"].append(min(young))
        V1 = k_d**2 / np.pi / np.tan(u)
        out["step_K1"].append((z1 * K1) @ z1 - 2.0 * np.min(K1) * V1)
        out["V1_over_half_z1sq"].append(V1 / (0.5 * z1 @ z1) if z1 @ z1 > 0 else 1.0)
        out["z1K1z1"].append((z1 * K1) @ z1)
        out["V1"].append(V1)
        out["tanh_excess"].append(-(z2 * Kr) @ sgn + z2 @ eps)
        out["norm_I_minus_Minv"].append(np.linalg.norm(np.eye(_N) - Minv, 2))
        out["t"].append(ta[j])
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}

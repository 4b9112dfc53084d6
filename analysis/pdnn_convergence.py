"""LVI-PDNN (27) convergence and solver timings for the reshaping QP (19)-(21).

Writes ``pdnn_gap.png`` (relative gap to the exact optimum against time, for several settling
times / λ, and one case with an active bound) and ``pdnn_convergence.json``, and prints the
table: PDNN time to 10⁻³ and 10⁻⁶ (network time, and wall time as a fixed-step RK3 solver),
and per-solve time (median) and error of the dense KKT solve, OSQP and Clarabel, beside the
paper's 0.018 s (PDNN) and 0.3 s ("traditional solver", Remark 1).

    python analysis/pdnn_convergence.py --out DIR
"""

import argparse
import json
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
from drake_exo.cli import run_guarded
from drake_exo.laws import reshaping_qp as rq
from drake_exo.laws.desired_trajectory import DesiredTrajectory, DesiredTrajectoryConfig
from drake_exo.results.folder import StagedFolder

PAPER = {"pdnn_s": 0.018, "traditional_s": 0.3}


def _median_us(fn, repeats):
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return 1e6 * float(np.median(samples))



def study(settling_times=(0.1, 0.2, 0.4, 0.8), f_h=10.0) -> dict:
    cfg = ReshapingConfig()
    n = cfg.num_waypoints
    desired = DesiredTrajectory(DesiredTrajectoryConfig())
    x_d = desired.sample(3.0 + cfg.delta * np.arange(n))[:, 0]  # x axis of a window at 3 s
    qp = rq.ScaledReshapingQp(n, cfg.alpha)
    x_ref = rq.null_space_optimum(x_d, f_h, cfg.alpha)
    free_lo, free_hi = np.full(n, -np.inf), np.full(n, np.inf)
    mu = qp.mu(f_h)
    lo, hi = qp.bounds(x_d, free_lo, free_hi)

    rows = []
    fig, ax = plt.subplots(figsize=(7, 4.5))
    times = np.linspace(0.0, 3.0, 1201)
    for T in settling_times:
        lam = qp.lambda_for(T)
        gap = rq.pdnn_gap_history(qp, f_h, lam, times, free_lo, free_hi, x_ref, x_d)
        ax.semilogy(times, np.maximum(gap, 1e-12), label=f"T = {T} s (λ = {lam:.3g} 1/s)")
        row = {"settling_time_s": T, "lambda_per_s": lam}
        for tol in (1e-3, 1e-6):
            start = time.perf_counter()
            steps, t_net, v = rq.pdnn_rk3_solve(qp, mu, lo, hi, lam, x_ref - x_d, tol)
            row[f"network_time_{tol:.0e}_s"] = t_net
            row[f"rk3_steps_{tol:.0e}"] = steps
            row[f"wall_{tol:.0e}_us"] = 1e6 * (time.perf_counter() - start)
            row[f"error_{tol:.0e}_m"] = float(np.abs(x_d + v[:n] - x_ref).max())
        rows.append(row)

    # One window with an active bound: ξ⁺ 5 mm below the unconstrained optimum's peak.
    # The pinned ends stay on x_d (widened as the reshaper does, `ScaledReshapingQp.bounds`).
    upper = x_d + qp.bounds(x_d, free_lo, np.full(n, x_ref.max() - 0.005))[1][:n]
    # OSQP's polished (active-set) solution is exact at the bound; Clarabel's interior point
    # stops ~1e-9 m inside it.
    osqp = rq.QpSolver(n, cfg.alpha, "osqp")
    osqp.update(x_d, f_h, free_lo, upper)
    x_bound = osqp.solve()
    assert np.max(x_bound - upper) > -1e-9, "the bound should be active"
    lam = qp.lambda_for(cfg.settling_time)
    gap = rq.pdnn_gap_history(qp, f_h, lam, times, free_lo, upper, x_bound, x_d)
    ax.semilogy(times, np.maximum(gap, 1e-12), "k--",
                label=f"T = {cfg.settling_time} s, bound ξ⁺ active")
    ax.axhline(0.02, color="gray", lw=0.8)
    ax.set_xlabel("network time t − t_i [s]")
    ax.set_ylabel("‖x̃(t) − x̃*‖ / ‖x̃* − x_d‖")
    ax.set_title(f"LVI-PDNN (27), N = {n}, scaled W = R/‖R‖, β = {qp.beta:.4f}")
    ax.set_ylim(1e-9, 2.0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()

    solvers = {"kkt": {"us": _median_us(lambda: qp.kkt_solve(mu), 20000),
                       "error_m": float(np.abs(x_d + qp.kkt_solve(mu)[:n] - x_ref).max())}}
    for name in ("osqp", "clarabel"):
        solver = rq.QpSolver(n, cfg.alpha, name)

        def solve(solver=solver, upper=free_hi):
            solver.update(x_d, f_h, free_lo, upper)
            return solver.solve()

        solvers[name] = {"us": _median_us(solve, 300),
                         "error_m": float(np.abs(solve() - x_ref).max()),
                         "us_bound_active": _median_us(lambda s=solve: s(upper=upper), 300),
                         "error_bound_active_vs_osqp_m": float(
                             np.abs(solve(upper=upper) - x_bound).max())}
    return {"window_x_d_m": x_d.tolist(), "force_N": f_h, "alpha_m_per_N": cfg.alpha,
            "beta": qp.beta, "pdnn": rows, "solvers": solvers, "paper": PAPER}, fig


def _print_table(result):
    print(f"{'PDNN settling T [s]':>20} {'λ [1/s]':>10} {'t(1e-3) [s]':>12} {'t(1e-6) [s]':>12}"
          f" {'RK3 wall 1e-3 [µs]':>19} {'RK3 wall 1e-6 [µs]':>19} {'error [m]':>10}")
    for r in result["pdnn"]:
        print(f"{r['settling_time_s']:>20} {r['lambda_per_s']:>10.4g} "
              f"{r['network_time_1e-03_s']:>12.4f} {r['network_time_1e-06_s']:>12.4f} "
              f"{r['wall_1e-03_us']:>19.0f} {r['wall_1e-06_us']:>19.0f} "
              f"{r['error_1e-06_m']:>10.2e}")
    print(f"\n{'solver':>10} {'µs/solve':>10} {'error [m]':>10} {'µs (bound)':>11}"
          f" {'error vs OSQP (bound) [m]':>26}")
    for name, s in result["solvers"].items():
        print(f"{name:>10} {s['us']:>10.1f} {s['error_m']:>10.2e} "
              f"{s.get('us_bound_active', float('nan')):>11.1f} "
              f"{s.get('error_bound_active_vs_osqp_m', float('nan')):>26.2e}")
    print(f"\npaper: PDNN {PAPER['pdnn_s']} s = {1e6 * PAPER['pdnn_s']:.0f} µs, "
          f"traditional {PAPER['traditional_s']} s = {1e6 * PAPER['traditional_s']:.0f} µs")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True,
                        help="output folder (new or empty; an earlier one with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    args = parser.parse_args(argv)

    def run() -> int:
        with StagedFolder(args.out, "pdnn_convergence", args.overwrite) as folder:
            result, fig = study()
            _print_table(result)
            fig.savefig(folder.path / "pdnn_gap.png", dpi=120)
            (folder.path / "pdnn_convergence.json").write_text(json.dumps(result, indent=2))
        return 0

    return run_guarded(run, "pdnn_convergence")


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmarks B1-B5 of the closed loop (issue 7): prints a table, writes JSON and a PNG.

    python analysis/benchmarks.py --out DIR            # full: 20 s runs (tens of minutes)
    python analysis/benchmarks.py --out DIR --quick    # short horizons (a few minutes)
    python analysis/benchmarks.py --out DIR --only B1,B3

B1 the default scenario beside the floor (the plant under a trivial Python PD), B2 wall time
against error per integrator and accuracy (``work_precision.png``), B3 one reshaping solve per
solver in µs, B4 wall time against N and the number of RBF nodes, B5 a lower bound on the
closed loop's wall time (the reshaper's RK3 steps alone × the C++ cost of one RK3 step at the
closed loop's state sizes) and the real-time factor it caps. Every run is a fresh child
process (its own peak memory, ru_maxrss); capped runs are reported as capped. Library code:
``drake_exo.benchmarks``.
"""

import argparse
import json
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from drake_exo import benchmarks as bm

#: The benchmarks ``--only`` may name.
BENCHMARKS = ("B1", "B2", "B3", "B4", "B5")


def _fmt(value, spec=".3g"):
    return "—" if value is None else format(value, spec)


def _print_b1(b1):
    run, floor = b1["closed_loop"], b1["floor"]
    print("\nB1 closed loop (default scenario) vs floor (plant + trivial Python PD)")
    if run.get("status") != "ok":
        print(f"  closed loop: {run.get('status')} {run.get('error', '')}")
        return
    print(f"  {'':14s} {'wall s':>8s} {'RTF':>7s} {'steps':>8s} {'deriv evals':>12s} "
          f"{'µs/eval':>8s} {'peak RSS MB':>12s}")
    for name, r in (("closed loop", run), ("floor", floor)):
        if r.get("status") == "ok":
            evals = r["stats"]["derivative_evaluations"]
            print(f"  {name:14s} {r['wall_s']:8.2f} {r['real_time_factor']:7.2f} "
                  f"{r['stats']['steps']:8d} {evals:12d} {1e6 * r['wall_s'] / evals:8.1f} "
                  f"{r['peak_rss_mb']:12.0f}")
    print(f"  wall ratio closed loop / floor: {_fmt(b1.get('wall_ratio_to_floor'), '.1f')} "
          f"(peak RSS: the child process's ru_maxrss)")
    print(f"  barrier: max ‖z1‖ = {run['max_z1_norm']:.4f} < k_d = {run['k_d']} "
          f"({'ok' if run['barrier_ok'] else 'BROKEN'}); settling criterion "
          f"({'ok' if run['settling_ok'] else 'FAILED'}) over {len(run['settling'])} windows")
    err = b1.get("errors_vs_reference")
    if err:
        print(f"  vs reference (accuracy {b1['reference']['stats']['accuracy']:g}): "
              f"max |q − q_ref| = {err['q_max_error']:.2e} rad, max ‖W − W_ref‖/‖W_ref‖ = "
              f"{err['weights_max_rel_error']:.2e}")


def _print_b2(b2):
    print(f"\nB2 work-precision ({b2['duration']} s; reference {b2['reference']['integrator']} "
          f"at {b2['reference']['accuracy']:g})")
    print(f"  {'integrator':18s} {'accuracy':>8s} {'wall s':>8s} {'steps':>8s} "
          f"{'max|Δq| rad':>12s} {'max ΔW rel':>11s}")
    for r in b2["rows"]:
        if r["status"] == "ok":
            print(f"  {r['integrator']:18s} {r['accuracy']:8.0e} {r['wall_s']:8.2f} "
                  f"{r['steps']:8d} {r['q_max_error']:12.2e} {r['weights_max_rel_error']:11.2e}")
        else:
            print(f"  {r['integrator']:18s} {r['accuracy']:8.0e} {r['status']:>8s} "
                  f"(cap {r['cap_s']:.0f} s wall; reached t = {_fmt(r.get('reached_t'))} s)")


def _plot_b2(b2, path):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name in dict.fromkeys(r["integrator"] for r in b2["rows"]):
        rows = [r for r in b2["rows"] if r["integrator"] == name and r["status"] == "ok"]
        if not rows:
            continue
        for ax, key in zip(axes, ("q_max_error", "weights_max_rel_error"), strict=True):
            ax.loglog([r[key] for r in rows], [r["wall_s"] for r in rows], "o-", label=name)
    axes[0].set_xlabel("max |q − q_ref| [rad]")
    axes[1].set_xlabel("max ‖Ŵ − Ŵ_ref‖ / ‖Ŵ_ref‖")
    for ax in axes:
        ax.set_ylabel("wall time [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Work-precision, default scenario, first {b2['duration']} s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _print_b3(b3):
    print(f"\nB3 reshaping solve (N = 11; λ = {b3['lam']:.0f} 1/s for settling time "
          f"{b3['settling_time']} s)")
    for r in b3["rows"]:
        extra = (f", network time {r['network_time_s'] * 1e3:.1f} ms, {r['steps']} steps"
                 if "network_time_s" in r else "")
        print(f"  {r['solver']:48s} {r['us']:10.1f} µs  error {r['error_m']:.1e} m{extra}")
    print(f"  paper: PDNN {b3['paper_s']['pdnn']} s, traditional solver "
          f"{b3['paper_s']['traditional']} s")


def _print_b4(b4):
    print(f"\nB4 scaling (default scenario, first {b4['duration']} s)")
    for r in b4["waypoints"]:
        tail = (f"wall {r['wall_s']:7.1f} s, {r['steps']} steps" if r["status"] == "ok"
                else f"{r['status']} (reached t = {_fmt(r.get('reached_t'))} s)")
        print(f"  N = {r['N']:2d} (δ = {r['delta']:.4f} s, λ = {r['lam']:.3g}, PDNN RK3 "
              f"{r['pdnn_rk3_steps_per_s']:.3g} steps/s): {tail}")
    for r in b4["rbf"]:
        tail = (f"wall {r['wall_s']:7.1f} s, {r['steps']} steps, peak {r['peak_rss_mb']:.0f} MB"
                if r["status"] == "ok" else f"{r['status']}")
        print(f"  RBF {r['nodes_DGd']:4d}/{r['nodes_C']:4d} nodes (D, G, d / C): {tail}")


def _print_b5(b5, b1=None):
    r, o = b5["reshaper"], b5["overhead"]
    print(f"\nB5 lower bound on the closed loop's wall time (default scenario, "
          f"{_fmt(b5['duration'])} s)")
    if r.get("status") != "ok" or not r.get("applicable"):
        print(f"  not applicable: {r.get('reason') or r.get('status')} {r.get('error', '')}")
        return
    print(f"  {'':34s} {'steps':>8s} {'deriv evals':>12s} {'wall s':>8s} {'µs/step':>8s} "
          f"{'peak RSS MB':>12s}")
    print(f"  {'(a) reshaper alone (' + str(r['continuous_states']) + ' states)':34s} "
          f"{r['steps']:8d} {r['derivative_evaluations']:12d} {r['wall_s']:8.2f} "
          f"{1e6 * r['wall_s'] / r['steps']:8.1f} {r['peak_rss_mb']:12.0f}")
    median = r["median_live_step_s"]
    print(f"      {r['integrator']} at {r['accuracy']:g}: live {r['live_time_s']:.2f} s in "
          f"{len(r['windows'])} windows; {r['live_steps']} live steps, "
          f"{_fmt(r['live_steps_per_s'], '.0f')}/s, median "
          f"{_fmt(None if median is None else 1e6 * median, '.1f')} µs")
    print(f"      RK3 stability limit of the PDNN: h = {1e6 * r['rk3_stable_step_s']:.1f} µs, "
          f"{1 / r['rk3_stable_step_s']:.0f} steps/s -> {r['stable_limit_steps']:.0f} steps "
          f"while live")
    if o.get("status") != "ok":
        print(f"  (b) integrator overhead: {o.get('status')} {o.get('error', '')}")
        return
    sizes = " + ".join(str(n) for _, n in o["sizes"])
    print(f"  {'(b) C++ Integrators (' + str(o['continuous_states']) + ' states)':34s} "
          f"{o['steps']:8d} {round(o['derivative_evaluations_per_step'] * o['steps']):12d} "
          f"{1e-6 * o['us_per_step'] * o['steps']:8.2f} {o['us_per_step']:8.1f} "
          f"{o['peak_rss_mb']:12.0f}")
    print(f"      sizes {sizes}, max step {o['max_step_size']:g} s; "
          f"{1e3 * o['us_per_state_step']:.0f} ns per state per step; per repeat: "
          + ", ".join(f"{u:.0f}" for u in o["us_per_step_all"]) + " µs/step")
    if "wall_floor_s" not in b5:
        return
    print(f"  (c) wall floor = {b5['stiff_steps']} steps × "
          f"{b5['integrator_overhead_us_per_step']:.1f} µs = {b5['wall_floor_s']:.2f} s; "
          f"max real-time factor {b5['max_real_time_factor']:.2f}")
    run = (b1 or {}).get("closed_loop", {})
    if run.get("status") == "ok" and run["stats"]["sim_time_s"] == b5["duration"]:
        print(f"      closed loop (B1): {run['wall_s']:.1f} s wall, RTF "
              f"{run['real_time_factor']:.2f}, {run['stats']['steps']} steps: "
              f"{run['wall_s'] / b5['wall_floor_s']:.1f}× the floor")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for benchmarks.json and PNGs")
    parser.add_argument("--quick", action="store_true", help="short horizons")
    parser.add_argument("--only", default=",".join(BENCHMARKS),
                        help="comma-separated subset of " + ", ".join(BENCHMARKS))
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="scenario override for B1, B2 and B5 (repeatable)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    which = {s.strip().upper() for s in args.only.split(",")}
    if which - set(BENCHMARKS):
        parser.error(f"--only: unknown {', '.join(sorted(which - set(BENCHMARKS)))}")
    results = {"quick": args.quick, "overrides": args.set}
    if "B3" in which:
        results["B3"] = bm.reshaping_solves(repeats=500 if args.quick else 2000)
        _print_b3(results["B3"])
    if "B1" in which:
        results["B1"] = bm.closed_loop(overrides=args.set, duration=5.0 if args.quick else None,
                                       reference_accuracy=1e-7)
        _print_b1(results["B1"])
    if "B2" in which:
        results["B2"] = bm.work_precision(
            overrides=args.set, duration=3.6 if args.quick else 5.0,
            accuracies=(1e-2, 1e-3, 1e-4) if args.quick else (1e-2, 1e-3, 1e-4, 1e-5),
            timeout=240.0 if args.quick else 900.0,
            implicit_timeout=60.0 if args.quick else 300.0)
        _print_b2(results["B2"])
        _plot_b2(results["B2"], out / "work_precision.png")
    if "B4" in which:
        results["B4"] = bm.scaling(duration=3.6 if args.quick else 5.0,
                                   timeout=120.0 if args.quick else 600.0)
        _print_b4(results["B4"])
    if "B5" in which:
        results["B5"] = bm.lower_bound(overrides=args.set, duration=5.0 if args.quick else None,
                                       timeout=600.0)
        _print_b5(results["B5"], results.get("B1"))
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".benchmarks.", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(results, f, indent=2, allow_nan=True, default=float)
    os.replace(tmp, out / "benchmarks.json")
    print(f"\nwrote {out / 'benchmarks.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

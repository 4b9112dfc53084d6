"""Benchmarks B1-B7 of the closed loop (issues 7, 12, 23): prints tables, writes JSON and a PNG.

    python analysis/benchmarks.py --out DIR            # full: 20 s runs (tens of minutes)
    python analysis/benchmarks.py --out DIR --quick    # short horizons (a few minutes)
    python analysis/benchmarks.py --out DIR --only B1,B3

B1 the default scenario beside the floor (the plant under a trivial Python PD), B2 wall time
against error per integrator and accuracy (``work_precision.png``), B3 one reshaping solve per
solver in µs, B4 wall time against N and the number of RBF nodes, B5 a lower bound on the
closed loop's wall time (the reshaper's RK3 steps alone × the C++ cost of one RK3 step at the
closed loop's state sizes) and the real-time factor it caps; since issue 12 (the network
integrated per window) B5 measures what sets the floor now: the steps the 200 Hz sensor and
the reshaper's checks force, the C++ cost per step at 1,551 states, the Python cost per
evaluation. B6 (with B1, in the same run) the same closed loop as one flat ODE with scipy's
solve_ivp (RK45, LSODA, BDF): wall time and agreement with the diagram. B7 the default scenario
with the controller sampled at 200 Hz (``controller.update: sampled``) beside the continuous
one, alternating, in the same run: the speed-up ratio. Every run is a fresh child
process (its own peak memory, ru_maxrss); capped runs are reported as capped. Library code:
``analysis/bench/benchmarks.py``.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from bench import benchmarks as bm

from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError
from drake_exo.results.folder import StagedFolder
from drake_exo.scenario import load_scenario

#: The benchmarks ``--only`` may name.
BENCHMARKS = ("B1", "B2", "B3", "B4", "B5", "B6", "B7")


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
    if run.get("cpu_with_build_s"):
        print(f"  (closed loop CPU / wall with build: {run['cpu_with_build_s']:.1f} / "
              f"{run['wall_with_build_s']:.1f} s)")
    for name, r in (("closed loop", run), ("floor", floor)):
        if r.get("status") == "ok":
            evals = r["stats"]["derivative_evaluations"]
            print(f"  {name:14s} {r['wall_s']:8.2f} {r['real_time_factor']:7.2f} "
                  f"{r['stats']['steps']:8d} {evals:12d} {1e6 * r['wall_s'] / evals:8.1f} "
                  f"{r['peak_rss_mb']:12.0f}")
    print(f"  wall ratio closed loop / floor: {_fmt(b1.get('wall_ratio_to_floor'), '.1f')} "
          f"(peak RSS: the child process's ru_maxrss; at the end of the run itself, before "
          f"the benchmark's post-processing: {_fmt(run.get('run_peak_rss_mb'), '.0f')} MB)")
    print(f"  barrier: max ‖z1‖ = {run['max_z1_norm']:.4f} < k_d = {run['k_d']} "
          f"({'ok' if run['barrier_ok'] else 'BROKEN'}); settling criterion, gap <= 2 % "
          f"{run['settling_time']} s after each latch "
          f"({'ok' if run['settling_ok'] else 'FAILED'}) over {len(run['settling'])} windows; "
          f"pdnn_max_gap {run['pdnn_max_gap']:.2e} "
          f"({'ok' if run['pdnn_max_gap_ok'] else 'FAILED'}, <= 0.02)")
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
    budget = b3["window_budget_ms"]
    print(f"  per-window network integration (WindowIntegrator, both axes, {b3['window_s']} s "
          f"window; budget {budget['budget']:.0f} ms, aim {budget['aim']:.0f} ms):")
    print(f"  {'integrator':20s} {'ms':>8s} {'steps':>6s} {'evals':>6s} {'gap@T_s':>9s} "
          f"{'final gap':>9s} {'2 % at s':>9s}")
    for r in b3.get("window_rows", []):
        print(f"  {r['integrator'] + ' ' + format(r['accuracy'], 'g'):20s} {r['ms']:8.1f} "
              f"{r['steps']:6d} {r['evaluations']:6d} {r['gap_at_settling_time']:9.2e} "
              f"{r['final_gap']:9.1e} {r['settled_2pct_at_s']:9.4f}")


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
    e, o, c = b5["events"], b5["overhead"], b5["evaluation"]
    print(f"\nB5 what sets the closed loop's wall time (default scenario, "
          f"{_fmt(b5['duration'])} s; the network is integrated per window)")
    if e.get("status") == "ok":
        print(f"  (a) event-forced steps: {e['steps']} ({e['integrator']} at {e['accuracy']:g}, "
              f"max step {e['max_step_size']} s, periodic events "
              + ", ".join(f"{k} {v:g} s" for k, v in e["event_periods"].items())
              + f"); C++ only: {e['wall_s']:.2f} s wall, {e['us_per_step']:.0f} µs/step, "
              f"{1e3 * e['us_per_state_step']:.0f} ns per state per step at "
              f"{e['continuous_states']} states, peak {e['peak_rss_mb']:.0f} MB")
        print(f"      floor: wall >= {b5['wall_floor_s']:.2f} s, real-time factor <= "
              f"{b5['max_real_time_factor']:.1f}")
    else:
        print(f"  (a) {e.get('status')} {e.get('error', '')}")
    if o.get("status") == "ok":
        print(f"  (b) RK3 step without events (max step {o['max_step_size']:g} s): "
              f"{o['us_per_step']:.0f} µs/step, {1e3 * o['us_per_state_step']:.0f} ns per "
              f"state per step")
    re = b5.get("real_events", {})
    if re.get("status") == "ok":
        print(f"  (a') the same with the real human force, sensor and reshaper (their Python "
              f"events, {re['windows']} windows' network integrations): {re['steps']} steps, "
              f"{re['wall_s']:.2f} s wall ({re['cpu_s']:.2f} s CPU; (a) {e['cpu_s']:.2f} s CPU)")
    if c.get("status") == "ok":
        print(f"  (c) one full derivative evaluation at t = {c['at_t']} s (window live: "
              f"{c['window_active']}): {c['us_per_evaluation']:.0f} µs; controller's τ with "
              f"its inputs {c['us_controller_tau']:.0f} µs, reshaper's desired "
              f"{c['us_reshaper_desired']:.0f} µs; simulate's barrier monitor "
              f"{c['us_monitor']:.0f} µs per step; one sample of the logs "
              f"{c['us_publish']:.0f} µs per 0.01 s")
    cl = b5.get("closed_loop")
    if cl:
        parts = cl["model_parts_s"]
        print(f"  closed loop (B1): {cl['steps']} steps = {cl['event_forced_steps']} "
              f"event-forced + {cl['error_control_steps']} by error control; "
              f"{cl['evaluations_per_step']:.2f} evaluations per step; {cl['windows']} windows")
        print("      model: " + " + ".join(f"{k[:-2]} {v:.2f} s" for k, v in parts.items())
              + f" = {cl['model_s']:.2f} s against {cl['wall_s']:.2f} s wall "
              f"(≈ {_fmt(cl['cpu_s'], '.2f')} s CPU) measured; "
              f"{cl['wall_to_floor']:.1f}× the floor (a)")


def _print_b7(b7):
    print("\nB7 sampled controller at 200 Hz vs the continuous default (alternating, "
          f"{b7['repeats']} each)")
    for name in ("continuous", "sampled_200hz"):
        for r in b7[name]:
            if "wall_s" not in r:
                print(f"  {name:14s} {r.get('status')} {r.get('error', '')}")
                continue
            st = r["stats"]
            print(f"  {name:14s} wall {r['wall_s']:7.2f} s  RTF {r['real_time_factor']:6.2f}  "
                  f"steps {st['steps']:6d}  evaluations {st['derivative_evaluations']:7d}  "
                  f"max ‖z1‖ {r['max_z1_norm']:.4f}")
    if "speedup" in b7:
        d = b7["q_difference"]
        print(f"  speed-up (median wall continuous / sampled): {b7['speedup']:.2f}×; "
              f"max |q_sampled − q_continuous| = {d['q_max_difference']:.2e} rad at t = "
              f"{d['at_t']:.2f} s")


def _print_b6(b6):
    print(f"\nB6 the flat ODE peer (drake_exo.flat_closed_loop; scipy solve_ivp, rtol = atol = "
          f"{b6['tolerance']:g}; pieces: restarted at every event instant, through: one call "
          f"through the precomputed inputs)")
    print(f"  {'variant':22s} {'wall s':>8s} {'RTF':>6s} {'reached':>8s} {'steps':>7s} "
          f"{'evals':>8s} {'jacs':>5s} {'µs/eval':>8s} {'max|Δq| vs diagram':>19s} "
          f"{'own error':>10s} {'latches':>8s} {'RSS MB':>7s}")
    for r in b6["rows"]:
        name = f"{r['method']} {r['mode']}" + (" sparse J" if r["sparse_jacobian"] else "")
        if r["status"] != "ok":
            print(f"  {name:22s} {r['status']} (cap {_fmt(r.get('cap_s'))} s; reached t = "
                  f"{_fmt(r.get('reached_t'))} s) {r.get('error', '')}")
            continue
        d = r.get("vs_diagram") or {}
        print(f"  {name:22s} {r['wall_s']:8.2f} {r['real_time_factor']:6.2f} "
              f"{r['reached_t']:8.2f} {_fmt(r['steps'], 'd'):>7s} {r['rhs_evaluations']:8d} "
              f"{r['njev']:5d} {_fmt(r['us_per_evaluation'], '.0f'):>8s} "
              f"{_fmt(d.get('q_max_difference'), '.2e'):>19s} "
              f"{_fmt((r.get('vs_flat_tight') or {}).get('q_max_difference'), '.2e'):>10s} "
              f"{'same' if r.get('same_latches') else 'differ':>8s} {r['peak_rss_mb']:7.0f}")
    print("  (own error: max |Δq| against the flat ODE at the cross-check's tight tolerance)")
    if "diagram_to_best_flat_wall_ratio" in b6:
        print(f"  diagram wall / best flat ({b6['best_method']}): {b6['diagram_wall_s']:.2f} / "
              f"{b6['best_wall_s']:.2f} s = {b6['diagram_to_best_flat_wall_ratio']:.2f} "
              f"(CPU ratio {b6['diagram_to_best_flat_cpu_ratio']:.2f})")
    x = b6.get("cross_check")
    if x and x.get("status") == "ok" and "vs_diagram_reference" in x:
        ref = x["vs_diagram_reference"]
        print(f"  wiring cross-check: flat RK45 at {x['tolerance']:g} vs the diagram's "
              f"reference (accuracy {x['reference_accuracy']:g}): max |Δq| = "
              f"{ref['q_max_difference']:.2e} rad at t = {ref['at_t']:.2f} s; latches "
              f"{'same' if x['same_latches'] else 'DIFFER'} ({x['wall_s']:.1f} s wall)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for benchmarks.json and PNGs")
    parser.add_argument("--quick", action="store_true", help="short horizons")
    parser.add_argument("--only", default=",".join(BENCHMARKS),
                        help="comma-separated subset of " + ", ".join(BENCHMARKS))
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="scenario override for B1, B2 and B5 (repeatable)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _guarded(args), "benchmarks")


def _guarded(args) -> int:
    which = {s.strip().upper() for s in args.only.split(",")}
    if which - set(BENCHMARKS):
        raise ConfigError(COMMAND_LINE, "--only", f"unknown "
                          f"{', '.join(sorted(which - set(BENCHMARKS)))}; known: "
                          f"{', '.join(BENCHMARKS)}")
    # The overrides are checked here, once: inside a benchmark a bad one would only be a
    # failed row of its table.
    load_scenario(None, args.set)
    with StagedFolder(args.out, "benchmarks", args.overwrite) as folder:
        _run(args, which, folder.path)
    print(f"\nwrote {folder.out / 'benchmarks.json'}")
    return 0


def _run(args, which: set[str], out: Path) -> None:
    """The benchmarks in ``which``, printed, with benchmarks.json and plots in ``out``."""
    results = {"quick": args.quick, "overrides": args.set}
    if "B3" in which:
        results["B3"] = bm.reshaping_solves(repeats=500 if args.quick else 2000)
        _print_b3(results["B3"])
    if "B1" in which or "B6" in which:
        results["B1"] = bm.closed_loop(
            overrides=args.set, duration=5.0 if args.quick else None, reference_accuracy=1e-7,
            flat_methods=bm.FLAT_METHODS if "B6" in which else (),
            flat_cap=60.0)
        _print_b1(results["B1"])
        if "B6" in results["B1"]:
            results["B6"] = results["B1"].pop("B6")
            _print_b6(results["B6"])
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
        window_ms = next((r["ms"] for r in results.get("B3", {}).get("window_rows", [])
                          if r["integrator"] == "radau3"), None)
        results["B5"] = bm.lower_bound(overrides=args.set, duration=5.0 if args.quick else None,
                                       timeout=600.0,
                                       closed_loop_run=results.get("B1", {}).get("closed_loop"),
                                       window_ms=window_ms)
        _print_b5(results["B5"], results.get("B1"))
    if "B7" in which:
        results["B7"] = bm.sampled_vs_continuous(overrides=args.set,
                                                 duration=5.0 if args.quick else None)
        _print_b7(results["B7"])
    with open(out / "benchmarks.json", "w") as f:  # inside the staging folder
        json.dump(results, f, indent=2, allow_nan=True, default=float)


if __name__ == "__main__":
    raise SystemExit(main())

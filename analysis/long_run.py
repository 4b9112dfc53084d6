"""Long run: ``virtual_human`` for 300 s, with its memory use and a NaN check.

Simulates the scenario (the human's three intentions in the first 15 s, then the arm tracks
x_d* under the disturbance), sampling the process's resident set size (RSS) after each 1 %
of simulated time, and writes the results folder (signals, summary, figures, diagram) as
``drake-exo simulate`` does, plus OUT/long_run.json and OUT/long_run.md:

- peak RSS (``getrusage``) and RSS at ``--growth-from`` (30 s) and at the end (300 s);
- RSS growth between them, in MB and as a fraction of the RSS at 30 s (the issue asks
  ≤ 10 %), beside what the signal logs themselves grew by in that time (the logs are kept in
  memory until the run ends: samples × width × 8 bytes), so a leak is told from logging;
- whether every logged signal is finite (no NaN or inf).

The controller's 1542 adaptive states are logged every ``--weights-log-period`` (1 s
here, 0.05 s in ``drake-exo simulate``: 300 s of them at 0.05 s would be 74 MB of log).

    python analysis/long_run.py --out DIR [--duration 300] [--growth-from 30]
"""

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
import psutil

from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError, check_positive
from drake_exo.results.writer import ResultsWriter, summarize
from drake_exo.scenario import load_scenario, option_override
from drake_exo.simulation import ADAPTIVE_PORTS, simulate

MB = 1024.0 * 1024.0


def log_bytes(signals: dict[str, np.ndarray], t_end: float) -> float:
    """Bytes the logs held at simulated time ``t_end``: samples logged by then × width × 8."""
    total = 0.0
    for name, data in signals.items():
        if name in ("t", "t_adaptive"):
            continue
        adaptive = name in ADAPTIVE_PORTS or name.endswith("_adaptive")
        times = signals["t_adaptive" if adaptive else "t"]
        width = data.shape[1] if data.ndim > 1 else 1
        total += np.count_nonzero(times <= t_end + 1e-9) * (width + 1) * 8.0
    return total


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="virtual_human")
    parser.add_argument("--out", required=True, help="results folder to write")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    parser.add_argument("--duration", type=float, default=300.0, help="simulated time [s]")
    parser.add_argument("--growth-from", type=float, default=30.0,
                        help="RSS growth is measured from this simulated time [s]")
    parser.add_argument("--weights-log-period", type=float, default=1.0, help="[s]")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "long_run")


def _run(args) -> int:
    scenario = load_scenario(args.scenario, [option_override(
        "duration", args.duration, f"--duration {args.duration:g}")])
    if not 0.0 < args.growth_from < args.duration:
        raise ConfigError(COMMAND_LINE, "--growth-from", f"must lie inside (0, --duration "
                          f"{args.duration:g}), got {args.growth_from:g}")
    # The adaptive states are 1542 columns: below the signals' own 0.01 s period the log
    # alone would outgrow memory on a long run.
    check_positive(COMMAND_LINE, "--weights-log-period", args.weights_log_period,
                   minimum=0.01, maximum=args.duration, unit=" s")
    process = psutil.Process()
    rss: list[tuple[float, float]] = []  # (simulated time [s], RSS [bytes])
    writer = ResultsWriter(args.out, overwrite=args.overwrite)
    start = time.perf_counter()
    try:
        result = simulate(scenario, progress=True, weights_log_period=args.weights_log_period,
                          on_advance=lambda t: rss.append((t, process.memory_info().rss)))
        wall = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0  # Linux: KiB
        finite = {k: bool(np.all(np.isfinite(v))) for k, v in result.signals.items()}
        times = np.array([t for t, _ in rss])
        values = np.array([r for _, r in rss])
        i0 = int(np.argmin(np.abs(times - args.growth_from)))
        t0, r0, t1, r1 = times[i0], values[i0], times[-1], values[-1]
        logs = log_bytes(result.signals, t1) - log_bytes(result.signals, t0)
        report = dict(
            scenario=scenario.source, duration_s=args.duration, wall_time_s=wall,
            real_time_factor=args.duration / wall,
            peak_rss_mb=peak / MB, rss_mb_at=dict(t0=float(t0), rss0=r0 / MB, t1=float(t1),
                                                  rss1=r1 / MB),
            rss_growth_mb=(r1 - r0) / MB, rss_growth_fraction=(r1 - r0) / r0,
            log_growth_mb=logs / MB, rss_growth_less_logs_fraction=(r1 - r0 - logs) / r0,
            all_signals_finite=all(finite.values()),
            non_finite_signals=[k for k, ok in finite.items() if not ok],
            max_z1_norm=result.max_z1_norm, k_d=scenario.controller.k_d,
            rss_trace_mb=[[float(t), r / MB] for t, r in rss])
        writer.write(result, summarize(result))
        writer.write_extras(result, figures=not args.no_figures)
        (writer.path / "long_run.json").write_text(json.dumps(report, indent=1))
        text = _markdown(report)
        (writer.path / "long_run.md").write_text(text)
    except BaseException:
        writer.abort()
        raise
    out = writer.commit()
    print(text)
    print(f"results written to {out}", file=sys.stderr)
    return 0 if report["all_signals_finite"] else 1


def _markdown(r: dict) -> str:
    a = r["rss_mb_at"]
    return "\n".join([
        f"# Long run: {Path(r['scenario']).stem}, {r['duration_s']:g} s simulated", "",
        f"- wall time {r['wall_time_s'] / 60:.1f} min (real-time factor "
        f"{r['real_time_factor']:.3f}); max ‖z1‖ {r['max_z1_norm']:.4g} rad (k_d {r['k_d']})",
        f"- peak RSS {r['peak_rss_mb']:.0f} MB",
        f"- RSS {a['rss0']:.1f} MB at {a['t0']:g} s, {a['rss1']:.1f} MB at {a['t1']:g} s: "
        f"growth {r['rss_growth_mb']:.1f} MB = {100 * r['rss_growth_fraction']:.1f} % "
        f"(the signal logs grew by {r['log_growth_mb']:.1f} MB; growth less logs "
        f"{100 * r['rss_growth_less_logs_fraction']:.1f} %)",
        "- every logged signal finite: " + ("yes" if r["all_signals_finite"] else
                                            f"NO ({', '.join(r['non_finite_signals'])})"),
        ""])


if __name__ == "__main__":
    sys.exit(main())

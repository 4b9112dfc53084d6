"""Reshapers side by side: the LVI-PDNN (27) against the exact QP, the closed-form deformation
and no reshaping, and every inner-loop controller with the worked example beside them.

    python analysis/reshaper_comparison.py --out DIR [--duration T] [--scenarios a,b]
        [--reshapers pdnn,exact_qp,closed_form,none] [--set FIELD=VALUE ...]
        [--controllers blf_nn,...,example] [--controller-duration T]

Reshapers (``reshaping.kind``) on the shipped scenarios, the virtual human among them, and
``subject1_tight_box`` (the box (21) at x <= 0.38 m, which the first push reaches), with the
paper's controller. Per run: human effort ∫‖F_h‖² dt and peak ‖F_h‖ (true force), RMS z1,
the peak applied |τ|, the jerk of x_d and of its deformation x_d − x_d* (∫‖x⃛‖² dt from
differences of ẍ_d on a fine grid, ``replay``: the run's reshaper replayed on the force
samples it decided on, 20 kHz after each latch and 1 kHz elsewhere; the 200 Hz log misses
87 % of the PDNN's. Over the intervals without a latch or window end, where ẍ_d steps: the
steps are reported apart, as the largest ‖Δẍ_d‖; the part in the first 5 ms after each
latch, where the PDNN's network rises, as ``rise_jerk``), the largest excursion of x_d
beyond (21), the largest ‖x_d − x_d*‖ and the time x_d takes to return to x_d* (within
1 µm) after each push (‖F_h‖ > force_threshold) ends, the windows, the wall time per window
spent computing them and the simulated time until the deformation is within 2 % of its
final value (the PDNN's settling; 0 for a deformation fixed at the latch).

Controllers (``controller.kind``: the four built-ins and ``example``, the worked example
``analysis/examples/custom_controller.py``) through ``analysis/baselines.py``'s runs and
table, with reshaping on and off, on its scenarios (default: subject 1 and its two stress
variants, 6 s).

Writes DIR/reshapers.json, DIR/reshapers.md, DIR/figures/<metric>.png (a panel per scenario,
a bar per reshaper) and DIR/controllers/{baselines.json, baselines.md, figures/}. DIR follows
the rules of every ``--out`` (``drake_exo.results.folder``): a new or empty folder, or an
earlier reshaper comparison with ``--overwrite``; it is staged and appears only when the
comparison is complete. Bad options, scenarios and ``--set`` values exit 2 before any run
(``drake_exo.cli.run_guarded``).
"""

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError, check_positive
from drake_exo.diagram import make_reshaper
from drake_exo.laws.kinematics import WorkspaceError
from drake_exo.results.folder import StagedFolder
from drake_exo.scenario import MAX_DURATION, SCENARIOS_DIR, load_scenario, option_override
from drake_exo.simulation import simulate

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("baselines", HERE / "baselines.py")
baselines = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(baselines)

RESHAPERS = ("pdnn", "exact_qp", "closed_form", "none")
#: The worked example as a ``controller.kind`` (an absolute path: any current folder).
EXAMPLE = f"{HERE / 'examples' / 'custom_controller.py'}:PDIntegralGravity"
VARIANTS = {"subject1_tight_box": (
    "subject 1 with the box (21) at x <= 0.38 m (reshaping.upper_bound = [0.38, -0.10]): "
    "the first push (+10 N in x) reaches it", ["reshaping.upper_bound=[0.38, -0.10]"])}
#: Returned to x_d*: ‖x_d − x_d*‖ below this [m].
RETURNED = 1e-6
#: The replay's sampling [Hz] (``replay_grid``): the PDNN's ∫‖x⃛‖² over a window is within
#: 0.3 % of its value at 10× these rates (measured on one window), where the 200 Hz log
#: misses 87 % of it (the network's transient).
FINE, COARSE, TRANSIENT = 2e4, 1e3, 0.05
#: The jerk reported apart as ``rise_jerk``: in the first RISE s after a latch [s].
RISE = 0.005
#: Plotted metrics: key -> axis label.
METRICS = {"human_effort": "∫‖F_h‖² dt [N² s]", "peak_force": "peak ‖F_h‖ [N]",
           "rms_z1": "RMS ‖z1‖ [rad]", "peak_torque": "peak |τ| [N m]",
           "jerk": "∫‖x⃛_d‖² dt [m² s⁻⁵]",
           "deformation_jerk": "∫‖x⃛_d − x⃛_d*‖² dt [m² s⁻⁵]",
           "rise_jerk": "of ∫‖x⃛_d‖² dt, in the 5 ms after latches [m² s⁻⁵]",
           "max_step": "largest ‖Δẍ_d‖ at an event [m/s²]",
           "box_violation": "largest excursion beyond (21) [m]",
           "max_deviation": "max ‖x_d − x_d*‖ [m]", "return_time": "return after a push [s]",
           "ms_per_window": "wall per window [ms]", "settle_time": "within 2 % after [s]"}


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.yaml"))


def make_scenario(name: str, reshaper: str, duration: float | None, extra=()):
    """The scenario ``name`` (shipped or a VARIANT) with ``reshaping.kind = reshaper``."""
    overrides = [f"reshaping.kind={reshaper}", *VARIANTS.get(name, ("", []))[1], *extra]
    if duration is not None:
        overrides.append(option_override("duration", duration, f"--duration {duration:g}"))
    return load_scenario("subject1" if name in VARIANTS else name, overrides)


def push_episodes(t: np.ndarray, pushing: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) [s] of every maximal run of samples where ``pushing``."""
    edges = np.diff(np.concatenate([[0], pushing.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)]


def replay(result) -> tuple[np.ndarray, np.ndarray, float]:
    """The run's reshaper built again (``diagram.make_reshaper``) and fed the force samples
    it decided on (the sensor's log: the sample taken at t_k is logged at t_k+1, as a sample
    holds the values before the updates at its instant), sampled on ``replay_grid``: (times
    (K,), desired (K, 6), max |replayed − logged desired| at the log's own samples). Its
    outputs depend on time and its state only (the protocol), so the replay is the run's."""
    sc, s = result.scenario, result.signals
    builder = DiagramBuilder()
    reshaper = builder.AddSystem(make_reshaper(sc, result.exo.desired))
    ts, F = s["t_sensor"], s["F_measured_sensor"]
    held = F[1:] if sc.reshaping.latch_sample == "current" else F[:-1]
    breaks = np.append(ts[:len(held)], ts[len(held) - 1] + 1.0)
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([held, held[-1:]]).T)))
    builder.Connect(source.get_output_port(), reshaper.GetInputPort("F_h"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    context = reshaper.GetMyContextFromRoot(simulator.get_context())
    port = reshaper.GetOutputPort("desired")
    grid = replay_grid(s["t"], np.unique(s["latch_time"][s["latch_time"] >= 0]))
    out = np.empty((len(grid), 6))
    for k, t in enumerate(grid):
        simulator.AdvanceTo(t)
        out[k] = port.Eval(context)
    logged = np.searchsorted(grid, s["t"])
    return grid, out, float(np.max(np.abs(out[logged] - s["desired"])))


def replay_grid(t: np.ndarray, latches: np.ndarray) -> np.ndarray:
    """``FINE`` Hz through ``TRANSIENT`` s after each latch (the PDNN's transient), ``COARSE``
    Hz elsewhere, and the log's own samples ``t``."""
    extra = np.unique(np.concatenate(
        [np.arange(0.0, t[-1], 1.0 / COARSE),
         *(np.arange(t_i, min(t_i + TRANSIENT, t[-1]), 1.0 / FINE) for t_i in latches)]))
    extra = extra[np.concatenate([[True], np.diff(extra) > 1e-9])]
    near = np.clip(np.searchsorted(t, extra), 1, len(t) - 1)
    apart = np.minimum(np.abs(t[near] - extra), np.abs(t[near - 1] - extra)) > 1e-9
    return np.unique(np.concatenate([t, extra[apart]]))  # the log's own times exactly


def jerk(times: np.ndarray, acc: np.ndarray, acc_star: np.ndarray, latches: np.ndarray,
         ends: np.ndarray) -> dict:
    """∫‖x⃛_d‖² dt (``jerk``) and the part of it in the ``RISE`` s after each latch
    (``rise_jerk``) from differences of ẍ_d (``acc``, (K, 2) at ``times``) over the
    intervals without an event (a latch or a window end: ẍ_d steps there); the same for
    the deformation (``acc − acc_star``); the largest ‖Δẍ‖ of the deformation over the
    intervals with one (``max_step``)."""
    h = np.diff(times)
    lo, hi = times[:-1] - 1e-9, times[1:] + 1e-9
    stepped, rise = np.zeros(len(h), dtype=bool), np.zeros(len(h), dtype=bool)
    for e in np.concatenate([latches, ends]):
        stepped |= (lo <= e) & (e <= hi)
    for t_i in latches:
        rise |= (times[:-1] >= t_i - 1e-9) & (times[1:] <= t_i + RISE + 1e-9)
    out = {}
    for key, a in (("", acc), ("deformation_", acc - acc_star)):
        power = np.sum((np.diff(a, axis=0) / h[:, None]) ** 2, axis=1) * h
        out[f"{key}jerk"] = float(np.sum(power[~stepped]))
        out[f"{key}rise_jerk"] = float(np.sum(power[~stepped & rise]))
    steps = np.linalg.norm(np.diff(acc - acc_star, axis=0), axis=1)[stepped]
    out["max_step"] = float(steps.max()) if steps.size else 0.0
    return out


def metrics(result) -> dict:
    """The table's numbers for one run (module docstring)."""
    s, cfg = result.signals, result.scenario.reshaping
    t, desired = s["t"], result.exo.desired
    force = np.linalg.norm(s["F_h"], axis=1)
    z1 = s["state"][:, :2] - s["q_r"]
    deviation = np.linalg.norm(s["x_d"] - desired.sample(t), axis=1)
    lo, hi = np.asarray(cfg.lower_bound), np.asarray(cfg.upper_bound)
    latches = np.unique(s["latch_time"][s["latch_time"] >= 0])
    times, replayed, replay_error = replay(result)
    acc_star = np.array([desired.values(float(t))[2] for t in times])
    source = "replay"
    if not replay_error <= 1e-9:  # not reproduced: the sensor-rate log (coarse)
        times, acc_star = s["t_sensor"], np.array([desired.values(float(t))[2]
                                                   for t in s["t_sensor"]])
        replayed, source = s["desired_sensor"], "log"
    episodes = push_episodes(t, force > cfg.force_threshold)
    returns = []
    for j, (_, end) in enumerate(episodes):
        until = episodes[j + 1][0] if j + 1 < len(episodes) else np.inf
        span = (t >= end) & (t < until)
        away = np.flatnonzero(span & (deviation > RETURNED))
        if len(away) and away[-1] == np.flatnonzero(span)[-1]:
            returns.append(None)  # not back before the next push or the end of the run
        else:
            returns.append(float(t[away[-1] + 1] - end) if len(away) else 0.0)
    stats = getattr(result.exo.reshaper, "latch_statistics", None)
    windows = stats()["windows"] if stats and cfg.active_kind != "none" else None
    settle = 0.0 if windows else None
    if cfg.active_kind == "pdnn":
        for t_i in latches:
            after = np.flatnonzero((s["latch_time"][:, 0] == t_i) & (t > t_i + 1e-9)
                                   & (s["gap"][:, 0] <= 0.02))
            settle = max(settle or 0.0, float(t[after[0]] - t_i)) if len(after) else settle
    known = [r for r in returns if r is not None]
    return dict(
        status="ok", sim_time=float(result.stats["sim_time_s"]),
        human_effort=float(np.trapezoid(force**2, t)), peak_force=float(force.max()),
        rms_z1=float(np.sqrt(np.mean(np.sum(z1**2, axis=1)))),
        rms_error=np.sqrt(np.mean(z1**2, axis=0)).tolist(),
        peak_torque=float(np.max(np.abs(s["tau"]))),
        **jerk(times, replayed[:, 4:6], acc_star, latches, latches + cfg.window),
        jerk_source=source, replay_error=replay_error,
        box_violation=float(max(0.0, np.max(np.maximum(s["x_d"] - hi, lo - s["x_d"])))),
        max_deviation=float(deviation.max()),
        rms_deviation=float(np.sqrt(np.mean(deviation**2))),
        latches=[[float(t_i), *s["latched_force"][np.flatnonzero(t > t_i + 1e-9)[0]].tolist()]
                 for t_i in latches if np.any(t > t_i + 1e-9)],
        pushes=len(episodes), return_time=max(known) if known else None,
        returns=returns, windows=windows,
        ms_per_window=(1e3 * stats()["wall_s"] / windows) if windows else None,
        settle_time=settle, wall_time=float(result.stats["wall_time_s"]),
        max_z1_norm=float(result.max_z1_norm))


def run_one(name: str, reshaper: str, duration: float | None, extra=()) -> dict:
    row = dict(scenario=name, reshaper=reshaper)
    scenario = make_scenario(name, reshaper, duration, extra)
    try:
        row.update(metrics(simulate(scenario)))
    except (RuntimeError, WorkspaceError) as e:  # e.g. the barrier broke: a result
        row.update(status="failed", message=str(e).splitlines()[0][:300])
    row["duration"] = scenario.duration
    return row


def _fmt(value, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def to_markdown(rows: list[dict], note: str) -> str:
    lines = ["# Reshapers", "", note, ""]
    head = ("| reshaper | ∫‖F_h‖² [N² s] | peak ‖F_h‖ [N] | RMS z1 [rad] sh / el | "
            "peak abs τ [N m] | "
            "∫‖x⃛_d‖² [m²/s⁵] | of it, 5 ms after latches | max ‖Δẍ_d‖ [m/s²] | "
            "beyond (21) [mm] | max ‖x_d − x_d*‖ [mm] | return [s] | windows | ms / window | "
            "2 % after [s] | wall [s] |")
    for name in dict.fromkeys(r["scenario"] for r in rows):
        text = VARIANTS[name][0] if name in VARIANTS else f"models/scenarios/{name}.yaml"
        lines += [f"## {name}", "", text, "", head, "|" + "---|" * 15]
        for r in (r for r in rows if r["scenario"] == name):
            if r["status"] != "ok":
                lines.append(f"| {r['reshaper']} | failed: {r['message']} |" + " |" * 14)
                continue
            lines.append(
                f"| {r['reshaper']} | {r['human_effort']:.1f} | {r['peak_force']:.2f} | "
                f"{r['rms_error'][0]:.4f} / {r['rms_error'][1]:.4f} | {r['peak_torque']:.2f} | "
                f"{r['jerk']:.4g} | "
                f"{r['rise_jerk']:.4g} | {r['max_step']:.3f} | "
                f"{1e3 * r['box_violation']:.2f} | {1e3 * r['max_deviation']:.2f} | "
                f"{_fmt(r['return_time'], '.2f')} | {_fmt(r['windows'], 'd')} | "
                f"{_fmt(r['ms_per_window'], '.2f')} | {_fmt(r['settle_time'], '.2f')} | "
                f"{r['wall_time']:.1f} |")
        lines.append("")
    return "\n".join(lines)


def plot(rows: list[dict], out: Path) -> list[Path]:
    import matplotlib  # lazy: only when figures are written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    kinds = list(dict.fromkeys(r["reshaper"] for r in rows))
    paths = []
    for metric, label in METRICS.items():
        fig, axes = plt.subplots(1, len(names), figsize=(2.6 * len(names) + 1, 3.2),
                                 squeeze=False, sharey=metric != "human_effort")
        for ax, name in zip(axes[0], names, strict=True):
            for i, kind in enumerate(kinds):
                r = next((r for r in rows if r["scenario"] == name and r["reshaper"] == kind),
                         None)
                if r is not None and r["status"] == "ok" and r[metric] is not None:
                    ax.bar(i, r[metric], 0.7, color=f"C{i}")
            ax.set_xticks(range(len(kinds)), kinds, rotation=30, ha="right", fontsize=8)
            ax.set_title(name, fontsize=8)
        axes[0][0].set_ylabel(label, fontsize=8)
        fig.tight_layout()
        paths.append(out / f"{metric}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths


def controller_rows(names: list[str], kinds: list[str], duration: float) -> list[dict]:
    """``baselines.run_one`` for every controller (``example``: the worked example), with
    reshaping on and off."""
    rows = []
    for name in names:
        for kind in kinds:
            for reshaping in (True, False):
                row = baselines.run_one(name, EXAMPLE if kind == "example" else kind,
                                        reshaping, duration)
                row["controller"] = kind
                rows.append(row)
                print(f"{name:28s} {kind:16s} reshaping {'on ' if reshaping else 'off'} "
                      f"{row['status']}", file=sys.stderr, flush=True)
    return rows


def _names(text: str | None, allowed: list[str], what: str, empty: bool = False) -> list[str]:
    """The comma-separated names of ``--what`` (all of ``allowed`` when not given; none only
    when ``empty`` allows it)."""
    if text is None:
        return list(allowed)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in allowed]
    if unknown or not (names or empty):
        raise ConfigError(COMMAND_LINE, f"--{what}", f"unknown {unknown or text!r}; known: "
                          f"{', '.join(allowed)}")
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder (a new one, or an "
                        "earlier reshaper comparison with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier reshaper comparison")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per reshaper run [s] (default: each scenario's)")
    parser.add_argument("--scenarios", default=None, help="comma-separated subset of the "
                        f"shipped scenarios and {', '.join(VARIANTS)} (default: all)")
    parser.add_argument("--reshapers", default=None, help=f"subset of {', '.join(RESHAPERS)}")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="FIELD=VALUE", help="override a field of every reshaper run")
    parser.add_argument("--controllers", default=None, help="subset of "
                        f"{', '.join((*baselines.CONTROLLER_KINDS, 'example'))}, '' for none")
    parser.add_argument("--controller-scenarios", default="subject1,subject1_heavy,"
                        "subject1_double_disturbance")
    parser.add_argument("--controller-duration", type=float, default=6.0)
    args = parser.parse_args(argv)

    def run() -> int:
        names = _names(args.scenarios, shipped_scenarios() + list(VARIANTS), "scenarios")
        kinds = _names(args.reshapers, list(RESHAPERS), "reshapers")
        controllers = _names(args.controllers, [*baselines.CONTROLLER_KINDS, "example"],
                             "controllers", empty=True)
        places = _names(args.controller_scenarios, baselines.shipped_scenarios()
                        + list(baselines.VARIANTS), "controller-scenarios")
        for option, value in (("--duration", args.duration),
                              ("--controller-duration", args.controller_duration)):
            if value is not None:
                check_positive(COMMAND_LINE, option, value, maximum=MAX_DURATION, unit=" s")
        for name in names:  # bad scenarios and overrides fail before any simulation
            make_scenario(name, kinds[0], args.duration, args.overrides)
        for name in places if controllers else ():
            baselines.make_scenario(name, "pd_gravity", True, args.controller_duration)
        with StagedFolder(args.out, "reshaper_comparison", args.overwrite) as folder:
            _run_all(names, kinds, args, controllers, places, folder.path)
        print(f"written to {folder.out}", file=sys.stderr)
        return 0

    return run_guarded(run, prog="reshaper_comparison")


def _run_all(names, kinds, args, controllers, places, out: Path) -> None:
    rows = []
    for name in names:
        for kind in kinds:
            rows.append(run_one(name, kind, args.duration, args.overrides))
            r = rows[-1]
            print(f"{name:26s} {kind:12s} {r['status']:6s} " + (
                f"effort {r['human_effort']:.1f}, wall {r['wall_time']:.1f} s"
                if r["status"] == "ok" else r["message"]), file=sys.stderr, flush=True)
    note = ("Horizon: " + (f"{args.duration:g} s per run." if args.duration else
                           "each scenario's own duration.") + " Controller: "
            + (f"the scenario's, overrides {args.overrides}." if args.overrides
               else "blf_nn (the paper's)."))
    plot(rows, out / "figures")
    baselines._write_text(out / "reshapers.json", json.dumps(dict(note=note, rows=rows),
                                                             indent=1, allow_nan=False))
    baselines._write_text(out / "reshapers.md", to_markdown(rows, note))
    if controllers:
        crows = controller_rows(places, controllers, args.controller_duration)
        folder = out / "controllers"
        folder.mkdir()
        text = (f"Horizon: {args.controller_duration:g} s per run. example = "
                "analysis/examples/custom_controller.py:PDIntegralGravity.")
        baselines.plot(crows, folder / "figures")
        baselines._write_text(folder / "baselines.json", json.dumps(
            dict(note=text, rows=crows), indent=1, allow_nan=False))
        baselines._write_text(folder / "baselines.md", baselines.to_markdown(crows, text))


if __name__ == "__main__":
    raise SystemExit(main())

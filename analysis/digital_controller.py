"""The controller as the hardware runs it: a sweep of sample rate × loop delay.

For each scenario (``subject1``; ``subject1_heavy``: subject 1 30 % heavier than the
controller's nominal model, the heaviest variant of the baselines; ``faster_motion``) and
each cell of the grid, one run of ``controller.update: sampled`` at the rate f (T_s = 1/f)
with a loop delay D from the instant the joints are measured to the instant the torque they
produce reaches the drives:

    D <= T_s:   controller.compute_delay = D
    D >  T_s:   encoders.delay = m T_s (m = floor(D / T_s) whole encoder samples at f, the
                controller reads the sample of t_k − m T_s) + controller.compute_delay =
                D − m T_s

plus a "continuous" column: the paper's continuous-time controller with the measurement
delay D on the encoders (sampled at 2 kHz, so D is a whole number of samples and the
measured q is at most 0.5 ms older than D).

The mechanism (why one 200 Hz sample of encoder delay breaks the barrier): near the
reference the law (43) acts on the elbow, at frequencies above K_d, as a damping

    c = K2 + Kr/ε + K_d (+ M̂ K1 from M̂ α̇1)      [N m s/rad]

(K2 z2; the smoothed sign Kr tanh(z2/ε) ≈ (Kr/ε) z2; the observer's f̂ = ẑ − K_d q̇, whose
ẑ cannot follow above K_d, so f̂ ≈ −K_d q̇), on a link of small inertia. The velocity loop
M q̈ = −C q̇(t − D) crosses over at ω_c = the largest eigenvalue of M⁻¹C and loses its phase
margin π/2 − ω_c D at D* = π/(2 ω_c); a held sample adds half its period. The mechanism
runs (``MECHANISM``): the continuous controller with a measurement delay D on the encoders
(2 kHz) for gain sets that lower c, the largest D at which the barrier held, against D*, and
the RMS z1 each costs without delay.

Each run is simulated and verified through the campaign machinery (``drake_exo.campaign``:
``worker.run_one`` on Dask, one record per run streamed to OUT/runs.jsonl, ``--resume`` by
run key; ``--scheduler ADDRESS`` to scale out). Writes OUT/digital_controller.md (the
table: barrier margin k_d − max‖z1‖, RMS z1, peak |τ|, barrier held, claims' pass rate,
real-time factor; the minimum rate and the largest delay at which the barrier holds on every
scenario), OUT/digital_controller.json and heat maps OUT/<metric>.png.

    python analysis/digital_controller.py --out DIR [--rates 100,200,500,1000,5000]
        [--delays-ms 0,2.5,5,10,20] [--duration 6] [--scenarios a,b,c]
        [--scheduler ADDRESS | --workers N] [--resume] [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from drake_exo.campaign.report import wilson_interval
from drake_exo.campaign.runner import RECORDS, run_tasks
from drake_exo.campaign.scheduler import (
    add_cluster_arguments,
    check_connect_timeout,
    check_scheduler_address,
    check_workers,
    probe_scheduler,
)
from drake_exo.campaign.spec import run_key
from drake_exo.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated, run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError, check_positive
from drake_exo.results.folder import check_claim
from drake_exo.scenario import MAX_DURATION, load_scenario, scenario_path

#: The kind of the output folder (its ``.drake_exo`` marker).
KIND = "digital_controller"
#: Bounds of --rates [Hz] and --delays-ms [ms]: beyond them a cell cannot be meant (100 kHz
#: is 10^5 discrete updates per simulated second; a second of loop delay is no controller).
MAX_RATE, MAX_DELAY_MS = 1e5, 1e3

#: The scenarios of the sweep: name -> (shipped scenario, extra overrides).
SCENARIOS = {"subject1": ("subject1", ()),
             "subject1_heavy": ("subject1", ("subject.mass_scale=1.3",)),
             "faster_motion": ("faster_motion", ())}
RATES = (100.0, 200.0, 500.0, 1000.0, 5000.0)   # [Hz]
DELAYS_MS = (0.0, 2.5, 5.0, 10.0, 20.0)          # [ms]
#: The encoders' rate in the continuous column [Hz] (D in whole samples of it).
CONTINUOUS_ENCODER_RATE = 2000.0
#: Horizon [s]: the ramp, one period of x_d* (1.5 for faster_motion), the first push
#: (3-4.5 s) and its windows. A delay that destabilises the loop breaks the barrier within
#: the first second (0.62 s for one 200 Hz encoder sample on subject1).
DURATION = 6.0
CONTINUOUS = "continuous"
BARRIER = "theorem5.barrier"
#: The mechanism runs: gain set -> overrides of the controller (continuous, subject1).
MECHANISM = {"Table II (default)": (),
             "ε = 0.2 rad/s": ("controller.sign_width=0.2",),
             "K_d = 3 /s": ("controller.K_d=[3.0, 3.0]",),
             "ε = 0.2, K_d = 3": ("controller.sign_width=0.2", "controller.K_d=[3.0, 3.0]"),
             "observer off": ("controller.observer=false",)}
MECHANISM_DELAYS_MS = (0.0, 3.0, 4.5, 6.0, 8.0, 11.0)
#: Horizon of the mechanism runs [s]: the ramp and the start of the first period, no push
#: (a delay past the margin breaks the barrier within the first second). Each run is the
#: continuous controller with encoder samples at 2 kHz, about 8 s of wall time per
#: simulated second, so this is what keeps the mechanism a few minutes on two workers.
MECHANISM_DURATION = 1.5


def cell_overrides(rate: float | str, delay_s: float) -> list[str]:
    """The overrides of one cell: ``rate`` [Hz] or CONTINUOUS, the loop delay D [s]."""
    if rate == CONTINUOUS:
        if delay_s == 0:
            return []
        samples = round(delay_s * CONTINUOUS_ENCODER_RATE)
        return [f"encoders.sample_rate={CONTINUOUS_ENCODER_RATE!r}",
                f"encoders.delay={samples / CONTINUOUS_ENCODER_RATE!r}"]
    period = 1.0 / float(rate)
    out = ["controller.update=sampled", f"controller.sample_period={period!r}"]
    m = math.floor(delay_s / period + 1e-9)
    rest = delay_s - m * period
    if rest < 1e-12 and m >= 1:  # a whole number of periods: the last one as compute delay
        m, rest = m - 1, period
    if m >= 1:
        out += [f"encoders.sample_rate={float(rate)!r}", f"encoders.delay={m * period!r}"]
    if rest > 0:
        out.append(f"controller.compute_delay={min(rest, period)!r}")
    return out


def make_grid(scenarios, rates, delays_ms, duration: float) -> list[dict]:
    """One campaign task per (scenario, rate or CONTINUOUS, delay), in a fixed order."""
    tasks = []
    for name in scenarios:
        base, extra = SCENARIOS[name]
        path = scenario_path(base).resolve()
        text = path.read_text(encoding="utf-8")
        for rate in (CONTINUOUS, *rates):
            for delay_ms in delays_ms:
                overrides = [*extra, *cell_overrides(rate, delay_ms * 1e-3)]
                tasks.append(dict(
                    index=len(tasks), key=run_key(text, duration, overrides),
                    scenario=str(path), scenario_text=text, duration=duration,
                    overrides=overrides, out=None, time_budget=max(600.0, 120.0 * duration),
                    cell=dict(scenario=name, rate=rate, delay_ms=delay_ms)))
    for task in tasks:  # a bad value fails here, once, not in every worker
        load_scenario(task["scenario"], task["overrides"])
    return tasks


def mechanism_tasks(start: int, delays_ms=MECHANISM_DELAYS_MS,
                    duration: float = MECHANISM_DURATION) -> list[dict]:
    """The mechanism runs (module docstring), indexed from ``start``."""
    path = scenario_path("subject1").resolve()
    text = path.read_text(encoding="utf-8")
    tasks = []
    for name, gains in MECHANISM.items():
        for delay_ms in delays_ms:
            overrides = [*gains, *cell_overrides(CONTINUOUS, delay_ms * 1e-3)]
            tasks.append(dict(
                index=start + len(tasks), key=run_key(text, duration, overrides),
                scenario=str(path), scenario_text=text, duration=duration,
                overrides=overrides, out=None, time_budget=max(600.0, 120.0 * duration),
                cell=dict(scenario="mechanism", gains=name, rate=CONTINUOUS,
                          delay_ms=delay_ms)))
    for task in tasks:
        load_scenario(task["scenario"], task["overrides"])
    return tasks


def velocity_loop(gains: tuple[str, ...]) -> dict:
    """c per joint, the crossover ω_c (largest eigenvalue of M⁻¹C, M of subject 1 at the
    middle of the first trajectory) and the delay margin D* = π/(2 ω_c) of the velocity
    loop for the controller ``gains`` (module docstring)."""
    from drake_exo.blocks.exoskeleton import PlantModel
    from drake_exo.laws.desired_trajectory import DesiredTrajectory
    from drake_exo.laws.kinematics import ArmKinematics

    sc = load_scenario("subject1", list(gains))
    c = sc.controller
    width = c.sign_width if c.sign_width > 0 else math.inf
    damping = (np.asarray(c.K2) + np.asarray(c.Kr) / width
               + (np.asarray(c.K_d) if c.observer else 0.0))
    plant = PlantModel.of_subject(sc.subject)
    kin = ArmKinematics(*plant.exo.geometry.lengths)
    desired = DesiredTrajectory(sc.desired_trajectory)
    ts = np.linspace(sc.desired_trajectory.ramp_time, sc.desired_trajectory.ramp_time
                     + sc.desired_trajectory.period, 9)
    rates = [float(np.max(np.real(np.linalg.eigvals(
        np.linalg.solve(plant.mass(kin.inverse(desired(float(t))[0])), np.diag(damping))))))
        for t in ts]
    omega = max(rates)
    return dict(damping=damping.tolist(), omega_c=omega, delay_margin_ms=1e3 * math.pi
                / (2.0 * omega), omega_c_range=[min(rates), max(rates)])


def cell_row(record: dict) -> dict:
    """What the table and the maps show of one run."""
    claims = record.get("claims", {})
    evaluated = [c for c in claims.values() if c["status"] in ("pass", "fail")]
    passed = sum(c["status"] == "pass" for c in evaluated)
    barrier = claims.get(BARRIER, {})
    metrics = record.get("metrics", {})
    held = record["status"] in ("ok", "claim_failed") and barrier.get("status") == "pass"
    return dict(**record["cell"], status=record["status"], held=held,
                margin=barrier.get("margin") if held else None,
                rms_z1=metrics.get("rms_error_rad"), tau_peak=metrics.get("max_abs_torque"),
                rtf=metrics.get("real_time_factor"), claims_passed=passed,
                claims_evaluated=len(evaluated),
                failed=[cid for cid, c in claims.items() if c["status"] == "fail"],
                message=(record.get("message") or "").strip().splitlines()[:1])


def margins_summary(rows: list[dict], rates, delays_ms) -> dict:
    """The minimum rate (delay 0) and, per rate, the largest delay at which the barrier held
    on every scenario; and the largest delay that held at every rate from the minimum up."""
    def held_everywhere(rate, delay):
        cell = [r for r in rows if r["rate"] == rate and r["delay_ms"] == delay]
        return bool(cell) and all(r["held"] for r in cell)

    rates = sorted(rates)
    ok_rates = [f for f in rates if all(held_everywhere(g, 0.0) for g in rates if g >= f)]
    min_rate = ok_rates[0] if ok_rates else None
    largest = {}
    for rate in (CONTINUOUS, *rates):
        held = [d for d in sorted(delays_ms)
                if all(held_everywhere(rate, e) for e in sorted(delays_ms) if e <= d)]
        largest[str(rate)] = held[-1] if held else None
    common = None
    if min_rate is not None:
        per_rate = [largest[str(f)] for f in rates if f >= min_rate]
        common = min(per_rate) if all(v is not None for v in per_rate) else None
    return dict(min_rate_hz=min_rate, largest_delay_ms_by_rate=largest,
                largest_delay_ms_every_rate_from_min=common)


def _fmt(x, spec=".3g") -> str:
    return "—" if x is None else format(x, spec)


def markdown(rows: list[dict], summary: dict, rates, delays_ms, meta: dict) -> str:
    lines = [f"# Digital controller: sample rate × loop delay ({meta['duration']} s runs)", "",
             f"{len(rows)} runs on {meta['workers']} Dask workers in "
             f"{meta['wall_s'] / 60:.1f} min; the runs' simulations at real-time factor "
             f"{_fmt(meta['rtf_median'])} (median), {_fmt(meta['rtf_min'])} – "
             f"{_fmt(meta['rtf_max'])}.", "",
             f"**Minimum rate at which the barrier holds on every scenario (no delay, and at "
             f"every faster rate of the grid): {_fmt(summary['min_rate_hz'], 'g')} Hz.** "
             f"**Largest loop delay at which it holds on every scenario at every rate from "
             f"there up: {_fmt(summary['largest_delay_ms_every_rate_from_min'], 'g')} ms.**",
             "", "Largest delay [ms] holding on every scenario (with every smaller one), per "
             "rate: " + ", ".join(f"{k} {'Hz' if k != CONTINUOUS else ''}: {_fmt(v, 'g')}"
                                  for k, v in summary["largest_delay_ms_by_rate"].items()), "",
             "| scenario | rate [Hz] | delay [ms] | barrier | margin k_d − max‖z1‖ [rad] | "
             "RMS z1 sh / el [rad] | peak \\|τ\\| sh / el [N m] | claims pass | "
             "real-time factor | failed claims / message |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rms = "—" if r["rms_z1"] is None else " / ".join(f"{v:.4f}" for v in r["rms_z1"])
        tau = "—" if r["tau_peak"] is None else " / ".join(f"{v:.1f}" for v in r["tau_peak"])
        note = ", ".join(r["failed"]) if r["failed"] else " ".join(r["message"])
        rate = r["rate"] if r["rate"] == CONTINUOUS else int(r["rate"])
        state = "held" if r["held"] else "BROKE"
        lines.append(f"| {r['scenario']} | {rate} | {r['delay_ms']:g} | {state} | "
                     f"{_fmt(r['margin'], '.4f')} | {rms} | {tau} | "
                     f"{r['claims_passed']}/{r['claims_evaluated']} | {_fmt(r['rtf'], '.2f')} | "
                     f"{note.replace('|', '/')[:120]} |")
    return "\n".join(lines) + "\n"


def mechanism_rows(rows: list[dict]) -> list[dict]:
    """Per gain set: the velocity loop's prediction, the largest delay held (with every
    smaller one), the first that broke, and the tracking at zero delay."""
    out = []
    for name, gains in MECHANISM.items():
        mine = sorted((r for r in rows if r.get("gains") == name), key=lambda r: r["delay_ms"])
        if not mine:
            continue
        held = [r["delay_ms"] for r in mine]
        first_broken = next((r for r in mine if not r["held"]), None)
        if first_broken is not None:
            held = [d for d in held if d < first_broken["delay_ms"]]
        zero = next((r for r in mine if r["delay_ms"] == 0.0), None)
        out.append(dict(gains=name, overrides=list(gains), **velocity_loop(gains),
                        largest_held_ms=held[-1] if held else None,
                        first_broken_ms=None if first_broken is None
                        else first_broken["delay_ms"],
                        first_broken_message=None if first_broken is None
                        else " ".join(first_broken["message"]),
                        rms_z1_no_delay=None if zero is None else zero["rms_z1"],
                        margin_no_delay=None if zero is None else zero["margin"]))
    return out


def mechanism_markdown(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["", f"## Mechanism: measurement delay on the encoders (2 kHz), continuous "
             f"controller, subject1, {MECHANISM_DURATION} s", "",
             "c = K2 + Kr/ε + K_d per joint (shoulder / elbow); ω_c the largest eigenvalue of "
             "M⁻¹C along the first trajectory (its range); D* = π/(2ω_c) the delay at which "
             "the velocity loop loses its phase margin.", "",
             "| gains | c sh / el [N m s/rad] | ω_c [rad/s] | D* [ms] | largest delay held "
             "[ms] | first broken [ms] | RMS z1 sh / el, no delay [rad] |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        c = " / ".join(f"{v:.1f}" for v in r["damping"])
        lo, hi = r["omega_c_range"]
        rms = ("—" if r["rms_z1_no_delay"] is None
               else " / ".join(f"{v:.4f}" for v in r["rms_z1_no_delay"]))
        lines.append(f"| {r['gains']} | {c} | {lo:.0f}–{hi:.0f} | "
                     f"{1e3 * math.pi / (2 * hi):.1f}–{1e3 * math.pi / (2 * lo):.1f} | "
                     f"{_fmt(r['largest_held_ms'], 'g')} | {_fmt(r['first_broken_ms'], 'g')} | "
                     f"{rms} |")
    return "\n".join(lines) + "\n"


def heat_maps(rows: list[dict], rates, delays_ms, scenarios, out: Path) -> list[Path]:
    """One figure per metric: a panel per scenario, delays × (continuous, rates); cells
    whose barrier broke are hatched and marked ×."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [CONTINUOUS, *rates]
    metrics = {"barrier_margin": ("barrier margin (k_d − max‖z1‖)/k_d",
                                  lambda r: r["margin"] / 0.3 if r["margin"] is not None
                                  else None),
               "rms_z1": ("RMS z1, elbow [rad]", lambda r: r["rms_z1"][1] if r["rms_z1"]
                          else None),
               "tau_peak": ("peak |τ|, elbow [N m]", lambda r: r["tau_peak"][1]
                            if r["tau_peak"] else None),
               "claims_pass_rate": ("claims passing", lambda r: r["claims_passed"] / max(
                   r["claims_evaluated"], 1))}
    paths = []
    for name, (title, value) in metrics.items():
        fig, axes = plt.subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 3.6),
                                 constrained_layout=True, squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            grid = np.full((len(delays_ms), len(columns)), np.nan)
            broke = np.zeros_like(grid, dtype=bool)
            for r in rows:
                if r["scenario"] != scenario:
                    continue
                i, j = list(delays_ms).index(r["delay_ms"]), columns.index(r["rate"])
                v = value(r)
                grid[i, j] = np.nan if v is None else v
                broke[i, j] = not r["held"]
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            for i, j in zip(*np.nonzero(broke), strict=True):
                ax.text(j, i, "×", ha="center", va="center", color="red", fontsize=14)
            ax.set_xticks(range(len(columns)),
                          ["cont."] + [f"{int(f)}" for f in rates], fontsize=8)
            ax.set_yticks(range(len(delays_ms)), [f"{d:g}" for d in delays_ms], fontsize=8)
            ax.set_xlabel("sample rate [Hz]")
            ax.set_ylabel("loop delay [ms]")
            ax.set_title(scenario, fontsize=9)
            fig.colorbar(image, ax=ax, shrink=0.8)
        fig.suptitle(f"{title}; × barrier broke")
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def _numbers(option: str, text: str, low: float, high: float, unit: str,
             strict: bool) -> tuple[float, ...]:
    """The comma-separated numbers of ``option``, each finite and in (low or [low, high]
    ``unit``; ConfigError naming the option otherwise."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(COMMAND_LINE, option, f"expected comma-separated numbers, got "
                          f"{text!r}") from None
    for v in values:
        if not (math.isfinite(v) and (v > low if strict else v >= low) and v <= high):
            raise ConfigError(COMMAND_LINE, option, f"each value must be finite and in "
                              f"{'(' if strict else '['}{low:g}, {high:g}] {unit}, got {v:g}")
    if len(set(values)) != len(values):
        raise ConfigError(COMMAND_LINE, option, f"a value repeats in {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--rates", default=",".join(f"{f:g}" for f in RATES),
                        help="sample rates [Hz], comma-separated")
    parser.add_argument("--delays-ms", default=",".join(f"{d:g}" for d in DELAYS_MS),
                        help="loop delays [ms], comma-separated")
    parser.add_argument("--duration", type=float, default=DURATION, help="per run [s]")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    add_cluster_arguments(parser)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier digital_controller folder")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--no-mechanism", action="store_true",
                        help="skip the mechanism runs (encoder delay × gain sets)")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "digital_controller")


def _run(args) -> int:
    """Everything is checked before the folder is claimed or a cluster starts (as
    ``campaign.runner.run_campaign`` does); the folder is filled run by run (resumable)."""
    rates = _numbers("--rates", args.rates, 0.0, MAX_RATE, "Hz", strict=True)
    delays = _numbers("--delays-ms", args.delays_ms, 0.0, MAX_DELAY_MS, "ms", strict=False)
    check_positive(COMMAND_LINE, "--duration", args.duration, maximum=MAX_DURATION, unit=" s")
    scenarios = tuple(args.scenarios.split(","))
    unknown = [s for s in scenarios if s not in SCENARIOS]
    if unknown or len(set(scenarios)) != len(scenarios):
        raise ConfigError(COMMAND_LINE, "--scenarios", f"unknown or repeated: "
                          f"{', '.join(unknown) or args.scenarios}; known: "
                          f"{', '.join(SCENARIOS)}")
    scheduler = None if args.scheduler is None else check_scheduler_address(args.scheduler)
    check_workers(args.workers)
    check_connect_timeout(args.connect_timeout)
    if scheduler is not None:
        probe_scheduler(scheduler, args.connect_timeout)
    target = check_claim(args.out, KIND, overwrite=args.overwrite, resume=args.resume)
    start = time.perf_counter()
    tasks = make_grid(scenarios, rates, delays, args.duration)
    if not args.no_mechanism:
        tasks += mechanism_tasks(len(tasks))
    try:
        done, workers = run_tasks(tasks, target, KIND, scheduler=scheduler,
                                  workers=args.workers, resume=args.resume,
                                  overwrite=args.overwrite,
                                  connect_timeout=args.connect_timeout)
    except (KeyboardInterrupt, Terminated) as e:
        what = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        print(f"\ndigital_controller: {what}; the finished runs are in {target / RECORDS}: "
              "rerun with --resume", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
    by_key = {t["key"]: t for t in tasks}
    records = sorted((dict(r, cell=by_key[k]["cell"]) for k, r in done.items()),
                     key=lambda r: r["index"])
    rows = [cell_row(r) for r in records if r["cell"]["scenario"] != "mechanism"]
    mechanism = mechanism_rows([cell_row(r) for r in records
                                if r["cell"]["scenario"] == "mechanism"])
    summary = margins_summary(rows, rates, delays)
    rtfs = [r["rtf"] for r in rows if r["rtf"] is not None]
    held = sum(r["held"] for r in rows)
    meta = dict(duration=args.duration, mechanism_duration=MECHANISM_DURATION,
                workers=workers, wall_s=time.perf_counter() - start,
                worker_s=sum(r["wall_time_s"] for r in records),
                rtf_median=float(np.median(rtfs)) if rtfs else None,
                rtf_min=min(rtfs, default=None), rtf_max=max(rtfs, default=None),
                barrier_held=held, barrier_wilson95=wilson_interval(held, len(rows)),
                statuses={s: sum(r["status"] == s for r in records)
                          for s in sorted({r["status"] for r in records})})
    _write_atomic(target / "digital_controller.json", json.dumps(
        dict(summary=summary, meta=meta, rows=rows, mechanism=mechanism), indent=1,
        default=float))
    text = markdown(rows, summary, rates, delays, meta) + mechanism_markdown(mechanism)
    _write_atomic(target / "digital_controller.md", text)
    if not args.no_figures:
        heat_maps(rows, rates, delays, scenarios, target)
    print(text)
    return 0


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())

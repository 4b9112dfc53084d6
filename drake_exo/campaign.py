"""Monte-Carlo campaign: seeded runs of one scenario, each simulated and verified.

Each run draws, from one ``numpy`` generator seeded by ``CampaignSpec.seed``:

- the subject's mass: ``subject.mass_scale`` ~ U[1 − m, 1 + m] (the controller keeps its
  nominal prior, so this is model error it must absorb);
- the disturbance f_dis of (1): amplitude per joint ~ U[0, A] [N·m], phase per joint
  ~ U[0, 2π) [rad] (the scenario's frequency and bias are kept);
- one force pulse: onset ~ U[onset range] [s], amplitude ‖F‖ ~ U[force range] [N] in a
  uniformly drawn task-space direction (replaces the scenario's pulses, which a short
  horizon would not reach);
- the initial joint error z1(0) (``initial_joint_error``): uniform direction, norm
  ~ U[0, e·k_d] [rad], inside the barrier as Theorem 5 requires.

A run is described by ``FIELD=VALUE`` overrides of the scenario file (the same syntax as
``drake-exo simulate --set``), so workers rebuild their own diagram (pydrake objects do not
pickle) and every run can be repeated from the campaign table. Runs execute in a
``ProcessPoolExecutor`` with the spawn start method.
"""

import concurrent.futures
import csv
import dataclasses
import json
import multiprocessing
import os
import time
import traceback
from pathlib import Path

import numpy as np

from drake_exo.config_io import check_positive

__all__ = ["CampaignSpec", "run_campaign", "run_one", "sample_overrides", "summarize_runs"]


@dataclasses.dataclass
class CampaignSpec:
    """What to vary and how much; ranges are [low, high]."""

    scenario: str = "subject1"
    runs: int = 50
    #: Simulated time per run [s].
    duration: float = 3.0
    seed: int = 0
    mass_scale_spread: float = 0.2
    disturbance_amplitude: float = 1.0
    pulse_onset: tuple[float, float] = (0.3, 1.0)
    pulse_force: tuple[float, float] = (5.0, 12.0)
    pulse_duration: float = 0.8
    pulse_rise_time: float = 0.3
    #: Largest ‖z1(0)‖ as a fraction of k_d.
    initial_error_fraction: float = 0.3
    #: Overrides applied to every run; by default windows that the short horizon cuts are
    #: still latched (so Theorem 3 is checked on them).
    extra_overrides: tuple[str, ...] = ("reshaping.past_end_policy=run_past",)

    def validate(self, source: str = "campaign") -> None:
        """Raises ConfigError naming the field of a value no campaign can mean."""
        from drake_exo.config_io import ConfigError, check_finite, check_nonnegative
        from drake_exo.scenario import MAX_DURATION

        if isinstance(self.runs, bool) or not 1 <= self.runs <= 100_000:
            raise ConfigError(source, "runs", f"needs an integer in [1, 100000], got "
                              f"{self.runs!r}")
        check_positive(source, "duration", self.duration, maximum=MAX_DURATION, unit=" s")
        check_nonnegative(source, "seed", self.seed)
        for name in ("mass_scale_spread", "disturbance_amplitude", "pulse_duration",
                     "pulse_rise_time", "initial_error_fraction"):
            check_nonnegative(source, name, getattr(self, name))
        if not self.mass_scale_spread < 1.0:
            raise ConfigError(source, "mass_scale_spread",
                              f"must be < 1 (a mass scale must stay > 0), got "
                              f"{self.mass_scale_spread}")
        if not self.initial_error_fraction < 1.0:
            raise ConfigError(source, "initial_error_fraction",
                              f"must be < 1 (inside the barrier, Theorem 5), got "
                              f"{self.initial_error_fraction}")
        for name in ("pulse_onset", "pulse_force"):
            value = getattr(self, name)
            check_finite(source, name, list(value))
            if len(value) != 2 or not 0 <= value[0] <= value[1]:
                raise ConfigError(source, name, f"needs [low, high] with 0 <= low <= high, "
                                  f"got {list(value)}")


def sample_overrides(spec: CampaignSpec, k_d: float, rng: np.random.Generator) -> list[str]:
    """One run's overrides (see the module docstring for the distributions)."""
    m = rng.uniform(1.0 - spec.mass_scale_spread, 1.0 + spec.mass_scale_spread)
    amp = rng.uniform(0.0, spec.disturbance_amplitude, 2)
    phase = rng.uniform(0.0, 2.0 * np.pi, 2)
    onset = rng.uniform(*spec.pulse_onset)
    force = rng.uniform(*spec.pulse_force)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    e_dir = rng.uniform(0.0, 2.0 * np.pi)
    e_norm = rng.uniform(0.0, spec.initial_error_fraction * k_d)

    def pair(v):
        return f"[{v[0]:.6g}, {v[1]:.6g}]"

    pulse = (f"[{{onset: {onset:.6g}, duration: {spec.pulse_duration:.6g}, amplitude: "
             f"{pair(force * np.array([np.cos(angle), np.sin(angle)]))}, "
             f"rise_time: {spec.pulse_rise_time:.6g}}}]")
    return [f"subject.mass_scale={m:.6g}", f"disturbance.amplitude={pair(amp)}",
            f"disturbance.phase={pair(phase)}", "human_force.kind=pulses",
            f"human_force.pulses={pulse}",
            f"initial_joint_error={pair(e_norm * np.array([np.cos(e_dir), np.sin(e_dir)]))}",
            *spec.extra_overrides]


def run_one(task: dict) -> dict:
    """Simulates and verifies one run (in a worker process). ``task``: index, scenario path,
    overrides, duration, out folder. Returns a JSON-able record; never raises."""
    from drake_exo.results import ResultsWriter, summarize
    from drake_exo.scenario import load_scenario
    from drake_exo.simulation import simulate
    from drake_exo.verification import load_results, verify, write_report

    start = time.perf_counter()
    record = dict(index=task["index"], overrides=task["overrides"], status="ok", claims={},
                  message="")
    try:
        scenario = load_scenario(task["scenario"], task["overrides"])
        scenario.duration = task["duration"]
        scenario.validate()
        folder = Path(task["out"])
        try:
            result = simulate(scenario, progress=False)
        except RuntimeError as e:  # the barrier monitor stopped the run
            record.update(status="barrier_broken", message=str(e))
            record["claims"]["theorem5.barrier"] = dict(status="fail", margin=None,
                                                        measured=None, bound=None)
            return record
        writer = ResultsWriter(folder)
        writer.write(result, summarize(result))
        writer.commit()
        scenario_run, signals = load_results(folder)
        v = verify(scenario_run, signals)
        write_report(v, folder, folder / "verification", plots=False)
        record["claims"] = {c.id: dict(status=c.status, margin=c.margin, measured=c.measured,
                                       bound=c.bound) for c in v.claims}
        record["status"] = "ok" if v.passed else "claim_failed"
    except Exception as e:  # report, do not kill the campaign
        record.update(status="error", message=f"{type(e).__name__}: {e}\n"
                      f"{traceback.format_exc(limit=3)}")
    finally:
        record["wall_time_s"] = time.perf_counter() - start
    return record


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group; the parent handles it
    (and stops the workers), so workers do not print a traceback each."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Cancels the pending runs and terminates this pool's worker processes."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10.0)


def summarize_runs(records: list[dict]) -> dict:
    """Pass rate of the runs (every claim pass or n/a) and, per claim, pass/fail/n/a counts
    and the worst margin with the run it came from."""
    claims: dict[str, dict] = {}
    for r in records:
        for cid, c in r["claims"].items():
            e = claims.setdefault(cid, dict(passed=0, failed=0, na=0, worst_margin=None,
                                            worst_run=None))
            e[{"pass": "passed", "fail": "failed"}.get(c["status"], "na")] += 1
            m = c["margin"]
            if m is not None and (e["worst_margin"] is None or m < e["worst_margin"]):
                e["worst_margin"], e["worst_run"] = m, r["index"]
    for e in claims.values():
        evaluated = e["passed"] + e["failed"]
        e["pass_rate"] = e["passed"] / evaluated if evaluated else None
    ok = sum(r["status"] == "ok" for r in records)
    return dict(runs=len(records), passed=ok, pass_rate=ok / len(records) if records else None,
                statuses={s: sum(r["status"] == s for r in records)
                          for s in ("ok", "claim_failed", "barrier_broken", "error")},
                claims=claims)


def _markdown(summary: dict, spec: CampaignSpec) -> str:
    lines = [f"# Monte-Carlo campaign: {spec.scenario}, {summary['runs']} runs of "
             f"{spec.duration} s, seed {spec.seed}", "",
             f"Runs with every claim holding: {summary['passed']}/{summary['runs']} "
             f"({100 * (summary['pass_rate'] or 0):.0f} %); statuses {summary['statuses']}.",
             "", "| claim | pass | fail | n/a | pass rate | worst margin | worst run |",
             "|---|---|---|---|---|---|---|"]
    for cid, e in summary["claims"].items():
        rate = "—" if e["pass_rate"] is None else f"{100 * e['pass_rate']:.0f} %"
        margin = "—" if e["worst_margin"] is None else f"{e['worst_margin']:.4g}"
        lines.append(f"| `{cid}` | {e['passed']} | {e['failed']} | {e['na']} | {rate} | "
                     f"{margin} | {e['worst_run']} |")
    return "\n".join(lines) + "\n"


def run_campaign(spec: CampaignSpec, out: Path, workers: int | None = None,
                 progress: bool = True, overwrite: bool = False) -> dict:
    """Runs the campaign into OUT (runs/run_NNN results folders, campaign.json,
    campaign.md, runs.csv) in parallel local processes; returns the summary.

    OUT is written atomically (``output_folder.StagedFolder``): it must be new or empty, or
    an earlier output folder of ours with ``overwrite``."""
    from drake_exo.output_folder import StagedFolder
    from drake_exo.scenario import load_scenario, scenario_path

    spec.validate()
    path = str(scenario_path(spec.scenario).resolve())
    base = load_scenario(path)
    folder = StagedFolder(out, "campaign", overwrite)
    try:
        summary = _run_campaign(spec, path, base, folder.path, workers, progress)
    except BaseException:
        folder.abort()
        raise
    folder.commit()
    return summary


def _run_campaign(spec: CampaignSpec, path: str, base, out: Path, workers: int | None,
                  progress: bool) -> dict:
    rng = np.random.default_rng(spec.seed)
    tasks = [dict(index=i, scenario=path, duration=spec.duration,
                  overrides=sample_overrides(spec, base.controller.k_d, rng),
                  out=str(out / "runs" / f"run_{i:03d}")) for i in range(spec.runs)]
    workers = workers or os.cpu_count() or 1
    records = []
    context = multiprocessing.get_context("spawn")
    pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=context,
                                                  initializer=_ignore_sigint)
    try:
        for record in pool.map(run_one, tasks):
            records.append(record)
            if progress:
                print(f"run {record['index']:3d}: {record['status']:14s} "
                      f"{record['wall_time_s']:6.1f} s", flush=True)
    except BaseException:  # Ctrl-C, SIGTERM: stop the workers now, not after every run
        _stop(pool)
        raise
    pool.shutdown()
    summary = summarize_runs(records)
    summary["spec"] = dataclasses.asdict(spec)
    (out / "campaign.json").write_text(json.dumps(dict(summary=summary, runs=records),
                                                  indent=1, default=float))
    (out / "campaign.md").write_text(_markdown(summary, spec))
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "status", "wall_time_s", "failed_claims", "overrides"])
        for r in records:
            failed = [c for c, v in r["claims"].items() if v["status"] == "fail"]
            w.writerow([r["index"], r["status"], f"{r['wall_time_s']:.1f}", " ".join(failed),
                        " ".join(r["overrides"])])
    return summary

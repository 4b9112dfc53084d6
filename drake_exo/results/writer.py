"""A run's results folder, written atomically (README, "Results").

    OUT/summary.json   metrics, integrator statistics, wall time, real-time factor, versions
    OUT/signals.npz    every logged signal (``t`` plus one array per port, samples × size)
    OUT/scenario.yaml  the scenario exactly as run
    OUT/figures/*.png  Figs. 5(a)-(f) and 8 for this run
    OUT/diagram.svg    the diagram (Graphviz)
    OUT/.drake_exo     the marker of a finished output folder of ours (``results.folder``)

Everything is written to a hidden sibling folder first and renamed into place at the end, so
a failed or interrupted run never leaves a folder that looks finished; an existing target is
replaced only if it is an earlier results folder of ours and ``overwrite`` is set.
"""

import json
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from drake_exo import __version__
from drake_exo.blocks.controller_config import DIAGNOSTICS
from drake_exo.results.figures import plot_run
from drake_exo.results.folder import StagedFolder
from drake_exo.results.reader import latch_times
from drake_exo.results.rendering import render_diagram
from drake_exo.results.replay import replay_html, write_replay
from drake_exo.simulation import RunResult

__all__ = ["ResultsWriter", "derived_signals", "pdnn_integration", "pdnn_max_gap",
           "reshaper_statistics", "summarize"]


def _versions() -> dict:
    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return dict(drake_exo=__version__, drake=installed("drake"), numpy=np.__version__,
                matplotlib=installed("matplotlib"), python=platform.python_version())


def derived_signals(result: RunResult) -> dict[str, np.ndarray]:
    """Signals computed after the run from logged ones: x_d*, its joint version q_d*, the
    joint version of the reshaped x_d, and the diagnostics split by name."""
    s = result.signals
    exo = result.exo
    t = s["t"]
    x_star = exo.desired.sample(t)
    out = {"x_d_star": x_star,
           "q_d_star": np.array([exo.kinematics.inverse(x) for x in x_star]),
           "q_d": np.array([exo.kinematics.inverse(x) for x in s["x_d"]])}
    for i, name in enumerate(DIAGNOSTICS):
        out[f"diag_{name}"] = s["diagnostics"][:, i]
    return out


def summarize(result: RunResult) -> dict:
    """The metrics of ``summary.json`` (all finite for a successful run)."""
    s, stats = result.signals, result.stats
    t = s["t"]
    z1 = s["state"][:, :2] - s["q_r"]
    force_sq = np.sum(s["F_h"] ** 2, axis=1)
    scenario = result.scenario
    return dict(
        scenario=dict(source=scenario.source, description=scenario.description,
                      subject=scenario.subject.name, duration=scenario.duration,
                      seed=scenario.seed, controller_kind=scenario.controller.kind,
                      reshaping_kind=scenario.reshaping.active_kind),
        sim_time_s=stats["sim_time_s"],
        wall_time_s=stats["wall_time_s"],
        real_time_factor=stats["sim_time_s"] / stats["wall_time_s"],
        integrator={k: stats[k] for k in ("name", "accuracy", "max_step_size", "steps",
                                          "derivative_evaluations",
                                          "step_shrinkages_from_error_control")},
        max_z1_norm=result.max_z1_norm,
        k_d=scenario.controller.k_d,
        rms_error_rad=np.sqrt(np.mean(z1**2, axis=0)).tolist(),
        max_abs_torque=np.max(np.abs(s["tau"]), axis=0).tolist(),
        human_effort=float(np.trapezoid(force_sq, t)),
        pdnn_max_gap=pdnn_max_gap(result),
        pdnn_integration=pdnn_integration(result),
        reshaper=reshaper_statistics(result),
        versions=_versions(),
    )


def reshaper_statistics(result: RunResult) -> dict:
    """The reshaper that ran (``reshaping.kind``; "none" when disabled) and, for a built-in
    one, the windows it latched and the wall time per window [ms] spent computing them (the
    exact optimum and the network's trajectory for pdnn, the optimum for exact_qp, the
    formula for closed_form; None for a user's reshaper)."""
    kind = result.scenario.reshaping.active_kind
    stats = getattr(result.exo.reshaper, "latch_statistics", None)
    if kind == "none" or stats is None:
        return dict(kind=kind, windows=None, ms_per_window=None)
    totals = stats()
    return dict(kind=kind, windows=totals["windows"],
                ms_per_window=1e3 * totals["wall_s"] / max(totals["windows"], 1))


def pdnn_integration(result: RunResult) -> dict:
    """How the PDNN was integrated: the mode and, per window, its own Simulator's steps,
    field evaluations and wall time [ms], and how many windows needed the projection of
    (27) (``WindowIntegrator``; per_window; zeros without a window). For another
    ``reshaping.kind`` the mode is "n/a"."""
    if result.scenario.reshaping.active_kind not in ("pdnn", "none"):
        return dict(mode="n/a", reason=f"reshaping.kind = {result.scenario.reshaping.kind}")
    integrator = result.exo.reshaper.window_integrator
    out = dict(mode=result.scenario.reshaping.pdnn_integration)
    if integrator is not None:
        totals = integrator.totals
        windows = max(totals["windows"], 1)
        out.update(integrator=integrator.integrator_name, accuracy=integrator.accuracy,
                   windows=totals["windows"], steps_per_window=totals["steps"] / windows,
                   evaluations_per_window=totals["evaluations"] / windows,
                   ms_per_window=1e3 * totals["wall_s"] / windows,
                   projected_windows=totals["projected"])
    return out


def pdnn_max_gap(result: RunResult) -> float:
    """Largest relative gap of the PDNN to the exact QP optimum, sampled once each window
    has had its settling time (0 when no window was latched)."""
    s, config = result.signals, result.scenario.reshaping
    t, gap = s["t"], s["gap"][:, 0]
    settled = np.zeros(len(t), dtype=bool)
    starts = latch_times(s["latch_time"])
    ends = np.append(starts[1:], np.inf)[: len(starts)]
    for start, end in zip(starts, ends, strict=True):
        after = t > start + config.settling_time + 1e-9  # the exact network is at 2 % at T
        settled |= after & (t < min(end, start + config.window))
    return float(np.max(gap[settled])) if np.any(settled) else 0.0


class ResultsWriter(StagedFolder):
    """A results folder (``StagedFolder``, kind "results"): the staging folder is created up
    front (so a refused or unwritable destination fails before any simulation), filled by
    ``write`` and the figures, and moved into place on ``commit``. ``overwrite`` allows
    replacing an earlier results folder of ours; nothing else is ever replaced."""

    def __init__(self, out_dir: str | Path, overwrite: bool = False, option: str = "--out"):
        super().__init__(out_dir, "results", overwrite, option)

    def write(self, result: RunResult, summary: dict) -> None:
        staging = self.staging
        signals = dict(result.signals)
        signals.update(derived_signals(result))
        np.savez_compressed(staging / "signals.npz", **signals)
        (staging / "scenario.yaml").write_text(yaml_dump_typed(result.scenario))
        with open(staging / "summary.json", "w") as f:
            json.dump(summary, f, indent=2, allow_nan=False)

    def write_extras(self, result: RunResult, figures: bool = True, replay: bool = False
                     ) -> None:
        """The figures (titled with the scenario), the diagram and, with ``replay``, the 3D
        replay, into the staging folder (after ``write``)."""
        signals = dict(result.signals)
        signals.update(derived_signals(result))
        scenario = result.scenario
        if figures:
            plot_run(signals, scenario.controller.k_d, self.staging / "figures",
                     title=f"{Path(scenario.source).stem}: {scenario.description}")
            render_diagram(result.exo.diagram, self.staging / "diagram.svg")
        if replay:
            write_replay(replay_html(scenario, signals), self.staging / "replay.html")

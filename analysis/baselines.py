"""Baselines: the BLF adaptive NN controller against the controllers people already use.

    python analysis/baselines.py --out DIR [--duration T] [--scenarios a,b] [--controllers k,..]

Runs every inner-loop controller (``controller.kind``: blf_nn, pd_gravity, computed_torque,
blf_fixed; see ``drake_exo/baseline_controllers.py``) with trajectory reshaping on and off
(``reshaping.enabled``; off = impedance model only) on the shipped scenarios and two stress
variants of ``subject1``: ``subject1_heavy`` (a subject 30 % heavier than the controllers'
nominal model, ``subject.mass_scale = 1.3``) and ``subject1_double_disturbance`` (f_dis
twice the shipped amplitude and bias).

A run that breaks the barrier ‖z1‖ < k_d is a result, not an error: the BLF laws (blf_nn,
blf_fixed), undefined beyond it, stop there; the PD laws (pd_gravity, computed_torque) run
on, so their max ‖z1‖/k_d says by how much. Metrics are over the simulated part.

Writes DIR/baselines.json (every run), DIR/baselines.md (one table per scenario) and
DIR/figures/<metric>.png (one bar plot per metric: a panel per scenario, a bar per
controller and reshaping setting; hatched where the barrier broke).
"""

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from drake_exo.blocks.controller_config import CONTROLLER_KINDS
from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError
from drake_exo.laws.kinematics import WorkspaceError
from drake_exo.results.folder import StagedFolder
from drake_exo.scenario import SCENARIOS_DIR, load_scenario, option_override
from drake_exo.simulation import simulate

#: Stress variants of subject1: name -> (description, how the scenario is changed).
VARIANTS = {
    "subject1_heavy": "subject 1, 30 % heavier than the controllers' nominal model "
                      "(subject.mass_scale = 1.3)",
    "subject1_double_disturbance": "subject 1, twice the disturbance f_dis (amplitude and bias)",
}
#: Laws defined beyond the barrier run on after breaking it; the others stop there.
RUNS_ON_PAST_BARRIER = ("pd_gravity", "computed_torque")
JOINTS = ("shoulder", "elbow")
#: Plotted metrics: key in a row -> (axis label, joint index or None).
METRICS = {
    "rms_error_shoulder": ("RMS z1, shoulder [rad]", ("rms_error", 0)),
    "rms_error_elbow": ("RMS z1, elbow [rad]", ("rms_error", 1)),
    "max_error_shoulder": ("max |z1|, shoulder [rad]", ("max_error", 0)),
    "max_error_elbow": ("max |z1|, elbow [rad]", ("max_error", 1)),
    "barrier_margin": ("max ‖z1‖ / k_d", ("barrier_margin", None)),
    "rms_torque_shoulder": ("RMS τ, shoulder [N m]", ("rms_torque", 0)),
    "rms_torque_elbow": ("RMS τ, elbow [N m]", ("rms_torque", 1)),
    "human_effort": ("human effort ∫‖F_h‖² dt [N² s]", ("human_effort", None)),
    "wall_time": ("wall time [s]", ("wall_time", None)),
}


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.yaml"))


def make_scenario(name: str, kind: str, reshaping: bool, duration: float | None):
    """The scenario ``name`` (shipped or a VARIANT) with the controller and reshaping set."""
    base = "subject1" if name in VARIANTS else name
    overrides = [f"controller.kind={kind}", f"reshaping.enabled={str(reshaping).lower()}"]
    if name == "subject1_heavy":
        overrides.append("subject.mass_scale=1.3")
    if duration is not None:
        overrides.append(option_override("duration", duration, f"--duration {duration:g}"))
    if name == "subject1_double_disturbance":
        d = load_scenario(base).disturbance
        overrides += [f"disturbance.amplitude={[2.0 * a for a in d.amplitude]}",
                      f"disturbance.bias={[2.0 * b for b in d.bias]}"]
    return load_scenario(base, overrides)


def metrics(result) -> dict:
    """The table's numbers for one run (over its simulated part)."""
    s, stats = result.signals, result.stats
    z1 = s["state"][:, :2] - s["q_r"]
    k_d = result.scenario.controller.k_d
    broke = stats.get("barrier_break")
    return dict(
        status="broke" if broke else "ok",
        broke_at=broke["time"] if broke else None,
        sim_time=float(stats["sim_time_s"]),
        rms_error=np.sqrt(np.mean(z1**2, axis=0)).tolist(),
        max_error=np.max(np.abs(z1), axis=0).tolist(),
        barrier_margin=float(result.max_z1_norm / k_d),
        rms_torque=np.sqrt(np.mean(s["tau"] ** 2, axis=0)).tolist(),
        human_effort=float(np.trapezoid(np.sum(s["F_h"] ** 2, axis=1), s["t"])),
        wall_time=float(stats["wall_time_s"]),
        steps=int(stats["steps"]),
    )


def run_one(name: str, kind: str, reshaping: bool, duration: float | None) -> dict:
    row = dict(scenario=name, controller=kind, reshaping=reshaping)
    scenario = make_scenario(name, kind, reshaping, duration)
    mode = "continue" if kind in RUNS_ON_PAST_BARRIER else "stop"
    try:
        row.update(metrics(simulate(scenario, on_barrier=mode)))
    except (RuntimeError, WorkspaceError) as e:  # not a barrier break: reported as such
        row.update(status="failed", message=str(e).splitlines()[0][:300])
    row["duration"] = scenario.duration
    return row


def _cell(row: dict, key: str, joint: int | None = None, fmt: str = ".4f") -> str:
    if row["status"] == "failed":
        return "—"
    value = row[key] if joint is None else row[key][joint]
    return format(value, fmt)


def to_markdown(rows: list[dict], duration_note: str) -> str:
    lines = ["# Baselines", "", duration_note, "",
             "z1 = q − q_r* (the inner loop's tracking error); barrier margin max ‖z1‖/k_d "
             "(k_d = 0.3 rad; ≥ 1: broken); τ applied (after saturation); human effort "
             "∫‖F_h‖² dt of the true force.", ""]
    for name in dict.fromkeys(r["scenario"] for r in rows):
        lines += [f"## {name}", "", VARIANTS.get(name, f"models/scenarios/{name}.yaml"), "",
                  "| controller | reshaping | RMS z1 [rad] sh / el | max abs z1 [rad] sh / el | "
                  "max ‖z1‖/k_d | broke k_d | RMS τ [N m] sh / el | ∫‖F_h‖² [N² s] | wall [s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in rows if r["scenario"] == name):
            if r["status"] == "failed":
                lines.append(f"| {r['controller']} | {'on' if r['reshaping'] else 'off'} | "
                             f"failed: {r['message']} | | | | | | |")
                continue
            broke = (f"yes, at {r['broke_at']:.2f} s"
                     + ("" if r["controller"] in RUNS_ON_PAST_BARRIER else " (stopped)")
                     if r["status"] == "broke" else "no")
            lines.append(
                f"| {r['controller']} | {'on' if r['reshaping'] else 'off'} | "
                f"{_cell(r, 'rms_error', 0)} / {_cell(r, 'rms_error', 1)} | "
                f"{_cell(r, 'max_error', 0)} / {_cell(r, 'max_error', 1)} | "
                f"{_cell(r, 'barrier_margin', fmt='.3f')} | {broke} | "
                f"{_cell(r, 'rms_torque', 0, '.2f')} / {_cell(r, 'rms_torque', 1, '.2f')} | "
                f"{_cell(r, 'human_effort', fmt='.1f')} | {_cell(r, 'wall_time', fmt='.1f')} |")
        lines.append("")
    return "\n".join(lines)


def plot(rows: list[dict], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    kinds = list(dict.fromkeys(r["controller"] for r in rows))
    paths = []
    for metric, (label, (key, joint)) in METRICS.items():
        fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names) + 1, 3.4),
                                 squeeze=False, sharey=True)
        for ax, name in zip(axes[0], names, strict=True):
            for j, reshaping in enumerate((True, False)):
                for i, kind in enumerate(kinds):
                    r = next((r for r in rows if r["scenario"] == name and r["controller"] ==
                              kind and r["reshaping"] == reshaping), None)
                    if r is None or r["status"] == "failed":
                        continue
                    value = r[key] if joint is None else r[key][joint]
                    ax.bar(i + (j - 0.5) * 0.38, value, 0.38, color=f"C{j}",
                           hatch="//" if r["status"] == "broke" else None,
                           edgecolor="k" if r["status"] == "broke" else None,
                           label=("reshaping on" if reshaping else "reshaping off")
                           if i == 0 else None)
            if metric == "barrier_margin":
                ax.axhline(1.0, color="r", ls="--", lw=1)
            ax.set_xticks(range(len(kinds)), kinds, rotation=30, ha="right", fontsize=8)
            ax.set_title(name, fontsize=9)
        axes[0][0].set_ylabel(label)
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"{label} (hatched: barrier broken)", fontsize=9)
        fig.tight_layout()
        paths.append(out / f"{metric}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths


def _write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _names(text: str | None, allowed: list[str], what: str) -> list[str]:
    if text is None:
        return allowed
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise ConfigError(COMMAND_LINE, f"--{what}", f"unknown {unknown or text!r}; known: "
                          f"{', '.join(allowed)}")
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder (a new one, or an "
                        "earlier one of ours with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per run [s] (default: each scenario's)")
    parser.add_argument("--scenarios", default=None,
                        help="comma-separated subset of the shipped scenarios and "
                             f"{', '.join(VARIANTS)} (default: all)")
    parser.add_argument("--controllers", default=None,
                        help=f"comma-separated subset of {', '.join(CONTROLLER_KINDS)}")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "baselines")


def _run(args) -> int:
    names = _names(args.scenarios, shipped_scenarios() + list(VARIANTS), "scenarios")
    kinds = _names(args.controllers, list(CONTROLLER_KINDS), "controllers")
    for name in names:  # bad scenarios (and --duration) fail before any simulation
        make_scenario(name, kinds[0], True, args.duration)
    with StagedFolder(args.out, "baselines", args.overwrite) as folder:
        _run_all(names, kinds, args.duration, folder.path)
    print(f"baselines written to {folder.out}", file=sys.stderr)
    return 0


def _run_all(names: list[str], kinds: list[str], duration: float | None, out: Path) -> None:
    """Every controller with reshaping on and off on every scenario; tables and plots in
    ``out``."""
    rows = []
    for name in names:
        for kind in kinds:
            for reshaping in (True, False):
                row = run_one(name, kind, reshaping, duration)
                rows.append(row)
                print(f"{name:28s} {kind:16s} reshaping {'on ' if reshaping else 'off'} "
                      f"{row['status']:6s} " + (
                          f"max‖z1‖/k_d {row['barrier_margin']:.3f}, wall "
                          f"{row['wall_time']:.1f} s" if row["status"] != "failed"
                          else row["message"]), file=sys.stderr, flush=True)
    note = ("Horizon: " + (f"{duration:g} s per run (--duration)." if duration
                           else "each scenario's own duration."))
    plot(rows, out / "figures")
    _write_text(out / "baselines.json", json.dumps(
        dict(note=note, variants=VARIANTS, rows=rows), indent=1, allow_nan=False))
    _write_text(out / "baselines.md", to_markdown(rows, note))


if __name__ == "__main__":
    raise SystemExit(main())

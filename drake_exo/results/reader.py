"""Reads a results folder written by ``drake-exo simulate`` (``results.writer``), checked.

``load_results`` is what ``verify`` and ``replay`` read: the scenario as run (without the
controller's range checks, so that invalid gains are reported as failed claims, not as bad
input), the signals (every array ``verify`` needs, one row per sample) and the summary.
"""

import copy
import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from drake_exo.blocks.controller_config import CONTROLLER_KINDS, DIAGNOSTICS, ControllerConfig
from drake_exo.config_io import (
    ConfigError,
    check_finite,
    check_input_file,
    load_typed,
    read_text,
)
from drake_exo.laws.controller_parameters import controller_layout
from drake_exo.results.folder import MARKER, read_marker
from drake_exo.scenario import Scenario

__all__ = ["SUMMARY_KEYS", "latch_times", "load_results"]

#: The keys of ``summary.json``.
SUMMARY_KEYS = ("scenario", "sim_time_s", "wall_time_s", "real_time_factor", "integrator",
                "max_z1_norm", "k_d", "rms_error_rad", "max_abs_torque", "human_effort",
                "pdnn_max_gap", "pdnn_integration", "versions")


def latch_times(latch_time: np.ndarray) -> np.ndarray:
    """Times t_i [s] at which a window was latched, from the logged ``latch_time`` signal
    (t_i of the last latched window, −1 before the first)."""
    values = np.asarray(latch_time).ravel()
    return np.unique(values[values >= 0.0])


#: Signals ``verify`` and ``replay`` read, with their number of columns (samples × columns;
#: None: any, "diagnostics": one per ``DIAGNOSTICS`` entry). Each is required.
_SIGNAL_COLUMNS = {"state": 4, "q_r": 2, "qdot_r": 2, "tau": 2, "tau_command": 2, "tau_e": 2,
                   "f_dis": 2, "F_h": 2, "F_measured": 2, "x_d": 2, "x_d_star": 2, "q_d": 2,
                   "q_d_star": 2, "joint_reference": 6, "gap": 1, "residual": 1,
                   "latch_time": 1, "diagnostics": "diagnostics", "adaptive_state": None}
#: Signals some runs do not log (older results folders, faulty encoders only), with their
#: columns ("adaptive_state": as many as ``adaptive_state``).
_OPTIONAL_COLUMNS = {"measured_state": 4, "adaptive_state_derivative": "adaptive_state",
                     "state_adaptive": 4, "joint_reference_adaptive": 6, "tau_e_adaptive": 2,
                     "tau_adaptive": 2, "tau_command_adaptive": 2, "f_dis_adaptive": 2,
                     "F_h_adaptive": 2, "diagnostics_adaptive": "diagnostics",
                     "measured_state_adaptive": 4, "desired": 6, "reference": 6,
                     "latched_force": 2, "F_h_sensor": 2, "F_measured_sensor": 2,
                     "desired_sensor": 6, "reference_sensor": 6,
                     # controller.update: sampled (blocks.sampled_controller.SAMPLE_FIELDS)
                     "controller_sample": 18, "sample_adaptive_state": "adaptive_state"}
#: The sample-time arrays every results folder has: ``t`` (every signal without a grid of
#: its own) and ``t_adaptive`` (the adaptive state's samples, every ``weights_log_period``,
#: a subset of ``t``). Any other ``t_NAME`` (``t_sensor``) is the grid of the signals
#: ``*_NAME``.
_TIMES = ("t", "t_adaptive")
#: The signals on ``t_adaptive`` (``simulation.ADAPTIVE_PORTS``).
_ADAPTIVE = ("adaptive_state", "adaptive_state_derivative", "controller_sample",
             "sample_adaptive_state")


def _grid(name: str, grids) -> str:
    """The sample times of signal ``name``: ``t_NAME`` for a signal ``*_NAME`` (and the
    adaptive state and its rate), else ``t``."""
    if name in _ADAPTIVE:
        return "t_adaptive"
    for grid in grids:
        if grid != "t" and name.endswith(grid[1:]):
            return grid
    return "t"


def _check_times(source: str, name: str, t: np.ndarray, least: int = 2) -> None:
    if t.ndim != 1 or len(t) < least:
        raise ConfigError(source, name, f"needs at least {least} sample times in one row, "
                          f"got shape {t.shape}")
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0))
    if len(bad):
        i = int(bad[0]) + 1
        raise ConfigError(source, name, f"sample times must increase strictly: sample {i} "
                          f"(t = {float(t[i]):.9g} s) follows t = {float(t[i - 1]):.9g} s")


def _check_values(source: str, name: str, a: np.ndarray, t: np.ndarray) -> None:
    """Real numbers (not complex, bool or text), every one finite."""
    if a.dtype.kind not in "fiu":
        raise ConfigError(source, name, f"expected real numbers, got {a.dtype} values")
    finite = np.isfinite(a)
    if not np.all(finite):
        i = int(np.argwhere(~finite)[0][0])
        when = f" (t = {t[i]:.6g} s)" if a.ndim >= 1 and i < len(t) else ""
        value = float(a.flat[np.argmin(finite)])
        raise ConfigError(source, name, f"holds a non-finite value ({value}) at sample {i}"
                          f"{when}: not what drake-exo simulate writes")


def _load_signals(path: Path) -> dict[str, np.ndarray]:
    """signals.npz, checked: a regular file that numpy reads; every signal ``verify`` and
    ``replay`` need; every array real and finite, one row per sample of its time grid, with
    its number of columns; sample times strictly increasing, the adaptive ones on ``t``."""
    source = str(path)
    check_input_file(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            signals = {k: np.asarray(data[k]) for k in data.files}
    except Exception as e:  # truncated, empty, not a zip: numpy and zipfile raise many kinds
        raise ConfigError(source, "<file>", f"not a readable signals file "
                          f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
                          ) from None
    for name in _TIMES:
        if name not in signals:
            raise ConfigError(source, name, "missing: the file is incomplete")
    grids = sorted(k for k in signals if k == "t" or k.startswith("t_"))
    for name in grids:
        _check_values(source, name, signals[name], signals[name])
        _check_times(source, name, signals[name], 2 if name in _TIMES else 1)
    t, t_adaptive = signals["t"], signals["t_adaptive"]
    on_grid = np.clip(np.searchsorted(t, t_adaptive - 1e-9), 0, len(t) - 1)
    off = np.flatnonzero(~(np.abs(t[on_grid] - t_adaptive) < 1e-9))
    if len(off):
        raise ConfigError(source, "t_adaptive", f"sample {int(off[0])} (t = "
                          f"{float(t_adaptive[off[0]]):.9g} s) is not one of the sample times "
                          "'t'")
    for name in _SIGNAL_COLUMNS:
        if name not in signals:
            raise ConfigError(source, name, "missing: the file is incomplete")
    widths = {"diagnostics": len(DIAGNOSTICS)}
    for name, a in signals.items():
        if name in grids:
            continue
        grid = _grid(name, grids)
        times = signals[grid]
        if a.ndim not in (1, 2) or a.shape[0] != len(times):
            raise ConfigError(source, name, f"expected one row per sample of "
                              f"'{grid}' ({len(times)} samples), got shape {a.shape}")
        _check_values(source, name, a, times)
    widths["adaptive_state"] = signals["adaptive_state"].shape[-1]
    for name, width in (*_SIGNAL_COLUMNS.items(), *_OPTIONAL_COLUMNS.items()):
        if name not in signals:
            continue
        a = signals[name]
        width = widths.get(width, width) if isinstance(width, str) else width
        if a.ndim != 2 or (width is not None and a.shape[1] != width):
            raise ConfigError(source, name, f"expected {len(signals[_grid(name, grids)])} "
                              "samples × "
                              f"{width if width is not None else 'N'} columns, got shape "
                              f"{a.shape}")
    return signals


def _load_summary(path: Path) -> dict:
    source = str(path)
    try:
        text = read_text(path)
        summary = json.loads(text)
    except ValueError as e:
        raise ConfigError(source, "<file>", f"not valid JSON: {e}") from None
    if not isinstance(summary, dict):
        raise ConfigError(source, "<file>", "expected a JSON object")
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:
        raise ConfigError(source, missing[0], "missing: the summary is incomplete")
    return summary


def load_results(results: Path, with_summary: bool = False):
    """The scenario as run (``scenario.yaml``, loaded *without* Scenario.validate so that
    invalid gains are reported as failed claims) and the signals of ``signals.npz``; with
    ``with_summary`` also ``summary.json``. The folder must carry the marker of a results
    folder written by ``drake-exo simulate``.

    Raises:
        ConfigError: naming the file and field: no marker, a missing, unreadable or
            incomplete file.
    """
    results = Path(results)
    if not results.is_dir():
        raise ConfigError(str(results), "<folder>", "is not a folder" if os.path.lexists(
            results) else "no such folder")
    marker = read_marker(results)
    if marker is None or marker.get("kind") != "results":
        raise ConfigError(str(results / MARKER), "<file>",
                          "missing or not a results marker: not a results folder written by "
                          "'drake-exo simulate'")
    for name in ("scenario.yaml", "signals.npz", "summary.json"):
        if not os.path.lexists(results / name):
            raise ConfigError(str(results / name), "<file>",
                              "no such file: the results folder is incomplete")
        check_input_file(results / name)
    scenario = load_typed(Scenario, filename=results / "scenario.yaml")
    scenario.source = str(results / "scenario.yaml")
    _check_scenario_numbers(scenario)
    signals = _load_signals(results / "signals.npz")
    _check_state_width(scenario, signals, str(results / "signals.npz"))
    summary = _load_summary(results / "summary.json")
    return (scenario, signals, summary) if with_summary else (scenario, signals)


#: The controller's gains whose ranges ``verify`` reports as claims (Theorem 4, (43)): in a
#: results folder they need only be finite numbers of the right size.
_CLAIMED_GAINS = ("k_d", "K1", "K2", "Kr", "K_d", "Gamma_D", "Gamma_C", "Gamma_G", "Gamma_d",
                  "theta_D", "theta_C", "theta_G", "theta_d")


def _check_state_width(scenario: Scenario, signals: dict, source: str) -> None:
    """The logged adaptive state has the width the scenario's controller gives it: the
    layout of ``laws.controller_parameters`` (blf_nn, blf_fixed), none for the PD laws. A
    user's controller (a ``"module:Class"`` kind) gives its state any width (README,
    "Extending"): the file alone says it, and the class is not imported to read a folder."""
    config = scenario.controller
    if config.kind not in CONTROLLER_KINDS:
        return
    if config.kind in ("blf_nn", "blf_fixed"):
        geometry = scenario.subject.validate(scenario.source)
        width = controller_layout(config, geometry).num_states
    else:
        width = 0
    got = signals["adaptive_state"].shape[1]
    if got != width:
        raise ConfigError(source, "adaptive_state", f"has {got} columns; the controller of "
                          f"{scenario.source} ({config.kind}) has {width} states: the file "
                          "and the scenario are not of the same run")


def _check_scenario_numbers(scenario: Scenario) -> None:
    """Every section must pass the scenario's own validation but for the controller's gains,
    which must be numbers of the right size (their *ranges* are claims, not errors). A
    relative ``csv_file`` resolved against the original scenario's folder, and ‖z1(0)‖
    against k_d (a claim), are not checked here."""
    probe = copy.copy(scenario)
    defaults = ControllerConfig()
    probe.controller = dataclasses.replace(scenario.controller, **{
        name: getattr(defaults, name) for name in _CLAIMED_GAINS})
    try:
        probe.validate()
    except ConfigError as e:
        if e.field not in ("initial_joint_error", "human_force.csv_file"):
            raise
    c = scenario.controller
    check_finite(scenario.source, "controller.k_d", c.k_d)
    for name in ("K1", "K2", "Kr", "K_d", "Gamma_D", "Gamma_C", "Gamma_G", "Gamma_d",
                 "theta_D", "theta_C", "theta_G", "theta_d"):
        value = getattr(c, name)
        if len(value) != 2:
            raise ConfigError(scenario.source, f"controller.{name}",
                              f"needs 2 entries, got {value!r}")
        check_finite(scenario.source, f"controller.{name}", value)
    check_finite(scenario.source, "duration", scenario.duration)

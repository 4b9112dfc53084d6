"""Monte-Carlo campaign: seeded runs of one scenario, each simulated and verified.

Each run draws, from one ``numpy`` generator seeded by ``CampaignSpec.seed``:

- the subject's mass: ``subject.mass_scale`` ~ U[1 − m, 1 + m] (the controller keeps its
  nominal prior, so this is model error it must absorb);
- the disturbance f_dis of (1): amplitude per joint ~ U[0, A_j] [N·m], phase per joint
  ~ U[0, 2π) [rad] (the scenario's frequency and bias are kept);
- ``pulse_count`` force pulses: onset ~ U[onset range] [s], amplitude ‖F‖ ~ U[force range]
  [N] in a uniformly drawn task-space direction (they replace the scenario's pulses, which a
  short horizon would not reach);
- the initial joint error z1(0) (``initial_joint_error``): uniform direction, norm
  ~ U[0, e·k_d] [rad], inside the barrier as Theorem 5 requires;
- then every entry of ``uniform`` (the draw spec): ``FIELD`` ~ U[low, high], in the order
  given — any scalar scenario field, e.g. the fault levels
  ``human_force.sensor.faults.spike_rate`` or ``actuators.torque_lag``; ``FIELD[n]`` draws
  a list of n independent values (``human_force.sensor.faults.bias_drift[2]``).

A run is described by ``FIELD=VALUE`` overrides of the scenario file (the same syntax as
``drake-exo simulate --set``), so workers rebuild their own diagram (pydrake objects do not
pickle) and every run can be repeated from the campaign table. A run is identified by
``run_key``: a hash of its overrides, duration and scenario text, which is what ``--resume``
matches. ``campaign.runner.run_campaign`` executes the runs on Dask, each through
``campaign.worker.run_one``.
"""

import dataclasses
import hashlib
import json
import math
import types
import typing
from pathlib import Path

import numpy as np

from drake_exo.config_io import (
    COMMAND_LINE,
    ConfigError,
    check_finite,
    check_nonnegative,
    check_positive,
    fields_of,
)
from drake_exo.scenario import (
    MAX_DURATION,
    Override,
    Scenario,
    load_scenario,
    option_override,
    scenario_path,
)

__all__ = ["MAX_DRAWN_ENTRIES", "CampaignSpec", "check_draw", "draw_option", "draw_values",
           "make_tasks", "run_key", "sample_overrides"]

#: Most values ``FIELD[n]`` of the draw spec draws per run.
MAX_DRAWN_ENTRIES = 16


@dataclasses.dataclass
class CampaignSpec:
    """What to vary and how much; ranges are [low, high]."""

    scenario: str = "subject1"
    runs: int = 50
    #: Simulated time per run [s].
    duration: float = 3.0
    seed: int = 0
    mass_scale_spread: float = 0.2
    #: Largest disturbance amplitude [N·m]: one value for both joints, or one per joint.
    disturbance_amplitude: float | tuple[float, float] = 1.0
    #: Number of random pushes per run.
    pulse_count: int = 1
    pulse_onset: tuple[float, float] = (0.3, 1.0)
    pulse_force: tuple[float, float] = (5.0, 12.0)
    pulse_duration: float = 0.8
    pulse_rise_time: float = 0.3
    #: Largest ‖z1(0)‖ as a fraction of k_d.
    initial_error_fraction: float = 0.3
    #: The draw spec: (FIELD, low, high) triples, FIELD ~ U[low, high] per run.
    uniform: tuple[tuple[str, float, float], ...] = ()
    #: Overrides applied to every run; by default windows that the short horizon cuts are
    #: still latched (so Theorem 3 is checked on them).
    extra_overrides: tuple[str, ...] = ("reshaping.past_end_policy=run_past",)
    #: Wall-time budget of one run's simulation [s]: a run past it is stopped and recorded
    #: with status "timeout" (and its overrides), and the worker moves on. None: the larger
    #: of 300 s and 60 s per simulated second (``run_budget``).
    time_budget: float | None = None

    def run_budget(self) -> float:
        """The per-run wall-time budget [s] (``time_budget``)."""
        if self.time_budget is not None:
            return float(self.time_budget)
        return max(300.0, 60.0 * float(self.duration))

    def validate(self, source: str = "campaign") -> None:
        """Raises ConfigError naming the field of a value no campaign can mean (the draw
        spec: ``check_draw``, naming ``--draw``)."""
        for name, top in (("runs", 100_000), ("pulse_count", 100)):
            value = getattr(self, name)
            if isinstance(value, bool) or not 1 <= value <= top:
                raise ConfigError(source, name, f"needs an integer in [1, {top}], got "
                                  f"{value!r}")
        check_positive(source, "duration", self.duration, maximum=MAX_DURATION, unit=" s")
        if self.time_budget is not None:
            check_positive(source, "time_budget", self.time_budget, unit=" s")
        check_nonnegative(source, "seed", self.seed)
        amplitude = self.disturbance_amplitude
        check_nonnegative(source, "disturbance_amplitude",
                          list(amplitude) if isinstance(amplitude, tuple) else amplitude)
        for name in ("mass_scale_spread", "pulse_duration", "pulse_rise_time",
                     "initial_error_fraction"):
            check_nonnegative(source, name, getattr(self, name))
        for name, why in (("mass_scale_spread", "a mass scale must stay > 0"),
                          ("initial_error_fraction", "inside the barrier, Theorem 5")):
            if not getattr(self, name) < 1.0:
                raise ConfigError(source, name, f"must be < 1 ({why}), got "
                                  f"{getattr(self, name)}")
        for name in ("pulse_onset", "pulse_force"):
            value = getattr(self, name)
            check_finite(source, name, list(value))
            if len(value) != 2 or not 0 <= value[0] <= value[1]:
                raise ConfigError(source, name, f"needs [low, high] with 0 <= low <= high, "
                                  f"got {list(value)}")
        for field, low, high in self.uniform:
            check_draw(field, low, high)


def draw_option(field: str, low: float, high: float) -> str:
    """The ``--draw`` option that stands for one entry of the draw spec."""
    return f"--draw {field}={low:g},{high:g}"


def _unwrap(kind):
    """``float | None`` -> float; other types as they are."""
    options = [a for a in typing.get_args(kind) if a is not type(None)]
    if typing.get_origin(kind) in (typing.Union, types.UnionType) and len(options) == 1:
        return options[0]
    return kind


def _field_type(path: str):
    """The type of the dotted scenario field ``path``, or None if there is no such field."""
    kind = Scenario
    for part in path.split("."):
        fields = fields_of(kind)
        if fields is None or part not in fields:
            return None
        kind = _unwrap(fields[part])
    return kind


def check_draw(field: str, low: float, high: float) -> None:
    """One entry of the draw spec: ``FIELD`` a real-valued scalar field of the scenario (or
    ``FIELD[n]`` a list of reals, n in [1, MAX_DRAWN_ENTRIES]) and LOW <= HIGH, both
    finite. Raises ConfigError naming the ``--draw`` option (``draw_option``)."""
    option = draw_option(field, low, high)
    for name, value in (("LOW", low), ("HIGH", high)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                value):
            raise ConfigError(COMMAND_LINE, option, f"{name} must be a finite number, got "
                              f"{value!r}")
    if not low <= high:
        raise ConfigError(COMMAND_LINE, option, f"needs LOW <= HIGH, got {low:g} > {high:g}")
    name, bracket, count = field.partition("[")
    if bracket:
        if not (count.endswith("]") and count[:-1].isdigit()
                and 1 <= int(count[:-1]) <= MAX_DRAWN_ENTRIES):
            raise ConfigError(COMMAND_LINE, option, f"FIELD[n] needs n in [1, "
                              f"{MAX_DRAWN_ENTRIES}], got {field!r}")
    kind = _field_type(name)
    if kind is None:
        raise ConfigError(COMMAND_LINE, option, f"'{name}' is not a field of the scenario")
    if bracket:
        if not (typing.get_origin(kind) in (list, tuple)
                and typing.get_args(kind)[:1] == (float,)):
            raise ConfigError(COMMAND_LINE, option, f"'{name}' is not a list of numbers; "
                              "draw a scalar field as FIELD=LOW,HIGH")
    elif kind is not float:
        what = ("a list: draw it as FIELD[n]=LOW,HIGH" if typing.get_origin(kind) in
                (list, tuple) else "an integer field (draws are real numbers)" if kind is int
                else "not a numeric scalar field")
        raise ConfigError(COMMAND_LINE, option, f"'{name}' is {what}")


def _pair(v) -> str:
    return f"[{v[0]:.6g}, {v[1]:.6g}]"


def sample_overrides(spec: CampaignSpec, k_d: float, rng: np.random.Generator) -> list[str]:
    """One run's overrides (see the module docstring for the distributions)."""
    m = rng.uniform(1.0 - spec.mass_scale_spread, 1.0 + spec.mass_scale_spread)
    amp = rng.uniform(0.0, 1.0, 2) * np.broadcast_to(spec.disturbance_amplitude, 2)
    phase = rng.uniform(0.0, 2.0 * np.pi, 2)
    pulses = []
    for _ in range(spec.pulse_count):
        onset = rng.uniform(*spec.pulse_onset)
        force = rng.uniform(*spec.pulse_force)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        pulses.append(f"{{onset: {onset:.6g}, duration: {spec.pulse_duration:.6g}, "
                      f"amplitude: {_pair(force * np.array([np.cos(angle), np.sin(angle)]))}, "
                      f"rise_time: {spec.pulse_rise_time:.6g}}}")
    e_dir = rng.uniform(0.0, 2.0 * np.pi)
    e_norm = rng.uniform(0.0, spec.initial_error_fraction * k_d)
    drawn = [_draw(field, low, high, rng) for field, low, high in spec.uniform]
    return [f"subject.mass_scale={m:.6g}", f"disturbance.amplitude={_pair(amp)}",
            f"disturbance.phase={_pair(phase)}", "human_force.kind=pulses",
            f"human_force.pulses=[{', '.join(pulses)}]",
            f"initial_joint_error={_pair(e_norm * np.array([np.cos(e_dir), np.sin(e_dir)]))}",
            *drawn, *spec.extra_overrides]


def _draw(field: str, low: float, high: float, rng: np.random.Generator) -> str:
    """``FIELD=v`` with v ~ U[low, high], or ``FIELD=[v1, ..]`` for ``FIELD[n]``."""
    name, bracket, count = field.partition("[")
    if not bracket:
        return f"{field}={rng.uniform(low, high):.6g}"
    values = rng.uniform(low, high, int(count.rstrip("]")))
    return f"{name}=[{', '.join(f'{v:.6g}' for v in values)}]"


def draw_values(record: dict, field: str) -> list[float] | None:
    """The values a run drew for ``field`` of the draw spec (parsed from its overrides)."""
    name = field.partition("[")[0]
    for override in record["overrides"]:
        key, _, value = override.partition("=")
        if key == name:
            return [float(v) for v in value.strip("[]").split(",")]
    return None


def run_key(scenario_text: str, duration: float, overrides: list[str]) -> str:
    """The run's identity for ``--resume``: a SHA-256 of the scenario file's text, the
    duration and the overrides (16 hex digits). Independent of the run's index."""
    blob = json.dumps(dict(scenario=scenario_text, duration=float(duration),
                           overrides=list(overrides)), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _blamed(spec: CampaignSpec, overrides: list[str]) -> list[Override]:
    """One run's overrides, each naming the option that gave it: ``--draw`` for the draw
    spec's fields, ``--set`` for the extra overrides, the campaign's own draws otherwise."""
    draws = {field.partition("[")[0]: draw_option(field, low, high)
             for field, low, high in spec.uniform}
    extras = set(spec.extra_overrides)
    out = []
    for text in overrides:
        field, _, value = text.partition("=")
        option = (f"--set {text}" if text in extras else draws.get(field)
                  or f"the campaign's draw {text}")
        out.append(Override(field, value, option))
    return out


def _extreme(spec: CampaignSpec, overrides: list[str], end: int) -> list[str]:
    """``overrides`` with every field of the draw spec at its LOW (``end`` 0) or HIGH (1)."""
    at = {}
    for field, *bounds in spec.uniform:
        name, _, count = field.partition("[")
        value = f"{bounds[end]:.6g}"
        at[name] = f"[{', '.join([value] * int(count.rstrip(']')))}]" if count else value
    extras = set(spec.extra_overrides)
    return [f"{name}={at[name]}" if (name := text.partition("=")[0]) in at
            and text not in extras else text for text in overrides]


def make_tasks(spec: CampaignSpec, out: Path | None) -> list[dict]:
    """The campaign's runs, in index order: index, key, scenario path and text, overrides,
    duration, results folder (None: the worker verifies in a temporary folder) and the
    per-run wall-time budget (not part of the key).

    The first run's overrides with every drawn field at its LOW and at its HIGH, then as drawn,
    are applied to the scenario once here, so a bad field or value fails before any run,
    naming the option (``--draw``, ``--set``, ``--duration``) that gave it."""
    path = scenario_path(spec.scenario).resolve()
    base = load_scenario(path)
    text = path.read_text(encoding="utf-8")  # as the workers compare it (load_scenario
    # has checked it is a UTF-8 text file of bounded size)
    rng = np.random.default_rng(spec.seed)
    tasks = []
    for i in range(spec.runs):
        overrides = sample_overrides(spec, base.controller.k_d, rng)
        key = run_key(text, spec.duration, overrides)
        tasks.append(dict(index=i, key=key, scenario=str(path), scenario_text=text,
                          duration=spec.duration, overrides=overrides,
                          out=None if out is None else str(Path(out) / f"run_{i:04d}"),
                          time_budget=spec.run_budget()))
    duration = option_override("duration", float(spec.duration),
                               f"--duration {spec.duration:g}")
    if tasks:  # a bad --draw or --set field fails here, once, not in every worker
        first = tasks[0]["overrides"]
        for overrides in (_extreme(spec, first, 0), _extreme(spec, first, 1), first):
            load_scenario(path, [*_blamed(spec, overrides), duration])
    return tasks

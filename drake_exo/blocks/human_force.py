"""Human force source block of Fig. 2: F_h at the handle [N], task axes (x, z).

Three sources, one output port ``F_h`` (2) each, the force the human applies *to* the handle
(positive along world +x, +z; the paper's F_x, F_y of Figs. 5(d)-7(d), its y being our z):

- ``ScriptedHumanForce``: a sum of smooth pulses (C², quintic-blended plateaus); time only.
- ``VirtualHuman``: an arm impedance pulling the handle toward an intended path
  x_int(t) = x_d*(t) + offset during chosen intervals, so the force answers the robot's motion.
- ``ReplayedHumanForce``: a recorded CSV (columns time, F_x, F_y), linearly interpolated.
- ``LiveHumanForce`` (``live_force.py``): a person at a browser (``drake-exo interact``).

``AddHumanForce`` adds the configured source and the force sensor (``force_sensor.py``) to a
builder: the true force goes to the plant, the measured one to the controller and reshaper.
"""

import csv
import dataclasses
import io
import math
from pathlib import Path

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
    System,
)
from pydrake.systems.primitives import ConstantVectorSource

from drake_exo.blocks.force_sensor import ForceSensor, ForceSensorConfig
from drake_exo.blocks.live_force import LiveForceConfig, LiveHumanForce
from drake_exo.config_io import (
    ConfigError,
    check_input_file,
    check_nonnegative,
    check_positive,
    read_text,
)
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.laws.kinematics import ArmKinematics
from drake_exo.laws.law_set import PAPER_LAWS, Laws
from drake_exo.resources import resolve_path

__all__ = ["CSV_COLUMNS", "KINDS", "AddHumanForce", "ForcePulse", "HumanForceBlock",
           "HumanForceConfig", "IntentInterval", "ReplayedHumanForce", "ScriptedHumanForce",
           "VirtualHuman", "VirtualHumanConfig", "load_force_record", "pulse_force",
           "resolve_csv", "smoothstep"]

#: Values of ``HumanForceConfig.kind``.
KINDS = ("none", "pulses", "virtual_human", "csv", "live")
#: Most pulses a scenario may script: every evaluation of F_h sums all of them in Python.
MAX_PULSES = 1000
#: Largest force recording read [bytes]: about 5 million samples at 20 bytes a line.
MAX_CSV_BYTES = 100 << 20


def smoothstep(u: float) -> float:
    """Quintic blend s(u) = 10u³ − 15u⁴ + 6u⁵ on [0, 1], clamped outside; C², ∫₀¹ s = 1/2."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 + u * (6.0 * u - 15.0))


def _window(t: float, start: float, end: float, ramp: float) -> float:
    """0 outside (start, end), 1 on [start + ramp, end − ramp], quintic blends between."""
    if t <= start or t >= end:
        return 0.0
    return smoothstep((t - start) / ramp) * smoothstep((end - t) / ramp)


def _check_pair(source: str, field: str, values) -> None:
    if len(values) != 2:
        raise ConfigError(source, field, f"needs 2 entries (x, z), got {values}")
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(source, field, f"must be finite, got {values}")


# --- scripted pulses -------------------------------------------------------------------------

@dataclasses.dataclass
class ForcePulse:
    """A smooth push: ``amplitude`` [N] per task axis (x, z), from ``onset`` for ``duration``.

    The force rises over ``rise_time`` with a quintic blend (C²), holds ``amplitude``, and
    falls over ``rise_time``; its impulse is amplitude · (duration − rise_time) [N s].
    """

    onset: float = 0.0
    duration: float = 1.0
    amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Length of each blend [s]; 0 means duration / 2 (a bell-shaped push, no plateau).
    rise_time: float = 0.0

    @property
    def ramp(self) -> float:
        """The blend length actually used [s]."""
        return self.rise_time if self.rise_time > 0.0 else 0.5 * self.duration

    def validate(self, source: str, field: str = "human_force.pulses[0]") -> None:
        check_nonnegative(source, f"{field}.onset", self.onset)
        check_positive(source, f"{field}.duration", self.duration)
        _check_pair(source, f"{field}.amplitude", self.amplitude)
        check_nonnegative(source, f"{field}.rise_time", self.rise_time)
        if self.rise_time > 0.5 * self.duration:
            raise ConfigError(source, f"{field}.rise_time",
                              f"must be <= duration / 2 = {0.5 * self.duration}, "
                              f"got {self.rise_time}")


def pulse_force(t: float, pulses: list[ForcePulse]) -> np.ndarray:
    """F_h(t) [N] of a sum of pulses (overlapping pulses add)."""
    fx = fz = 0.0
    for p in pulses:
        w = _window(t, p.onset, p.onset + p.duration, p.ramp)
        fx += w * p.amplitude[0]
        fz += w * p.amplitude[1]
    return np.array([fx, fz])


class ScriptedHumanForce(LeafSystem):
    """Output ``F_h`` (2) [N]: a sum of smooth pulses; depends on time only."""

    def __init__(self, pulses: list[ForcePulse]):
        super().__init__()
        # (start, end, ramp, ax, az) tuples: the callback runs tens of thousands of times.
        self._pulses = tuple((float(p.onset), float(p.onset + p.duration), float(p.ramp),
                              float(p.amplitude[0]), float(p.amplitude[1])) for p in pulses)
        self.DeclareVectorOutputPort("F_h", 2, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        t = context.get_time()
        fx = fz = 0.0
        for start, end, ramp, ax, az in self._pulses:
            if start < t < end:
                w = _window(t, start, end, ramp)
                fx += w * ax
                fz += w * az
        output.SetAtIndex(0, fx)
        output.SetAtIndex(1, fz)


# --- virtual human ---------------------------------------------------------------------------

@dataclasses.dataclass
class IntentInterval:
    """The human wants the handle at x_d*(t) + ``offset`` [m] on [``start``, ``end``] [s].

    The force is blended on over the first ``ramp_time`` and off over the last (quintic, C²).
    """

    start: float = 0.0
    end: float = 1.0
    offset: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    ramp_time: float = 0.3

    def validate(self, source: str, field: str) -> None:
        check_nonnegative(source, f"{field}.start", self.start)
        check_nonnegative(source, f"{field}.end", self.end)
        if not self.end > self.start:
            raise ConfigError(source, f"{field}.end",
                              f"must be > start = {self.start}, got {self.end}")
        _check_pair(source, f"{field}.offset", self.offset)
        check_positive(source, f"{field}.ramp_time", self.ramp_time)
        if self.ramp_time > 0.5 * (self.end - self.start):
            raise ConfigError(source, f"{field}.ramp_time",
                              f"must be <= (end − start) / 2 = {0.5 * (self.end - self.start)},"
                              f" got {self.ramp_time}")


@dataclasses.dataclass
class VirtualHumanConfig:
    """Scenario section ``human_force.virtual_human``: the arm impedance of the wearer.

    F_h = w(t) · sat(K_h (x_int − x) − D_h ẋ), x_int = x_d*(t) + offset, with w the blend of
    the active interval (0 outside every interval) and sat the clip of ‖·‖ to ``max_force``.
    Defaults: endpoint stiffness and damping of a relaxed human arm (a few hundred N/m and
    tens of N s/m, Mussa-Ivaldi et al. 1985; Tsuji et al. 1995), 20 N maximum push.
    """

    #: K_h per task axis (x, z) [N/m].
    stiffness: list[float] = dataclasses.field(default_factory=lambda: [300.0, 300.0])
    #: D_h per task axis (x, z) [N s/m]; acts on the handle velocity ẋ.
    damping: list[float] = dataclasses.field(default_factory=lambda: [20.0, 20.0])
    #: Largest ‖F_h‖ the human applies [N].
    max_force: float = 20.0
    #: Non-overlapping intervals, in time order.
    intervals: list[IntentInterval] = dataclasses.field(default_factory=list)

    def validate(self, source: str, prefix: str = "human_force.virtual_human") -> None:
        _check_pair(source, f"{prefix}.stiffness", self.stiffness)
        _check_pair(source, f"{prefix}.damping", self.damping)
        check_nonnegative(source, f"{prefix}.stiffness", self.stiffness)
        check_nonnegative(source, f"{prefix}.damping", self.damping)
        check_positive(source, f"{prefix}.max_force", self.max_force)
        previous_end = -math.inf
        for i, interval in enumerate(self.intervals):
            field = f"{prefix}.intervals[{i}]"
            interval.validate(source, field)
            if interval.start < previous_end:
                raise ConfigError(source, f"{field}.start",
                                  f"intervals must be in time order and not overlap: starts at "
                                  f"{interval.start} before the previous one ends at "
                                  f"{previous_end}")
            previous_end = interval.end


class VirtualHuman(LeafSystem):
    """Input ``state`` (4: plant [q; q̇]) -> output ``F_h`` (2) [N], see VirtualHumanConfig.

    The handle's position and velocity are x = Ω(q), ẋ = J(q) q̇ (``ArmKinematics``).
    ``F_h`` feeds through from ``state``; the plant's state output does not depend on its
    force inputs, so plant -> VirtualHuman -> plant is no algebraic loop.
    """

    def __init__(self, config: VirtualHumanConfig, desired: DesiredTrajectory,
                 kinematics: ArmKinematics):
        super().__init__()
        self._desired = desired
        self._kinematics = kinematics
        self._K = np.asarray(config.stiffness, dtype=float)
        self._D = np.asarray(config.damping, dtype=float)
        self._max = float(config.max_force)
        self._intervals = tuple((float(i.start), float(i.end), float(i.ramp_time),
                                 np.asarray(i.offset, dtype=float)) for i in config.intervals)
        self._state = self.DeclareVectorInputPort("state", 4)
        self.DeclareVectorOutputPort(
            "F_h", 2, self._calc,
            prerequisites_of_calc={self.time_ticket(), self._state.ticket()})

    def force(self, t: float, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """F_h [N] at time t [s], handle position x [m] and velocity ẋ [m/s]."""
        for start, end, ramp, offset in self._intervals:
            if start < t < end:
                w = _window(t, start, end, ramp)
                x_int = self._desired(t)[0] + offset
                f = self._K * (x_int - x) - self._D * xdot
                norm = math.hypot(f[0], f[1])
                if norm > self._max:
                    f *= self._max / norm
                return w * f
        return np.zeros(2)

    def _active(self, t: float) -> bool:
        return any(start < t < end for start, end, _, _ in self._intervals)

    def _calc(self, context, output: BasicVector) -> None:
        t = context.get_time()
        if not self._active(t):
            output.SetZero()
            return
        s = self._state.Eval(context)
        q, v = s[:2], s[2:]
        x = self._kinematics.forward(q)
        xdot = self._kinematics.jacobian(q) @ v
        output.SetFromVector(self.force(t, x, xdot))


# --- replay of a recording -------------------------------------------------------------------

#: Columns a force recording must have: time [s], F_x [N], F_y [N] (F_y is our task z).
CSV_COLUMNS = ("time", "F_x", "F_y")


def load_force_record(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Reads a CSV recording: (times (n,) [s], forces (n, 2) [N]).

    The header names the columns (others are ignored); blank lines are skipped.

    Raises:
        ConfigError: naming the file, the line and column, and the reason (no such file,
            empty, missing column, unparsable or non-finite number, time not increasing,
            fewer than 2 samples).
    """
    source = str(path)
    text = read_text(path, max_bytes=MAX_CSV_BYTES)  # UTF-8; a byte-order mark is dropped
    rows = [(n, row) for n, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1)
            if any(cell.strip() for cell in row)]
    if not rows:
        raise ConfigError(source, "<file>", "the file is empty (expected a header "
                          f"{','.join(CSV_COLUMNS)} and data rows)")
    header = [cell.strip() for cell in rows[0][1]]
    for name in CSV_COLUMNS:
        if name not in header:
            raise ConfigError(source, f"column '{name}'",
                              f"missing from the header (line {rows[0][0]}: {header})")
    columns = [header.index(name) for name in CSV_COLUMNS]
    data = rows[1:]
    if len(data) < 2:
        raise ConfigError(source, "<file>",
                          f"needs at least 2 data rows, got {len(data)}")
    values = np.empty((len(data), 3))
    for i, (line, row) in enumerate(data):
        for j, (name, c) in enumerate(zip(CSV_COLUMNS, columns, strict=True)):
            where = f"line {line}, column '{name}'"
            if c >= len(row):
                raise ConfigError(source, where, f"missing value (the row has {len(row)} cells)")
            try:
                value = float(row[c])
            except ValueError:
                raise ConfigError(source, where, f"not a number: {row[c]!r}") from None
            if not math.isfinite(value):
                raise ConfigError(source, where, f"must be finite, got {row[c].strip()}")
            values[i, j] = value
        if i > 0 and not values[i, 0] > values[i - 1, 0]:
            raise ConfigError(source, f"line {line}, column 'time'",
                              f"time must increase strictly: {values[i, 0]} after "
                              f"{values[i - 1, 0]}")
    return values[:, 0].copy(), values[:, 1:].copy()


class ReplayedHumanForce(LeafSystem):
    """Output ``F_h`` (2) [N]: a recording, linearly interpolated; depends on time only.

    Outside the recorded span the force is zero (``outside="zero"``, the default: a
    recording should start and end near zero) or holds the first/last sample
    (``outside="hold"``).
    """

    def __init__(self, csv_path: str | Path, outside: str = "zero"):
        super().__init__()
        if outside not in ("zero", "hold"):
            raise ConfigError(str(csv_path), "human_force.csv_outside",
                              f"must be 'zero' or 'hold', got {outside!r}")
        self._t, forces = load_force_record(csv_path)
        self._fx, self._fz = forces[:, 0].copy(), forces[:, 1].copy()
        if outside == "zero":
            self._edges = ((0.0, 0.0), (0.0, 0.0))
        else:
            self._edges = ((self._fx[0], self._fx[-1]), (self._fz[0], self._fz[-1]))
        self.DeclareVectorOutputPort("F_h", 2, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    @property
    def span(self) -> tuple[float, float]:
        """First and last recorded time [s]."""
        return float(self._t[0]), float(self._t[-1])

    def _calc(self, context, output: BasicVector) -> None:
        t = context.get_time()
        (lx, rx), (lz, rz) = self._edges
        output.SetAtIndex(0, np.interp(t, self._t, self._fx, left=lx, right=rx))
        output.SetAtIndex(1, np.interp(t, self._t, self._fz, left=lz, right=rz))


# --- configuration and the factory -----------------------------------------------------------

def resolve_csv(csv_file: str, scenario_file: str | Path | None) -> Path:
    """``package://drake_exo/...``, an absolute path, or a path relative to the folder of
    ``scenario_file`` (the current folder when there is no scenario file)."""
    path = resolve_path(csv_file)
    if not path.is_absolute() and not csv_file.startswith("package://"):
        scenario = Path(scenario_file) if scenario_file is not None else None
        base = scenario.parent if scenario is not None and scenario.is_file() else Path.cwd()
        path = base / path
    return path


@dataclasses.dataclass
class HumanForceConfig:
    """Scenario section ``human_force``.

    ``kind`` picks the source: "none" (F_h = 0), "pulses" (``pulses``), "virtual_human"
    (``virtual_human``), "csv" (``csv_file``: ``package://drake_exo/...``, absolute, or
    relative to the scenario file) or "live" (``live``: the user of ``drake-exo interact``).
    ``sensor`` models the force sensor in every case.
    """

    kind: str = "pulses"
    pulses: list[ForcePulse] = dataclasses.field(default_factory=list)
    virtual_human: VirtualHumanConfig = dataclasses.field(default_factory=VirtualHumanConfig)
    csv_file: str = ""
    #: Force outside the recorded span: "zero" or "hold" (first/last sample).
    csv_outside: str = "zero"
    live: LiveForceConfig = dataclasses.field(default_factory=LiveForceConfig)
    sensor: ForceSensorConfig = dataclasses.field(default_factory=ForceSensorConfig)

    def validate(self, source: str) -> None:
        if self.kind not in KINDS:
            raise ConfigError(source, "human_force.kind",
                              f"must be one of {', '.join(KINDS)}; got {self.kind!r}")
        if len(self.pulses) > MAX_PULSES:
            raise ConfigError(source, "human_force.pulses",
                              f"holds {len(self.pulses):,} pulses; at most {MAX_PULSES:,}")
        for i, pulse in enumerate(self.pulses):
            pulse.validate(source, f"human_force.pulses[{i}]")
        self.virtual_human.validate(source)
        self.live.validate(source)
        self.sensor.validate(source)
        if self.csv_outside not in ("zero", "hold"):
            raise ConfigError(source, "human_force.csv_outside",
                              f"must be 'zero' or 'hold', got {self.csv_outside!r}")
        if self.kind == "csv":
            if not self.csv_file:
                raise ConfigError(source, "human_force.csv_file",
                                  "kind is 'csv' but no csv_file is given")
            path = resolve_csv(self.csv_file, source)
            check_input_file(path, source, "human_force.csv_file", MAX_CSV_BYTES, "CSV file")
            load_force_record(path)


@dataclasses.dataclass
class HumanForceBlock:
    """What ``AddHumanForce`` returns.

    ``F_true`` (2) [N] acts on the plant; ``F_measured`` (2) [N] is what the controller and
    the reshaper see, held since the sensor's last sample; ``F_sample`` (2) [N] is the sample
    taken at the present instant (``blocks.force_sensor.ForceSensor``). ``state_input`` is
    None, or the virtual human's ``state`` input (4) to connect to the plant's state output.
    """

    F_true: OutputPort
    F_measured: OutputPort
    F_sample: OutputPort
    state_input: InputPort | None
    source: System
    sensor: System | None


def AddHumanForce(builder: DiagramBuilder, config: HumanForceConfig,
                  desired: DesiredTrajectory, kinematics: ArmKinematics, seed: int = 0,
                  scenario_file: str | Path | None = None,
                  laws: Laws = PAPER_LAWS) -> HumanForceBlock:
    """Adds the human force source ("human_force") of a validated ``config`` and its sensor
    ("force_sensor").

    Wiring left to the caller: ``F_true`` -> the plant's handle force, ``F_measured`` ->
    reshaper, impedance model and controller, and, when ``state_input`` is not None, the
    plant's state output -> ``state_input``. ``seed`` is the scenario's seed (sensor noise);
    a relative ``csv_file`` is read from the folder of ``scenario_file``.
    """
    if config.kind == "none":
        system = ConstantVectorSource(np.zeros(2))
    elif config.kind == "pulses":
        system = ScriptedHumanForce(config.pulses)
    elif config.kind == "virtual_human":
        system = VirtualHuman(config.virtual_human, desired, kinematics)
    elif config.kind == "live":
        system = LiveHumanForce(config.live)
    else:
        system = ReplayedHumanForce(resolve_csv(config.csv_file, scenario_file),
                                    config.csv_outside)
    builder.AddNamedSystem("human_force", system)
    F_true = system.get_output_port(0)
    state_input = system.GetInputPort("state") if config.kind == "virtual_human" else None
    sensor = None
    F_measured = F_sample = F_true
    if config.sensor.enabled:
        sensor = builder.AddNamedSystem("force_sensor",
                                        ForceSensor(config.sensor, seed, laws))
        builder.Connect(F_true, sensor.GetInputPort("F_true"))
        F_measured = sensor.GetOutputPort("F_measured")
        F_sample = sensor.GetOutputPort("F_sample")
    return HumanForceBlock(F_true=F_true, F_measured=F_measured, F_sample=F_sample,
                           state_input=state_input, source=system, sensor=sensor)

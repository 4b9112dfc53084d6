"""The scenario: one dataclass with a section per block of Fig. 2, read from YAML.

Each block owns its section's dataclass (in its own module); this module only composes
them, loads a file with Drake's ``yaml_load_typed`` (through ``config_io.load_typed``, which
names file, field and reason on error), applies overrides (``--set``, and the options that
stand for one, such as ``--duration``) and validates the result once: every section, then
the checks across sections. What is built from a loaded scenario can assume it is valid.
"""

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar, NamedTuple

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from drake_exo.blocks.actuators import ActuatorConfig
from drake_exo.blocks.controller_config import ControllerConfig
from drake_exo.blocks.disturbance import DisturbanceConfig
from drake_exo.blocks.encoders import EncoderConfig
from drake_exo.blocks.exoskeleton import SubjectConfig
from drake_exo.blocks.human_force import HumanForceConfig
from drake_exo.blocks.impedance_model import ImpedanceConfig
from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
from drake_exo.config_io import (
    COMMAND_LINE,
    ConfigError,
    check_finite,
    check_input_file,
    check_nonnegative,
    check_positive,
    load_typed,
    read_text,
)
from drake_exo.laws.desired_trajectory import DesiredTrajectory, DesiredTrajectoryConfig
from drake_exo.laws.kinematics import ArmKinematics, WorkspaceError
from drake_exo.resources import SCENARIOS_DIR

__all__ = ["DEFAULT_SCENARIO", "INTEGRATION_SCHEMES", "MAX_DESCRIPTION", "MAX_DURATION",
           "SCENARIOS_DIR", "Override", "Scenario", "blame_overrides", "load_scenario",
           "option_override", "scenario_path"]

DEFAULT_SCENARIO = SCENARIOS_DIR / "subject1.yaml"
#: Drake's integration schemes (``simulator.integration_scheme``, ``--integrator``).
INTEGRATION_SCHEMES = tuple(GetIntegrationSchemes())
#: Longest simulated time a scenario accepts [s] (a day; the default run is 20 s).
MAX_DURATION = 86400.0
#: Smallest ``simulator.max_step_size`` [s]: below it a run of MAX_DURATION would need more
#: than 10¹⁰ steps, i.e. it stalls.
MIN_MAX_STEP_SIZE = 1e-6
#: Longest ``description`` [characters]: a line that titles figures and reports; it is
#: copied into summary.json and scenario.yaml.
MAX_DESCRIPTION = 1000


def _default_simulator() -> SimulatorConfig:
    # runge_kutta3 at 1e-3: over the first 6 s of subject1 the joints stay within 5.6e-7 rad
    # of a run at 1e-7 (8.6e-8 at 1e-4) with 39 % fewer derivative evaluations (README).
    return SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-3,
                           max_step_size=0.01)


@dataclasses.dataclass
class Scenario:
    """Everything one run needs. Units: SI, radians."""

    description: str = ""
    subject: SubjectConfig = dataclasses.field(default_factory=SubjectConfig)
    desired_trajectory: DesiredTrajectoryConfig = dataclasses.field(
        default_factory=DesiredTrajectoryConfig)
    human_force: HumanForceConfig = dataclasses.field(default_factory=HumanForceConfig)
    reshaping: ReshapingConfig = dataclasses.field(default_factory=ReshapingConfig)
    impedance: ImpedanceConfig = dataclasses.field(default_factory=ImpedanceConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    simulator: SimulatorConfig = dataclasses.field(default_factory=_default_simulator)
    #: Fault injection at the joint encoders and the drives (off by default).
    encoders: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)
    actuators: ActuatorConfig = dataclasses.field(default_factory=ActuatorConfig)
    #: Simulated time [s].
    duration: float = 20.0
    #: z1(0) = q(0) − q_r*(0) [rad]: the plant starts this far from the reference. Theorem 5
    #: needs ‖z1(0)‖ < k_d.
    initial_joint_error: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Seeds every random source of the run (sensor noise, Monte Carlo draws).
    seed: int = 0
    #: Where the scenario was read from: set by ``load_scenario``; not a YAML field.
    source = "<defaults>"
    #: Fields set on the command line -> the option as typed (``load_scenario``, the CLI),
    #: so that errors found later (building the diagram) still name the option.
    overrides: ClassVar[dict[str, str]] = {}  # a default; instances get their own

    def validate(self) -> None:
        """Checks every section and the conditions across them; raises ConfigError naming
        the field.

        Every number must be finite (and within the bounds named in the messages) before any
        work starts: an infinite duration would run forever, an infinite accuracy would fail
        only when the summary is written. Across sections: ‖z1(0)‖ < k_d (Theorem 5) and
        x_d*(t) inside the arm's workspace over the run."""
        check_positive(self.source, "duration", self.duration, maximum=MAX_DURATION, unit=" s")
        check_nonnegative(self.source, "seed", self.seed, maximum=2**63 - 1)
        if len(self.description) > MAX_DESCRIPTION:
            raise ConfigError(self.source, "description",
                              f"holds {len(self.description):,} characters; at most "
                              f"{MAX_DESCRIPTION:,} (it titles figures and reports)")
        sim = self.simulator
        if sim.integration_scheme not in INTEGRATION_SCHEMES:
            raise ConfigError(self.source, "simulator.integration_scheme",
                              f"unknown scheme {sim.integration_scheme!r} (valid: "
                              f"{', '.join(INTEGRATION_SCHEMES)})")
        check_positive(self.source, "simulator.accuracy", sim.accuracy, maximum=1.0)
        check_positive(self.source, "simulator.max_step_size", sim.max_step_size,
                       minimum=MIN_MAX_STEP_SIZE, unit=" s")
        check_finite(self.source, "simulator.start_time", sim.start_time)
        if sim.start_time != 0.0:
            raise ConfigError(self.source, "simulator.start_time",
                              f"runs start at t = 0 (the trajectories are defined from 0), "
                              f"got {sim.start_time}")
        check_nonnegative(self.source, "simulator.target_realtime_rate",
                          sim.target_realtime_rate)
        if len(self.initial_joint_error) != 2:
            raise ConfigError(self.source, "initial_joint_error",
                              f"needs 2 entries (shoulder, elbow), got {self.initial_joint_error}")
        check_finite(self.source, "initial_joint_error", self.initial_joint_error)
        # Sections first: the checks below need a valid controller.k_d and a usable model.
        geometry = self.subject.validate(self.source)
        for name in ("desired_trajectory", "human_force", "reshaping", "impedance",
                     "controller", "disturbance", "encoders", "actuators"):
            getattr(self, name).validate(self.source)
        self._check_reachable(ArmKinematics(*geometry.lengths))
        z1_norm = sum(e * e for e in self.initial_joint_error) ** 0.5
        if not z1_norm < self.controller.k_d:
            raise ConfigError(self.source, "initial_joint_error",
                              f"‖z1(0)‖ = {z1_norm:.4g} rad must be < k_d = "
                              f"{self.controller.k_d} rad (Theorem 5)")

    def loop_time_scale(self) -> float:
        """The fastest time scale the closed loop resolves [s]: the shortest sample period
        of its sampled devices (the force sensor, faulty encoders, a sampled controller)
        and the controller's filter T_f (5 ms by default: the sensor's 200 Hz). A torque
        lag much shorter than it is algebraic (``actuators.effective_torque_lag``)."""
        sensor, c = self.human_force.sensor, self.controller
        periods = [float(c.filter_time_constant)]
        if sensor.enabled and sensor.sampled:
            periods.append(1.0 / sensor.sample_rate)
        if self.encoders.active:
            periods.append(1.0 / self.encoders.sample_rate)
        if getattr(c, "update", "continuous") == "sampled":
            periods.append(float(c.sample_period))
        return min(periods)

    def _check_reachable(self, kinematics: ArmKinematics) -> None:
        """x_d*(t) stays in the workspace over the run: a path out of reach is a bad
        scenario, not a failed run. x_d* is periodic after its ramp, so
        [0, min(duration, ramp_time + period)] is sampled every 5 ms (at most 100,001
        samples)."""
        config = self.desired_trajectory
        desired = DesiredTrajectory(config)
        horizon = min(self.duration, config.ramp_time + config.period)
        for t in np.linspace(0.0, horizon, min(int(horizon / 0.005) + 2, 100_001)):
            try:
                kinematics.inverse(desired(float(t))[0])
            except WorkspaceError as e:
                field = "desired_trajectory" if t > 0.0 else "desired_trajectory.start"
                raise ConfigError(self.source, field,
                                  f"x_d*(t = {t:.2f} s) is out of reach: {e}") from None


class Override(NamedTuple):
    """One override of a scenario field: ``FIELD=VALUE`` (``field`` dotted, ``value`` YAML
    text) and the command-line option that gave it, which errors about the field name."""

    field: str
    value: str
    option: str


def _parse_override(text: str) -> Override:
    """``--set controller.k_d=0.25`` -> Override("controller.k_d", "0.25", "--set ...")."""
    key, sep, value = text.partition("=")
    option = f"--set {text}"
    if not sep or not key.strip():
        raise ConfigError(f"{COMMAND_LINE} ({option})", text,
                          "an override reads FIELD.PATH=VALUE")
    return Override(key.strip(), value, option)


def _yaml_number(x: float) -> str:
    """A float as YAML reads it back (1e-4 with a dot, .inf, .nan)."""
    if math.isnan(x):
        return ".nan"
    if math.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    return repr(float(x))


def option_override(field: str, value, option: str) -> Override:
    """The override a dedicated option stands for, e.g. ``--duration 5`` for
    ``duration=5.0``: the value (a number or a string) and the option as typed."""
    text = _yaml_number(value) if isinstance(value, float) else str(value)
    return Override(field, text, option)


def scenario_path(name_or_path: str | Path | None) -> Path:
    """A path, or the name of a shipped scenario (``subject2`` -> models/scenarios/...)."""
    if name_or_path is None:
        return DEFAULT_SCENARIO
    path = Path(name_or_path)
    if not path.exists() and (SCENARIOS_DIR / f"{path.name}.yaml").exists():
        return SCENARIOS_DIR / f"{path.name}.yaml"
    return path


def _override_yaml(override: Override, source: str) -> str:
    """Override("controller.k_d", "0.25") -> the YAML ``controller: {k_d: 0.25}``."""
    try:
        tree = yaml_load(data=f"v: {override.value}")["v"]
    except Exception as e:
        raise ConfigError(source, override.field, f"value is not valid YAML: {e}") from None
    for part in reversed(override.field.split(".")):
        tree = {part: tree}
    return yaml_dump(tree)


def blame_overrides(error: ConfigError, overrides: dict[str, str]) -> ConfigError:
    """``error`` re-sourced to the command-line option that set its field, if one did.

    ``overrides`` maps a dotted field (``controller.k_d``, ``duration``) to the option as
    typed (``--set controller.k_d=-1``, ``--duration inf``)."""
    for key, option in overrides.items():
        if (error.field == key or error.field.startswith((f"{key}.", f"{key}["))
                or key.startswith(f"{error.field}.")):  # an error about the whole section
            return ConfigError(f"{COMMAND_LINE} ({option})", error.field, error.reason)
    return error


def load_scenario(name_or_path: str | Path | None = None,
                  overrides: Sequence[str | Override] = ()) -> Scenario:
    """Reads a scenario file, applies the overrides in order and validates the result.

    ``overrides`` are ``FIELD=VALUE`` strings (``--set``) or ``Override``s (an option that
    stands for one: ``option_override``). An error in a value an override gave names that
    option (``command line (--set controller.k_d=-1)``), not the file."""
    path = scenario_path(name_or_path)
    check_input_file(path, what="scenario file")
    scenario = load_typed(Scenario, filename=path)
    text = read_text(path)
    if not any(line.strip() and not line.lstrip().startswith("#")
               for line in text.splitlines()):
        raise ConfigError(str(path), "<file>", "holds no settings (it is empty or only "
                          "comments): not a scenario file")
    blamed = {}
    for item in overrides:
        override = _parse_override(item) if isinstance(item, str) else item
        source = f"{COMMAND_LINE} ({override.option})"
        scenario = load_typed(Scenario, data=_override_yaml(override, source),
                              defaults=scenario, source=source)
        blamed[override.field] = override.option
    scenario.source = str(path)
    scenario.overrides = blamed
    try:
        scenario.validate()
    except ConfigError as e:
        raise blame_overrides(e, blamed) from None
    return scenario

"""The scenario: one dataclass with a section per block of Fig. 2, read from YAML.

Each block owns its section's dataclass (in its own module); this module only composes
them, loads a file with Drake's ``yaml_load_typed`` (through ``config_io.load_typed``, which
names file, field and reason on error) and applies command-line overrides.
"""

import dataclasses
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_load
from pydrake.systems.analysis import SimulatorConfig

from drake_exo import MODELS_DIR
from drake_exo.actuators import ActuatorConfig
from drake_exo.blf_adaptive_controller import ControllerConfig
from drake_exo.config_io import ConfigError, check_nonnegative, check_positive, load_typed
from drake_exo.desired_trajectory import DesiredTrajectoryConfig
from drake_exo.disturbance import DisturbanceConfig
from drake_exo.encoders import EncoderConfig
from drake_exo.human_force import HumanForceConfig
from drake_exo.impedance_model import ImpedanceConfig
from drake_exo.subjects import SubjectConfig
from drake_exo.trajectory_reshaper import ReshapingConfig

__all__ = ["DEFAULT_SCENARIO", "SCENARIOS_DIR", "Scenario", "load_scenario", "scenario_path"]

SCENARIOS_DIR = MODELS_DIR / "scenarios"
DEFAULT_SCENARIO = SCENARIOS_DIR / "subject1.yaml"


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

    def validate(self) -> None:
        """Checks value ranges of every section; raises ConfigError naming the field."""
        check_positive(self.source, "duration", self.duration)
        check_nonnegative(self.source, "seed", self.seed)
        check_positive(self.source, "simulator.accuracy", self.simulator.accuracy)
        check_positive(self.source, "simulator.max_step_size", self.simulator.max_step_size)
        if len(self.initial_joint_error) != 2:
            raise ConfigError(self.source, "initial_joint_error",
                              f"needs 2 entries (shoulder, elbow), got {self.initial_joint_error}")
        z1_norm = sum(e * e for e in self.initial_joint_error) ** 0.5
        if not z1_norm < self.controller.k_d:
            raise ConfigError(self.source, "initial_joint_error",
                              f"‖z1(0)‖ = {z1_norm:.4g} rad must be < k_d = "
                              f"{self.controller.k_d} rad (Theorem 5)")
        for name in ("subject", "desired_trajectory", "human_force", "reshaping", "impedance",
                     "controller", "disturbance", "encoders", "actuators"):
            section = getattr(self, name)
            if hasattr(section, "validate"):
                section.validate(self.source)


def scenario_path(name_or_path: str | Path | None) -> Path:
    """A path, or the name of a shipped scenario (``subject2`` -> models/scenarios/...)."""
    if name_or_path is None:
        return DEFAULT_SCENARIO
    path = Path(name_or_path)
    if not path.exists() and (SCENARIOS_DIR / f"{path.name}.yaml").exists():
        return SCENARIOS_DIR / f"{path.name}.yaml"
    return path


def _override_yaml(override: str, source: str) -> str:
    """``controller.k_d=0.25`` -> the YAML ``controller: {k_d: 0.25}``."""
    key, sep, value = override.partition("=")
    if not sep or not key:
        raise ConfigError(source, override, "an override reads FIELD.PATH=VALUE")
    try:
        tree = yaml_load(data=f"v: {value}")["v"]
    except Exception as e:
        raise ConfigError(source, key, f"value is not valid YAML: {e}") from None
    for part in reversed(key.split(".")):
        tree = {part: tree}
    return yaml_dump(tree)


def load_scenario(name_or_path: str | Path | None = None,
                  overrides: list[str] = ()) -> Scenario:
    """Reads and validates a scenario file, then applies ``FIELD=VALUE`` overrides."""
    path = scenario_path(name_or_path)
    if not path.is_file():
        raise ConfigError(str(path), "<file>", "no such scenario file")
    scenario = load_typed(Scenario, filename=path)
    for override in overrides:
        scenario = load_typed(Scenario, data=_override_yaml(override, "--set"),
                              defaults=scenario)
    scenario.source = str(path)
    scenario.validate()
    return scenario

"""Scenario files: every shipped one loads; bad ones fail naming file, field and reason."""

import pytest

from drake_exo.config_io import ConfigError
from drake_exo.scenario import SCENARIOS_DIR, load_scenario

SHIPPED = sorted(SCENARIOS_DIR.glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.duration > 0
    assert scenario.source == str(path)


def test_default_scenario_is_subject1_for_20s():
    scenario = load_scenario()
    assert scenario.subject.name == "subject1"
    assert scenario.duration == 20.0


def _write(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, field, reason", [
    ("controller: {k_dd: 0.3}\n", "controller.k_dd", "unknown key"),
    ("simulator: {integration_schem: radau3}\n", "simulator.integration_schem", "unknown key"),
    ("duration: twenty\n", "duration", "expected a number"),
    ("controller: {K2: [3.3, x]}\n", "controller.K2[1]", "expected a number"),
    ("subject: {model: /nonexistent/exo.urdf}\n", "subject.model", "no such file"),
    ("subject: {body_mass: -60.0}\n", "subject.body_mass", "must be > 0"),
    ("desired_trajectory: {amplitude: [0.1, -0.05]}\n", "desired_trajectory.amplitude",
     "must be >= 0"),
    ("subject: {name: subject9}\n", "subject.name", "unknown subject 'subject9'"),
])
def test_bad_scenario_names_file_field_reason(tmp_path, text, field, reason):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    assert f"'{field}'" in message
    assert reason in message


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.yaml")


def test_overrides_change_one_field():
    scenario = load_scenario(None, ["controller.k_d=0.25", "duration=3"])
    assert scenario.controller.k_d == 0.25
    assert scenario.duration == 3.0
    assert scenario.subject.name == "subject1"


def test_exponent_without_dot_is_a_number():
    """YAML 1.1 reads 1e-4 as a string; the scenario accepts it as the number it means."""
    scenario = load_scenario(None, ["simulator.accuracy=1e-5", "reshaping.alpha=2e-4"])
    assert scenario.simulator.accuracy == 1e-5
    assert scenario.reshaping.alpha == 2e-4


def test_bad_override_is_named():
    with pytest.raises(ConfigError, match=r"controller\.kd"):
        load_scenario(None, ["controller.kd=0.25"])

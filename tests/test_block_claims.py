"""The block claims of ``verification.joints`` and ``verification.sensor``: each passes on a
correct short run and fails on a defect (an edited signal, a scenario that declares
something else than what ran, or a short run with a defective law set).

Runs: the session's ``short_results`` (0.6 s, one push, default sensor, ideal drives), one
0.6 s run with a torque lag, a loss of actuation, every sensor fault and noisy encoders
(``faulty``), and one 0.6 s run whose drives saturate at 0.1× the effort limits without the
scenario saying so (``clipped``; 0.8× would never bind: the commands stay below 9 N m of
the 60 / 40 N m limits).
"""

import copy
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drake_exo.laws.law_set import PAPER_LAWS
from drake_exo.results.reader import load_results
from drake_exo.scenario import Scenario, load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification.joints import (
    actuator_claims,
    interaction_claims,
    joint_reference_claims,
)
from drake_exo.verification.sensor import continuous_measurement, sensor_claims

FAULTY = """\
description: "block claims: lag, loss, sensor faults, noisy encoders"
human_force:
  kind: pulses
  pulses:
    - {onset: 0.1, duration: 1.0, amplitude: [12.0, 6.0], rise_time: 0.1}
  sensor:
    faults: {spike_rate: 20.0, spike_amplitude: 5.0, dropout_rate: 10.0,
             dropout_duration: 0.02, bias_drift: [0.5, -0.3], delay: 0.01}
reshaping: {settling_time: 1.6}
controller: {fit_samples: 400}
actuators: {torque_lag: 0.01, loss_start: 0.3, loss_duration: 0.02}
encoders: {quantization: 3.8e-4, noise_std_q: [1.0e-4, 1.0e-4],
           noise_std_qdot: [1.0e-3, 1.0e-3]}
duration: 0.6
"""


@pytest.fixture(scope="module")
def short(short_results) -> tuple[Scenario, dict]:
    """The session's short run (read only: tests edit copies of its signals)."""
    return load_results(short_results)


@pytest.fixture(scope="module")
def faulty(tmp_path_factory) -> tuple[Scenario, dict]:
    """0.6 s of ``FAULTY``: lag, loss, every sensor fault, noisy encoders."""
    path = tmp_path_factory.mktemp("block_claims") / "faulty.yaml"
    path.write_text(FAULTY)
    result = simulate(load_scenario(path))
    return result.scenario, result.signals


@pytest.fixture(scope="module")
def clipped(short) -> tuple[Scenario, dict]:
    """The short run's scenario simulated with drives saturating at 0.1× the limits."""
    laws = dataclasses.replace(PAPER_LAWS,
                               saturation_limits=lambda e: 0.1 * np.asarray(e, dtype=float))
    scenario = copy.deepcopy(short[0])
    result = simulate(scenario, laws=laws, duration=0.6, on_barrier="stop")
    return scenario, result.signals


def _edited(s: dict, **arrays) -> dict:
    out = dict(s)
    out.update(arrays)
    return out


def _declared(scenario: Scenario, section: str, **values) -> Scenario:
    """A copy of ``scenario`` whose ``section`` (dotted path) declares ``values``."""
    out = copy.deepcopy(scenario)
    target = out
    for name in section.split("."):
        target = getattr(target, name)
    for k, v in values.items():
        setattr(target, k, v)
    return out


def _status(claims) -> dict:
    return {c.id: c.status for c in claims}


def _one(claims):
    (c,) = claims
    return c


def _jacobian(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Textbook J(q) of the planar 2R arm, angles from the downward vertical (samples × 2 × 2)."""
    s1, c1 = np.sin(q[:, 0]), np.cos(q[:, 0])
    s12, c12 = np.sin(q[:, 0] + q[:, 1]), np.cos(q[:, 0] + q[:, 1])
    return np.stack([np.stack([l1 * c1 + l2 * c12, l2 * c12], -1),
                     np.stack([l1 * s1 + l2 * s12, l2 * s12], -1)], -2)


@pytest.fixture(scope="module")
def lengths(urdf_facts) -> tuple[float, float]:
    j = urdf_facts["joints"]
    return -j["elbow"]["origin"][2], -j["handle_weld"]["origin"][2]


# --- joint reference ----------------------------------------------------------------------

def test_joint_reference_passes(short):
    claims = joint_reference_claims(*short)
    assert _status(claims) == dict.fromkeys(
        ("joint_reference.position", "joint_reference.velocity",
         "joint_reference.acceleration"), "pass")
    assert all(c.measured < 1e-12 for c in claims)


def test_joint_reference_position_fails_on_an_offset_q_r(short):
    scenario, s = short
    jr = s["joint_reference"].copy()
    jr[:, 1] += 1e-3  # elbow q_r* off by 1 mrad
    status = _status(joint_reference_claims(scenario, _edited(s, joint_reference=jr)))
    assert status["joint_reference.position"] == "fail"


def test_joint_reference_velocity_fails_on_a_scaled_qdot_r(short):
    scenario, s = short
    jr = s["joint_reference"].copy()
    jr[:, 2:4] *= 1.001
    status = _status(joint_reference_claims(scenario, _edited(s, joint_reference=jr)))
    assert status == {"joint_reference.position": "pass", "joint_reference.velocity": "fail",
                      "joint_reference.acceleration": "fail"}


def test_joint_reference_acceleration_fails_without_the_jdot_term(short, lengths):
    """q̈_r* = J⁻¹ẍ_r (the J̇q̇ term of q̈ = J⁻¹(ẍ − J̇q̇) left out), from textbook formulas."""
    scenario, s = short
    l1, l2 = lengths
    jr = s["joint_reference"].copy()
    q, w = jr[:, :2], jr[:, 2:4]
    w12 = w[:, 0] + w[:, 1]
    jdot_qdot = np.c_[-l1 * np.sin(q[:, 0]) * w[:, 0] ** 2 - l2 * np.sin(q.sum(1)) * w12 ** 2,
                      l1 * np.cos(q[:, 0]) * w[:, 0] ** 2 + l2 * np.cos(q.sum(1)) * w12 ** 2]
    jr[:, 4:] += np.linalg.solve(_jacobian(q, l1, l2), jdot_qdot[..., None])[..., 0]
    status = _status(joint_reference_claims(scenario, _edited(s, joint_reference=jr)))
    assert status == {"joint_reference.position": "pass", "joint_reference.velocity": "pass",
                      "joint_reference.acceleration": "fail"}


# --- interaction torque -------------------------------------------------------------------

def test_interaction_passes(short, faulty):
    for run in (short, faulty):
        c = _one(interaction_claims(*run))
        assert c.status == "pass" and c.measured < 1e-12, c
    assert "measured_state" in _one(interaction_claims(*faulty)).statement


def test_interaction_fails_on_j_instead_of_j_transpose(short, lengths):
    scenario, s = short
    J = _jacobian(s["state"][:, :2], *lengths)
    tau_e = (J @ s["F_measured"][..., None])[..., 0]
    assert _one(interaction_claims(scenario, _edited(s, tau_e=tau_e))).status == "fail"


def test_interaction_fails_on_the_true_force_or_state(short, faulty):
    scenario, s = short
    edited = _edited(s, F_measured=s["F_h"])  # τ_e logged from F_measured, checked on F_h
    assert _one(interaction_claims(scenario, edited)).status == "fail"
    scenario, s = faulty  # τ_e saw the encoders' q: checked against the true q it fails
    without = {k: v for k, v in s.items() if k != "measured_state"}
    assert _one(interaction_claims(scenario, without)).status == "fail"


# --- actuators ----------------------------------------------------------------------------

def test_actuators_pass_and_saturation_is_modelled(short, urdf_facts):
    scenario, s = short
    assert _one(actuator_claims(scenario, s)).status == "pass"
    limits = np.array([urdf_facts["joints"][j]["effort"] for j in ("shoulder", "elbow")])
    command, tau = s["tau_command"].copy(), s["tau"].copy()
    command[20:30], tau[20:30] = 1.5 * limits, limits  # a command beyond the limits
    c = _one(actuator_claims(scenario, _edited(s, tau_command=command, tau=tau)))
    assert c.status == "pass" and "10 samples clipped" in c.detail, c
    tau[20:30] = 0.8 * limits  # clipped at 0.8× the limits, undeclared
    assert _one(actuator_claims(scenario, _edited(s, tau_command=command, tau=tau))
                ).status == "fail"


def test_actuators_fail_on_an_undeclared_clipping(clipped):
    c = _one(actuator_claims(*clipped))
    assert c.status == "fail" and c.measured > 0.1, c


def test_actuators_fail_on_an_undeclared_loss(short):
    scenario, s = short
    lossy = _declared(scenario, "actuators", loss_start=0.2, loss_duration=0.05)
    assert _one(actuator_claims(lossy, s)).status == "fail"


def test_actuators_with_a_lag_and_a_loss(faulty):
    scenario, s = faulty
    c = _one(actuator_claims(scenario, s))
    assert c.status == "pass" and "lag T = 0.01 s" in c.detail and "not compared" in c.detail, c
    # Measured: 0.66 (no lag), 0.25 (T = 0.02 s), 0.30 (no loss) against the bound 0.15.
    for declared in (dict(torque_lag=0.0), dict(torque_lag=0.02), dict(loss_duration=0.0)):
        wrong = _declared(scenario, "actuators", **declared)
        assert _one(actuator_claims(wrong, s)).status == "fail", declared


# --- force sensor -------------------------------------------------------------------------

def test_sensor_passes(short, faulty):
    for run in (short, faulty):
        c = _one(sensor_claims(*run))
        assert c.status == "pass" and c.measured < 1e-12, c


def test_sensor_fails_on_a_sample_late(short):
    scenario, s = short
    late = np.vstack((s["F_measured_sensor"][:1], s["F_measured_sensor"][:-1]))
    assert _one(sensor_claims(scenario, _edited(s, F_measured_sensor=late))).status == "fail"


@pytest.mark.parametrize("declared", [dict(cutoff_frequency=25.0), dict(deadband=0.6),
                                      dict(noise_std=[0.2, 0.25]), dict(bias=[0.05, 0.0])])
def test_sensor_fails_on_another_model(short, declared):
    scenario, s = short
    wrong = _declared(scenario, "human_force.sensor", **declared)
    assert _one(sensor_claims(wrong, s)).status == "fail"


def test_sensor_fails_on_another_seed(short):
    scenario, s = short
    other = copy.deepcopy(scenario)
    other.seed += 1
    assert _one(sensor_claims(other, s)).status == "fail"


@pytest.mark.parametrize("declared", [dict(spike_rate=0.0), dict(dropout_rate=0.0),
                                      dict(bias_drift=[0.0, 0.0]), dict(delay=0.005)])
def test_sensor_fails_on_undeclared_faults(faulty, declared):
    scenario, s = faulty
    wrong = _declared(scenario, "human_force.sensor.faults", **declared)
    assert _one(sensor_claims(wrong, s)).status == "fail"


def test_disabled_sensor(short):
    scenario, s = short
    ideal = _declared(scenario, "human_force.sensor", enabled=False)
    assert _one(sensor_claims(ideal, s)).status == "fail"  # the run had a sensor
    passed = _one(sensor_claims(ideal, _edited(s, F_measured=s["F_h"],
                                               F_measured_sensor=s["F_h_sensor"])))
    assert passed.status == "pass" and passed.derived


def _continuous_case(cutoff: float) -> tuple[Scenario, dict]:
    """sampled: false without noise or deadband on F = 5 sin(2π t) [N]: F_measured from an
    independent high-accuracy solution of τẏ = F − y (filter of ``cutoff``)."""
    scenario = Scenario()
    sensor = scenario.human_force.sensor
    sensor.sampled, sensor.noise_std, sensor.deadband = False, [0.0, 0.0], 0.0
    t = np.arange(0.0, 0.5 + 1e-12, 0.005)

    def force(time):
        return 5.0 * np.array([np.sin(2 * np.pi * time), np.cos(2 * np.pi * time)])

    tau = 1.0 / (2 * np.pi * cutoff)
    y = solve_ivp(lambda time, y: (force(time) - y) / tau, (0.0, t[-1]), [0.0, 0.0],
                  t_eval=t, rtol=1e-11, atol=1e-12).y.T
    return scenario, {"t_sensor": t, "F_h_sensor": force(t).T, "F_measured_sensor": y,
                      "F_h": force(t).T, "F_measured": y}


def test_continuous_sensor():
    scenario, s = _continuous_case(20.0)
    c = _one(sensor_claims(scenario, s))
    assert c.status == "pass" and c.measured < 0.2 * c.bound, c
    _, s30 = _continuous_case(30.0)  # a 30 Hz filter where 20 Hz is declared
    assert _one(sensor_claims(scenario, s30)).status == "fail"


def test_continuous_step_response():
    """Constant F, no noise: y(t) = F (1 − exp(−t/τ)) at every log sample, exactly."""
    scenario = Scenario()
    sensor = scenario.human_force.sensor
    sensor.sampled, sensor.noise_std, sensor.deadband = False, [0.0, 0.0], 0.0
    t = np.arange(0.0, 0.2, 0.005)
    F = np.tile([3.0, -2.0], (len(t), 1))
    tau = 1.0 / (2 * np.pi * sensor.cutoff_frequency)
    expected = F * (1.0 - np.exp(-t / tau))[:, None]
    np.testing.assert_allclose(continuous_measurement(sensor, 0, t, F), expected, atol=1e-12)

"""Fault injection: each fault's signature in the logged signals of a short run (0.5 s).

The force sensor is made ideal apart from the fault (no noise, deadband or filter), so the
measured force is the true one, sampled: the logger at t_j sees the sample taken at t_{j−1}
(its publish runs before that instant's discrete update), and everything else in
F_measured − F_true is the fault. Log period = the sensor's period (5 ms).
"""

import numpy as np
import pytest
import scipy.signal

from drake_exo.blocks.actuators import ActuatorConfig, effective_torque_lag
from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.campaign.spec import CampaignSpec, sample_overrides
from drake_exo.config_io import ConfigError
from drake_exo.diagram import build_diagram
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification.consistency import consistency_claims
from drake_exo.verification.law_claims import law_claims
from drake_exo.verification.proofs import proof_claims

PERIOD = 0.005  # the sensor's sample period [s] (200 Hz), also the log period
BASE = ["reshaping.enabled=false", "human_force.kind=pulses",
        # bell-shaped push (no plateau): the true force changes at every sample
        "human_force.pulses=[{onset: 0.0, duration: 0.5, amplitude: [8.0, -5.0]}]",
        "human_force.sensor.noise_std=[0.0, 0.0]", "human_force.sensor.deadband=0.0",
        "human_force.sensor.cutoff_frequency=0.0"]
SENSOR = "human_force.sensor.faults."


def _run(overrides: list[str], duration: float = 0.5):
    scenario = load_scenario("subject1", [*BASE, *overrides])
    scenario.duration = duration
    return simulate(scenario, log_period=PERIOD).signals


def _sensor_error(s, delay_samples: int = 0) -> np.ndarray:
    """F_measured(t_j) − F_true(t_{j−1−d}), j > d."""
    d = 1 + delay_samples
    return s["F_measured"][d:] - s["F_h"][:-d]


@pytest.fixture(scope="module")
def sensor_faults():
    """Delay 50 ms, drift [2, −1] N/s and spikes (40/s of 4 N) in one run."""
    return _run([f"{SENSOR}delay=0.05", f"{SENSOR}bias_drift=[2.0, -1.0]",
                 f"{SENSOR}spike_rate=40", f"{SENSOR}spike_amplitude=4.0"])


def _spikes(s) -> np.ndarray:
    """The measured force minus the delayed true force minus the drift (at the sample's
    own time t_{j−1}), per sample."""
    t = s["t"][10:-1]
    return _sensor_error(s, 10) - np.outer(t, [2.0, -1.0])


def test_transport_delay_shifts_the_measured_force(sensor_faults):
    s = sensor_faults
    e = _spikes(s)
    clean = np.linalg.norm(e, axis=1) < 1e-9
    assert clean.mean() > 0.6
    # Without the 10-sample shift the same samples are off by the force's change over 50 ms.
    t = s["t"][10:-1]
    unshifted = (s["F_measured"][11:] - s["F_h"][10:-1]) - np.outer(t, [2.0, -1.0])
    assert np.max(np.linalg.norm(unshifted[clean], axis=1)) > 1.0
    # Before the delay has elapsed the sensor reads zero true force (plus drift and spikes).
    head = s["F_measured"][1:11] - np.outer(s["t"][:10], [2.0, -1.0])
    assert np.sum(np.linalg.norm(head, axis=1) < 1e-9) >= 5


def test_bias_drift_grows_linearly(sensor_faults):
    s = sensor_faults
    e = _sensor_error(s, 10)
    t = s["t"][10:-1]
    clean = np.linalg.norm(e - np.outer(t, [2.0, -1.0]), axis=1) < 1e-9
    slope = np.polyfit(t[clean], e[clean], 1)[0]  # least squares, independent of the model
    assert slope == pytest.approx([2.0, -1.0], abs=1e-6)
    assert abs(e[clean][-1, 0]) > 0.8  # ≈ 2 N/s · 0.44 s


def test_spikes_have_the_amplitude_and_rate(sensor_faults):
    e = _spikes(sensor_faults)
    norms = np.linalg.norm(e, axis=1)
    spikes = norms[norms > 1e-9]
    assert np.allclose(spikes, 4.0, atol=1e-9)  # one-sample spikes of norm 4 N
    n = len(norms)
    expected = n * (1.0 - np.exp(-40.0 * PERIOD))  # Poisson 40/s per 5 ms sample
    assert abs(len(spikes) - expected) < 4.0 * np.sqrt(expected), (len(spikes), expected)


def test_dropouts_hold_the_last_sample():
    s = _run([f"{SENSOR}dropout_rate=6", f"{SENSOR}dropout_duration=0.05"], duration=0.5)
    e = np.linalg.norm(_sensor_error(s), axis=1)
    lost = e > 1e-9
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    runs = list(zip(edges[::2], edges[1::2], strict=True))
    assert runs, "no dropout in this run"
    measured = s["F_measured"][1:]
    for start, end in runs:
        # The held value is the sample before the dropout, for 10 samples (or back-to-back
        # dropouts: a multiple of 10), unless the run ends first.
        assert np.all(measured[start:end] == measured[start - 1])
        if end < len(lost):
            assert (end - start) % 10 == 0, (start, end)
    assert np.mean(lost) < 0.7


@pytest.fixture(scope="module")
def encoder_faults():
    return _run(["encoders.quantization=0.002", "encoders.noise_std_qdot=[0.05, 0.05]"],
                duration=0.4)


def test_encoder_quantization_is_what_the_controller_sees(encoder_faults):
    s = encoder_faults
    q, q_m = s["state"][:, :2], s["measured_state"][:, :2]
    assert np.array_equal(q_m, 0.002 * np.round(q / 0.002))
    assert np.max(np.abs(q_m - q)) <= 0.001 + 1e-12
    assert np.max(np.abs(q_m - q)) > 0.0005
    # The controller's z1 is measured q − q_r*, not the true one.
    z1 = s["diagnostics"][:, :2]
    assert np.max(np.abs(z1 - (q_m - s["q_r"]))) < 1e-12
    assert np.max(np.abs(z1 - (q - s["q_r"]))) > 0.0005


def test_laws_are_re_derived_from_what_the_encoders_gave_the_controller(encoder_faults):
    """With faulty encoders the re-derived laws (43)-(48) hold on the measured q, q̇ (what the
    controller saw, logged at the adaptive samples) and not on the true ones; the proofs'
    steps, which assume exact measurement, are n/a."""
    scenario = load_scenario("subject1", [*BASE, "encoders.quantization=0.002",
                                          "encoders.noise_std_qdot=[0.05, 0.05]"])
    plant = PlantModel.of_subject(scenario.subject)
    claims = {c.id: c for c in law_claims(scenario, encoder_faults, plant)}
    assert all(c.status == "pass" for c in claims.values()), claims
    truth = {k: v for k, v in encoder_faults.items() if k != "measured_state_adaptive"}
    claims = {c.id: c for c in law_claims(scenario, truth, plant)}
    assert claims["laws.tau"].status == "fail"  # the true state is not what it saw
    proof, _ = proof_claims(scenario, encoder_faults, {"plant": plant})
    assert proof and all(c.status == "n/a" for c in proof)


def test_encoder_velocity_noise_has_its_standard_deviation(encoder_faults):
    s = encoder_faults
    noise = s["measured_state"][:, 2:] - s["state"][:, 2:]
    n = len(noise)
    # Sample std of n normal samples: within ±25 % of σ = 0.05 (n ≈ 80: > 3 standard errors).
    assert np.std(noise, axis=0) == pytest.approx([0.05, 0.05], rel=0.25)
    assert n > 60
    assert np.abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.35  # independent joints


def test_torque_lag_is_a_first_order_filter_of_the_command():
    lag = 0.03
    s = _run([f"actuators.torque_lag={lag}"], duration=0.4)
    scenario = load_scenario("subject1", BASE)
    limits = build_diagram(scenario).exo.geometry.effort_limits
    command = np.clip(s["tau_command"], -limits, limits)
    assert np.all(s["tau"][0] == 0.0)  # the lag starts from rest
    filt = scipy.signal.lti([1.0], [lag, 1.0])
    for j in range(2):
        _, expected, _ = scipy.signal.lsim(filt, command[:, j], s["t"], X0=[0.0])
        gap = np.max(np.abs(s["tau"][:, j] - command[:, j]))  # the lag's own effect
        assert gap > 0.5
        assert np.max(np.abs(s["tau"][:, j] - expected)) < 0.05 * gap


def test_a_lag_far_below_the_loop_time_scale_is_algebraic():
    """The issue's 4.4 µs lag is no actuator in the diagram (5 % of T_f = 5 ms is the
    threshold); ``algebraic_lag_below: 0`` integrates it, and a sampled controller's period
    sets the scale when it is the shortest."""
    def faults(*overrides):
        diagram = build_diagram(load_scenario("subject1", list(overrides))).diagram
        return [s.get_name() for s in diagram.GetSystems()].count("actuator_faults")

    assert load_scenario("subject1").loop_time_scale() == 0.005
    assert effective_torque_lag(ActuatorConfig(torque_lag=2.4e-4), 0.005) == 0.0
    assert effective_torque_lag(ActuatorConfig(torque_lag=2.6e-4), 0.005) == 2.6e-4
    assert faults("actuators.torque_lag=4.43399e-06") == 0
    assert faults("actuators.torque_lag=4.43399e-06", "actuators.algebraic_lag_below=0") == 1
    sampled = load_scenario("subject1", ["controller.update=sampled",
                                         "controller.sample_period=0.001"])
    assert sampled.loop_time_scale() == 0.001


def test_an_algebraic_lag_moves_the_arm_by_the_order_of_the_lag_times_its_speed():
    """Dropping a lag T shifts τ by about T in time, so q by the order of T·|q̇|: the run
    with the lag of 0.1 ms integrated (the reference) and the one with it algebraic differ
    by between 0.1 and 2 T·max|q̇| over 0.15 s of a push (measured: 1.1)."""
    lag = 1e-4
    algebraic = _run([f"actuators.torque_lag={lag}"], duration=0.15)
    integrated = _run([f"actuators.torque_lag={lag}", "actuators.algebraic_lag_below=0"],
                      duration=0.15)
    gap = np.max(np.abs(algebraic["state"][:, :2] - integrated["state"][:, :2]))
    speed = np.max(np.abs(integrated["state"][:, 2:]))
    assert 0.1 * lag * speed < gap < 2.0 * lag * speed


def test_loss_of_actuation_zeroes_the_torque():
    s = _run(["actuators.loss_start=0.2", "actuators.loss_duration=0.05"], duration=0.4)
    t, tau, command = s["t"], s["tau"], s["tau_command"]
    limits = build_diagram(load_scenario("subject1", BASE)).exo.geometry.effort_limits
    during = (t >= 0.2 + 1e-9) & (t < 0.25 - 1e-9)
    outside = (t < 0.2 - 1e-9) | (t > 0.25 + 1e-9)
    assert np.all(tau[during] == 0.0)
    assert np.min(np.abs(command[during]).max(axis=1)) > 1.0  # the controller still commands
    assert np.allclose(tau[outside], np.clip(command[outside], -limits, limits))
    # Unactuated, the arm falls under gravity: its speed jumps while the drives are off.
    speed = np.linalg.norm(s["state"][:, 2:], axis=1)
    assert np.max(speed[during]) > 3.0 * np.max(speed[(t > 0.1) & (t < 0.2)])


def test_faults_off_add_no_system_and_no_state():
    exo = build_diagram(load_scenario("subject1"))
    names = {s.get_name() for s in exo.diagram.GetSystems()}
    assert names == {"plant", "scene_graph", "handle_force", "minus_f_dis", "human_force",
                     "force_sensor", "trajectory_reshaper", "impedance_model",
                     "impedance_model_inputs", "impedance_model_outputs", "joint_reference",
                     "interaction_torque", "controller", "actuators",
                     "disturbance", "joint_stops", "applied_generalized_force"}
    sensor = exo.diagram.GetSubsystemByName("force_sensor")
    sensor_context = sensor.CreateDefaultContext()  # [y_k] and [deadband(y_k)]: no fault state
    assert [sensor_context.get_discrete_state(i).size() for i in range(
        sensor_context.num_discrete_state_groups())] == [2, 2]
    assert not exo.diagram.HasOutputPort("measured_state")


@pytest.mark.parametrize("override, field", [
    (f"{SENSOR}delay=-0.01", "human_force.sensor.faults.delay"),
    (f"{SENSOR}bias_drift=[1.0]", "human_force.sensor.faults.bias_drift"),
    ("encoders.noise_std_q=[0.1, -0.1]", "encoders.noise_std_q"),
    ("actuators.torque_lag=-1", "actuators.torque_lag"),
])
def test_bad_fault_levels_name_the_field(override, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_scenario("subject1", [override])


def test_faults_need_a_sampled_sensor():
    with pytest.raises(ConfigError, match="sampled"):
        load_scenario("subject1", ["human_force.sensor.sampled=false", f"{SENSOR}delay=0.01"])


def test_a_campaign_can_draw_every_fault():
    draws = ((f"{SENSOR}spike_rate", 0.0, 2.0), (f"{SENSOR}spike_amplitude", 0.0, 5.0),
             (f"{SENSOR}dropout_rate", 0.0, 1.0), (f"{SENSOR}dropout_duration", 0.0, 0.05),
             (f"{SENSOR}delay", 0.0, 0.02), ("encoders.quantization", 0.0, 1e-3),
             ("actuators.torque_lag", 0.0, 0.02), ("actuators.loss_start", 0.5, 2.0),
             ("actuators.loss_duration", 0.0, 0.03))
    spec = CampaignSpec(uniform=draws)
    seen = []
    for seed in range(5):
        s = load_scenario("subject1", sample_overrides(spec, 0.3, np.random.default_rng(seed)))
        f = s.human_force.sensor.faults
        values = (f.spike_rate, f.spike_amplitude, f.dropout_rate, f.dropout_duration,
                  f.delay, s.encoders.quantization, s.actuators.torque_lag,
                  s.actuators.loss_start, s.actuators.loss_duration)
        for v, (_, low, high) in zip(values, draws, strict=True):
            assert low <= v <= high
        seen.append(values)
    assert len(set(seen)) == 5


def test_consistency_claims_use_the_measured_state(encoder_faults):
    scenario = load_scenario("subject1", BASE)
    claims = {c.id: c for c in consistency_claims(scenario, encoder_faults)}
    assert claims["consistency.z1"].status == "pass"
    assert claims["consistency.V1"].status == "pass"
    truth_only = {k: v for k, v in encoder_faults.items() if k != "measured_state"}
    claims = {c.id: c for c in consistency_claims(scenario, truth_only)}
    assert claims["consistency.z1"].status == "fail"  # the controller did not see the truth

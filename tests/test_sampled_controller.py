"""``controller.update: sampled`` (``blocks.sampled_controller``) and ``encoders.delay``.

Against independent sources: closed forms of forward Euler and Adams-Bashforth 2 on a toy
controller whose rates are known polynomials, the hold and the compute delay read off the
simulated output, the continuous controller as the sample period goes to 0 (first-order
convergence of the zero-order hold), and the plant's own logged state for the encoders'
delay. Short horizons; the 20 s figures are in the README.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_exo.blocks.controller_config import DIAGNOSTICS
from drake_exo.blocks.sampled_controller import SampledController, sample_layout
from drake_exo.cli import main
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification.claims import Verification
from drake_exo.verification.verify import verify

A = 3.0  # the toy's decay rate [1/s]


class _Clock(LeafSystem):
    """Output [t, 0, 0, 0]: the toy's ``state`` input."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 4, lambda c, o: o.SetFromVector([c.get_time(), 0, 0,
                                                                           0]))


class _Toy(LeafSystem):
    """A controller with known rates: ẋ0 = y0 (= t), ẋ1 = −A x1; τ = [y0, x1]."""

    def __init__(self):
        super().__init__()
        index = self.DeclareContinuousState(BasicVector([0.0, 1.0]))
        self._y = self.DeclareVectorInputPort("state", 4)
        self.DeclareVectorInputPort("reference", 6)
        self.DeclareVectorInputPort("tau_e", 2)
        self.DeclareVectorOutputPort(
            "tau", 2, lambda c, o: o.SetFromVector(
                [self._y.Eval(c)[0], c.get_continuous_state_vector().GetAtIndex(1)]))
        self.DeclareVectorOutputPort("diagnostics", len(DIAGNOSTICS),
                                     lambda c, o: o.SetFromVector(np.zeros(len(DIAGNOSTICS))))
        self.DeclareStateOutputPort("adaptive_state", index)
        self.DeclareVectorOutputPort("adaptive_state_derivative", 2, self._rate)

    def _rate(self, context, output):
        output.SetFromVector(self.EvalTimeDerivatives(context).CopyToVector())

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        derivatives.get_mutable_vector().SetFromVector([self._y.Eval(context)[0], -A * x[1]])


def _toy_simulator(period, delay=0.0, discretization="forward_euler"):
    builder = DiagramBuilder()
    sampled = builder.AddSystem(SampledController(_Toy(), period, delay, discretization))
    clock = builder.AddSystem(_Clock())
    builder.Connect(clock.get_output_port(), sampled.GetInputPort("state"))
    for name, size in (("reference", 6), ("tau_e", 2)):
        source = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        builder.Connect(source.get_output_port(), sampled.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    return simulator, sampled, sampled.GetMyContextFromRoot(simulator.get_mutable_context())


@pytest.mark.parametrize("scheme", ["forward_euler", "adams_bashforth2"])
def test_the_states_advance_by_the_documented_scheme(scheme):
    h, k = 0.01, 25
    simulator, sampled, context = _toy_simulator(h, discretization=scheme)
    simulator.AdvanceTo(k * h - 0.5 * h)  # samples 0 .. k−1 taken: x_k in the state
    x = sampled.GetOutputPort("adaptive_state").Eval(context)
    if scheme == "forward_euler":  # x0_k = Σ h·t_j = h²k(k−1)/2, x1_k = (1 − Ah)^k
        expected = [h * h * k * (k - 1) / 2, (1 - A * h) ** k]
    else:  # first step Euler's, then x0_k = h²(k² − 1)/2 (error −h²/2 against t²/2)
        x1 = [1.0, 1 - A * h]
        for _ in range(k - 1):
            x1.append(x1[-1] + h * (-1.5 * A * x1[-1] + 0.5 * A * x1[-2]))
        expected = [h * h * (k * k - 1) / 2, x1[k]]
    assert x == pytest.approx(expected, rel=1e-12)
    exact = [(k * h) ** 2 / 2, np.exp(-A * k * h)]
    # Second order beats first: the error of x0 is h²/2 with AB2, h²k/2 with Euler.
    assert abs(x[0] - exact[0]) == pytest.approx(h * h / 2 * (1 if scheme != "forward_euler"
                                                               else k), rel=1e-9)


@pytest.mark.parametrize("delay", [0.0, 0.004, 0.01])
def test_the_command_is_held_and_applied_after_the_compute_delay(delay):
    h = 0.01
    simulator, sampled, context = _toy_simulator(h, delay)
    tau = sampled.GetOutputPort("tau")
    for k in range(1, 6):
        t_k = k * h
        # Just before t_k + d the drives still hold τ_{k−1} (= [t_{k−1}, ·]) ...
        simulator.AdvanceTo(t_k + delay - 1e-6 if delay else t_k - 1e-6)
        assert tau.Eval(context)[0] == pytest.approx(t_k - h, abs=1e-12)
        # ... and from t_k + d on they apply τ_k, computed from the sample at t_k.
        simulator.AdvanceTo(t_k + delay + 1e-6)
        assert tau.Eval(context)[0] == pytest.approx(t_k, abs=1e-12)
    record = sampled.GetOutputPort("controller_sample").Eval(context)
    layout = sample_layout()
    assert record[layout["tau"]][0] == pytest.approx(record[layout["t"]][0], abs=1e-12)


def test_before_the_first_command_arrives_the_drives_hold_the_initial_one():
    simulator, sampled, context = _toy_simulator(0.01, 0.006)
    simulator.AdvanceTo(0.003)
    assert sampled.GetOutputPort("tau").Eval(context) == pytest.approx([0.0, 1.0])


# --- the closed loop --------------------------------------------------------------------------

SHORT = ["human_force.pulses=[{onset: 0.1, duration: 1.0, amplitude: [12.0, 6.0], "
         "rise_time: 0.1}]", "reshaping.settling_time=1.6", "controller.fit_samples=400"]
HORIZON = 0.4


def _run(*overrides, duration=HORIZON, **kwargs):
    return simulate(load_scenario("subject1", [*SHORT, *overrides]), duration=duration,
                    **kwargs)


@pytest.fixture(scope="module")
def continuous():
    return _run()


@pytest.fixture(scope="module")
def sampled_10khz():
    return _run("controller.update=sampled", "controller.sample_period=1e-4")


@pytest.fixture(scope="module")
def sampled_1khz():
    return _run("controller.update=sampled", "controller.sample_period=1e-3")


def _dq(a, b) -> float:
    return float(np.max(np.abs(a.signals["state"][:, :2] - b.signals["state"][:, :2])))


def test_a_fast_sampled_controller_approaches_the_continuous_one(continuous, sampled_10khz,
                                                                sampled_1khz):
    fine, coarse = _dq(sampled_10khz, continuous), _dq(sampled_1khz, continuous)
    assert fine < 1e-4  # the acceptance, here on 0.4 s (the 20 s figure: README)
    assert 0 < fine
    # First order in T_s (the zero-order hold): ten times the period, about ten times the gap.
    assert 5.0 < coarse / fine < 20.0
    # Both modes start from the same state and command (the initialization is shared).
    assert np.array_equal(sampled_10khz.signals["tau"][0], continuous.signals["tau"][0])


def test_the_closed_loop_integrator_no_longer_carries_the_controller(continuous, sampled_1khz):
    def continuous_states(result):
        return result.exo.diagram.CreateDefaultContext().num_continuous_states()

    assert continuous_states(continuous) == 1551
    assert continuous_states(sampled_1khz) == 9  # plant 4, impedance 4, stops 1


@pytest.mark.parametrize("kind", ["blf_nn", "blf_fixed", "pd_gravity", "computed_torque"])
def test_every_controller_kind_runs_sampled_with_a_held_command(kind):
    period, delay = 0.004, 0.001
    r = _run(f"controller.kind={kind}", "controller.update=sampled",
             f"controller.sample_period={period}", f"controller.compute_delay={delay}",
             duration=0.1, log_period=0.0005)
    t, tau = r.signals["t"], r.signals["tau_command"]
    jumps = t[1:][np.any(tau[1:] != tau[:-1], axis=1)]
    assert len(jumps) >= 20
    # τ changes only where a command arrives, t_k + d (the logger at an event time sees
    # the value before it, so a jump shows at the next log sample): at most 0.5 ms after.
    phase = np.mod(jumps - delay, period)
    assert np.all((phase > 0) & (phase <= 0.0005 + 1e-9)), jumps[:5]
    assert r.max_z1_norm < 0.3


def test_bad_values_exit_2_naming_the_field(capsys):
    cases = [("controller.sample_period=0", "controller.sample_period"),
             ("controller.sample_period=-0.001", "controller.sample_period"),
             ("controller.sample_period=1e-7", "controller.sample_period"),
             ("controller.compute_delay=0.006", "controller.compute_delay"),
             ("controller.compute_delay=-1e-3", "controller.compute_delay"),
             ("controller.discretization=rk4", "controller.discretization"),
             ("controller.update=digital", "controller.update")]
    for override, field in cases:
        argv = ["simulate", "--set", "controller.update=sampled", "--set", override,
                "--out", "never"]
        assert main(argv) == 2, override
        err = capsys.readouterr().err
        assert field in err and override in err, err
    # A compute delay needs a sampled controller; an encoder delay below half a sample
    # rounds to nothing and is refused.
    assert main(["simulate", "--set", "controller.compute_delay=0.001", "--out", "n"]) == 2
    assert "controller.update: sampled" in capsys.readouterr().err
    assert main(["simulate", "--set", "encoders.delay=0.001", "--out", "n"]) == 2
    assert "encoders.delay" in capsys.readouterr().err


def _claims(scenario, signals) -> tuple[dict, Verification]:
    v = verify(scenario, signals)
    return {c.id: c for c in v.claims}, v


def test_sampled_laws_are_re_derived_per_sample_and_the_proofs_are_na(sampled_1khz):
    claims, v = _claims(sampled_1khz.scenario, sampled_1khz.signals)
    for i in ("laws.tau", "laws.W_D", "laws.W_d", "laws.observer", "laws.filters",
              "laws.discrete_step", "sampling.instants", "sampling.hold", "consistency.z1",
              "theorem5.barrier"):
        assert claims[i].status == "pass", claims[i]
    assert claims["proof.V2dot_53"].status == "n/a"
    assert "sampled" in claims["proof.V2dot_53"].detail
    summary = v.quantities["sampling"]
    assert "laws.discrete_step" in summary["re_derived_per_sample"]
    assert "proof.cancel_D" in summary["not_applicable"]
    assert "theorem5.barrier" in summary["as_stated"]


def test_the_discrete_claims_see_a_wrong_scheme_and_a_wrong_record(sampled_1khz):
    scenario = sampled_1khz.scenario
    claimed = load_scenario("subject1", [*SHORT, "controller.update=sampled",
                                         "controller.sample_period=1e-3",
                                         "controller.discretization=adams_bashforth2"])
    s = dict(sampled_1khz.signals)
    s["sample_adaptive_state"] = np.hstack([s["sample_adaptive_state"],
                                            np.zeros_like(s["sample_adaptive_state"])])
    claims, _ = _claims(claimed, s)
    assert claims["laws.discrete_step"].status == "fail"
    # A record whose sampled state is not what the law was evaluated on.
    s = dict(sampled_1khz.signals)
    record = s["controller_sample"].copy()
    record[:, sample_layout()["state"].start + 3] += 1e-3  # q̇ of the elbow
    s["controller_sample"] = record
    claims, _ = _claims(scenario, s)
    assert claims["laws.tau"].status == "fail"
    assert claims["consistency.z1"].status == "pass"  # z1 uses q, not q̇


def test_the_encoders_delay_whole_samples_of_the_state():
    d, period = 2, 0.005
    r = _run(f"encoders.delay={d * period}", duration=0.2, log_period=period)
    s = r.signals
    # The logger at t_j sees the output of [t_{j−1}, t_j): the sample taken at t_{j−1−d}.
    lag = d + 1
    assert np.array_equal(s["measured_state"][lag:], s["state"][:-lag])
    assert np.max(np.abs(s["measured_state"][lag:] - s["state"][lag:])) > 1e-4


def test_a_sampled_controller_reads_the_samples_taken_at_its_instant():
    """Sample, then compute: at t_k the controller reads the encoders' sample of t_k − d
    (not the previous one still held) and the force sensor's sample of t_k."""
    d, period = 2, 0.005
    r = _run("controller.update=sampled", f"encoders.delay={d * period}", duration=0.2,
             log_period=period, weights_log_period=period)
    s, layout = r.signals, sample_layout()
    record = s["controller_sample"]
    assert np.allclose(s["t_adaptive"], s["t"]) and len(s["t"]) > 30
    # The logger at t_j sees the record of the sample at t_{j−1}: its state is q(t_{j−1−d}).
    k = np.flatnonzero(record[:, layout["count"]][:, 0] > 0)[3:]
    t_k = record[k, layout["t"]][:, 0]
    j = np.round(t_k / period).astype(int)
    assert np.array_equal(j, k - 1)
    assert np.array_equal(record[k, layout["state"]], s["state"][j - d])
    # Its τ_e is J(q_measured)ᵀ of the force sampled at t_k, which F_measured holds on
    # [t_k, t_{k+1}) (so the logger shows it at t_{k+1}), not the one held before t_k.
    kin = r.exo.kinematics
    expected = np.array([kin.jacobian(s["state"][i - d, :2]).T @ s["F_measured"][i + 1]
                         for i in j])
    assert np.allclose(record[k, layout["tau_e"]], expected, rtol=1e-12, atol=1e-12)
    stale = np.array([kin.jacobian(s["state"][i - d, :2]).T @ s["F_measured"][i] for i in j])
    assert np.max(np.abs(record[k, layout["tau_e"]] - stale)) > 1e-3

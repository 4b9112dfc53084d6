"""The claims that re-derive the reference chain (``verification.reference``), the impedance
model (8) (``verification.impedance``), the prior fit, Theorem 3's rate two-sided and
``summary.json``'s consistency: each passes on a correct run and fails on the signal edit or
the defect it is meant to see.

The run: 1 s of subject 1 pushed from 0.05 s for 0.6 s, windows of 0.4 s re-latched every
0.2 s, so it has latches, re-latches, frozen pieces and window ends (live and frozen).
"""

import copy
import dataclasses
import json
import shutil

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump, yaml_load

from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.cli import main
from drake_exo.laws.law_set import PAPER_LAWS
from drake_exo.results.reader import latch_times, load_results
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification import reference as ref
from drake_exo.verification.consistency import summary_claims
from drake_exo.verification.impedance import impedance_claims
from drake_exo.verification.law_claims import prior_claims
from drake_exo.verification.reshape_oracle import ExactWindow
from drake_exo.verification.reshaping import pdnn_claims

RUN = ["--set", "human_force.pulses=[{onset: 0.05, duration: 0.6, amplitude: [10.0, 4.0], "
       "rise_time: 0.1}]", "--set", "reshaping.delta=0.04", "--set",
       "reshaping.relatch_interval=0.2", "--set", "controller.fit_samples=400",
       "--duration", "1.0", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def relatch_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("relatch") / "run"
    assert main(["simulate", *RUN, "--out", str(out)]) == 0
    scenario, signals, summary = load_results(out, with_summary=True)
    return out, scenario, signals, summary


def _by_id(claims):
    return {c.id: c for c in claims}


def _edited(signals: dict, **changes) -> dict:
    out = {k: v.copy() for k, v in signals.items()}
    out.update(changes)
    return out


def test_the_run_has_every_kind_of_event(relatch_run):
    _, scenario, s, _ = relatch_run
    events = ref.reshaper_events(scenario, s)
    assert len(events.latches) == 3 and len(events.frozen) == 2
    # Latched 0.2 s apart; ends: the first (frozen) at the third latch, the second (frozen),
    # the third (live).
    assert np.allclose(np.diff(events.latches), 0.2)
    assert np.allclose(events.ends, events.latches + 0.4)
    assert events.ends[0] == pytest.approx(events.latches[2])


def test_reference_claims_pass_on_the_correct_run(relatch_run):
    _, scenario, s, _ = relatch_run
    claims = _by_id(ref.reference_claims(scenario, s))
    assert set(claims) == set(ref._IDS)
    failed = [c for c in claims.values() if c.status != "pass"]
    assert not failed, failed
    assert claims["reference.end_steps"].measured < 0.2  # 3 % of the tolerance band or less
    assert "2 ends" in claims["reference.end_steps"].detail


def _inside_windows(s, scenario):
    t, t_i = s["t"], s["latch_time"][:, 0]
    return (t_i >= 0) & (t > t_i) & (t <= t_i + scenario.reshaping.window)


@pytest.mark.parametrize("column, claim_id", [(0, "reference.curve"), (2, "reference.rates"),
                                              (4, "reference.rates")])
def test_curve_and_rates_fail_when_the_logged_reference_moves(relatch_run, column, claim_id):
    _, scenario, s, _ = relatch_run
    desired = s["desired"].copy()
    desired[_inside_windows(s, scenario), column] += 1e-6
    claims = _by_id(ref.reference_claims(scenario, _edited(s, desired=desired)))
    assert claims[claim_id].status == "fail", claims[claim_id]


def test_differences_fail_when_rates_are_not_derivatives(relatch_run):
    _, scenario, s, _ = relatch_run
    ts = s["t_sensor"]
    d = s["desired_sensor"].copy()
    d[:, 0] += 1e-4 * ts**2       # x_d moves, ẋ_d does not follow
    claims = _by_id(ref.reference_claims(scenario, _edited(s, desired_sensor=d)))
    assert claims["reference.differences.velocity"].status == "fail"
    assert claims["reference.differences.acceleration"].status == "pass"
    d = s["desired_sensor"].copy()
    d[:, 4] += 0.01                # ẍ_d offset, ẋ_d unchanged
    claims = _by_id(ref.reference_claims(scenario, _edited(s, desired_sensor=d)))
    assert claims["reference.differences.acceleration"].status == "fail"


def test_network_claim_matches_the_exact_network_and_fails_on_wrong_rates(relatch_run):
    _, scenario, s, _ = relatch_run
    cfg = scenario.reshaping
    n = cfg.num_waypoints
    # The oracle itself: ExactWindow's rates are the derivatives of its deformation.
    w = ExactWindow(0.1, np.array([5.0, 2.0]), cfg.alpha, n, cfg.delta, cfg.settling_time)
    h = 1e-7
    t = 0.1 + 0.004
    d = (w.deformation(t + h) - w.deformation(t - h)) / (2 * h)
    assert np.allclose(w.deformation_rates(t)[1], d, rtol=1e-5, atol=1e-9)
    cp = s["control_points"].copy()
    cp[:, 2 * n:4 * n] *= 1.01    # Ṗ 1 % off
    claims = _by_id(ref.reference_claims(scenario, _edited(s, control_points=cp)))
    assert claims["reference.network"].status == "fail"
    assert claims["reference.network"].measured == pytest.approx(1e-2, rel=0.1)


def test_network_claim_reads_the_window_up_to_its_end_not_the_end_sample(relatch_run):
    """At a window's end the sample holds what the past-end policy made of it (run_past:
    no deformation): the network claim compares only the samples inside the window."""
    _, scenario, s, _ = relatch_run
    t_i = ref.reshaper_events(scenario, s).latches[-1]
    end = int(np.argmin(np.abs(s["t"] - (t_i + scenario.reshaping.window))))
    assert np.isclose(s["t"][end], t_i + scenario.reshaping.window) and end < len(s["t"]) - 1
    for k, status in ((end, "pass"), (end - 1, "fail")):
        cp = s["control_points"].copy()
        cp[k] = 0.0
        claims = _by_id(ref.reference_claims(scenario, _edited(s, control_points=cp)))
        assert claims["reference.network"].status == status, k


def test_latched_force_fails_when_the_window_latched_another_sample(relatch_run):
    _, scenario, s, _ = relatch_run
    force = s["latched_force"].copy()
    force[_inside_windows(s, scenario)] += 0.1
    claims = _by_id(ref.reference_claims(scenario, _edited(s, latched_force=force)))
    assert claims["reference.latched_force"].status == "fail"
    # The same folder read as if the reshaper had decided on the other sample fails too.
    other = "current" if scenario.reshaping.latch_sample == "previous" else "previous"
    swapped = dataclasses.replace(scenario, reshaping=dataclasses.replace(
        scenario.reshaping, latch_sample=other))
    assert _by_id(ref.reference_claims(swapped, s))["reference.latched_force"].status == "fail"


def _shifted_after(s, t0, dx=0.0, dv=0.0):
    """desired_sensor with a jump dx in x_d (C⁰) or dv in ẋ_d (C¹, x_d following) at t0."""
    ts, d = s["t_sensor"], s["desired_sensor"].copy()
    after = ts > t0 + 1e-9
    d[after, 0] += dx + dv * (ts[after] - t0)
    d[after, 2] += dv
    return d


@pytest.mark.parametrize("kind", ["position", "velocity"])
def test_continuity_fails_on_a_jump_at_a_relatch(relatch_run, kind):
    """Jumps of 0.1 mm and 5 cm/s (an unpinned waypoint 1 of this run's 0.4 s windows would
    give (N − 1)/Δt · P_1 ≈ 0.5 m/s): the bounds are h²A/2 and hA with A ≈ 3.6 m/s² here."""
    _, scenario, s, _ = relatch_run
    t0 = float(latch_times(s["latch_time"])[1])
    d = _shifted_after(s, t0, **({"dx": 1e-4} if kind == "position" else {"dv": 5e-2}))
    claims = _by_id(ref.reference_claims(scenario, _edited(s, desired_sensor=d)))
    assert claims[f"reference.continuity.{kind}"].status == "fail"


def test_end_steps_fail_when_the_step_is_not_the_documented_one(relatch_run):
    _, scenario, s, _ = relatch_run
    ts, d = s["t_sensor"], s["desired_sensor"].copy()
    end = float(ref.reshaper_events(scenario, s).ends[-1])
    d[ts > end + 1e-9, 4] += 0.2    # ẍ_d after the live window's end
    claims = _by_id(ref.reference_claims(scenario, _edited(s, desired_sensor=d)))
    assert claims["reference.end_steps"].status == "fail"


def test_impedance_claims(relatch_run):
    _, scenario, s, _ = relatch_run
    claims = _by_id(impedance_claims(scenario, s))
    assert all(c.status == "pass" for c in claims.values()), claims
    r = s["reference_sensor"].copy()
    r[:, 4] += 1e-3                              # ẍ_r not (8)'s
    assert _by_id(impedance_claims(scenario, _edited(s, reference_sensor=r)))[
        "impedance.model_8"].status == "fail"
    heavier = dataclasses.replace(scenario, impedance=dataclasses.replace(
        scenario.impedance, inertia=[2.2, 2.2]))  # the folder documents another M
    assert _by_id(impedance_claims(heavier, s))["impedance.model_8"].status == "fail"
    r = s["reference_sensor"].copy()
    r[:, 0] += 2e-3 * s["t_sensor"]              # x_r drifting from ∫ẋ_r
    assert _by_id(impedance_claims(scenario, _edited(s, reference_sensor=r)))[
        "impedance.integration"].status == "fail"


def test_integration_claim_against_an_independent_integration():
    """impedance._propagators against scipy's solve_ivp of m ë + d ė + k e = F."""
    import scipy.integrate

    from drake_exo.verification.impedance import _propagators

    m, d, k, h, F = 2.0, 60.0, 400.0, 0.005, 3.0
    sol = scipy.integrate.solve_ivp(lambda _, z: [z[1], (F - d * z[1] - k * z[0]) / m],
                                    (0.0, h), [0.01, -0.2], rtol=1e-12, atol=1e-14)
    Phi, Gam = _propagators(m, d, k, h, True)
    assert np.allclose(Phi @ [0.01, -0.2] + Gam[:, 0] * F, sol.y[:, -1], rtol=1e-9,
                       atol=1e-13)


def test_prior_claims_fail_on_a_fit_to_another_model(relatch_run):
    _, scenario, s, _ = relatch_run
    plant = PlantModel.of_subject(scenario.subject)
    assert all(c.status == "pass" for c in prior_claims(scenario, s, plant))
    heavier = dataclasses.replace(scenario, subject=dataclasses.replace(
        scenario.subject, mass_scale=1.0, name="subject3"))  # the folder names a lighter one
    failed = {c.id for c in prior_claims(heavier, s, plant) if c.status == "fail"}
    assert {"prior.D", "prior.G"} <= failed


def test_theorem3_rate_is_two_sided(relatch_run):
    _, scenario, s, _ = relatch_run
    claims = _by_id(pdnn_claims(scenario, s)[0])
    assert claims["theorem3.rate_match"].status == "pass"
    assert claims["theorem3.rate_match"].measured < 1e-2
    for power in (2.0, 0.5):   # the gap decaying twice as fast, or half as fast
        gap = s["gap"] ** power
        c = _by_id(pdnn_claims(scenario, _edited(s, gap=gap))[0])["theorem3.rate_match"]
        assert c.status == "fail", (power, c)


def test_a_network_with_twice_the_documented_lambda_fails(tmp_path):
    """A defect, not an edit: λ doubled in the reshaper while the scenario documents the
    settling time (0.2 s, 3 windows latched on a short push)."""
    scenario = load_scenario("subject1", [
        "human_force.pulses=[{onset: 0.05, duration: 0.15, amplitude: [10.0, 4.0], "
        "rise_time: 0.05}]", "duration=0.2", "controller.fit_samples=400",
        "reshaping.past_end_policy=run_past"])
    laws = dataclasses.replace(PAPER_LAWS, pdnn_lambda=lambda qp, ts: 2.0
                               * PAPER_LAWS.pdnn_lambda(qp, ts))
    s = simulate(scenario, laws=laws).signals
    claims = _by_id(pdnn_claims(scenario, s)[0] + ref.reference_claims(scenario, s))
    assert claims["theorem3.rate_match"].status == "fail"
    assert claims["reference.network"].status == "fail"


def _summary_ids(scenario, s, summary):
    return {c.id: c for c in summary_claims(scenario, s, summary)}


def test_summary_consistency_is_two_sided(relatch_run):
    _, scenario, s, summary = relatch_run
    assert all(c.status == "pass" for c in _summary_ids(scenario, s, summary).values())
    for value, claim_id in ((float("nan"), "max_z1_norm"), (0.5, "max_z1_norm_above"),
                            (0.0, "max_z1_norm")):
        edited = copy.deepcopy(summary)
        edited["max_z1_norm"] = value
        c = _summary_ids(scenario, s, edited)[f"consistency.summary.{claim_id}"]
        assert c.status == "fail", (value, c)
    for key, value in (("pdnn_max_gap", 0.5), ("real_time_factor", 1e6)):
        edited = copy.deepcopy(summary)
        edited[key] = value
        assert _summary_ids(scenario, s, edited)[f"consistency.summary.{key}"].status == "fail"
    for section, key, value in (("scenario", "controller_kind", "pd_gravity"),
                                ("scenario", "seed", 7), ("integrator", "name", "radau3")):
        edited = copy.deepcopy(summary)
        edited[section][key] = value
        c = _summary_ids(scenario, s, edited)["consistency.summary.scenario"]
        assert c.status == "fail" and key in c.detail, (key, c)


def test_verify_fails_a_folder_whose_scenario_was_edited_after_the_run(relatch_run, tmp_path):
    out, *_ = relatch_run
    bad = tmp_path / "bad"
    shutil.copytree(out, bad, ignore=shutil.ignore_patterns("verification"))
    tree = yaml_load(filename=str(bad / "scenario.yaml"))
    tree["subject"]["name"] = "subject3"
    (bad / "scenario.yaml").write_text(yaml_dump(tree))
    assert main(["verify", str(bad), "--out", str(tmp_path / "report")]) == 1
    report = json.loads((tmp_path / "report" / "verification.json").read_text())
    failed = {c["id"] for c in report["claims"] if c["status"] == "fail"}
    assert "consistency.summary.scenario" in failed


@pytest.mark.parametrize("latch_sample, latch_time", [("current", 0.10), ("previous", 0.11)])
def test_event_order_sample_then_decide(latch_sample, latch_time):
    """The check at 0.10 s shares its instant with a sensor sample. A push that reaches the
    sensor between its samples at 0.095 s and 0.10 s (ideal sensor: no noise, deadband or
    filter) latches at 0.10 s when the check decides on the sample taken there (``current``,
    sample then decide) and one check later on the held one (``previous``)."""
    scenario = load_scenario("subject1", [
        "human_force.pulses=[{onset: 0.097, duration: 0.2, amplitude: [10.0, 0.0], "
        "rise_time: 0.001}]", "human_force.sensor.noise_std=[0.0, 0.0]",
        "human_force.sensor.deadband=0.0", "human_force.sensor.cutoff_frequency=0.0",
        f"reshaping.latch_sample={latch_sample}", "reshaping.past_end_policy=run_past",
        "duration=0.15", "controller.fit_samples=400"])
    s = simulate(scenario).signals
    assert latch_times(s["latch_time"]) == pytest.approx([latch_time])
    events = ref.reshaper_events(scenario, s)
    c = ref._latched_force_claim(scenario, s, events)
    assert c.status == "pass" and c.measured == 0.0
    assert s["latched_force"][-1, 0] == pytest.approx(10.0, rel=1e-3)

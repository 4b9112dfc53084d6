"""drake_exo.verification on one short simulated run (generated once per session).

The run: subject 1, one 10 N push at 0.3 s (one PDNN window that lasts past the time the
exact network needs for 1e-4), a small disturbance, integrator accuracy 1e-6 (at the
default 1e-4 the PDNN state, a few centimetres, is integrated with ~1e-4 absolute error and
Theorem 3's 1e-4 gap is out of reach; see the report).
"""

import json
import shutil
import textwrap

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump, yaml_load

from drake_exo import lyapunov as ly
from drake_exo.results import ResultsWriter, summarize
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification import load_results, run_verification, verify

SCENARIO = textwrap.dedent("""\
    description: "verification test: one early push"
    human_force:
      kind: pulses
      pulses:
        - {onset: 0.3, duration: 0.6, amplitude: [10.0, 0.0], rise_time: 0.2}
    reshaping:
      relatch_interval: 5.0
    disturbance:
      amplitude: [0.5, 0.3]
    simulator:
      accuracy: 1.0e-6
    duration: 1.45
    """)


@pytest.fixture(scope="session")
def good_run(tmp_path_factory):
    """A results folder of a correct short run, written by the same code as the CLI."""
    root = tmp_path_factory.mktemp("verification")
    (root / "scenario.yaml").write_text(SCENARIO)
    result = simulate(load_scenario(root / "scenario.yaml"))
    writer = ResultsWriter(root / "run")
    writer.write(result, summarize(result))
    return writer.commit()


@pytest.fixture(scope="session")
def good_verification(good_run):
    code = run_verification(good_run)
    report = json.loads((good_run / "verification" / "verification.json").read_text())
    return code, report


def _claims(report):
    return {c["id"]: c for c in report["claims"]}


def test_correct_run_passes(good_verification, good_run):
    code, report = good_verification
    failed = [c for c in report["claims"] if c["status"] == "fail"]
    assert code == 0, failed
    claims = _claims(report)
    for cid in ("theorem5.barrier", "theorem4.K_d", "theorem4.kappa", "(62)", "(66)",
                "omega.z1", "omega.W", "theorem3.settle", "theorem3.fine",
                "theorem3.residual", "theorem3.rate"):
        assert claims[cid]["status"] == "pass", claims[cid]
    for name in ("verification.md", "barrier.png", "lyapunov.png", "pdnn.png"):
        assert (good_run / "verification" / name).is_file()


def test_injected_barrier_violation_fails(good_run, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(good_run, bad, ignore=shutil.ignore_patterns("verification"))
    with np.load(bad / "signals.npz") as data:
        signals = {k: data[k] for k in data.files}
    k = len(signals["t"]) // 2
    signals["state"][k, 0] = signals["q_r"][k, 0] + 0.31  # ‖z1‖ >= k_d = 0.3
    np.savez_compressed(bad / "signals.npz", **signals)
    assert run_verification(bad, tmp_path / "out", plots=False) == 1
    claims = _claims(json.loads((tmp_path / "out" / "verification.json").read_text()))
    assert claims["theorem5.barrier"]["status"] == "fail"
    assert claims["theorem5.barrier"]["measured"] >= 0.3


def test_gains_breaking_theorem4_fail(good_run, tmp_path):
    bad = tmp_path / "gains"
    shutil.copytree(good_run, bad, ignore=shutil.ignore_patterns("verification"))
    tree = yaml_load(filename=str(bad / "scenario.yaml"))
    tree["controller"]["K_d"] = [1.5, 10.0]  # K_d − 2I not positive definite
    (bad / "scenario.yaml").write_text(yaml_dump(tree))
    assert run_verification(bad, tmp_path / "out", plots=False) == 1
    claims = _claims(json.loads((tmp_path / "out" / "verification.json").read_text()))
    assert claims["theorem4.K_d"]["status"] == "fail"
    assert claims["theorem4.K_d"]["measured"] == pytest.approx(-0.5)
    assert claims["theorem4.kappa"]["status"] == "fail"


def test_fitted_weights_reproduce_true_model(good_run, good_verification):
    """W*ᵀS against M, C, G of an independently built true plant, on the visited states."""
    _, report = good_verification
    fits = report["quantities"]["fits"]
    for name in ("D", "C", "G"):
        assert fits[name]["relative_rms"] < 0.01, fits[name]
        assert fits[name]["samples"] > 100
    scenario, s = load_results(good_run)
    plant = ly.TruePlant(scenario.subject)
    q = s["state"][::7, :2]
    qd = s["state"][::7, 2:]
    # The Christoffel C of the verifier reproduces Drake's bias term C(q, q̇)q̇.
    for x, v in zip(q, qd, strict=True):
        np.testing.assert_allclose(plant.coriolis_matrix(x, v) @ v, plant.bias(x, v),
                                   atol=1e-7)
    # The true plant carries the subject: heavier with mass_scale.
    heavier = ly.TruePlant(type(scenario.subject)(name=scenario.subject.name,
                                                  mass_scale=1.2))
    assert heavier.mass(q[0])[0, 0] > plant.mass(q[0])[0, 0]


def test_lyapunov_functions_are_consistent(good_run):
    scenario, s = load_results(good_run)
    v = verify(scenario, s)
    L = v.series["lyapunov"]
    assert np.all(L["V1"] >= 0.5 * v.series["barrier"]["z1_norm"] ** 2 - 1e-15)  # (32) ≥ ½‖z1‖²
    assert np.all(L["V2"] >= L["V1"]) and np.all(L["V3"] >= L["V2"])  # (38), (54)

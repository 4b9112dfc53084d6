"""The worked example analysis/examples/custom_controller.py, run as the README's
"Extending" section runs it (``drake-exo simulate --set controller.kind=...`` from the
checkout, then ``drake-exo verify``), and its law re-derived from the logged signals."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.cli import main
from drake_exo.results.reader import load_results

REPO = Path(__file__).resolve().parents[1]

KIND = "analysis/examples/custom_controller.py:PDIntegralGravity"
#: A tight integral limit, so that the anti-windup acts within the short run.
OPTIONS = "controller.options={K_i: [80.0, 40.0], limit: 0.002}"


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("example") / "custom"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(REPO)  # the README's command, from the checkout
        assert main(["simulate", "--out", str(out), "--set", f"controller.kind={KIND}",
                     "--set", OPTIONS, "--set", "human_force.pulses=[{onset: 0.1, duration: "
                     "1.0, amplitude: [12.0, 6.0], rise_time: 0.1}]", "--set",
                     "reshaping.past_end_policy=run_past", "--duration", "1.0",
                     "--quiet", "--no-figures"]) == 0
    return out, main(["verify", str(out)])


def test_the_example_is_short_and_outside_the_package():
    path = REPO / KIND.split(":")[0]
    assert len(path.read_text().splitlines()) <= 80
    assert "drake_exo" not in path.parent.parts


def test_the_example_runs_and_verify_passes(example_run):
    out, code = example_run
    assert code == 0
    claims = {c["id"]: c for c in json.loads(
        (out / "verification" / "verification.json").read_text())["claims"]}
    na = [i for i, c in claims.items() if c["status"] == "n/a"]
    for cid in ("laws.tau", "laws.W_C", "prior.D", "proof.V2dot_53", "proof.cancel_d",
                "theorem4.K2", "theorem4.lyapunov"):
        assert cid in na and "a user controller" in claims[cid]["detail"], cid
    for cid in ("theorem5.barrier", "theorem5.output_constraint", "theorem3.settle",
                "reference.network", "reshape.window", "impedance.integration",
                "joint_reference.position", "interaction.tau_e", "consistency.z1",
                "consistency.summary.scenario"):
        assert claims[cid]["status"] == "pass", (cid, claims[cid])


def test_the_logged_torque_is_the_examples_law(example_run):
    """τ = Ĝ(q) − K_p z1 − K_v ż1 − K_i sat(ζ) − τ_e at every sample of its state, with
    Ĝ from the MultibodyPlant (the example uses the closed form), K_p, K_v of pd_gravity
    (34 / 22, 3.3 / 2.1) and the options' K_i; ζ = ∫z1 dt until the limit, then held."""
    out, _ = example_run
    scenario, s = load_results(out)
    model = PlantModel.of_subject(dataclasses.replace(scenario.subject, mass_scale=1.0))
    zeta = s["adaptive_state"]
    y, r, e = s["state_adaptive"], s["joint_reference_adaptive"], s["tau_e_adaptive"]
    gravity = np.array([model.gravity(q) for q in y[:, :2]])
    tau = (gravity - np.array([34.0, 22.0]) * (y[:, :2] - r[:, :2])
           - np.array([3.3, 2.1]) * (y[:, 2:] - r[:, 2:4])
           - np.array([80.0, 40.0]) * np.clip(zeta, -0.002, 0.002) - e)
    np.testing.assert_allclose(s["tau_command_adaptive"], tau, rtol=0, atol=1e-9)
    # ζ integrates z1 (trapezoid at 100 Hz) while inside the limit, and is held at it
    t, z1 = s["t"], s["state"][:, :2] - s["q_r"]
    integral = np.concatenate([np.zeros((1, 2)), np.cumsum(
        0.5 * (z1[1:] + z1[:-1]) * np.diff(t)[:, None], axis=0)])
    for j in range(2):
        free = np.abs(np.interp(s["t_adaptive"], t, integral[:, j])) < 0.0015
        np.testing.assert_allclose(zeta[free, j], np.interp(s["t_adaptive"], t,
                                                            integral[:, j])[free],
                                   rtol=0, atol=2e-5)
    # the anti-windup acted: ζ reached the limit and stopped within one step's z1·h of it
    assert 0.002 <= np.max(np.abs(zeta)) <= 0.002 + 1e-4

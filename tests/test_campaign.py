"""A small Monte-Carlo campaign (4 short runs, 2 processes) through drake_exo.campaign."""

import json

import numpy as np

from drake_exo.campaign import CampaignSpec, run_campaign, sample_overrides
from drake_exo.scenario import load_scenario


def test_overrides_are_seeded_and_inside_the_barrier(tmp_path):
    spec = CampaignSpec(initial_error_fraction=0.5)
    a = [sample_overrides(spec, 0.3, np.random.default_rng(1)) for _ in range(2)]
    assert a[0] == a[1]
    for _ in range(20):
        overrides = sample_overrides(spec, 0.3, np.random.default_rng(_))
        scenario = load_scenario("subject1", overrides)  # validates ‖z1(0)‖ < k_d etc.
        assert 0.8 <= scenario.subject.mass_scale <= 1.2
        assert np.linalg.norm(scenario.initial_joint_error) <= 0.15
        assert len(scenario.human_force.pulses) == 1


def test_small_campaign_reports_pass_rate(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text("description: campaign test\nreshaping: {enabled: false}\n"
                    "duration: 0.8\n")
    spec = CampaignSpec(scenario=str(base), runs=4, duration=0.8, seed=3,
                        pulse_onset=(0.1, 0.3))
    summary = run_campaign(spec, tmp_path / "mc", workers=2, progress=False)
    assert summary["runs"] == 4
    assert summary["statuses"]["error"] == 0, json.loads(
        (tmp_path / "mc" / "campaign.json").read_text())["runs"]
    assert 0.0 <= summary["pass_rate"] <= 1.0
    barrier = summary["claims"]["theorem5.barrier"]
    assert barrier["passed"] + barrier["failed"] == 4
    assert barrier["worst_margin"] is not None
    assert (tmp_path / "mc" / "campaign.md").read_text().count("theorem5.barrier") == 1
    assert len((tmp_path / "mc" / "runs.csv").read_text().splitlines()) == 5

"""A campaign's per-run wall-time budget: a run past it is recorded with status ``timeout``
(and its overrides), the worker moves on, and the report counts the timeouts."""

import json

import numpy as np
import pytest

from drake_exo.campaign.report import STATUSES, markdown, summarize_runs
from drake_exo.campaign.runner import RECORDS, run_campaign
from drake_exo.campaign.spec import CampaignSpec, make_tasks
from drake_exo.campaign.worker import run_one
from drake_exo.config_io import ConfigError
from drake_exo.scenario import load_scenario
from drake_exo.simulation import WallTimeExceededError, simulate

QUICK = ("reshaping.past_end_policy=run_past", "controller.fit_samples=400",
         "reshaping.settling_time=1.6")


def _spec(**kwargs) -> CampaignSpec:
    return CampaignSpec(runs=2, duration=0.4, seed=3, pulse_onset=(0.05, 0.1),
                        extra_overrides=QUICK, **kwargs)


def test_simulate_stops_at_its_budget():
    scenario = load_scenario("subject1", list(QUICK))
    with pytest.raises(WallTimeExceededError) as e:
        simulate(scenario, duration=5.0, wall_time_budget=0.2)
    assert 0.0 <= e.value.sim_time < 5.0
    assert "wall-time budget of 0.2 s" in str(e.value)
    # Spent before the first step (the monitor also runs in Initialize): still a timeout,
    # not a failed run (it was recorded as barrier_broken before).
    with pytest.raises(WallTimeExceededError) as e:
        simulate(scenario, duration=5.0, wall_time_budget=1e-9)
    assert e.value.sim_time == 0.0


def test_a_run_past_its_budget_is_a_timeout_record_and_one_within_it_is_not():
    task = make_tasks(_spec(time_budget=0.05), None)[0]
    record = run_one(task)
    assert record["status"] == "timeout"
    assert record["overrides"] == task["overrides"] and record["key"] == task["key"]
    assert "budget" in record["message"] and record["sim_time_s"] < task["duration"]
    # The same run with the default budget (300 s here) completes and is verified, and
    # takes longer: the stopped one moved on without simulating or verifying the rest.
    ok = run_one(make_tasks(_spec(), None)[0])
    assert ok["status"] in ("ok", "claim_failed") and ok["claims"]
    assert record["wall_time_s"] < ok["wall_time_s"]


def test_the_budget_is_not_part_of_the_run_key():
    a, b = make_tasks(_spec(time_budget=1.0), None), make_tasks(_spec(), None)
    assert [t["key"] for t in a] == [t["key"] for t in b]
    assert a[0]["time_budget"] == 1.0 and b[0]["time_budget"] == 300.0
    assert CampaignSpec(duration=20.0).run_budget() == 1200.0


@pytest.mark.parametrize("budget", [0.0, -1.0, float("nan"), float("inf")])
def test_a_budget_must_be_positive_and_finite(budget):
    with pytest.raises(ConfigError, match="time_budget"):
        _spec(time_budget=budget).validate()


def test_the_report_counts_timeouts():
    records = [dict(index=0, key="a", overrides=["x=1"], status="timeout", claims={},
                    message="wall-time budget of 1 s exceeded at t = 0.5 s", wall_time_s=1.0),
               dict(index=1, key="b", overrides=["x=2"], status="ok",
                    claims={"theorem5.barrier": dict(status="pass", margin=0.2, measured=0.1,
                                                     bound=0.3)}, message="", wall_time_s=1.0)]
    summary = summarize_runs(records)
    assert "timeout" in STATUSES and summary["statuses"]["timeout"] == 1
    text = markdown(summary, "t", records)
    assert "Timeouts (stopped at the per-run wall-time budget): 1." in text
    assert "| 0 | `a` | timeout |" in text and "`x=1`" in text


def test_a_campaign_with_a_tiny_budget_records_every_run_as_a_timeout(tmp_path):
    out = tmp_path / "campaign"
    summary = run_campaign(_spec(time_budget=0.02), out, workers=1, keep_runs=False,
                           figures=False, progress=False)
    assert summary["statuses"]["timeout"] == 2 and summary["passed"] == 0
    records = [json.loads(line) for line in (out / RECORDS).read_text().splitlines()]
    assert sorted(r["index"] for r in records) == [0, 1]
    assert all(r["status"] == "timeout" and r["overrides"] for r in records)
    assert "Timeouts (stopped at the per-run wall-time budget): 2." in (
        out / "campaign.md").read_text()
    assert np.isclose(json.loads((out / "campaign.json").read_text())["summary"]["spec"][
        "time_budget"], 0.02)

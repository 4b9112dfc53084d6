"""The reading of a run's claims: a failed premise is not a violation; a failed conclusion
with every premise met is. The premises named must be claims verify emits."""

from drake_exo.campaign.report import markdown, summarize_runs
from drake_exo.results.reader import load_results
from drake_exo.verification.premises import PREMISE_PREFIXES, is_premise, run_reading
from drake_exo.verification.verify import verify


def test_every_premise_prefix_names_claims_of_a_real_report(short_results):
    scenario, signals = load_results(short_results)
    ids = [c.id for c in verify(scenario, signals).claims]
    for prefix in PREMISE_PREFIXES:
        assert any(i.startswith(prefix) for i in ids), prefix
    premises = [i for i in ids if is_premise(i)]
    # Ω0, the gain conditions and κ, the three fits and (61): the rest are conclusions.
    assert {"theorem5.initial", "fit.C", "(61).Kr", "theorem4.K1"} <= set(premises)
    assert not any(is_premise(i) for i in ("theorem5.barrier", "(62)", "laws.tau",
                                           "impedance.integration", "omega.z1"))


def test_run_reading_and_the_campaign_report():
    held = {"theorem5.initial": "pass", "fit.C": "pass", "(62)": "pass", "laws.tau": "n/a"}
    cases = [({}, "holds"),
             ({"fit.C": "fail"}, "premise not met, conclusions hold"),
             ({"fit.C": "fail", "(62)": "fail"}, "premise not met, a conclusion fails"),
             ({"(62)": "fail"}, "violation"),
             ({"laws.tau": "fail"}, "violation")]
    records = []
    for i, (changes, reading) in enumerate(cases):
        statuses = {**held, **changes}
        assert run_reading(statuses) == reading, changes
        records.append(dict(index=i, key=str(i), overrides=[], message="", wall_time_s=1.0,
                            status="ok" if not changes else "claim_failed",
                            claims={c: dict(status=s, margin=None)
                                    for c, s in statuses.items()}))
    summary = summarize_runs(records)
    assert {k: v["runs"] for k, v in summary["readings"].items()} == {
        "holds": 1, "premise not met, conclusions hold": 1,
        "premise not met, a conclusion fails": 1, "violation": 2}
    text = markdown(summary, "t", records)
    assert "- violation: 2, 40.0 %" in text and "| `fit.C` | premise |" in text

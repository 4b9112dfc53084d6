"""Monte-Carlo campaigns on Dask: draws, Wilson intervals, a local cluster, a real
``dask scheduler`` with two ``dask worker`` processes on localhost, and Ctrl-C + --resume."""

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from drake_exo.campaign.report import wilson_interval
from drake_exo.campaign.runner import load_records, run_campaign
from drake_exo.campaign.spec import CampaignSpec, make_tasks, sample_overrides
from drake_exo.config_io import ConfigError
from drake_exo.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DASK = str(Path(sys.executable).with_name("dask"))


def test_overrides_are_seeded_and_inside_the_barrier():
    spec = CampaignSpec(initial_error_fraction=0.5)
    a = [sample_overrides(spec, 0.3, np.random.default_rng(1)) for _ in range(2)]
    assert a[0] == a[1]
    for _ in range(20):
        overrides = sample_overrides(spec, 0.3, np.random.default_rng(_))
        scenario = load_scenario("subject1", overrides)  # validates ‖z1(0)‖ < k_d etc.
        assert 0.8 <= scenario.subject.mass_scale <= 1.2
        assert np.linalg.norm(scenario.initial_joint_error) <= 0.15
        assert len(scenario.human_force.pulses) == 1


def test_draw_spec_and_per_joint_disturbance():
    spec = CampaignSpec(disturbance_amplitude=(2.0, 1.0), pulse_count=2,
                        uniform=(("subject.mass_scale", 1.25, 1.3),))
    for seed in range(10):
        scenario = load_scenario("subject1",
                                 sample_overrides(spec, 0.3, np.random.default_rng(seed)))
        # The draw comes after the base draws, so it overrides the mass drawn first.
        assert 1.25 <= scenario.subject.mass_scale <= 1.3
        assert len(scenario.human_force.pulses) == 2
        assert 0 <= scenario.disturbance.amplitude[0] <= 2.0
        assert 0 <= scenario.disturbance.amplitude[1] <= 1.0


def test_run_keys_hash_the_overrides_not_the_index(tmp_path):
    spec = CampaignSpec(runs=5, seed=2)
    tasks = make_tasks(spec, tmp_path)
    assert len({t["key"] for t in tasks}) == 5
    # The first runs of a longer campaign of the same seed are the same runs, same keys.
    longer = make_tasks(CampaignSpec(runs=8, seed=2), tmp_path)
    assert [t["key"] for t in longer[:5]] == [t["key"] for t in tasks]
    # Another duration is another run.
    other = make_tasks(CampaignSpec(runs=5, seed=2, duration=1.0), tmp_path)
    assert not {t["key"] for t in other} & {t["key"] for t in tasks}


@pytest.mark.parametrize("k, n", [(0, 4), (4, 4), (3, 10), (480, 500), (1, 1)])
def test_wilson_interval_matches_scipy(k, n):
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


# --- campaigns through Dask (short runs: 0.3 s each, no figures) ------------------------------

SPEC = dict(runs=4, duration=0.3, seed=3, pulse_onset=(0.05, 0.15))


@pytest.fixture(scope="module")
def base_scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("campaign") / "base.yaml"
    path.write_text("description: campaign test\nreshaping: {enabled: false}\nduration: 0.3\n")
    return path


@pytest.fixture(scope="module")
def local_campaign(base_scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    summary = run_campaign(CampaignSpec(scenario=str(base_scenario), **SPEC), out, workers=2,
                           figures=False, progress=False)
    return out, summary


def test_local_cluster_campaign_reports_pass_rates(local_campaign):
    out, summary = local_campaign
    records = json.loads((out / "campaign.json").read_text())["runs"]
    assert summary["runs"] == 4
    assert summary["statuses"]["error"] == 0, records
    assert summary["executor"]["workers"] == 2
    barrier = summary["claims"]["theorem5.barrier"]
    assert barrier["passed"] + barrier["failed"] == 4
    assert barrier["worst_margin"] is not None
    assert tuple(barrier["wilson95"]) == pytest.approx(
        wilson_interval(barrier["passed"], 4))
    table = (out / "campaign.md").read_text()
    assert table.count("| `theorem5.barrier` |") == 1
    assert f"Barrier ‖z1‖ < k_d (Theorem 5): {barrier['passed']}/4 runs" in table
    assert len((out / "runs.csv").read_text().splitlines()) == 5
    assert len(load_records(out / "runs.jsonl")) == 4
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        f"run_{i:04d}" for i in range(4)]


def test_existing_records_need_resume(local_campaign, base_scenario):
    out, _ = local_campaign
    with pytest.raises(ConfigError, match="--resume"):
        run_campaign(CampaignSpec(scenario=str(base_scenario), **SPEC), out, workers=1,
                     figures=False, progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_until(done, procs, what: str, poll: float = 0.05) -> None:
    """Waits for the event ``done()`` as long as every process of ``procs`` runs: no clock
    limit (a loaded machine is slow, not wrong); a process that ends first fails the test."""
    while not done():
        for p in procs:
            if p.poll() is not None:
                out = p.communicate()[1] if p.stderr else ""
                pytest.fail(f"{what}: {p.args[:3]} ended with {p.returncode} first: {out}")
        time.sleep(poll)


@pytest.fixture
def dask_cluster():
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, waited for
    as long as they run (no clock limit: they start slowly on a loaded machine)."""
    from dask.distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                 "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

        clients = []

        def connected() -> bool:  # retried while the scheduler starts
            try:
                clients.append(Client(address, timeout="5s"))
            except OSError:
                return False
            return True

        _wait_until(connected, procs[:1], "the scheduler", poll=0.2)
        with clients[0] as client:
            _wait_until(lambda: len(client.nthreads()) >= 2, procs, "two workers", poll=0.2)
        yield address
    finally:
        # The workers (no nanny: no child processes) are killed outright, which is quick;
        # then the scheduler is asked to stop.
        for p in procs[1:]:
            p.kill()
            p.wait()
        procs[0].terminate()
        try:
            procs[0].wait(timeout=10)
        except subprocess.TimeoutExpired:
            procs[0].kill()
            procs[0].wait()


def test_scheduler_and_two_workers_match_the_local_run(dask_cluster, local_campaign,
                                                       base_scenario, tmp_path):
    """The first two runs of the local campaign's seed (the same keys), on two remote
    workers, give the same records."""
    local_out, local = local_campaign
    spec = dict(SPEC, runs=2)
    summary = run_campaign(CampaignSpec(scenario=str(base_scenario), **spec), tmp_path / "d",
                           scheduler=dask_cluster, keep_runs=False, figures=False,
                           progress=False)
    assert summary["executor"]["workers"] == 2
    remote = load_records(tmp_path / "d" / "runs.jsonl")
    here = load_records(local_out / "runs.jsonl")
    assert len(remote) == 2 and set(remote) <= set(here)
    for key, r in remote.items():
        h = here[key]
        assert (r["index"], r["status"]) == (h["index"], h["status"])
        assert r["max_z1_norm"] == pytest.approx(h["max_z1_norm"], rel=1e-9)
        assert r["claims"].keys() == h["claims"].keys()
        for cid, c in r["claims"].items():
            assert c["status"] == h["claims"][cid]["status"], cid
            if c["margin"] is not None:
                assert c["margin"] == pytest.approx(h["claims"][cid]["margin"], rel=1e-9,
                                                    abs=1e-12), cid
    assert sorted(r["index"] for r in remote.values()) == [0, 1]
    assert summary["statuses"]["error"] == local["statuses"]["error"] == 0


def test_sigint_then_resume_completes_without_repeating(base_scenario, tmp_path):
    """Waits on events (records on disk, the processes' exit), never on the clock: on a
    machine loaded tenfold each 0.3 s run takes tens of seconds. The one limit, on the
    interrupted process's exit, is a multiple of the time its own first runs took."""
    out = tmp_path / "mc"
    command = [sys.executable, str(ROOT / "analysis" / "monte_carlo.py"), "--out", str(out),
               "--scenario", str(base_scenario), "--runs", "4", "--duration", "0.3",
               "--seed", "11", "--workers", "1", "--onset", "0.05", "0.15", "--no-figures"]
    # SIGINT as a terminal gives it (a CI runner's background job inherits it ignored).
    start = time.monotonic()
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                         signal.SIG_DFL))
    records = out / "runs.jsonl"
    try:
        _wait_until(lambda: records.exists() and len(records.read_text().splitlines()) >= 2,
                    [first], "two finished runs")
        measured = time.monotonic() - start  # this machine, now: start-up and two runs
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=max(60.0, 10 * measured))
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 130, err
    assert "--resume" in err
    assert not (out / "campaign.md").exists()  # no summary that looks finished
    before = records.read_text().splitlines()
    assert 2 <= len(before) < 4
    second = subprocess.run([*command, "--resume"], capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    assert f"4 runs, {len(before)} already done, submitting {4 - len(before)}" in second.stderr
    after = records.read_text().splitlines()
    assert after[:len(before)] == before  # finished runs kept as they were
    keys = [json.loads(line)["key"] for line in after]
    assert len(keys) == 4 and len(set(keys)) == 4  # every run once: none repeated
    assert json.loads((out / "campaign.json").read_text())["summary"]["runs"] == 4


def _record(key: str, index: int) -> dict:
    return dict(key=key, index=index, overrides=[], status="ok", claims={}, message="",
                wall_time_s=0.5)


def test_a_record_cut_short_is_dropped_before_appending(tmp_path):
    from drake_exo.campaign.runner import RecordStream

    path = tmp_path / "runs.jsonl"
    path.write_text(json.dumps(_record("a", 0)) + '\n{"key": "b", "ind')  # crash mid-write
    assert set(load_records(path)) == {"a"}
    stream = RecordStream(path)
    stream.append(_record("c", 2))
    stream.close()
    assert set(load_records(path)) == {"a", "c"}
    assert path.read_text().count("\n") == 2


@pytest.mark.parametrize(("line", "reason"), [
    ('["not", "a", "record"]', "expected a JSON object"),
    ('{"key": "a", "index": 0}', "'status' missing"),
    (json.dumps(dict(_record("a", 0), status="great")), "unknown status 'great'"),
    (json.dumps(dict(_record("a", 0), claims={"x": 1})), "claim 'x' has no status"),
])
def test_a_malformed_record_names_the_file_and_line(tmp_path, line, reason):
    path = tmp_path / "runs.jsonl"
    path.write_text(json.dumps(_record("z", 5)) + "\n" + line + "\n" + json.dumps(
        _record("y", 6)) + "\n")
    with pytest.raises(ConfigError, match="line 2") as e:
        load_records(path)
    assert reason in str(e.value) and str(path) in str(e.value)


def test_a_bad_draw_field_fails_before_anything_is_written(tmp_path):
    spec = CampaignSpec(runs=2, uniform=(("encoders.quantisation", 0.0, 1e-3),))
    with pytest.raises(ConfigError, match=r"--draw encoders\.quantisation=0,0\.001"):
        run_campaign(spec, tmp_path / "mc", workers=1, progress=False)
    assert not (tmp_path / "mc").exists()


def test_progress_counts_runs_failures_and_eta():
    import io

    from drake_exo.campaign.runner import CampaignProgress

    stream = io.StringIO()
    bar = CampaignProgress(total=5, done=1, failed=1, stream=stream)  # one resumed failure
    bar.start -= 20.0  # 20 s ago
    bar.update(dict(index=3, status="ok", wall_time_s=1.0))
    bar.update(dict(index=4, status="barrier_broken", wall_time_s=1.0))
    last = stream.getvalue().splitlines()[-1]
    assert "3/5 runs, 2 failed" in last
    assert "ETA 0:20" in last  # 2 new runs in 20 s, 2 left
    assert "run 4: barrier_broken" in last

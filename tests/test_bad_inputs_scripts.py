"""Bad inputs of the analysis scripts and of campaigns, table-driven as in
``test_bad_inputs.py``: each script goes through ``drake_exo.cli.run_guarded`` (exit 2 naming
the option, no traceback) and its ``--out`` follows ``drake_exo.results.folder`` (links
resolved, only an earlier output of the same kind replaced, nothing outside a new folder
changed: the sandbox's tree is compared byte for byte).

Every case is refused before a simulation or a cluster starts: a scheduler nobody listens
on is refused by its first connection attempt, which fails at once.
"""

import json
import socket
from pathlib import Path

import pytest
from bad_input_support import (
    check_case,
    copy_run,
    link,
    make_sandbox,
    run_entry,
    tree,
    write,
)

from drake_exo.results.folder import MARKER


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    return make_sandbox(tmp_path, monkeypatch)


def _free_port() -> int:
    """A port of 127.0.0.1 that nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _marked(box: Path, name: str, kind: str, files: dict | None = None) -> str:
    folder = box / name
    folder.mkdir()
    (folder / MARKER).write_text(json.dumps(dict(written_by="drake_exo", kind=kind,
                                                 version="0")))
    for file, text in (files or {"data.json": "{}\n"}).items():
        (folder / file).write_text(text)
    return str(folder)


def _mc(*argv) -> tuple[str, list[str]]:
    return ("monte_carlo", ["--out", "mc", "--runs", "2", "--duration", "0.2", *argv])


def _stress(*argv) -> tuple[str, list[str]]:
    return ("stress_campaign", ["--out", "mc", "--runs", "2", *argv])


def _digital(*argv) -> tuple[str, list[str]]:
    return ("digital_controller", ["--out", "dc", "--duration", "0.05", "--no-mechanism",
                                   *argv])


#: Every analysis script that writes a folder, with arguments that keep it cheap; the
#: policy cases below run each of them against the same targets.
WRITERS = {
    "baselines": ["--scenarios", "subject1", "--controllers", "pd_gravity", "--duration",
                  "0.05"],
    "benchmarks": ["--only", "B3", "--quick"],
    "digital_controller": ["--scenarios", "subject1", "--rates", "1000", "--delays-ms", "0",
                           "--duration", "0.05", "--no-mechanism", "--workers", "1"],
    "long_run": ["--duration", "1", "--growth-from", "0.5"],
    "lyapunov_boundedness": ["--scenarios", "subject1", "--duration", "0.05"],
    "monte_carlo": ["--runs", "1", "--duration", "0.2"],
    "mutation_study": ["--only", "flip_45", "--duration", "0.05"],
    "pdnn_convergence": [],
    "reproduce_figures": ["--duration", "0.05"],
    "reshaper_comparison": ["--scenarios", "subject1", "--reshapers", "none", "--duration",
                            "0.05", "--controllers", ""],
    "stress_campaign": ["--runs", "1"],
}

#: (target name, how to make it, words): what any --out of any writer must refuse.
TARGETS = [
    ("current-folder", lambda b, r: ".", ["--out", "current folder"]),
    ("a-user-file", lambda b, r: "notes.txt", ["--out", "not a folder"]),
    ("a-foreign-folder", lambda b, r: "mine", ["--out", "no .drake_exo marker"]),
    ("a-link-to-a-foreign-folder", lambda b, r: link(b, "out", b / "mine"),
     ["--out", "no .drake_exo marker"]),
    ("a-link-to-a-report-with-overwrite", lambda b, r: link(
        b, "out", _marked(b, "report", "verification")), ["--out", "earlier verification"]),
    ("a-results-folder-with-overwrite", lambda b, r: str(copy_run(r, b / "run")),
     ["--out", "earlier results output"]),
    ("a-link-loop", lambda b, r: link(b, "out", b / "out"), ["--out", "cannot be resolved"]),
]

#: long_run writes a results folder: it may replace an earlier one (--overwrite).
_SAME_KIND = {("long_run", "a-results-folder-with-overwrite")}
POLICY_CASES = [
    (f"{script}-out-{target}",
     lambda b, r, script=script, make=make: (script, ["--out", make(b, r), "--overwrite",
                                                      *WRITERS[script]]), 2, words)
    for script in WRITERS for target, make, words in TARGETS
    if (script, target) not in _SAME_KIND]

CASES = [
    # human_effort (a ZeroDivisionError traceback before; a null ratio now, exit 0: below)
    ("human-effort-scenario-is-a-folder", lambda b, r: ("human_effort", ["mine"]), 2,
     ["mine", "is a folder"]),
    ("human-effort-duration-negative", lambda b, r: ("human_effort", ["--duration", "-1"]), 2,
     ["--duration -1", "> 0"]),
    # long_run (tracebacks before)
    ("long-run-bad-scenario", lambda b, r: ("long_run", ["--out", "n", "--scenario",
                                                         "nosuch.yaml"]), 2,
     ["nosuch.yaml", "no such scenario file"]),
    ("long-run-duration-inf", lambda b, r: ("long_run", ["--out", "n", "--duration", "inf"]),
     2, ["--duration inf", "finite"]),
    ("long-run-growth-outside", lambda b, r: ("long_run", ["--out", "n", "--duration", "10",
                                                           "--growth-from", "30"]), 2,
     ["--growth-from", "(0, --duration 10)"]),
    ("long-run-log-period-zero", lambda b, r: ("long_run", ["--out", "n", "--duration", "10",
                                                            "--growth-from", "5",
                                                            "--weights-log-period", "0"]), 2,
     ["--weights-log-period", "> 0"]),
    # mutation_study (wrote into '.', a traceback on a file before)
    ("mutation-only-unknown", lambda b, r: ("mutation_study", ["--out", "n", "--only",
                                                               "flip_99"]), 2,
     ["--only", "flip_99", "known: flip_45"]),
    ("mutation-duration-inf", lambda b, r: ("mutation_study", ["--out", "n", "--duration",
                                                               "inf"]), 2,
     ["--duration", "finite"]),
    ("mutation-bad-scenario", lambda b, r: ("mutation_study", ["--out", "n", "--scenario",
                                                               write(b, "s.yaml", "- 1\n")]),
     2, ["s.yaml", "expected a mapping"]),
    # benchmarks (exit 0 with the error in its table before)
    ("benchmarks-set-bad-gain", lambda b, r: ("benchmarks", ["--out", "n", "--set",
                                                             "controller.k_d=-1"]), 2,
     ["--set controller.k_d=-1", "'controller.k_d'"]),
    ("benchmarks-only-unknown", lambda b, r: ("benchmarks", ["--out", "n", "--only", "B9"]),
     2, ["--only", "B9"]),
    # baselines
    ("baselines-duration-inf", lambda b, r: ("baselines", ["--out", "n", "--scenarios",
                                                           "subject1", "--duration", "inf"]),
     2, ["--duration inf", "finite"]),
    ("baselines-scenario-unknown", lambda b, r: ("baselines", ["--out", "n", "--scenarios",
                                                               "subject9"]), 2,
     ["--scenarios", "subject9"]),
    # reshaper_comparison (issue 22)
    ("reshapers-unknown", lambda b, r: ("reshaper_comparison", ["--out", "n", "--reshapers",
                                                                "qp"]), 2,
     ["--reshapers", "'qp'", "known: pdnn, exact_qp"]),
    ("reshapers-controller-duration-inf", lambda b, r: (
        "reshaper_comparison", ["--out", "n", "--controller-duration", "inf"]), 2,
     ["--controller-duration", "finite"]),
    ("reshapers-set-unknown-controller-kind", lambda b, r: (
        "reshaper_comparison", ["--out", "n", "--scenarios", "subject1", "--set",
                                "controller.kind=nosuch"]), 2,
     ["--set controller.kind=nosuch", "'controller.kind'", "unknown kind 'nosuch'"]),
    # campaigns: where they run
    ("mc-scheduler-nobody-listens", lambda b, r: _mc("--scheduler",
                                                     f"tcp://127.0.0.1:{_free_port()}"), 2,
     ["--scheduler", "tcp://127.0.0.1:", "no Dask scheduler answered", "refused"]),
    ("mc-scheduler-not-an-address", lambda b, r: _mc("--scheduler", "not a url"), 2,
     ["--scheduler", "'not a url'", "tcp://HOST:PORT"]),
    ("mc-scheduler-port-99999", lambda b, r: _mc("--scheduler", "tcp://127.0.0.1:99999"), 2,
     ["--scheduler", "port 99999", "1-65535"]),
    ("mc-scheduler-unknown-host", lambda b, r: _mc("--scheduler",
                                                   "tcp://no-such-host.invalid:8786"), 2,
     ["--scheduler", "unknown host"]),
    ("mc-connect-timeout-zero", lambda b, r: _mc("--scheduler", "tcp://127.0.0.1:8786",
                                                 "--connect-timeout", "0"), 2,
     ["--connect-timeout", "(0, 3600]"]),
    ("mc-workers-minus-one", lambda b, r: _mc("--workers", "-1"), 2,
     ["--workers", "[1, 256]", "-1"]),
    ("mc-workers-zero", lambda b, r: _mc("--workers", "0"), 2, ["--workers", "got 0"]),
    ("mc-runs-a-million", lambda b, r: _mc("--runs", "1000000"), 2, ["--runs", "100000"]),
    ("mc-disturbance-three-values", lambda b, r: _mc("--disturbance", "1", "2", "3"), 2,
     ["--disturbance", "one value or two"]),
    ("mc-out-in-proc", lambda b, r: ("monte_carlo", ["--out", "/proc/drake_exo_mc", "--runs",
                                                     "1"]), 2,
     ["--out", "/proc/drake_exo_mc"]),
    ("mc-resume-records-fifo", lambda b, r: _mc("--resume") if _fifo_records(b) else None,
     2, ["runs.jsonl", "is a FIFO"]),
    ("mc-resume-records-garbage", lambda b, r: _mc("--resume") if _marked(
        b, "mc", "campaign", {"runs.jsonl": '{"key": 1}\n{"key": "b"}\n'}) else None, 2,
     ["runs.jsonl", "line 1", "not a run record"]),
    ("mc-resume-another-kind", lambda b, r: _mc("--resume", "--overwrite") if copy_run(
        r, b / "mc") else None, 2, ["--out", "neither resumed nor replaced"]),
    # campaigns: the draw spec (OverflowError and blame on a random --set before)
    ("mc-draw-infinite", lambda b, r: _mc("--draw", "actuators.torque_lag=0,inf"), 2,
     ["--draw actuators.torque_lag=0,inf", "HIGH must be a finite number"]),
    ("mc-draw-nan", lambda b, r: _mc("--draw", "actuators.torque_lag=nan,1"), 2,
     ["--draw actuators.torque_lag=nan,1", "LOW must be a finite number"]),
    ("mc-draw-unordered", lambda b, r: _mc("--draw", "actuators.torque_lag=0.02,0"), 2,
     ["--draw actuators.torque_lag=0.02,0", "LOW <= HIGH"]),
    ("mc-draw-unknown-field", lambda b, r: _mc("--draw", "encoders.quantisation=0,1"), 2,
     ["--draw encoders.quantisation=0,1", "not a field of the scenario"]),
    ("mc-draw-integer-field", lambda b, r: _mc("--draw", "reshaping.num_waypoints=5,9"), 2,
     ["--draw reshaping.num_waypoints=5,9", "integer field"]),
    ("mc-draw-string-field", lambda b, r: _mc("--draw", "controller.kind=0,1"), 2,
     ["--draw controller.kind=0,1", "not a numeric scalar"]),
    ("mc-draw-list-without-count", lambda b, r: _mc("--draw", "controller.K1=1,2"), 2,
     ["--draw controller.K1=1,2", "FIELD[n]"]),
    ("mc-draw-count-zero", lambda b, r: _mc("--draw", "controller.K1[0]=1,2"), 2,
     ["--draw controller.K1[0]=1,2", "n in [1, 16]"]),
    ("mc-draw-bad-low-value", lambda b, r: _mc("--draw", "controller.k_d=-1,0.3"), 2,
     ["--draw controller.k_d=-1,0.3", "'controller.k_d'", "k_d > 0"]),
    ("mc-draw-malformed", lambda b, r: _mc("--draw", "actuators.torque_lag=1"), 2,
     ["--draw", "FIELD=LOW,HIGH"]),
    ("mc-set-bad-value", lambda b, r: _mc("--set", "controller.K1=[-1, 1]"), 2,
     ["--set controller.K1=[-1, 1]", "'controller.K1'"]),
    # the digital-controller sweep
    ("digital-rates-zero", lambda b, r: _digital("--rates", "200,0"), 2,
     ["--rates", "(0, 100000] Hz", "got 0"]),
    ("digital-rates-not-numbers", lambda b, r: _digital("--rates", "fast"), 2,
     ["--rates", "comma-separated numbers", "'fast'"]),
    ("digital-delay-negative", lambda b, r: _digital("--delays-ms", "-1"), 2,
     ["--delays-ms", "[0, 1000] ms", "got -1"]),
    ("digital-scenario-unknown", lambda b, r: _digital("--scenarios", "subject9"), 2,
     ["--scenarios", "subject9", "known: subject1"]),
    ("digital-duration-zero", lambda b, r: _digital("--duration", "0"), 2,
     ["--duration", "> 0"]),
    ("digital-workers-zero", lambda b, r: _digital("--workers", "0"), 2, ["--workers"]),
    ("digital-resume-a-campaign", lambda b, r: _digital("--resume") if _marked(
        b, "dc", "campaign") else None, 2, ["--out", "neither resumed nor replaced"]),
    # the stress campaign
    ("stress-duration-too-short", lambda b, r: _stress("--duration", "0.2"), 2,
     ["--duration", ">= 0.286 s", "got 0.2"]),
    ("stress-runs-zero", lambda b, r: _stress("--runs", "0"), 2, ["--runs", "[1, 100000]"]),
    ("stress-workers-minus-one", lambda b, r: _stress("--workers", "-1"), 2, ["--workers"]),
    ("stress-scheduler-not-an-address", lambda b, r: _stress("--scheduler", "localhost"), 2,
     ["--scheduler", "'localhost'"]),
]


def _fifo_records(box: Path) -> bool:
    import os

    os.mkfifo(Path(_marked(box, "mc", "campaign")) / "runs.jsonl")
    return True


ALL_CASES = CASES + POLICY_CASES


def test_the_table_is_large_enough():
    assert len(CASES) >= 40
    assert len(POLICY_CASES) == len(WRITERS) * len(TARGETS) - len(_SAME_KIND)
    assert len({c[0] for c in ALL_CASES}) == len(ALL_CASES)


@pytest.mark.parametrize(("setup", "code", "words"), [c[1:] for c in ALL_CASES],
                         ids=[c[0] for c in ALL_CASES])
def test_bad_input(setup, code, words, sandbox, short_results, capsys):
    check_case(setup, code, words, sandbox, short_results, capsys)


def test_human_effort_without_a_push_reports_no_ratio(sandbox, capsys):
    """No push within the run with reshaping off: the ratio is undefined (a
    ZeroDivisionError traceback before), reported as null with a note, exit 0."""
    before = tree(sandbox)
    assert run_entry(("human_effort", ["subject1", "--duration", "0.05"])) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "ratio is undefined" in captured.err
    result = json.loads(captured.out)
    assert result["effort_ratio_on_over_off"] is None
    assert result["reshaping_off"]["human_effort"] == 0.0
    assert tree(sandbox) == before


def test_a_port_that_is_not_a_scheduler_leaves_nothing(sandbox, capsys):
    """Something listens, but it is not a Dask scheduler (it never says a word, and Dask's
    client would wait for its handshake forever): exit 2 naming --scheduler once
    --connect-timeout has passed, nothing created."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)  # the kernel completes the connection; nobody ever answers
        port = server.getsockname()[1]
        before = tree(sandbox)
        got = run_entry(_mc("--scheduler", f"tcp://127.0.0.1:{port}",
                            "--connect-timeout", "1"))
    err = capsys.readouterr().err
    assert got == 2, err
    assert "Traceback" not in err
    assert f"--scheduler: tcp://127.0.0.1:{port}" in err and "said nothing" in err
    assert tree(sandbox) == before


def test_a_cluster_that_cannot_start_takes_its_folder_back(sandbox, capsys):
    """A listener that answers with bytes that are not Dask's passes the first probe; the
    Dask client then fails after the campaign folder was claimed: exit 2 naming
    --scheduler, and the folder is gone again."""
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.1)  # accept() wakes up to see whether the test is over
    port = server.getsockname()[1]
    over = threading.Event()

    def answer() -> None:
        while not over.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            with conn:
                conn.sendall(b"HTTP/1.0 200 OK\r\n\r\nnot a scheduler\n")

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    try:
        before = tree(sandbox)
        got = run_entry(_mc("--scheduler", f"tcp://127.0.0.1:{port}",
                            "--connect-timeout", "2"))
    finally:
        over.set()
        thread.join()
        server.close()
    err = capsys.readouterr().err
    assert got == 2, err
    assert "Traceback" not in err and f"--scheduler: tcp://127.0.0.1:{port}" in err
    assert "what answered is not a Dask scheduler" in err  # it got past the probe
    assert tree(sandbox) == before

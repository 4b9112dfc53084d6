"""Bad inputs of the commands that read a results folder or write one file: ``verify``,
``replay`` and ``diagram``, table-driven as in ``test_bad_inputs.py`` (exit code, the file
and array or option named, no traceback, the sandbox's tree unchanged byte for byte).

The results folders are copies of the shared short run, changed one array or file at a
time: non-finite, complex or boolean values, repeated or too few samples, wrong shapes,
files that are folders, FIFOs or devices. Every one is refused (exit 2) while reading, before
any claim is computed or any Meshcat server started: none reaches a Drake assertion.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from bad_input_support import TINY, check_case, copy_run, link, make_sandbox, tree, write

from drake_exo.cli import main
from drake_exo.results.folder import MARKER, file_kind
from drake_exo.results.replay import MAX_FORCE_SCALE


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    return make_sandbox(tmp_path, monkeypatch)


def _run(box: Path, run: Path, name: str = "run") -> Path:
    return copy_run(run, box / name)


def _signals(box: Path, run: Path, change) -> str:
    """A copy of the run whose signals.npz went through ``change(signals)``."""
    folder = _run(box, run)
    with np.load(folder / "signals.npz") as data:
        signals = {k: data[k] for k in data.files}
    change(signals)
    np.savez(folder / "signals.npz", **signals)
    return str(folder)


def _set(name: str, value_of):
    return lambda s: s.__setitem__(name, value_of(s[name]))


def _nan_at(a: np.ndarray, value: float = np.nan) -> np.ndarray:
    a = a.copy()
    a.flat[7] = value
    return a


def _first_rows(n_t: int, n_adaptive: int):
    """Keeps the first samples of each grid."""
    def change(s):
        t, ta = len(s["t"]), len(s["t_adaptive"])
        for k, a in s.items():
            s[k] = a[:n_adaptive] if a.shape[0] == ta and (
                k == "t_adaptive" or k.startswith("adaptive_state") or k.endswith(
                    "_adaptive")) else a[:n_t] if a.shape[0] == t else a
    return change


def _repeat_time(name: str, i: int):
    def change(s):
        s[name] = s[name].copy()
        s[name][i] = s[name][i - 1]
    return change


def _replace(box: Path, run: Path, name: str, make) -> str:
    """A copy of the run whose file ``name`` is replaced by ``make(path)``."""
    folder = _run(box, run)
    (folder / name).unlink()
    make(folder / name)
    return str(folder)


def _report(box: Path, name: str, kind: str) -> Path:
    folder = box / name
    folder.mkdir()
    (folder / MARKER).write_text(json.dumps(dict(written_by="drake_exo", kind=kind,
                                                 version="0")))
    (folder / "data.json").write_text("{}\n")
    return folder


def _edit_scenario(box: Path, run: Path, text_from) -> str:
    folder = _run(box, run)
    scenario = folder / "scenario.yaml"
    scenario.write_text(text_from(scenario.read_text()))
    return str(folder)


def _linked_report(box: Path, run: Path, target: Path) -> str:
    """A copy of the run whose ``verification`` is a link to ``target``."""
    folder = _run(box, run)
    link(box, "run/verification", target)
    return str(folder)


def _replay(box, run, *options) -> list[str]:
    return ["replay", str(_run(box, run)), "--out", "r.html", *options]


CASES = [
    # data loss before: RESULTS/verification a link to another results folder; --overwrite
    # onto a results folder or a campaign
    ("verify-default-report-links-to-results", lambda b, r: ["verify", _linked_report(
        b, r, _run(b, r, "other"))], 2,
     ["--out", "earlier results output", "not a verification one", "left untouched"]),
    ("verify-default-report-links-to-campaign", lambda b, r: ["verify", _linked_report(
        b, r, _report(b, "mc", "campaign"))], 2, ["--out", "earlier campaign output"]),
    ("verify-out-results-with-overwrite", lambda b, r: ["verify", str(_run(b, r)), "--out",
                                                        str(_run(b, r, "other")),
                                                        "--overwrite"], 2,
     ["--out", "other", "not a verification one"]),
    ("verify-out-link-to-results", lambda b, r: ["verify", str(_run(b, r)), "--overwrite",
                                                 "--out", link(b, "rep", _run(b, r, "other"))],
     2, ["--out", "not a verification one"]),
    ("verify-out-campaign-with-overwrite", lambda b, r: ["verify", str(_run(b, r)), "--out",
                                                         str(_report(b, "mc", "campaign")),
                                                         "--overwrite"], 2,
     ["--out", "campaign"]),
    ("verify-out-broken-link", lambda b, r: ["verify", str(_run(b, r)), "--out",
                                             link(b, "rep", b / "gone")], 2,
     ["--out", "does not exist"]),
    ("verify-out-symlink-loop", lambda b, r: ["verify", str(_run(b, r)), "--out",
                                              link(b, "loop", b / "loop")], 2,
     ["--out", "cannot be resolved"]),
    # values that simulate never writes (a Drake assertion or warnings before)
    ("verify-nan-state", lambda b, r: ["verify", _signals(b, r, _set("state", _nan_at))], 2,
     ["signals.npz", "'state'", "non-finite", "sample 1"]),
    ("verify-inf-tau", lambda b, r: ["verify", _signals(b, r, _set(
        "tau", lambda a: _nan_at(a, np.inf)))], 2, ["signals.npz", "'tau'", "inf"]),
    ("verify-nan-adaptive-state", lambda b, r: ["verify", _signals(b, r, _set(
        "adaptive_state", _nan_at))], 2, ["'adaptive_state'", "non-finite"]),
    ("verify-nan-time", lambda b, r: ["verify", _signals(b, r, _set("t", _nan_at))], 2,
     ["'t'", "non-finite"]),
    ("verify-complex-tau", lambda b, r: ["verify", _signals(b, r, _set(
        "tau", lambda a: a.astype(complex)))], 2, ["'tau'", "real numbers", "complex128"]),
    ("verify-boolean-gap", lambda b, r: ["verify", _signals(b, r, _set(
        "gap", lambda a: a > 0))], 2, ["'gap'", "real numbers", "bool"]),
    ("verify-text-array", lambda b, r: ["verify", _signals(b, r, _set(
        "residual", lambda a: a.astype(str)))], 2, ["'residual'", "real numbers"]),
    ("verify-object-array", lambda b, r: ["verify", _signals(b, r, _set(
        "residual", lambda a: a.astype(object)))], 2, ["signals.npz", "not a readable"]),
    # sample times
    ("verify-repeated-sample-time", lambda b, r: ["verify", _signals(b, r, _repeat_time(
        "t", 5))], 2, ["'t'", "increase strictly", "sample 5"]),
    ("verify-repeated-adaptive-time", lambda b, r: ["verify", _signals(b, r, _repeat_time(
        "t_adaptive", 3))], 2, ["'t_adaptive'", "increase strictly"]),
    ("verify-decreasing-time", lambda b, r: ["verify", _signals(b, r, _set(
        "t", lambda a: a[::-1].copy()))], 2, ["'t'", "increase strictly"]),
    ("verify-two-samples", lambda b, r: ["verify", _signals(b, r, _first_rows(2, 2))], 2,
     ["'t_adaptive'", "not one of the sample times"]),
    ("verify-one-sample", lambda b, r: ["verify", _signals(b, r, _first_rows(1, 1))], 2,
     ["'t'", "at least 2"]),
    ("verify-adaptive-off-grid", lambda b, r: ["verify", _signals(b, r, _set(
        "t_adaptive", lambda a: a + 0.003))], 2, ["'t_adaptive'", "not one of"]),
    # shapes
    ("verify-state-one-column", lambda b, r: ["verify", _signals(b, r, _set(
        "state", lambda a: a[:, 0].copy()))], 2, ["'state'", "4 columns"]),
    ("verify-state-three-dims", lambda b, r: ["verify", _signals(b, r, _set(
        "state", lambda a: a[:, :, None].copy()))], 2, ["'state'", "got shape (61, 4, 1)"]),
    ("verify-diagnostics-too-narrow", lambda b, r: ["verify", _signals(b, r, _set(
        "diagnostics", lambda a: a[:, :5].copy()))], 2, ["'diagnostics'", "columns"]),
    ("verify-adaptive-state-too-narrow", lambda b, r: ["verify", _signals(b, r, lambda s: [
        s.__setitem__(k, s[k][:, :10].copy()) for k in ("adaptive_state",
                                                         "adaptive_state_derivative")])], 2,
     ["'adaptive_state'", "1542 states"]),
    ("verify-derivative-width-differs", lambda b, r: ["verify", _signals(b, r, _set(
        "adaptive_state_derivative", lambda a: a[:, :-1].copy()))], 2,
     ["'adaptive_state_derivative'", "1542 columns"]),
    ("verify-signal-missing-x-d-star", lambda b, r: ["verify", _signals(
        b, r, lambda s: s.pop("x_d_star"))], 2, ["'x_d_star'", "missing"]),
    # files of the folder that are not regular files (misleading "no such file" before)
    ("verify-signals-is-a-folder", lambda b, r: ["verify", _replace(
        b, r, "signals.npz", Path.mkdir)], 2, ["signals.npz", "is a folder"]),
    ("verify-signals-is-a-fifo", lambda b, r: ["verify", _replace(
        b, r, "signals.npz", os.mkfifo)], 2, ["signals.npz", "is a FIFO"]),
    ("verify-signals-links-to-dev-zero", lambda b, r: ["verify", _replace(
        b, r, "signals.npz", lambda p: p.symlink_to("/dev/zero"))], 2,
     ["signals.npz", "not a regular file"]),
    ("verify-scenario-is-a-fifo", lambda b, r: ["verify", _replace(
        b, r, "scenario.yaml", os.mkfifo)], 2, ["scenario.yaml", "is a FIFO"]),
    ("verify-summary-is-a-folder", lambda b, r: ["verify", _replace(
        b, r, "summary.json", Path.mkdir)], 2, ["summary.json", "is a folder"]),
    ("verify-summary-broken-link", lambda b, r: ["verify", _replace(
        b, r, "summary.json", lambda p: p.symlink_to(p.parent / "gone"))], 2,
     ["summary.json", "no such file"]),
    ("verify-results-is-a-file", lambda b, r: ["verify", "notes.txt"], 2,
     ["notes.txt", "is not a folder"]),
    ("verify-scenario-alias", lambda b, r: ["verify", _edit_scenario(
        b, r, lambda t: "x: &x 1.0\ny: *x\n" + t)], 2, ["scenario.yaml", "aliases"]),
    ("verify-scenario-rbf-centres-40", lambda b, r: ["verify", _edit_scenario(
        b, r, lambda t: t.replace("rbf_centres_q: 2", "rbf_centres_q: 40"))], 2,
     ["scenario.yaml", "controller.rbf_centres_q", "[1, 6]"]),
    # replay: options and the target file
    ("replay-frame-rate-1e12", lambda b, r: _replay(b, r, "--frame-rate", "1e12"), 2,
     ["--frame-rate", "1e+12", "at most 100"]),
    ("replay-frame-rate-zero", lambda b, r: _replay(b, r, "--frame-rate", "0"), 2,
     ["--frame-rate", "> 0"]),
    ("replay-frame-rate-nan", lambda b, r: _replay(b, r, "--frame-rate", "nan"), 2,
     ["--frame-rate", "nan"]),
    ("replay-force-scale-negative", lambda b, r: _replay(b, r, "--force-scale", "-1"), 2,
     ["--force-scale", "(0, 1] m/N"]),
    ("replay-force-scale-huge", lambda b, r: _replay(b, r, "--force-scale", "1e9"), 2,
     ["--force-scale", f"(0, {MAX_FORCE_SCALE:g}]"]),
    ("replay-nan-state", lambda b, r: ["replay", _signals(b, r, _set("state", _nan_at)),
                                       "--out", "r.html"], 2, ["'state'", "non-finite"]),
    ("replay-repeated-time", lambda b, r: ["replay", _signals(b, r, _repeat_time("t", 2)),
                                           "--out", "r.html"], 2, ["'t'", "strictly"]),
    ("replay-out-a-user-file", lambda b, r: ["replay", str(_run(b, r)), "--out",
                                             write(b, "talk.html", "<p>my talk</p>\n")], 2,
     ["--out", "talk.html", "not an earlier replay", "--overwrite"]),
    ("replay-out-link-to-a-user-file", lambda b, r: ["replay", str(_run(b, r)), "--out",
                                                     link(b, "r.html", b / "notes.txt")], 2,
     ["--out", "r.html", "left untouched"]),
    ("replay-out-link-to-dev-null", lambda b, r: ["replay", str(_run(b, r)), "--out",
                                                  link(b, "r.html", "/dev/null")], 2,
     ["--out", "is a device"]),
    ("replay-out-fifo", lambda b, r: ["replay", str(_run(b, r)), "--out", str(
        b / "r.html") if os.mkfifo(b / "r.html") is None else ""], 2, ["--out", "is a FIFO"]),
    ("replay-out-broken-link", lambda b, r: ["replay", str(_run(b, r)), "--out",
                                             link(b, "r.html", b / "gone.html")], 2,
     ["--out", "does not exist"]),
    ("replay-out-in-proc", lambda b, r: ["replay", str(_run(b, r)), "--out",
                                         "/proc/drake_exo/r.html"], 2,
     ["--out", "/proc/drake_exo/r.html"]),
    ("replay-results-not-a-folder", lambda b, r: ["replay", "notes.txt", "--out", "r.html"],
     2, ["notes.txt", "is not a folder"]),
    # diagram: the target file
    ("diagram-out-a-user-file", lambda b, r: ["diagram", "--out",
                                              write(b, "fig.svg", "<svg>mine</svg>\n")], 2,
     ["--out", "fig.svg", "--overwrite"]),
    ("diagram-out-link-to-a-user-file", lambda b, r: ["diagram", "--out",
                                                      link(b, "d.png", b / "notes.txt")], 2,
     ["--out", "d.png", "left untouched"]),
    ("diagram-out-link-to-dev-null", lambda b, r: ["diagram", "--out",
                                                   link(b, "d.svg", "/dev/null")], 2,
     ["--out", "is a device"]),
    ("diagram-out-symlink-loop", lambda b, r: ["diagram", "--out", link(b, "d.svg",
                                                                        b / "d.svg")], 2,
     ["--out", "cannot be resolved"]),
]


def test_the_table_is_large_enough():
    assert len(CASES) >= 45
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(("setup", "code", "words"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input(setup, code, words, sandbox, short_results, capsys):
    err = check_case(setup, code, words, sandbox, short_results, capsys)
    assert ".partial" not in err  # a temporary file is never what the message names


def test_verify_replaces_only_its_own_report_through_a_link(sandbox, short_results):
    """RESULTS/verification a link to an earlier report elsewhere: that report is replaced
    (it is the same kind), the link and everything else stay as they were."""
    run = copy_run(short_results, sandbox / "run")
    assert main(["verify", str(run), "--out", "elsewhere"]) == 0
    (run / "verification").symlink_to(sandbox / "elsewhere")
    before = tree(sandbox)
    report = (sandbox / "elsewhere" / "verification.json").stat().st_ino
    assert main(["verify", str(run)]) == 0
    after = tree(sandbox)
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert all(k.startswith("elsewhere/") for k in changed), changed
    assert (sandbox / "elsewhere" / "verification.json").stat().st_ino != report  # written
    assert os.readlink(run / "verification") == str(sandbox / "elsewhere")
    assert json.loads((sandbox / "elsewhere" / MARKER).read_text())["kind"] == "verification"


def test_replay_file_policy(sandbox, short_results, capsys):
    """An earlier replay is replaced as is; a user's file only with --overwrite; nothing
    else in the sandbox changes."""
    run = str(copy_run(short_results, sandbox / "run"))
    options = ["--frame-rate", "10"]
    assert main(["replay", run, "--out", "r.html", *options]) == 0
    assert file_kind(sandbox / "r.html") == "replay"
    assert (sandbox / "r.html").read_text().startswith("<!DOCTYPE html>\n<!-- drake_exo-output")
    before = tree(sandbox)
    assert main(["replay", run, "--out", "r.html", *options]) == 0  # ours: replaced
    after = tree(sandbox)
    assert {k for k in before if before[k] != after.get(k)} <= {"r.html"}
    assert set(after) == set(before)
    talk = sandbox / "talk.html"
    talk.write_text("<p>mine</p>\n")
    assert main(["replay", run, "--out", str(talk), *options]) == 2
    assert talk.read_text() == "<p>mine</p>\n"
    assert main(["replay", run, "--out", str(talk), "--overwrite", *options]) == 0
    assert file_kind(talk) == "replay"
    capsys.readouterr()


@pytest.mark.parametrize("suffix", [".svg", ".png"])
def test_diagram_file_policy(sandbox, suffix):
    """The diagram carries its marker in either format; rendering it again replaces it,
    nothing else in the sandbox changes; a user's file needs --overwrite."""
    out = sandbox / f"d{suffix}"
    assert main(["diagram", "--depth", "1", "--out", str(out)]) == 0
    assert file_kind(out) == "diagram"
    before = tree(sandbox)
    assert main(["diagram", "--depth", "1", "--out", str(out)]) == 0
    assert set(tree(sandbox)) == set(before)
    if suffix == ".png":
        assert out.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    else:
        assert "<svg" in out.read_text()
    (sandbox / f"mine{suffix}").write_bytes(b"not ours")
    assert main(["diagram", "--depth", "1", "--out", f"mine{suffix}"]) == 2
    assert (sandbox / f"mine{suffix}").read_bytes() == b"not ours"


def test_simulate_overwrite_through_a_link_replaces_the_target_only(sandbox, short_results):
    """--out a link to an earlier results folder, with --overwrite: the folder it points to
    is replaced, the link is kept, and nothing else changes."""
    old = copy_run(short_results, sandbox / "old")
    (sandbox / "latest").symlink_to(old)
    before = tree(sandbox)
    assert main(["simulate", *TINY, "--overwrite", "--out", "latest"]) == 0
    after = tree(sandbox)
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert changed and all(k.startswith("old/") for k in changed), changed
    assert os.readlink(sandbox / "latest") == str(old)
    assert oct((sandbox / "old").stat().st_mode & 0o777) == oct(0o777 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

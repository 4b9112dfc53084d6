"""Bad inputs, table-driven: each case asserts the exit code, a message naming the field or
option, no traceback, and that nothing outside a new results folder was written or deleted.

Every case runs in-process through ``drake_exo.cli.main`` (or an analysis script's ``main``)
inside a sandbox folder that is also the working directory; the sandbox's tree (paths, kinds,
sizes, contents, link targets: ``bad_input_support.tree``) must be identical afterwards.
Cases are refused before any simulation starts, so the table runs in seconds; the few runs
that must start are 0.05 s long without figures. Interrupts (SIGINT, SIGTERM) need a real
process: they run as subprocesses. This module holds ``simulate`` and the files a scenario
names; ``test_bad_inputs_results.py`` verify, replay and diagram, and
``test_bad_inputs_scripts.py`` the analysis scripts and campaigns.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from bad_input_support import TINY, check_case, make_sandbox, tree
from bad_input_support import copy_run as _copy_run
from bad_input_support import link as _link
from bad_input_support import write as _write

from drake_exo.blocks.human_force import MAX_CSV_BYTES, MAX_PULSES, load_force_record
from drake_exo.cli import main
from drake_exo.config_io import MAX_CONFIG_BYTES, ConfigError
from drake_exo.resources import MODELS_DIR
from drake_exo.results.folder import MARKER, STAGING_MARKER
from drake_exo.results.writer import ResultsWriter
from drake_exo.scenario import MAX_DESCRIPTION, Scenario

_tree = tree


@pytest.fixture(scope="module")
def tiny_run(short_results) -> Path:
    """A real results folder (the shared short run): the template for the verify and --out
    cases, copied before any change."""
    return short_results


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """The working directory, with files of a user that must survive every case."""
    return make_sandbox(tmp_path, monkeypatch)


SCENARIO = (MODELS_DIR / "scenarios" / "subject1.yaml").read_text()

# (id, setup(box, tiny_run) -> argv, exit code, substrings the message must contain)
CASES = [
    # --out safety (defect 1)
    ("out-empty", lambda b, r: ["simulate", *TINY, "--out", ""], 2, ["--out", "empty"]),
    ("out-dot", lambda b, r: ["simulate", *TINY, "--out", "."], 2, ["--out", "current folder"]),
    ("out-dotdot", lambda b, r: ["simulate", *TINY, "--out", ".."], 2, ["--out", "above it"]),
    ("out-file", lambda b, r: ["simulate", *TINY, "--out", "notes.txt"], 2,
     ["--out", "not a folder"]),
    ("out-foreign-folder", lambda b, r: ["simulate", *TINY, "--out", "mine"], 2,
     ["--out", "no .drake_exo marker"]),
    ("out-earlier-results", lambda b, r: ["simulate", *TINY, "--out",
                                          str(_copy_run(r, b / "old"))], 2,
     ["--out", "--overwrite"]),
    ("out-foreign-with-overwrite", lambda b, r: ["simulate", *TINY, "--overwrite", "--out",
                                                 "mine"], 2, ["--out", "no .drake_exo"]),
    ("out-home", lambda b, r: ["simulate", *TINY, "--out", os.environ["HOME"]], 2,
     ["--out", "home folder"]),
    ("verify-out-dot", lambda b, r: ["verify", str(_copy_run(r, b / "run")), "--out", "."], 2,
     ["--out", "current folder"]),
    ("verify-out-is-the-results", lambda b, r: ["verify", str(_copy_run(r, b / "run")),
                                                "--out", "run", "--overwrite"], 2,
     ["--out", "would replace the results folder"]),
    ("verify-out-foreign", lambda b, r: ["verify", str(_copy_run(r, b / "run")), "--out",
                                         "mine"], 2, ["--out", "marker"]),
    ("diagram-out-pdf", lambda b, r: ["diagram", "--out", "x.pdf"], 2, ["--out", ".svg"]),
    ("diagram-out-no-suffix", lambda b, r: ["diagram", "--out", "x"], 2, ["--out", ".png"]),
    ("diagram-out-folder", lambda b, r: ["diagram", "--out", "mine.svg"] if
     (b / "mine.svg").mkdir() is None else [], 2, ["--out", "is a folder"]),
    ("replay-out-empty", lambda b, r: ["replay", str(_copy_run(r, b / "run")), "--out", ""],
     2, ["--out", ".html"]),
    ("replay-out-no-suffix", lambda b, r: ["replay", str(_copy_run(r, b / "run")), "--out",
                                           "replay"], 2, ["--out", "FILE.html"]),
    ("replay-out-folder", lambda b, r: ["replay", str(_copy_run(r, b / "run")), "--out",
                                        "mine.html"] if (b / "mine.html").mkdir() is None
     else [], 2, ["--out", "is a folder"]),
    ("baselines-out-dot", lambda b, r: ("baselines", ["--out", ".", "--duration", "0.05"]),
     2, ["--out", "current folder"]),
    # infinite, NaN, out-of-range numbers (defect 2), and the option that gave them (defect 5)
    ("duration-inf-yaml", lambda b, r: ["simulate", "--set", "duration=.inf", "--out", "n"],
     2, ["duration", "finite", "--set duration=.inf"]),
    ("duration-inf-option", lambda b, r: ["simulate", "--duration", "inf", "--out", "n"], 2,
     ["--duration inf", "'duration'", "finite"]),
    ("duration-nan-option", lambda b, r: ["simulate", "--duration", "nan", "--out", "n"], 2,
     ["--duration nan", "'duration'"]),
    ("duration-negative", lambda b, r: ["simulate", "--duration", "-1", "--out", "n"], 2,
     ["--duration -1", "> 0"]),
    ("duration-too-long", lambda b, r: ["simulate", "--duration", "1e9", "--out", "n"], 2,
     ["--duration 1e+09", "<= 86400"]),
    ("accuracy-nan", lambda b, r: ["simulate", "--set", "simulator.accuracy=.nan", "--out", "n"],
     2, ["simulator.accuracy"]),
    ("accuracy-inf", lambda b, r: ["simulate", "--set", "simulator.accuracy=.inf", "--out", "n"],
     2, ["simulator.accuracy", "finite"]),
    ("accuracy-option-zero", lambda b, r: ["simulate", "--accuracy", "0", "--out", "n"], 2,
     ["--accuracy 0", "simulator.accuracy", "> 0"]),
    ("accuracy-option-negative", lambda b, r: ["simulate", "--accuracy", "-1", "--out", "n"],
     2, ["--accuracy -1", "> 0"]),
    ("max-step-inf", lambda b, r: ["simulate", "--set", "simulator.max_step_size=.inf", "--out",
                                   "n"], 2, ["simulator.max_step_size", "finite"]),
    ("max-step-tiny", lambda b, r: ["simulate", "--set", "simulator.max_step_size=1e-9", "--out",
                                    "n"], 2, ["simulator.max_step_size", ">= 1e-06"]),
    ("integrator-option", lambda b, r: ["simulate", "--integrator", "rk4", "--out", "n"], 2,
     ["--integrator", "runge_kutta3", "radau3"]),
    ("integrator-yaml", lambda b, r: ["simulate", "--set", "simulator.integration_scheme=rk4",
                                      "--out", "n"], 2,
     ["simulator.integration_scheme", "runge_kutta3"]),
    ("reshaping-delta-inf", lambda b, r: ["simulate", "--set", "reshaping.delta=.inf", "--out",
                                          "n"], 2, ["reshaping.delta"]),
    ("settling-time-inf", lambda b, r: ["simulate", "--set", "reshaping.settling_time=.inf",
                                        "--out", "n"], 2, ["reshaping.settling_time", "finite"]),
    ("settling-time-tiny", lambda b, r: ["simulate", "--set", "reshaping.settling_time=1e-6",
                                         "--out", "n"], 2,
     ["reshaping.settling_time", ">= 0.001"]),
    ("check-period-inf", lambda b, r: ["simulate", "--set", "reshaping.check_period=.inf",
                                       "--out", "n"], 2, ["reshaping.check_period"]),
    ("waypoints-huge", lambda b, r: ["simulate", "--set", "reshaping.num_waypoints=1000",
                                     "--out", "n"], 2, ["reshaping.num_waypoints", "<= 101"]),
    ("bound-nan", lambda b, r: ["simulate", "--set", "reshaping.lower_bound=[.nan, -0.5]",
                                "--out", "n"], 2, ["reshaping.lower_bound", "finite"]),
    ("sample-rate-inf", lambda b, r: ["simulate", "--set", "human_force.sensor.sample_rate=.inf",
                                      "--out", "n"], 2, ["human_force.sensor.sample_rate"]),
    ("sample-rate-huge", lambda b, r: ["simulate", "--set", "human_force.sensor.sample_rate=1e9",
                                       "--out", "n"], 2, ["sample_rate", "<= 100000"]),
    ("inertia-inf", lambda b, r: ["simulate", "--set", "impedance.inertia=[.inf, 2.0]", "--out",
                                  "n"], 2, ["impedance.inertia", "finite"]),
    ("rbf-centres-40", lambda b, r: ["simulate", "--set", "controller.rbf_centres_q=40", "--out",
                                     "n"], 2, ["controller.rbf_centres_q", "[1, 6]"]),
    ("fit-samples-1e8", lambda b, r: ["simulate", "--set", "controller.fit_samples=100000000",
                                      "--out", "n"], 2, ["controller.fit_samples", "50000"]),
    ("k_d-zero", lambda b, r: ["simulate", "--set", "controller.k_d=0", "--out", "n"], 2,
     ["'controller.k_d'", "--set controller.k_d=0"]),
    ("k_d-nan", lambda b, r: ["simulate", "--set", "controller.k_d=.nan", "--out", "n"], 2,
     ["'controller.k_d'"]),
    ("k_d-negative", lambda b, r: ["simulate", "--set", "controller.k_d=-0.3", "--out", "n"], 2,
     ["'controller.k_d'"]),
    ("body-mass-inf", lambda b, r: ["simulate", "--set", "subject.body_mass=.inf", "--out", "n"],
     2, ["subject.body_mass", "finite"]),
    ("mass-scale-inf", lambda b, r: ["simulate", "--set", "subject.mass_scale=.inf", "--out",
                                     "n"], 2, ["subject.mass_scale"]),
    ("start-nan", lambda b, r: ["simulate", "--set", "desired_trajectory.start=[.nan, -0.3]",
                                "--out", "n"], 2, ["desired_trajectory.start", "finite"]),
    ("start-unreachable", lambda b, r: ["simulate", *TINY, "--set",
                                        "desired_trajectory.start=[2.0, 0.0]", "--out", "n"], 2,
     ["--set desired_trajectory.start=[2.0, 0.0]", "'desired_trajectory.start'",
      "out of reach"]),
    ("path-leaves-workspace", lambda b, r: ["simulate", "--duration", "3", "--no-figures",
                                            "--set",
                                            "desired_trajectory.amplitude=[0.5, 0.5]", "--out",
                                            "n"], 2,
     ["--set desired_trajectory.amplitude=[0.5, 0.5]", "'desired_trajectory'", "out of reach"]),
    ("pulse-onset-inf", lambda b, r: ["simulate", "--set", "human_force.pulses=[{onset: .inf, "
                                      "duration: 1.0, amplitude: [1.0, 0.0]}]", "--out", "n"],
     2, ["human_force.pulses[0].onset"]),
    ("intent-end-inf", lambda b, r: ["simulate", "--set", "human_force.virtual_human.intervals="
                                     "[{start: 1.0, end: .inf}]", "--out", "n"], 2,
     ["human_force.virtual_human.intervals[0].end", "finite"]),
    ("cutoff-huge", lambda b, r: ["simulate", "--set", "human_force.sensor.cutoff_frequency=1e7",
                                  "--out", "n"], 2, ["cutoff_frequency", "<= 10000 Hz"]),
    ("disturbance-frequency-inf", lambda b, r: ["simulate", "--set",
                                                "disturbance.frequency=.inf", "--out", "n"], 2,
     ["disturbance.frequency"]),
    ("seed-negative", lambda b, r: ["simulate", "--set", "seed=-1", "--out", "n"], 2, ["seed"]),
    ("initial-error-nan", lambda b, r: ["simulate", "--set", "initial_joint_error=[.nan, 0.0]",
                                        "--out", "n"], 2, ["initial_joint_error", "finite"]),
    ("set-without-equals", lambda b, r: ["simulate", "--set", "controller.k_d", "--out", "n"], 2,
     ["--set controller.k_d", "FIELD.PATH=VALUE"]),
    ("set-unknown-key", lambda b, r: ["simulate", "--set", "controller.kd=1", "--out", "n"], 2,
     ["--set controller.kd=1", "controller.kd", "unknown key"]),
    ("set-bad-yaml", lambda b, r: ["simulate", "--set", "controller.K1=[1, 2", "--out", "n"], 2,
     ["--set controller.K1=[1, 2", "not valid YAML"]),
    # files (defects 3 and 5)
    ("scenario-not-utf8", lambda b, r: ["simulate", _write(b, "s.yaml", b"duration: 1\n\xff\xfe"),
                                        "--out", "n"], 2, ["s.yaml", "not UTF-8"]),
    ("scenario-duplicate-key", lambda b, r: ["simulate", _write(b, "s.yaml", SCENARIO +
                                                                "\nduration: 3.0\n"),
                                             "--out", "n"], 2, ["s.yaml", "duplicate key"]),
    ("scenario-not-yaml", lambda b, r: ["simulate", _write(b, "s.yaml", "a: [1, 2\n"), "--out",
                                        "n"], 2, ["s.yaml", "not valid YAML"]),
    ("scenario-a-list", lambda b, r: ["simulate", _write(b, "s.yaml", "- 1\n- 2\n"), "--out",
                                      "n"], 2, ["s.yaml", "expected a mapping"]),
    ("scenario-only-a-comment", lambda b, r: ["simulate", _write(b, "s.yaml", "# to do\n"),
                                              "--out", "n"], 2, ["s.yaml", "no settings"]),
    ("subjects-only-a-comment", lambda b, r: ["simulate", "--set", "subject.subjects_file=" +
                                              _write(b, "subj.yaml", "# nothing here\n"),
                                              "--out", "n"], 2, ["subject.name", "unknown"]),
    ("subjects-not-utf8", lambda b, r: ["simulate", "--set", "subject.subjects_file=" +
                                        _write(b, "subj.yaml", b"subject1: {body_mass: 6\xe9}\n"),
                                        "--out", "n"], 2, ["subj.yaml", "not UTF-8"]),
    ("subjects-duplicate", lambda b, r: ["simulate", "--set", "subject.subjects_file=" +
                                         _write(b, "subj.yaml", "subject1: {body_mass: 60}\n"
                                                "subject1: {body_mass: 70}\n"),
                                         "--out", "n"], 2, ["subj.yaml", "duplicate key"]),
    ("csv-not-utf8", lambda b, r: ["simulate", "--set", "human_force.kind=csv", "--set",
                                   "human_force.csv_file=" +
                                   _write(b, "f.csv", b"time,F_x,F_y\n0,0,0\n1,\xb5,0\n"),
                                   "--out", "n"], 2, ["f.csv", "not UTF-8"]),
    ("model-not-urdf", lambda b, r: ["simulate", *TINY, "--set", "subject.model=" +
                                     _write(b, "arm.urdf", "this is not xml\n"), "--out", "n"],
     2, ["--set subject.model=", "'subject.model'", "arm.urdf", "not a usable"]),
    # verify on broken results folders (defects 3 and 6)
    ("verify-no-marker", lambda b, r: ["verify", str(b / "mine")], 2, [MARKER, "results folder"]),
    ("verify-truncated-signals", lambda b, r: ["verify", str(_truncate(_copy_run(r, b / "run")))],
     2, ["signals.npz", "not a readable signals file"]),
    ("verify-empty-signals", lambda b, r: ["verify", str(_empty(_copy_run(r, b / "run")))], 2,
     ["signals.npz", "not a readable"]),
    ("verify-incomplete-signals", lambda b, r: ["verify", str(_drop(_copy_run(r, b / "run"),
                                                                     "state"))], 2,
     ["signals.npz", "'state'", "missing"]),
    ("verify-short-signal", lambda b, r: ["verify", str(_shorten(_copy_run(r, b / "run"),
                                                                  "tau"))], 2,
     ["signals.npz", "'tau'", "samples"]),
    ("verify-garbage-scenario", lambda b, r: ["verify", str(_garble(_copy_run(r, b / "run"),
                                                                     "scenario.yaml"))], 2,
     ["scenario.yaml"]),
    ("verify-garbage-summary", lambda b, r: ["verify", str(_garble(_copy_run(r, b / "run"),
                                                                    "summary.json"))], 2,
     ["summary.json", "not valid JSON"]),
    ("verify-summary-missing", lambda b, r: ["verify", str(_remove(_copy_run(r, b / "run"),
                                                                    "summary.json"))], 2,
     ["summary.json", "no such file"]),
    # the analysis scripts share the rules
    ("pdnn-convergence-out-dot", lambda b, r: ("pdnn_convergence", ["--out", "."]), 2,
     ["--out", "current folder"]),
    ("monte-carlo-out-foreign", lambda b, r: ("monte_carlo", ["--out", "mine", "--runs", "1"]),
     2, ["--out", "marker"]),
    ("monte-carlo-runs-zero", lambda b, r: ("monte_carlo", ["--out", "mc", "--runs", "0"]), 2,
     ["--runs", "[1, 100000]"]),
    ("monte-carlo-duration-inf", lambda b, r: ("monte_carlo", ["--out", "mc", "--duration",
                                                               "inf"]), 2,
     ["--duration", "finite"]),
    ("verify-scenario-bad-value", lambda b, r: ["verify", str(_edit_scenario(
        _copy_run(r, b / "run"), "reshaping", "num_waypoints", 3))], 2,
     ["scenario.yaml", "reshaping.num_waypoints", ">= 5"]),
    ("human-effort-duration-inf", lambda b, r: ("human_effort", ["--duration", "inf"]), 2,
     ["--duration", "finite"]),
    ("lyapunov-results-root-foreign", lambda b, r: ("lyapunov_boundedness", [
        "--results-root", "mine", "--scenarios", "subject1"]), 2, ["subject1", "no such folder"]),
    ("reproduce-figures-out-file", lambda b, r: ("reproduce_figures", ["--out", "notes.txt"]), 2,
     ["--out", "not a folder"]),
    ("lyapunov-out-empty", lambda b, r: ("lyapunov_boundedness", ["--out", ""]), 2,
     ["--out", "empty"]),
]


def _truncate(folder: Path) -> Path:
    data = (folder / "signals.npz").read_bytes()
    (folder / "signals.npz").write_bytes(data[: len(data) // 2])
    return folder


def _empty(folder: Path) -> Path:
    (folder / "signals.npz").write_bytes(b"")
    return folder


def _load(folder: Path) -> dict:
    with np.load(folder / "signals.npz") as data:
        return {k: data[k] for k in data.files}


def _drop(folder: Path, name: str) -> Path:
    signals = _load(folder)
    del signals[name]
    np.savez_compressed(folder / "signals.npz", **signals)
    return folder


def _shorten(folder: Path, name: str) -> Path:
    signals = _load(folder)
    signals[name] = signals[name][:-1]
    np.savez_compressed(folder / "signals.npz", **signals)
    return folder


def _garble(folder: Path, name: str) -> Path:
    (folder / name).write_text("{{{ not [ what you think\n")
    return folder


def _edit_scenario(folder: Path, section: str, key: str, value) -> Path:
    from pydrake.common.yaml import yaml_dump, yaml_load

    tree = yaml_load(filename=str(folder / "scenario.yaml"))
    tree[section][key] = value
    (folder / "scenario.yaml").write_text(yaml_dump(tree))
    return folder


def _remove(folder: Path, name: str) -> Path:
    (folder / name).unlink()
    return folder


def _fifo(box: Path, name: str) -> str:
    os.mkfifo(box / name)
    return str(box / name)


def _sparse(box: Path, name: str, size: int) -> str:
    """A file of ``size`` bytes that takes no disk space (a hole)."""
    with open(box / name, "wb") as f:
        f.truncate(size)
    return str(box / name)


def _marked(box: Path, name: str, kind: str) -> str:
    """A folder of ours of ``kind`` (its marker and one file)."""
    folder = box / name
    folder.mkdir()
    (folder / MARKER).write_text(json.dumps(dict(written_by="drake_exo", kind=kind,
                                                 version="0")))
    (folder / "data.json").write_text("{}\n")
    return str(folder)


def _alias_bomb(levels: int = 9, width: int = 9) -> str:
    """A 0.5 kB YAML file whose aliases stand for width**levels values."""
    lines = ["a0: &a0 [1.0]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def _pulses(n: int) -> str:
    pulse = "{onset: 1.0, duration: 0.5, amplitude: [1.0, 0.0]}"
    return f"human_force:\n  kind: pulses\n  pulses: [{', '.join([pulse] * n)}]\n"


def _csv(kind: str, path: str) -> list[str]:
    return ["simulate", "--set", f"human_force.kind={kind}", "--set",
            f"human_force.csv_file={path}", "--out", "n"]


#: Round two: what a scenario, a file it names and ``simulate --out`` can be besides a
#: regular file or folder, the bounds on size and count, and the output policy by kind.
SIMULATE_CASES = [
    # input files that are not regular files (misleading "no such file" before)
    ("scenario-is-a-folder", lambda b, r: ["simulate", "mine", "--out", "n"], 2,
     ["mine", "is a folder"]),
    ("scenario-is-a-fifo", lambda b, r: ["simulate", _fifo(b, "s.yaml"), "--out", "n"], 2,
     ["s.yaml", "is a FIFO"]),
    ("scenario-dev-null", lambda b, r: ["simulate", "/dev/null", "--out", "n"], 2,
     ["/dev/null", "character device"]),
    ("scenario-link-to-dev-zero", lambda b, r: ["simulate", _link(b, "s.yaml", "/dev/zero"),
                                                "--out", "n"], 2,
     ["s.yaml", "not a regular file"]),
    ("scenario-broken-link", lambda b, r: ["simulate", _link(b, "s.yaml", b / "gone.yaml"),
                                           "--out", "n"], 2,
     ["s.yaml", "no such scenario file", "symbolic link"]),
    ("csv-is-a-folder", lambda b, r: _csv("csv", str(b / "mine")), 2,
     ["human_force.csv_file", "is a folder"]),
    ("csv-is-a-fifo", lambda b, r: _csv("csv", _fifo(b, "f.csv")), 2,
     ["human_force.csv_file", "is a FIFO"]),
    ("csv-dev-null", lambda b, r: _csv("csv", "/dev/null"), 2,
     ["human_force.csv_file", "character device"]),
    ("csv-too-big", lambda b, r: _csv("csv", _sparse(b, "f.csv", MAX_CSV_BYTES + 1)), 2,
     ["human_force.csv_file", f"at most {MAX_CSV_BYTES:,} bytes"]),
    ("subjects-file-is-a-folder", lambda b, r: ["simulate", "--set",
                                                f"subject.subjects_file={b / 'mine'}",
                                                "--out", "n"], 2,
     ["subject.subjects_file", "is a folder"]),
    ("model-dev-null", lambda b, r: ["simulate", "--set", "subject.model=/dev/null", "--out",
                                     "n"], 2, ["subject.model", "character device"]),
    # bounds on size and count (hangs before)
    ("scenario-too-big", lambda b, r: ["simulate", _sparse(b, "s.yaml", MAX_CONFIG_BYTES + 1),
                                       "--out", "n"], 2,
     ["s.yaml", f"at most {MAX_CONFIG_BYTES:,} bytes"]),
    ("scenario-alias-bomb", lambda b, r: ["simulate", _write(b, "s.yaml", _alias_bomb()),
                                          "--out", "n"], 2, ["s.yaml", "aliases"]),
    ("scenario-merge-key-alias", lambda b, r: ["simulate", _write(
        b, "s.yaml", "base: &b {k_d: 0.3}\ncontroller:\n  <<: *b\n"), "--out", "n"], 2,
     ["s.yaml", "line 3", "aliases"]),
    ("subjects-alias", lambda b, r: ["simulate", "--set", "subject.subjects_file=" + _write(
        b, "subj.yaml", "subject1: &s {body_mass: 60}\nsubject2: *s\n"), "--out", "n"], 2,
     ["subj.yaml", "aliases"]),
    ("too-many-pulses", lambda b, r: ["simulate", _write(b, "s.yaml", _pulses(MAX_PULSES + 1)),
                                      "--out", "n"], 2,
     ["human_force.pulses", f"at most {MAX_PULSES:,}"]),
    ("description-too-long-set", lambda b, r: ["simulate", "--set", "description=" + "x" * (
        MAX_DESCRIPTION + 1), "--out", "n"], 2,
     ["'description'", f"at most {MAX_DESCRIPTION:,}", "--set description=xxx"]),
    ("description-too-long-file", lambda b, r: ["simulate", _write(
        b, "s.yaml", f"description: {'y' * 50_000}\n"), "--out", "n"], 2,
     ["s.yaml", "'description'", "50,000 characters"]),
    # --out: links, users, special files (exit 1 "the run failed" or data loss before)
    ("out-symlink-loop", lambda b, r: ["simulate", *TINY, "--out", _link(b, "loop", b / "loop")],
     2, ["--out", "symbolic links cannot be resolved"]),
    ("out-unknown-user", lambda b, r: ["simulate", *TINY, "--out", "~nosuchuser_drake_exo/run"],
     2, ["--out", "cannot expand '~'"]),
    ("out-broken-link", lambda b, r: ["simulate", *TINY, "--out", _link(b, "run", b / "gone")],
     2, ["--out", "does not exist"]),
    ("out-link-to-foreign", lambda b, r: ["simulate", *TINY, "--overwrite", "--out",
                                          _link(b, "run", b / "mine")], 2,
     ["--out", "no .drake_exo marker"]),
    ("out-link-to-a-report", lambda b, r: ["simulate", *TINY, "--overwrite", "--out",
                                           _link(b, "run", _marked(b, "report",
                                                                   "verification"))], 2,
     ["--out", "earlier verification output", "not a results one"]),
    ("out-report-inside-results", lambda b, r: ["simulate", *TINY, "--overwrite", "--out",
                                                _marked(Path(_copy_run(r, b / "old")),
                                                        "verification", "verification")], 2,
     ["--out", "old/verification", "not a results one"]),
    ("out-campaign-with-overwrite", lambda b, r: ["simulate", *TINY, "--overwrite", "--out",
                                                  _marked(b, "mc", "campaign")], 2,
     ["--out", "earlier campaign output", "left untouched"]),
    ("out-unknown-kind-with-overwrite", lambda b, r: ["simulate", *TINY, "--overwrite",
                                                      "--out", _marked(b, "x", "")], 2,
     ["--out", "earlier unknown output"]),
    ("out-dev-null", lambda b, r: ["simulate", *TINY, "--out", "/dev/null"], 2,
     ["--out", "/dev/null", "not a folder"]),
    ("out-fifo", lambda b, r: ["simulate", *TINY, "--out", _fifo(b, "pipe")], 2,
     ["--out", "pipe", "not a folder"]),
    ("out-under-a-file", lambda b, r: ["simulate", *TINY, "--out", "notes.txt/run"], 2,
     ["--out", "notes.txt/run", "is a file, not a folder"]),
    ("out-in-proc", lambda b, r: ["simulate", *TINY, "--out", "/proc/drake_exo_run"], 2,
     ["--out", "/proc/drake_exo_run"]),
]

ALL_CASES = CASES + SIMULATE_CASES


def test_the_table_is_large_enough():
    assert len(CASES) >= 40 and len(SIMULATE_CASES) >= 30
    assert len({c[0] for c in ALL_CASES}) == len(ALL_CASES)


@pytest.mark.parametrize(("setup", "code", "words"), [c[1:] for c in ALL_CASES],
                         ids=[c[0] for c in ALL_CASES])
def test_bad_input(setup, code, words, sandbox, tiny_run, capsys):
    check_case(setup, code, words, sandbox, tiny_run, capsys)


def _float_fields(schema, prefix: str = ""):
    """Dotted paths of every float (or list-of-float) field of the scenario, found by walking
    the dataclasses, so a field added later is covered without editing this file."""
    import types
    import typing

    from drake_exo.config_io import fields_of

    for name, kind in fields_of(schema).items():
        path = f"{prefix}{name}"
        options = [a for a in typing.get_args(kind) if a is not type(None)]
        if typing.get_origin(kind) in (typing.Union, types.UnionType) and options:
            kind = options[0]
        if fields_of(kind) is not None:
            yield from _float_fields(kind, path + ".")
        elif kind is float:
            yield path, False
        elif typing.get_origin(kind) in (list, tuple) and typing.get_args(kind)[:1] == (float,):
            yield path, True


FLOAT_FIELDS = list(_float_fields(Scenario))


def test_every_float_field_is_found():
    names = {path for path, _ in FLOAT_FIELDS}
    assert len(names) > 50
    assert {"duration", "simulator.accuracy", "reshaping.settling_time", "impedance.inertia",
            "human_force.sensor.sample_rate", "controller.K_d", "subject.body_mass"} <= names


@pytest.mark.parametrize("value", [".inf", ".nan", "-.inf"])
@pytest.mark.parametrize(("field", "is_list"), FLOAT_FIELDS, ids=[f for f, _ in FLOAT_FIELDS])
def test_every_float_field_refuses_non_finite(field, is_list, value, sandbox, capsys):
    option = f"{field}=[{value}, {value}]" if is_list else f"{field}={value}"
    before = _tree(sandbox)
    assert main(["simulate", "--set", option, "--out", "n"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"'{field}" in err and f"--set {option}" in err, err  # the field and the option
    assert _tree(sandbox) == before


def test_overwrite_replaces_only_an_earlier_results_folder(tiny_run, sandbox, capsys):
    old = _copy_run(tiny_run, sandbox / "old")
    (old / "stale.txt").write_text("from the earlier run\n")
    assert main(["simulate", *TINY, "--out", "old"]) == 2  # without --overwrite: refused
    assert (old / "stale.txt").is_file()
    assert main(["simulate", *TINY, "--overwrite", "--out", "old"]) == 0
    assert not (old / "stale.txt").exists()
    assert json.loads((old / MARKER).read_text())["kind"] == "results"
    assert (old / "summary.json").is_file()
    assert sorted(p.name for p in sandbox.iterdir()) == ["home", "mine", "notes.txt", "old"]
    assert (sandbox / "mine" / "thesis.tex").read_text() == "precious\n"


def test_empty_existing_folder_is_accepted(sandbox):
    (sandbox / "empty").mkdir()
    assert main(["simulate", *TINY, "--out", "empty"]) == 0
    assert (sandbox / "empty" / MARKER).is_file()


def test_stale_staging_of_a_dead_process_is_removed(sandbox, capsys):
    host = socket.gethostname()
    dead = sandbox / f".run.partial-{host}-999999999-abc"
    dead.mkdir()
    (dead / STAGING_MARKER).write_text(json.dumps(dict(host=host, pid=999999999)))
    live = sandbox / f".run.partial-{host}-{os.getpid()}-xyz"
    live.mkdir()
    (live / STAGING_MARKER).write_text(json.dumps(dict(host=host, pid=os.getpid())))
    legacy = sandbox / ".run.partial-oldformat"
    legacy.mkdir()
    writer = ResultsWriter(sandbox / "run")
    writer.abort()
    err = capsys.readouterr().err
    assert not dead.exists() and str(dead) in err
    assert live.is_dir()  # its process (this one) is alive
    assert legacy.is_dir() and str(legacy) in err  # cannot be attributed: named, kept
    assert not writer.staging.exists()


def test_commit_refuses_a_target_that_appeared_meanwhile(sandbox):
    writer = ResultsWriter(sandbox / "run")
    (writer.path / "summary.json").write_text("{}")
    (sandbox / "run").mkdir()  # another program writes there while we simulate
    (sandbox / "run" / "its_data.csv").write_text("1,2\n")
    with pytest.raises(ConfigError, match="--out"):
        writer.commit()
    assert not writer.staging.exists()
    assert [p.name for p in (sandbox / "run").iterdir()] == ["its_data.csv"]


def test_claim_output_folder_for_resumable_campaigns(sandbox):
    from drake_exo.results.folder import claim_output_folder

    for bad in ("", ".", "notes.txt", "mine", "home"):
        with pytest.raises(ConfigError, match="--out"):
            claim_output_folder(bad, "campaign", resume=True)
    out = claim_output_folder("mc", "campaign")
    assert json.loads((out / MARKER).read_text())["kind"] == "campaign"
    (out / "runs.jsonl").write_text("{}\n")
    with pytest.raises(ConfigError, match="--resume to continue it or --overwrite"):
        claim_output_folder("mc", "campaign")
    assert claim_output_folder("mc", "campaign", resume=True) == out
    assert (out / "runs.jsonl").is_file()  # resumed as it was
    for overwrite in (False, True):  # another kind: neither resumed nor replaced
        with pytest.raises(ConfigError, match="neither resumed nor replaced"):
            claim_output_folder("mc", "stress_campaign", resume=True, overwrite=overwrite)
    assert (out / "runs.jsonl").is_file()
    claim_output_folder("mc", "campaign", overwrite=True)
    assert [p.name for p in out.iterdir()] == [MARKER]
    assert (sandbox / "mine" / "thesis.tex").is_file() and (sandbox / "notes.txt").is_file()


def test_csv_header_with_a_utf8_bom_is_accepted(tmp_path):
    csv = tmp_path / "f.csv"
    csv.write_bytes("\ufefftime,F_x,F_y\n0,0,0\n1,2.5,-1\n".encode())
    t, f = load_force_record(csv)
    assert t.tolist() == [0.0, 1.0] and f[1].tolist() == [2.5, -1.0]


def test_help_lists_the_integrators(capsys):
    assert main(["simulate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for name in ("runge_kutta3", "radau3", "implicit_euler"):
        assert name in out


def test_verify_reports_a_summary_that_disagrees_with_the_signals(tiny_run, sandbox, capsys):
    run = _copy_run(tiny_run, sandbox / "run")
    summary = json.loads((run / "summary.json").read_text())
    summary["rms_error_rad"] = [0.0, 0.0]
    summary["scenario"]["seed"] += 1
    (run / "summary.json").write_text(json.dumps(summary))
    assert main(["verify", str(run), "--out", "report"]) == 1
    claims = {c["id"]: c for c in
              json.loads((sandbox / "report" / "verification.json").read_text())["claims"]}
    assert claims["consistency.summary.rms_error"]["status"] == "fail"
    assert claims["consistency.summary.scenario"]["status"] == "fail"
    assert claims["consistency.summary.human_effort"]["status"] == "pass"
    assert "consistency.summary.rms_error" in capsys.readouterr().out


def test_verify_out_replaces_only_with_overwrite(tiny_run, sandbox):
    run = _copy_run(tiny_run, sandbox / "run")
    assert main(["verify", str(run), "--out", "report"]) == 0
    assert main(["verify", str(run), "--out", "report"]) == 2
    assert main(["verify", str(run), "--out", "report", "--overwrite"]) == 0
    assert main(["verify", str(run)]) == 0  # RESULTS/verification: replaced each time
    assert main(["verify", str(run)]) == 0
    assert json.loads((run / "verification" / MARKER).read_text())["kind"] == "verification"


# -- interrupts: real processes ---------------------------------------------------------------

def _interactive_sigint() -> None:
    """In the child before exec: SIGINT as a terminal gives it. A background job of a
    non-interactive shell (a CI runner) inherits SIGINT ignored, and Python then leaves it
    ignored, so a Ctrl-C test would test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(tmp_path: Path, signum: int) -> tuple[int, str, str]:
    """Starts a 5 s run, sends ``signum`` once it reports progress; returns the exit code,
    all of stderr and what it printed after the signal. It waits on the run's own output,
    not on the clock (a loaded machine is slow, not wrong); the one limit, on the exit after
    the signal, is a multiple of the time the run took to report progress."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    start = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_exo", "simulate", "--duration", "5", "--no-figures",
         "--out", "run"], cwd=tmp_path, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
        text=True, env=env, preexec_fn=_interactive_sigint)
    lines = []
    try:
        # The progress lines start with "[ 10%]" once the simulation runs; EOF: it ended.
        for line in proc.stderr:
            lines.append(line)
            if line.startswith("["):
                break
        assert any(line.startswith("[") for line in lines), "".join(lines)
        assert list(tmp_path.glob(".run.partial-*")), "the run should be staging its results"
        watchdog = threading.Timer(max(60.0, 10 * (time.monotonic() - start)), proc.kill)
        watchdog.start()
        try:
            proc.send_signal(signum)
            rest = proc.stderr.read()
            return proc.wait(), "".join(lines) + rest, rest
        finally:
            watchdog.cancel()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                      (signal.SIGTERM, 143, "terminated")],
                         ids=["SIGINT", "SIGTERM"])
def test_interrupt_leaves_nothing_behind(tmp_path, signum, code, word):
    got, err, after = _interrupt(tmp_path, signum)
    assert got == code, err
    assert "Traceback" not in err, err
    message = [ln for ln in after.splitlines() if ln.strip() and not ln.startswith("[")]
    assert len(message) == 1 and word in message[0], after  # one line (progress aside)
    assert list(tmp_path.iterdir()) == []  # no results folder, no staging folder

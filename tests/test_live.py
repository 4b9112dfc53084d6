"""The live session (``drake-exo interact``) without a browser: the live force block, the
keys' logic, the status text, and whole sessions driven through Meshcat's own interfaces
(``SetSliderValue``, and button clicks sent to its websocket as the page sends them), fast
(unpaced). The browser test is tests/test_live_browser.py."""

import base64
import json
import os
import signal
import socket
import struct
import time

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from drake_exo.blocks.live_force import LiveForceConfig, LiveHumanForce
from drake_exo.cli import main
from drake_exo.live.browser import SessionProcess, free_port
from drake_exo.live.command import live_scenario
from drake_exo.live.controls import ACTIONS, PUSH_KEYS, SLIDERS, Controls, KeyPushes
from drake_exo.live.session import (
    FORCE_FILE,
    REPLAY_FILE,
    SESSION_FILE,
    LiveSession,
    SessionOptions,
    write_session,
)
from drake_exo.live.text import line_bitmap, text_mesh
from drake_exo.results.reader import latch_times, load_results
from drake_exo.results.writer import ResultsWriter
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate

#: Cheap settings (as tests/conftest.py's SHORT_RUN): a smaller prior fit.
FAST = ["controller.fit_samples=400"]


# --- the block, the keys, the text -------------------------------------------------------

def _force_system(config: LiveForceConfig):
    system = LiveHumanForce(config)
    simulator = Simulator(system)
    return system, simulator, simulator.get_mutable_context()


def test_live_force_is_clipped_rate_limited_and_linear_between_knots():
    config = LiveForceConfig(period=0.01, max_force=20.0, slew_rate=100.0)
    system, simulator, context = _force_system(config)
    system.command_input.FixValue(context, np.array([30.0, 40.0]))  # ‖·‖ = 50 > 20
    F = system.get_output_port(0)
    simulator.AdvanceTo(0.01)  # the sample at t = 0 set the first target
    direction = np.array([0.6, 0.8])
    assert np.allclose(F.Eval(context), 1.0 * direction)  # slew: 100 N/s × 10 ms
    simulator.AdvanceTo(0.015)
    assert np.allclose(F.Eval(context), 1.5 * direction)  # halfway between the knots
    simulator.AdvanceTo(0.5)
    assert np.allclose(F.Eval(context), [12.0, 16.0])  # clipped to 20 N along the command
    t_k, F_k = system.knot(context)
    assert t_k == pytest.approx(0.49) and np.allclose(F_k, [12.0, 16.0])


def test_live_force_without_a_command_is_zero():
    system, simulator, context = _force_system(LiveForceConfig())
    simulator.AdvanceTo(0.2)
    assert np.array_equal(system.get_output_port(0).Eval(context), [0.0, 0.0])


def test_key_pushes_hold_cancel_and_release():
    keys = KeyPushes(force=10.0, hold=0.4)
    keys.press("push_forward", 1.0)
    assert np.array_equal(keys.command(1.39), [10.0, 0.0])
    assert np.array_equal(keys.command(1.41), [0.0, 0.0])  # the hold is over
    keys.press("push_forward", 2.0)
    keys.press("push_back", 2.1)
    assert np.array_equal(keys.command(2.2), [0.0, 0.0])  # opposite keys cancel
    keys.press("push_up", 2.2)
    assert np.array_equal(keys.command(2.3), [0.0, 10.0])
    keys.release()
    assert keys.active(2.3) == []


def test_status_text_mesh_covers_exactly_the_lit_pixels():
    lines = ["t   1.23 s   |z1|/k_d 0.05", "", "rate 0.50 (target 0.5)"]
    pixel = 0.001
    vertices, faces = text_mesh(lines, (0.0, -0.1, 0.0), pixel)
    lit = sum(int(line_bitmap(line).sum()) for line in lines)
    assert lit > 200
    a, b, c = (vertices[:, faces[i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross((b - a).T, (c - a).T), axis=1).sum()
    assert area == pytest.approx(lit * pixel**2, rel=1e-9)
    assert np.all(vertices[1] == -0.1)  # in the plane in front of the arm
    assert text_mesh([""], (0.0, 0.0, 0.0), pixel)[1].shape == (3, 0)


def test_live_config_is_validated():
    with pytest.raises(ValueError, match=r"human_force\.live\.key_force"):
        load_scenario(None, ["human_force.live.key_force=30", "human_force.live.max_force=20"])
    with pytest.raises(ValueError, match=r"human_force\.live\.period"):
        load_scenario(None, ["human_force.live.period=0"])


# --- sessions driven through Meshcat -----------------------------------------------------

def msgpack(value) -> bytes:
    """The msgpack encoding of the small values the page sends (maps, arrays, strings,
    small ints, floats)."""
    if isinstance(value, dict):
        assert len(value) < 16
        return bytes([0x80 | len(value)]) + b"".join(msgpack(k) + msgpack(v)
                                                      for k, v in value.items())
    if isinstance(value, list):
        assert len(value) < 16
        return bytes([0x90 | len(value)]) + b"".join(msgpack(v) for v in value)
    if isinstance(value, str):
        data = value.encode()
        return (bytes([0xA0 | len(data)]) if len(data) < 32 else bytes([0xD9, len(data)])) + data
    if isinstance(value, int):
        assert 0 <= value < 128
        return bytes([value])
    return b"\xcb" + struct.pack(">d", float(value))


def send(meshcat: Meshcat, message: dict) -> None:
    """Sends ``message`` to Meshcat's websocket as the page does (one msgpack frame)."""
    payload = msgpack(message)
    with socket.create_connection(("127.0.0.1", meshcat.port()), timeout=10) as ws:
        key = base64.b64encode(os.urandom(16)).decode()
        ws.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{meshcat.port()}\r\n"
                    "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                    f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += ws.recv(4096)
        assert head.startswith(b"HTTP/1.1 101"), head[:80]
        mask = os.urandom(4)
        assert len(payload) < 126
        ws.sendall(bytes([0x82, 0x80 | len(payload)]) + mask
                   + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
        time.sleep(0.05)  # let the server read it before the connection closes


def click(meshcat: Meshcat, label: str) -> None:
    """Clicks the button ``label`` as the page does ({type: button, name: label}); returns
    once the server counted it."""
    before = meshcat.GetButtonClicks(label)
    send(meshcat, {"type": "button", "name": label})
    deadline = time.time() + 10
    while meshcat.GetButtonClicks(label) == before:
        assert time.time() < deadline, f"Meshcat never counted the click on {label}"
        time.sleep(0.005)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost", port=free_port()))


def test_gamepad_stick_pushes_with_the_sliders_and_keys():
    """A gamepad message as the page sends it (left stick half right, a little up: inside
    the dead zone), the F_z slider and a push key: the command is their sum, clipped to
    max_force."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=free_port()))  # its own gamepad
    config = LiveForceConfig(max_force=20.0, key_force=10.0, key_hold=0.4)
    controls = Controls(meshcat, config)
    try:
        assert np.array_equal(controls.poll(0.0).command, [0.0, 0.0])
        send(meshcat, {"type": "gamepad", "name": "",
                       "gamepad": {"index": 0, "button_values": [0.0, 0.0],
                                   "axes": [0.5, -0.05, 0.0, 0.0]}})
        deadline = time.time() + 10
        while meshcat.GetGamepad().index is None:
            assert time.time() < deadline, "Meshcat never got the gamepad message"
            time.sleep(0.005)
        poll = controls.poll(0.0)
        assert np.allclose(poll.stick, [10.0, 0.0])  # −0.05 is inside the dead zone
        meshcat.SetSliderValue(SLIDERS[1], -4.0)
        click(meshcat, PUSH_KEYS["push_forward"][0])
        poll = controls.poll(1.0)
        assert poll.pressed == ["push_forward"]
        assert np.allclose(poll.command, [20.0, -4.0] / np.hypot(20.0, 4.0) * 20.0)
        assert np.allclose(controls.poll(1.5).command, [10.0, -4.0])  # the key's hold ended
    finally:
        controls.close()


class Script:
    """Drives the controls at simulated times, once each: ``(t, action)`` pairs."""

    def __init__(self, steps):
        self.steps = list(steps)
        self.done = []

    def __call__(self, t: float) -> None:
        while self.steps and t >= self.steps[0][0] - 1e-9:
            when, action = self.steps.pop(0)
            action()
            self.done.append((when, t))


@pytest.fixture(scope="module")
def session(meshcat, tmp_path_factory):
    """A session: the F_x slider to 12 N at 0.2 s and back to 0 at 0.45 s, a click on the
    push-up key at 0.6 s, Quit at 1.3 s (of 3 s); written to a results folder."""
    scenario = live_scenario(None, FAST, duration=3.0)
    script = Script([
        (0.2, lambda: meshcat.SetSliderValue(SLIDERS[0], 12.0)),
        (0.45, lambda: meshcat.SetSliderValue(SLIDERS[0], 0.0)),
        (0.6, lambda: click(meshcat, PUSH_KEYS["push_up"][0])),
        (1.3, lambda: click(meshcat, ACTIONS["quit"][0])),
    ])
    start = time.perf_counter()
    record = LiveSession(scenario, meshcat, SessionOptions(realtime_rate=0.0,
                                                           wait_for_browser=False),
                         before_poll=script).run()
    wall = time.perf_counter() - start
    out = write_session(record, ResultsWriter(tmp_path_factory.mktemp("live") / "session"),
                        figures=False)
    return dict(record=record, out=out, wall=wall, script=script)


def test_slider_push_latches_a_window_along_it(session):
    s = session["record"].result.signals
    t, F = s["t"], s["F_h"]
    assert np.all(F[t <= 0.2 + 1e-9] == 0.0)  # nothing before the slider moved
    latches = latch_times(s["latch_time"])
    assert len(latches) >= 1 and 0.2 < latches[0] < 0.3
    latched = s["latched_force"][np.searchsorted(t, latches[0] + 1e-9)]  # the window's f_h
    assert latched[0] > 2.0 and abs(latched[1]) < 1.0  # along the push, +x
    assert np.max(F[:, 0]) == pytest.approx(12.0)
    # The slew limit: 12 N reached 0.12 s after the first sample that saw the command.
    assert np.all(F[(t > 0.2) & (t < 0.3), 0] < 12.0)


def test_key_click_pushes_up_for_its_hold(session):
    record = session["record"]
    presses = [e for e in record.session["controls"] if e["control"] == "push_up"]
    assert len(presses) == 1
    t0 = presses[0]["t"]
    s = record.result.signals
    t, F = s["t"], s["F_h"]
    live = record.result.scenario.human_force.live
    held = (t > t0 + live.key_force / live.slew_rate + 0.02) & (t < t0 + live.key_hold - 0.01)
    assert held.sum() > 20 and np.allclose(F[held], [0.0, live.key_force])
    released = t > t0 + live.key_hold + live.key_force / live.slew_rate + 0.02
    assert released.sum() > 10 and np.all(F[released] == 0.0)  # ramped back down to 0
    assert len(latch_times(s["latch_time"])) >= 2  # the key's push latched a window too


def test_quit_ends_the_session_and_writes_the_folder(session):
    record, out = session["record"], session["out"]
    assert record.session["ended_by"] == "quit"
    scenario, signals, summary = load_results(out, with_summary=True)
    assert scenario.human_force.kind == "live"
    assert scenario.duration == pytest.approx(1.3, abs=0.011)  # where the session got to
    assert signals["t"][-1] == pytest.approx(scenario.duration)
    assert summary["live"]["ended_by"] == "quit"
    written = json.loads((out / SESSION_FILE).read_text())
    assert [e["control"] for e in written["controls"]] == [SLIDERS[0], SLIDERS[0], "push_up",
                                                            "quit"]


def test_session_folder_verifies(session, tmp_path):
    assert main(["verify", str(session["out"]), "--out", str(tmp_path / "verification")]) == 0


def test_recorded_force_interpolates_to_the_logged_force(session):
    out = session["out"]
    knots = np.loadtxt(out / FORCE_FILE, delimiter=",", skiprows=1)
    s = session["record"].result.signals
    for axis in range(2):
        assert np.array_equal(np.interp(s["t"], knots[:, 0], knots[:, 1 + axis]),
                              s["F_h"][:, axis])


def test_replaying_the_recorded_force_reproduces_q(session):
    """replay.yaml (human_force.kind: csv on human_force.csv) run by ``simulate``: the same
    force to the bit, and the session's q within the integrator's accuracy. (Not to the bit:
    ``simulate`` advances in hundredths of the duration, 13 ms here, so its steps end at
    other times than the session's 10 ms periods; README, "Live session".)"""
    replay = load_scenario(session["out"] / REPLAY_FILE)
    assert replay.human_force.kind == "csv"
    again = simulate(replay)
    s = session["record"].result.signals
    assert np.array_equal(again.signals["t"], s["t"])
    assert np.array_equal(again.signals["F_h"], s["F_h"])
    assert np.max(np.abs(s["F_h"])) > 5.0  # there was a push to replay
    q_error = float(np.max(np.abs(again.signals["state"][:, :2] - s["state"][:, :2])))
    assert q_error <= 1e-5
    assert np.array_equal(latch_times(again.signals["latch_time"]), latch_times(s["latch_time"]))


def test_reshaping_toggle_starts_over_without_reshaping(meshcat, tmp_path):
    phase = [0]

    def drive(t):
        if phase[0] == 0 and t >= 0.05:  # run 1: switch reshaping off (a new run starts)
            click(meshcat, ACTIONS["reshaping"][0])
            phase[0] = 1
        elif phase[0] == 1 and t >= 0.1:  # run 2: push up
            meshcat.SetSliderValue(SLIDERS[1], 10.0)
            phase[0] = 2
        elif phase[0] == 2 and t >= 0.4:
            meshcat.SetSliderValue(SLIDERS[1], 0.0)
            click(meshcat, ACTIONS["quit"][0])
            phase[0] = 3

    record = LiveSession(live_scenario(None, FAST, duration=2.0), meshcat,
                         SessionOptions(realtime_rate=0.0, wait_for_browser=False),
                         before_poll=drive).run()
    assert record.session["runs"] == 2 and record.session["ended_by"] == "quit"
    assert record.result.scenario.reshaping.enabled is False
    s = record.result.signals
    assert np.max(s["F_h"][:, 1]) > 5.0  # pushed in the run that was kept ...
    assert len(latch_times(s["latch_time"])) == 0  # ... and nothing latched
    assert np.allclose(s["x_d"], record.result.exo.desired.sample(s["t"]))  # x_d = x_d*


def test_ctrl_c_ends_the_session_and_keeps_it(meshcat, tmp_path):
    handler = signal.getsignal(signal.SIGINT)

    def interrupt(t):
        if t >= 0.2:
            os.kill(os.getpid(), signal.SIGINT)  # inside the session: a flag, not an error

    record = LiveSession(live_scenario(None, FAST, duration=2.0), meshcat,
                         SessionOptions(realtime_rate=0.0, wait_for_browser=False),
                         before_poll=interrupt).run()
    assert record.session["ended_by"] == "Ctrl-C"
    assert record.result.scenario.duration == pytest.approx(0.2, abs=0.011)
    assert signal.getsignal(signal.SIGINT) is handler  # outside the session, as before


def test_interrupted_write_leaves_nothing(session, tmp_path, monkeypatch):
    out = tmp_path / "abandoned"
    writer = ResultsWriter(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "write_extras", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_session(session["record"], writer)
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no staging folder either


# --- the command --------------------------------------------------------------------------

def test_taken_port_exits_2_naming_port(tmp_path, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["interact", "--port", str(port), "--no-wait", "--out",
                     str(tmp_path / "out")])
    assert code == 2
    err = capsys.readouterr().err
    assert "option --port" in err and str(port) in err and "taken" in err
    assert list(tmp_path.iterdir()) == []  # the staged folder was removed


@pytest.mark.parametrize("args, option", [
    (["--realtime-rate", "-1"], "option --realtime-rate"),
    (["--realtime-rate", "nan"], "option --realtime-rate"),
    (["--port", "70000"], "option --port"),
    (["--duration", "-2"], "--duration -2"),
    (["--set", "human_force.kind=pulses"], "human_force.kind"),
    (["--set", "human_force.live.max_force=-3"], "human_force.live.max_force"),
])
def test_bad_options_exit_2_naming_them(args, option, tmp_path, capsys):
    assert main(["interact", "--no-wait", "--out", str(tmp_path / "out"), *args]) == 2
    assert option in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_sigterm_ends_the_session_with_a_complete_folder(tmp_path):
    out = tmp_path / "live"
    args = ["--no-wait", "--port", str(free_port()), "--duration", "60", "--realtime-rate",
            "1", "--no-figures", "--out", str(out), *[a for s in FAST for a in ("--set", s)]]
    with SessionProcess(args) as session:
        deadline = time.time() + 120
        while "the session runs" not in session.output:
            assert session.proc.poll() is None and time.time() < deadline, session.output
            time.sleep(0.05)
        time.sleep(0.5)
        session.proc.send_signal(signal.SIGTERM)
        assert session.wait(120) == 0, session.output
    assert "session ended (SIGTERM)" in session.output
    scenario, signals = load_results(out)
    assert 0.1 < scenario.duration < 60 and signals["t"][-1] == scenario.duration
    assert json.loads((out / SESSION_FILE).read_text())["ended_by"] == "SIGTERM"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live"]  # no staging left

"""The browser test of ``drake-exo interact``: the real page in headless Chromium, driven
over the DevTools protocol (``drake_exo.live.browser``), a key pressed as a user presses it.

It skips, with a message, where no Chromium exists; ``.ci/run`` installs Debian's
``chromium`` and sets DRAKE_EXO_REQUIRE_CHROMIUM so that CI fails rather than skips.

The target real-time rate is 0.1, a pace the 2-core machine gives a session with a browser
connected even while other runs load it to a load average of 6 (README, "Live session",
Pace), so that the 10 % verdict is about the pacing, not the machine's speed. Chromium runs
at a lower CPU priority (nice 10) for the same reason: its software rendering must not
decide the verdict.
"""

import json
import os
import time

import numpy as np
import pytest

from drake_exo.cli import main
from drake_exo.live.browser import HeadlessPage, SessionProcess, free_port
from drake_exo.live.session import SESSION_FILE
from drake_exo.results.chromium import find_chromium
from drake_exo.results.reader import latch_times, load_results

TARGET_RATE = 0.1


@pytest.fixture(scope="module")
def chromium():
    path = find_chromium()
    if path is None and os.environ.get("DRAKE_EXO_REQUIRE_CHROMIUM"):
        pytest.fail("DRAKE_EXO_REQUIRE_CHROMIUM is set (.ci/run) but no Chromium was found")
    if path is None:
        pytest.skip("no Chromium on this machine, so the browser test cannot run (Debian: "
                    "apt-get install -y chromium; .ci/run installs it)")
    return path


def test_key_pressed_in_the_browser_latches_a_window(chromium, tmp_path):
    out = tmp_path / "live"
    args = ["--port", str(free_port()), "--duration", "1.2", "--realtime-rate",
            str(TARGET_RATE), "--no-figures", "--out", str(out),
            "--set", "controller.fit_samples=400"]
    with SessionProcess(args) as session:
        url = session.url()
        with HeadlessPage((640, 480), chromium=chromium, nice=10) as page:
            page.navigate(url)
            # The page has the session's controls (sent over the websocket once connected).
            page.wait_for("document.body && document.body.innerText.includes('Push +x (D)')")
            deadline = time.time() + 120
            while "the session runs" not in session.output:  # it starts on the connection
                assert session.proc.poll() is None and time.time() < deadline, session.output
                time.sleep(0.05)
            time.sleep(0.4 / TARGET_RATE)  # about 0.4 s of simulated time without a push
            page.press("KeyD", "d", 68)  # push forward (+x)
            assert session.wait(120) == 0, session.output

    record = json.loads((out / SESSION_FILE).read_text())
    presses = [e for e in record["controls"] if e["control"] == "push_forward"]
    assert len(presses) == 1, record["controls"]
    t_press = presses[0]["t"]
    assert t_press > 0.2

    # A window latched because of the key: nothing before it, the first latch within the
    # push's rise, on a measured force along +x (the window's latched f_h).
    _, signals = load_results(out)
    t, F_h = signals["t"], signals["F_h"]
    assert np.all(F_h[t <= t_press + 1e-9] == 0.0)
    latches = latch_times(signals["latch_time"])
    assert len(latches) >= 1 and t_press < latches[0] < t_press + 0.15, (t_press, latches)
    latched = signals["latched_force"][np.searchsorted(t, latches[0] + 1e-9)]
    assert latched[0] > 2.0 and abs(latched[1]) < 1.0

    assert main(["verify", str(out), "--out", str(tmp_path / "verification")]) == 0

    achieved = record["achieved_realtime_rate"]
    print(f"achieved real-time rate {achieved:.4f} (target {TARGET_RATE})")
    assert abs(achieved / TARGET_RATE - 1.0) <= 0.10, (achieved, record["pace"])

"""The README's screenshot of a live session (``drake-exo interact``), taken by headless
Chromium on the real page: a session of subject 1 starts, the page's controls are opened,
the push key D is pressed a few times (a push forward, +x), and the page is captured while
the reshaping window is open. The session runs at real-time rate 0.25 by default, a pace the
2-core machine keeps even when loaded while Chromium renders the page in software (at normal
priority, so that the captured frame is the current one).

    python analysis/live_screenshot.py [--out analysis/figures/live_session.png]
                                       [--realtime-rate R]
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from drake_exo.cli import run_guarded
from drake_exo.live.browser import HeadlessPage, SessionProcess, free_port

FIGURES = Path(__file__).resolve().parent / "figures"


def take(out: Path, rate: float = 0.25, size: tuple[int, int] = (1100, 720)) -> Path:
    with tempfile.TemporaryDirectory() as scratch:
        args = ["--port", str(free_port()), "--duration", "4", "--realtime-rate", str(rate),
                "--no-figures", "--out", str(Path(scratch) / "session")]
        with SessionProcess(args) as session, HeadlessPage(size) as page:
            page.navigate(session.url())
            page.wait_for("document.body && document.body.innerText.includes('Push +x (D)')")
            page.evaluate("document.querySelector('.dg .close-button').click()")  # open them
            time.sleep(2.5 / rate)  # 2.5 s into the run: past the ramp, x_d* is moving
            for _ in range(6):  # a held key: its auto-repeat presses again
                page.press("KeyD", "d", 68)
                time.sleep(0.1 / rate)
            time.sleep(0.1 / rate)
            page.screenshot(out)
            if session.wait(60) != 0:
                raise RuntimeError(f"the session failed: {session.output[-2000:]}")
        print(json.dumps({k: v for k, v in json.loads(
            (Path(scratch) / "session" / "session.json").read_text()).items()
            if k != "controls"}), file=sys.stderr)
    print(f"screenshot written to {out}", file=sys.stderr)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=FIGURES / "live_session.png")
    parser.add_argument("--realtime-rate", type=float, default=0.25)
    args = parser.parse_args()
    return run_guarded(lambda: take(args.out, args.realtime_rate) and 0,
                       prog="live_screenshot")


if __name__ == "__main__":
    raise SystemExit(main())

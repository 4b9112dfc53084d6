"""The live page in a real browser: headless Chromium driven over the Chrome DevTools
Protocol (CDP), with the standard library only.

``--remote-debugging-pipe`` makes Chromium read CDP commands from file descriptor 3 and write
responses and events to descriptor 4, each message one JSON text ended by a NUL byte. The
browser is started with ``os.posix_spawn`` (its file actions put the pipe ends on 3 and 4;
safe in a process with threads, unlike ``preexec_fn``), in a session of its own so that
``close`` can end its whole process group. Flags as in ``results.chromium``: a fresh
profile, no network but 127.0.0.1 and localhost (the Meshcat server).

``SessionProcess`` runs ``drake-exo interact`` as a child process and reads its Meshcat
address from its messages. Both serve the browser test of ``drake-exo interact`` and
``analysis/live_screenshot.py``.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from drake_exo.results.chromium import find_chromium

__all__ = ["CdpError", "HeadlessPage", "SessionProcess", "free_port"]


class CdpError(RuntimeError):
    """Chromium answered a command with an error, closed the pipe, or did not answer."""


class HeadlessPage:
    """One page of a headless Chromium of window ``size`` [px]; a context manager.

    ``nice`` > 0 starts the browser at that lower CPU priority (its software WebGL renderer
    then yields to the simulation on a small machine)."""

    def __init__(self, size: tuple[int, int] = (1000, 700), chromium: str | None = None,
                 nice: int = 0):
        chromium = chromium or find_chromium()
        if chromium is None:
            raise CdpError("no Chromium found (Debian: apt-get install -y chromium)")
        self._profile = tempfile.mkdtemp(prefix="drake_exo_cdp_")
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []
        args = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                f"--user-data-dir={self._profile}",
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1, EXCLUDE localhost",
                "--run-all-compositor-stages-before-draw", "--remote-debugging-pipe",
                f"--window-size={size[0]},{size[1]}", "about:blank"]
        if nice > 0:
            args = [shutil.which("nice") or "/usr/bin/nice", "-n", str(int(nice)), *args]
        to_browser, from_browser = os.pipe(), os.pipe()
        devnull = os.open(os.devnull, os.O_RDWR | os.O_CLOEXEC)
        # All above 10, so that the file actions' dup2 onto 0-4 cannot clobber one of them.
        ends = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
                for fd in (to_browser[0], from_browser[1], devnull)]
        for fd in (to_browser[0], from_browser[1], devnull):
            os.close(fd)
        null = ends.pop()
        try:
            self.pid = os.posix_spawn(args[0], args, os.environ, file_actions=[
                (os.POSIX_SPAWN_DUP2, ends[0], 3), (os.POSIX_SPAWN_DUP2, ends[1], 4),
                (os.POSIX_SPAWN_DUP2, null, 0), (os.POSIX_SPAWN_DUP2, null, 1),
                (os.POSIX_SPAWN_DUP2, null, 2)], setsid=True)
        finally:
            for fd in (*ends, null):
                os.close(fd)
        self._write, self._read = to_browser[1], from_browser[0]
        try:
            targets = self.call("Target.getTargets")["targetInfos"]
            page = next(t for t in targets if t["type"] == "page")
            self._session = self.call("Target.attachToTarget",
                                      {"targetId": page["targetId"], "flatten": True},
                                      session=False)["sessionId"]
            self.call("Page.enable")
            self.call("Emulation.setDeviceMetricsOverride",
                      {"width": size[0], "height": size[1], "deviceScaleFactor": 1,
                       "mobile": False})
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> HeadlessPage:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _receive(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            ready, _, _ = select.select([self._read], [], [], max(0.0, deadline - time.time()))
            if not ready:
                raise CdpError("Chromium did not answer in time")
            chunk = os.read(self._read, 1 << 16)
            if not chunk:
                raise CdpError("Chromium closed the DevTools pipe")
            self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        try:
            return json.loads(message)
        except ValueError:
            raise CdpError(f"not a CDP message: {message[:200]!r}") from None

    def call(self, method: str, params: dict | None = None, timeout: float = 30.0,
             session: bool = True) -> dict:
        """Sends one CDP command (to the page's session unless ``session`` is False) and
        returns its result; events that arrive meanwhile are kept in ``events``."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session and getattr(self, "_session", None):
            message["sessionId"] = self._session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        deadline = time.time() + timeout
        while True:
            answer = self._receive(deadline)
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise CdpError(f"{method}: {answer['error']}")
                return answer.get("result", {})
            self.events.append(answer)

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str) -> object:
        """The value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", {"expression": expression,
                                                "returnByValue": True})
        if "exceptionDetails" in result:
            raise CdpError(f"{expression}: {result['exceptionDetails'].get('text')}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60.0, poll: float = 0.1) -> object:
        """Evaluates ``expression`` until it is truthy; returns that value. Raises CdpError
        after ``timeout`` s."""
        deadline = time.time() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.time() > deadline:
                raise CdpError(f"still false after {timeout} s: {expression}")
            time.sleep(poll)

    def press(self, code: str, key: str, key_code: int) -> None:
        """One key press (down, up) as a user's keyboard gives it: ``code`` as in
        KeyboardEvent.code ("KeyD"), ``key`` ("d") and the Windows virtual key code (68)."""
        for kind in ("keyDown", "keyUp"):
            self.call("Input.dispatchKeyEvent", {"type": kind, "code": code, "key": key,
                                                 "windowsVirtualKeyCode": key_code})

    def screenshot(self, png: str | Path) -> Path:
        """Saves what the page shows now as a PNG."""
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        png = Path(png)
        png.write_bytes(base64.b64decode(data))
        return png

    def close(self) -> None:
        """Closes the browser (its whole process group if it does not exit in 10 s)."""
        if getattr(self, "pid", None) is None:
            return
        try:
            self.call("Browser.close", session=False, timeout=5.0)
        except (CdpError, OSError):
            pass
        deadline = time.time() + 10.0
        while os.waitpid(self.pid, os.WNOHANG) == (0, 0):
            if time.time() > deadline:
                try:
                    os.killpg(self.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                os.waitpid(self.pid, 0)
                break
            time.sleep(0.05)
        self.pid = None
        for fd in (self._write, self._read):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class SessionProcess:
    """``drake-exo interact ARGS`` as a child process (``python -m drake_exo``), its
    messages (stderr) collected line by line in ``lines``; a context manager that kills it
    if it is still running at the end."""

    def __init__(self, args: list[str]):
        self.proc = subprocess.Popen([sys.executable, "-m", "drake_exo", "interact", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    def __enter__(self) -> SessionProcess:
        return self

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def url(self, timeout: float = 120.0) -> str:
        """The Meshcat address the session printed, as http://127.0.0.1:PORT/."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            found = re.search(r"Meshcat at http://[^:]+:(\d+)", self.output)
            if found:
                return f"http://127.0.0.1:{found.group(1)}/"
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise RuntimeError(f"interact printed no Meshcat address: {self.output[-2000:]}")

    def wait(self, timeout: float) -> int:
        """The exit code, once the session ended (within ``timeout`` s)."""
        code = self.proc.wait(timeout)
        self._reader.join(5.0)
        return code

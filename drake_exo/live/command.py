"""``drake-exo interact``: options checked, scenario loaded, Meshcat opened, the session run
and its folder written (``session``). Bad input fails before anything is built, with the
option named: ``--out`` (``results.folder``), ``--port``, ``--realtime-rate``, ``--duration``
and the ``--set`` overrides (``scenario.load_scenario``)."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams

from drake_exo.config_io import COMMAND_LINE, ConfigError
from drake_exo.live.session import (
    REPLAY_FILE,
    LiveSession,
    SessionOptions,
    write_session,
)
from drake_exo.results.replay import open_meshcat
from drake_exo.results.writer import ResultsWriter
from drake_exo.scenario import Scenario, load_scenario, option_override

__all__ = ["InteractOptions", "default_out", "interact", "live_scenario", "meshcat_on"]


@dataclasses.dataclass
class InteractOptions:
    """The command line of ``drake-exo interact``."""

    scenario: str | None = None
    overrides: list[str] = dataclasses.field(default_factory=list)
    out: str | None = None
    overwrite: bool = False
    port: int | None = None
    duration: float | None = None
    realtime_rate: float = 1.0
    wait: bool = True
    figures: bool = True


def default_out() -> str:
    """``results/live-YYYYmmdd-HHMMSS``: a new folder per session."""
    return str(Path("results") / time.strftime("live-%Y%m%d-%H%M%S"))


def meshcat_on(port: int | None) -> Meshcat:
    """A Meshcat server on localhost: on ``port``, or the first free one of Drake's range
    (then 7100-7199). Raises ConfigError naming --port if that port is out of range or
    taken."""
    if port is None:
        return open_meshcat()
    if not 1 <= port <= 65535:
        raise ConfigError(COMMAND_LINE, "--port", f"must be a TCP port in 1-65535, got {port}")
    try:
        return Meshcat(MeshcatParams(host="localhost", port=port))
    except RuntimeError:
        raise ConfigError(COMMAND_LINE, "--port",
                          f"port {port} is taken (Meshcat cannot listen on it): name "
                          "another port, or leave --port out to take a free one") from None


def live_scenario(name: str | None, overrides: list[str],
                  duration: float | None = None) -> Scenario:
    """The scenario of a session: ``name`` with the user as its human force
    (``human_force.kind: live``). ``reshaping.past_end_policy`` is ``run_past`` unless
    overridden (a session ends when the user quits, so a window is latched whatever its end;
    the folder's scenario then replays the same windows). ``duration`` stands for --duration.
    """
    for text in overrides:
        field, _, value = text.partition("=")
        if field.strip() == "human_force.kind" and value.strip() != "live":
            raise ConfigError(f"{COMMAND_LINE} (--set {text})", "human_force.kind",
                              "interact makes you the human force (kind live); drop this "
                              "override, or replay a recorded force with 'simulate'")
    items = [option_override("reshaping.past_end_policy", "run_past",
                             "interact (a session latches every window)"), *overrides,
             option_override("human_force.kind", "live", "interact (you are the force)")]
    if duration is not None:
        items.append(option_override("duration", duration, f"--duration {duration:g}"))
    scenario = load_scenario(name, items)
    source = Path(scenario.source).stem
    scenario.description = f"live session (drake-exo interact) on {source}"
    return scenario


def interact(options: InteractOptions) -> int:
    """Runs a session; returns the exit code (0: folder written, 1: the barrier broke, the
    folder is written all the same)."""
    rate = options.realtime_rate
    if not (math.isfinite(rate) and rate >= 0):
        raise ConfigError(COMMAND_LINE, "--realtime-rate",
                          f"must be a finite number >= 0 (0: as fast as it goes), got {rate}")
    scenario = live_scenario(options.scenario, options.overrides, options.duration)
    writer = ResultsWriter(options.out or default_out(), overwrite=options.overwrite)
    try:
        meshcat = meshcat_on(options.port)
        print(f"drake-exo: live session of {scenario.source} for up to {scenario.duration:g} s "
              f"at real-time rate {rate:g} -> {writer.out}", file=sys.stderr)
        print(f"drake-exo: Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True)
        session = LiveSession(scenario, meshcat,
                              SessionOptions(realtime_rate=rate, wait_for_browser=options.wait))
        record = session.run()
    except BaseException:
        writer.abort()
        raise
    info = record.session
    print(f"drake-exo: session ended ({info['ended_by']}) at t = {info['sim_time_s']:.2f} s; "
          f"achieved real-time rate {info['achieved_realtime_rate']:.3f} (target {rate:g}); "
          "writing the results", file=sys.stderr, flush=True)
    out = write_session(record, writer, figures=options.figures)
    print(f"results written to {out}; replay the recorded force with: drake-exo simulate "
          f"{out / REPLAY_FILE} --out {out}-replay", file=sys.stderr)
    if record.barrier_broken:
        print(f"drake-exo: the run failed: {info['barrier']}", file=sys.stderr)
        return 1
    return 0

"""A live session: the closed loop of Fig. 2 paced at a real-time rate, the user's controls
as its human force, drawn live in Meshcat, and a results folder on quit.

``LiveSession.run`` loops, one sampling period of the live force (``human_force.live.period``,
10 ms) per turn: look at the controls (``controls.Controls``), fix the commanded force on
``LiveHumanForce``'s ``command`` input, ``Simulator.AdvanceTo`` the next sample time (the
Simulator paces itself, ``set_target_realtime_rate``), read the knot the block sampled, and
redraw (``view.LiveView``: frames at ``frame_rate`` per wall second, the status text at
``status_rate``, the reshaped plan at each latch). It ends at ``duration``, at Quit, at
Ctrl-C or at SIGTERM (both only set a flag that the loop reads between two periods, so the
simulation is never interrupted inside a step), or when the barrier breaks.

Reset and Reshaping on/off start a new run from t = 0 (reshaping toggled in its scenario):
the folder written at the end holds one run of one scenario, so that the recorded force
replays it.

``write_session`` writes a normal results folder (``results.writer``: the staged folder is
moved into place complete, or not at all) and three more files:

    OUT/human_force.csv   the user's force at every knot (time, F_x, F_y): linear
                          interpolation through them is F_h exactly (``blocks.live_force``)
    OUT/replay.yaml       the scenario as run with ``human_force.kind: csv`` on that file:
                          ``drake-exo simulate OUT/replay.yaml`` reproduces the session
    OUT/session.json      target and achieved real-time rate, how it ended, the controls
                          used (simulated time of each press or slider move), the knots'
                          count, and ``pace``: (running wall time, simulated time) every
                          0.5 s of wall-clock time
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from drake_exo.blocks.human_force import CSV_COLUMNS
from drake_exo.blocks.live_force import LiveHumanForce
from drake_exo.diagram import build_diagram
from drake_exo.laws.blf import barrier_message
from drake_exo.live.controls import SLIDERS, Controls
from drake_exo.live.view import LiveView
from drake_exo.results.writer import ResultsWriter, summarize
from drake_exo.scenario import Scenario
from drake_exo.simulation import (
    RunResult,
    log_periods,
    logged_signals,
    simulator_config,
)

__all__ = ["FORCE_FILE", "REPLAY_FILE", "SESSION_FILE", "LiveSession", "SessionOptions",
           "SessionRecord", "write_session"]

FORCE_FILE = "human_force.csv"
REPLAY_FILE = "replay.yaml"
SESSION_FILE = "session.json"
#: Wall-clock period [s] of the (running wall time, simulated time) samples of session.json.
PACE_PERIOD = 0.5


@dataclasses.dataclass
class SessionOptions:
    """How a session runs (not part of the scenario: nothing here changes the run)."""

    #: Target real-time rate (``Simulator.set_target_realtime_rate``); 0: as fast as it goes.
    realtime_rate: float = 1.0
    #: Start only once a browser has connected to the Meshcat page.
    wait_for_browser: bool = True
    #: Frames drawn per wall-clock second, and status-text updates per second.
    frame_rate: float = 30.0
    status_rate: float = 5.0
    #: Wall-clock span [s] over which the status text's "rate" is measured.
    rate_window: float = 2.0


@dataclasses.dataclass
class SessionRecord:
    """What a session leaves: its last run (``result``, as ``simulate`` returns one, its
    scenario's duration the time the run reached), the user's force at the knots
    (``knots``: rows t, F_x, F_z) and ``session`` (session.json)."""

    result: RunResult
    knots: np.ndarray
    session: dict

    @property
    def barrier_broken(self) -> bool:
        return self.session["ended_by"] == "barrier"


class _StopSignals:
    """Inside the block, SIGINT and SIGTERM only record that they came (``name``): the loop
    ends the session at its next turn. Outside it, the previous handlers are back, so a
    second Ctrl-C while the folder is written abandons it (nothing is left behind)."""

    def __init__(self):
        self.name: str | None = None
        self._previous: dict = {}

    def _handler(self, signum, frame) -> None:
        self.name = "Ctrl-C" if signum == signal.SIGINT else "SIGTERM"

    def __enter__(self) -> _StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


class _Run:
    """One simulation of ``scenario`` from t = 0, built and logged as ``simulate`` does
    (``build_diagram``, ``ApplySimulatorConfig``, ``simulation.log_periods`` and
    ``logged_signals``, the barrier monitor),
    with the live force's ``command`` input fixed by the session."""

    def __init__(self, scenario: Scenario, realtime_rate: float):
        self.scenario = scenario
        self.exo = exo = build_diagram(scenario, log_periods(scenario))
        self.simulator = Simulator(exo.diagram)
        self.config = simulator_config(scenario)
        ApplySimulatorConfig(self.config, self.simulator)
        # The pace is the session's, not the scenario's: replay.yaml runs unpaced.
        self.simulator.set_target_realtime_rate(realtime_rate)
        self.context = context = self.simulator.get_mutable_context()
        plant_context = exo.plant.GetMyMutableContextFromRoot(context)
        exo.plant.SetPositions(plant_context, exo.q0 + np.asarray(scenario.initial_joint_error))
        exo.plant.SetVelocities(plant_context, np.zeros(2))
        self.plant_context = plant_context
        force = exo.diagram.GetSubsystemByName("human_force")
        if not isinstance(force, LiveHumanForce):
            raise ValueError("a live session needs human_force.kind = live")
        self.force = force
        self.force_context = force.GetMyMutableContextFromRoot(context)
        self.reshaper_context = exo.reshaper.GetMyContextFromRoot(context)
        self.period = force.period
        self._command = np.zeros(2)
        force.command_input.FixValue(self.force_context, self._command)
        self._F_h = exo.diagram.GetOutputPort("F_h")
        self._x_d = exo.diagram.GetOutputPort("x_d")
        self.knots: list[tuple[float, float, float]] = []
        self.k = 0  # sample periods simulated
        self.z1_ratio = 0.0
        self.peak_z1 = 0.0
        self.broken: str | None = None
        self._totals = collections.Counter()
        self._set_monitor()

    def _set_monitor(self) -> None:
        """The monitor of ``simulate``: Theorem 5's barrier at every accepted step."""
        plant, inverse = self.exo.plant, self.exo.kinematics.inverse
        plant_context = self.plant_context
        task_reference = self.exo.impedance.position_reader(self.context)
        k_d = float(self.scenario.controller.k_d)
        controller_name = self.exo.controller.get_name()
        succeeded = EventStatus.Succeeded()

        def monitor(root_context) -> EventStatus:
            z1 = plant.GetPositions(plant_context) - inverse(task_reference())
            norm = math.sqrt(z1 @ z1)
            self.z1_ratio = norm / k_d
            self.peak_z1 = max(self.peak_z1, norm)
            if norm < k_d:
                return succeeded
            message = barrier_message(root_context.get_time(), z1, k_d)
            if message is None:
                return succeeded
            self.broken = f"{controller_name}: {message}"
            return EventStatus.Failed(None, self.broken)

        self.simulator.set_monitor(monitor)

    @property
    def t(self) -> float:
        return self.context.get_time()

    def start(self) -> None:
        self.simulator.Initialize()

    def resume(self) -> None:
        """After a pause: the pace restarts from now (the Simulator would otherwise run
        flat out to catch up), keeping the integrator's counts."""
        self._keep_statistics()
        self.simulator.ResetStatistics()

    def _keep_statistics(self) -> None:
        integrator = self.simulator.get_integrator()
        self._totals.update(
            steps=integrator.get_num_steps_taken(),
            derivative_evaluations=integrator.get_num_derivative_evaluations(),
            step_shrinkages_from_error_control=(
                integrator.get_num_step_shrinkages_from_error_control()))

    def command(self, force: np.ndarray) -> None:
        """The force the user commands [N], sampled at the next knot."""
        if not np.array_equal(force, self._command):
            self._command = np.array(force, dtype=float)
            self.force.command_input.FixValue(self.force_context, self._command)

    def advance(self, end: float) -> bool:
        """Simulates one sample period (or up to ``end``); False if the barrier broke."""
        target = min((self.k + 1) * self.period, end)
        try:
            self.simulator.AdvanceTo(target)
        except RuntimeError:
            if self.broken is None:
                raise
            return False
        if target == (self.k + 1) * self.period:
            self.k += 1
        self._record_knot()
        return True

    def _record_knot(self) -> None:
        t_k, F_k = self.force.knot(self.force_context)
        if self.knots and t_k <= self.knots[-1][0]:
            return
        if self.knots and t_k - self.knots[-1][0] > 1.5 * self.period:
            raise RuntimeError(f"live force: the knot after t = {self.knots[-1][0]} s came at "
                               f"t = {t_k} s (a sample period was skipped)")
        self.knots.append((t_k, float(F_k[0]), float(F_k[1])))

    def F_h(self) -> np.ndarray:
        return self._F_h.Eval(self.context).copy()

    def x_d(self) -> np.ndarray:
        return self._x_d.Eval(self.context).copy()

    def q(self) -> np.ndarray:
        return self.exo.plant.GetPositions(self.plant_context)

    def window(self):
        """The reshaper's latched window (``ReshapingWindow``)."""
        return self.exo.reshaper.latched_window(self.reshaper_context)

    def plan(self, samples: int = 81) -> np.ndarray | None:
        """x_d [m] over the live window [t_i, t_f] as latched (samples × 2), or None without
        one. Evaluated on a copy of the reshaper's context at later times: with the default
        ``per_window`` integration x_d depends on time and the latched window only."""
        window = self.window()
        if not window.active or self.scenario.reshaping.pdnn_integration != "per_window":
            return None
        reshaper = self.exo.reshaper
        scratch = reshaper.CreateDefaultContext()
        scratch.SetTimeStateAndParametersFrom(self.reshaper_context)
        port = reshaper.GetOutputPort("x_d")
        points = []
        for t in np.linspace(window.t_i, window.t_f, samples):
            scratch.SetTime(float(t))
            points.append(port.Eval(scratch).copy())
        return np.array(points)

    def record(self, wall: float, session: dict) -> SessionRecord:
        """The run as ``simulate`` would return it, ending where it got to."""
        self._keep_statistics()
        end = self.t
        final = self.force.get_output_port(0).Eval(self.force_context)
        if not self.knots or end > self.knots[-1][0]:
            self.knots.append((end, float(final[0]), float(final[1])))
        signals = logged_signals(self.exo, self.context)
        if len(signals["t"]) < 2 or len(signals["t_adaptive"]) < 2:
            raise RuntimeError(f"the session ended at t = {end:.3f} s, before two samples of "
                               "every signal were logged: nothing to save")
        as_run = copy.deepcopy(self.scenario)
        as_run.duration = float(signals["t"][-1])
        stats = dict(name=self.config.integration_scheme, accuracy=self.config.accuracy,
                     max_step_size=self.config.max_step_size, **self._totals,
                     sim_time_s=as_run.duration, wall_time_s=wall)
        result = RunResult(scenario=as_run, signals=signals, config=self.config,
                           stats=stats, max_z1_norm=self.peak_z1, exo=self.exo)
        return SessionRecord(result=result, knots=np.array(self.knots), session=session)


def _toggled_reshaping(scenario: Scenario) -> Scenario:
    toggled = copy.deepcopy(scenario)
    toggled.reshaping.enabled = not scenario.reshaping.enabled
    return toggled


class LiveSession:
    """A session of ``scenario`` (``human_force.kind: live``) in ``meshcat``, up to
    ``duration`` [s] of simulated time (the scenario's if None).

    ``before_poll(t)``, if given, is called before each look at the controls with the
    simulated time (tests drive the controls through Meshcat's own API there)."""

    def __init__(self, scenario: Scenario, meshcat: Meshcat,
                 options: SessionOptions | None = None, duration: float | None = None,
                 before_poll: Callable[[float], None] | None = None):
        if scenario.human_force.kind != "live":
            raise ValueError("a live session needs human_force.kind = live")
        self.scenario = scenario
        self.meshcat = meshcat
        self.options = options or SessionOptions()
        self.duration = float(scenario.duration if duration is None else duration)
        self._before_poll = before_poll
        self._events: list[dict] = []
        self._rates: collections.deque = collections.deque()
        self._pace: list[tuple[float, float]] = []  # (running wall time, t) of the last run

    def _wait_for_browser(self) -> None:
        print(f"drake-exo: open {self.meshcat.web_url()} in a browser; the session starts "
              "when it connects (Ctrl-C to give up)", file=sys.stderr, flush=True)
        while self.meshcat.GetNumActiveConnections() == 0:
            time.sleep(0.05)

    def _recent_rate(self, wall: float, t: float) -> float:
        """Simulated over wall time over the last ``rate_window`` s of running."""
        rates = self._rates
        rates.append((wall, t))
        while len(rates) > 2 and wall - rates[1][0] >= self.options.rate_window:
            rates.popleft()
        (w0, t0) = rates[0]
        return (t - t0) / (wall - w0) if wall > w0 else 0.0

    def _status(self, run: _Run, rate: float, paused: bool, window_open: bool
                ) -> list[str]:
        target = self.options.realtime_rate
        F = run.F_h()
        pace = f"rate {rate:4.2f}" + (f" (target {target:g})" if target > 0 else " (unpaced)")
        if target > 0 and rate < 0.9 * target:
            pace += " SLOWER THAN TARGET"
        return [
            f"t {run.t:6.2f} s   |z1|/k_d {run.z1_ratio:4.2f}   window "
            f"{'OPEN' if window_open else 'closed'}",
            f"{pace}   reshaping {'on' if run.scenario.reshaping.enabled else 'off'}"
            + ("   PAUSED" if paused else ""),
            f"F_h {F[0]:+5.1f} {F[1]:+5.1f} N   push W A S D, pause Space, quit Q",
        ]

    def run(self) -> SessionRecord:
        """Runs the session to its end (module docstring) and returns its last run."""
        options = self.options
        if options.wait_for_browser:
            self._wait_for_browser()
        scenario = self.scenario
        view = LiveView(self.meshcat, scenario)
        controls = Controls(self.meshcat, scenario.human_force.live)
        run = _Run(scenario, options.realtime_rate)
        runs, paused, ended_by = 1, False, None
        wall = 0.0  # running wall time of the current run (pauses excluded)
        last_frame = last_status = -math.inf
        latched = -math.inf
        sliders = np.zeros(len(SLIDERS))
        run.start()
        print(f"drake-exo: the session runs (up to {self.duration:g} s): push with W A S D, "
              "the sliders or a gamepad's stick; Space pauses, R resets, T turns reshaping "
              "on/off, Q (or Ctrl-C) quits and saves", file=sys.stderr, flush=True)
        mark = time.perf_counter()
        try:
            with _StopSignals() as stop:
                while True:
                    now = time.perf_counter()
                    if not paused:
                        wall += now - mark
                    mark = now
                    if stop.name is not None:
                        ended_by = stop.name
                        break
                    if self._before_poll is not None:
                        self._before_poll(run.t)
                    poll = controls.poll(run.t)
                    for name in poll.pressed:
                        self._events.append(dict(run=runs, t=run.t, control=name))
                    for label, value, old in zip(SLIDERS, poll.sliders, sliders, strict=True):
                        if value != old:
                            self._events.append(dict(run=runs, t=run.t, control=label,
                                                     value=float(value)))
                    sliders = poll.sliders
                    if "quit" in poll.pressed:
                        ended_by = "quit"
                        break
                    if "reset" in poll.pressed or "reshaping" in poll.pressed:
                        if "reshaping" in poll.pressed:
                            scenario = _toggled_reshaping(scenario)
                        run = _Run(scenario, options.realtime_rate)
                        runs += 1
                        controls.restart()
                        view.restart(scenario)
                        self._rates.clear()
                        self._pace.clear()
                        wall, latched, last_status = 0.0, -math.inf, -math.inf
                        run.start()
                        mark = time.perf_counter()
                        continue
                    if poll.pressed.count("pause") % 2:
                        paused = not paused
                        last_status = -math.inf
                        if not paused:
                            run.resume()
                            self._rates.clear()
                    if run.t >= self.duration - 1e-12:
                        ended_by = "duration"
                        break
                    window = run.window()
                    window_open = window.active and run.t <= window.t_f
                    if paused:
                        if now - last_status >= 1.0 / options.status_rate:
                            view.show_status(self._status(run, 0.0, True, window_open),
                                             window_open)
                            last_status = now
                        time.sleep(0.02)
                        continue
                    run.command(poll.command)
                    if not run.advance(self.duration):
                        ended_by = "barrier"
                        break
                    window = run.window()
                    if window.active and window.t_i != latched:
                        latched = window.t_i
                        plan = run.plan()
                        if plan is not None:
                            view.show_plan(plan)
                    now = time.perf_counter()
                    rate = self._recent_rate(wall + (now - mark), run.t)
                    if wall + (now - mark) >= len(self._pace) * PACE_PERIOD:
                        self._pace.append((round(wall + (now - mark), 3), run.t))
                    if now - last_frame >= 1.0 / options.frame_rate:
                        view.show(run.t, run.q(), run.F_h(), run.x_d(),
                                  run.exo.desired(run.t)[0])
                        last_frame = now
                    if now - last_status >= 1.0 / options.status_rate:
                        window_open = window.active and run.t <= window.t_f
                        view.show_status(self._status(run, rate, False, window_open),
                                         window_open)
                        last_status = now
        finally:
            controls.close()
        if not paused:
            wall += time.perf_counter() - mark
        session = dict(
            target_realtime_rate=options.realtime_rate,
            achieved_realtime_rate=run.t / wall if wall > 0 else 0.0,
            wall_time_s=wall, sim_time_s=run.t, ended_by=ended_by, runs=runs,
            reshaping=run.scenario.reshaping.enabled, barrier=run.broken,
            controls=self._events, pace=self._pace)
        record = run.record(wall, session)
        session["knots"] = len(record.knots)
        return record


def write_session(record: SessionRecord, writer: ResultsWriter, figures: bool = True
                  ) -> Path:
    """Writes ``record`` into ``writer``'s staging folder (the results folder of
    ``results.writer`` plus human_force.csv, replay.yaml and session.json) and commits it;
    on any failure the staging folder is removed and nothing is left."""
    try:
        result = record.result
        summary = summarize(result)
        summary["live"] = {k: record.session[k] for k in (
            "target_realtime_rate", "achieved_realtime_rate", "ended_by", "runs")}
        writer.write(result, summary)
        staging = writer.staging
        with open(staging / FORCE_FILE, "w", encoding="utf-8", newline="") as f:
            f.write(",".join(CSV_COLUMNS) + "\n")
            for t, fx, fz in record.knots:
                f.write(f"{float(t)!r},{float(fx)!r},{float(fz)!r}\n")
        replay = copy.deepcopy(result.scenario)
        replay.human_force.kind = "csv"
        replay.human_force.csv_file = FORCE_FILE
        replay.human_force.csv_outside = "zero"
        (staging / REPLAY_FILE).write_text(
            "# The live session of this folder with its recorded force (human_force.csv):\n"
            "#   drake-exo simulate replay.yaml --out FOLDER  reproduces it.\n"
            + yaml_dump_typed(replay), encoding="utf-8")
        with open(staging / SESSION_FILE, "w", encoding="utf-8") as f:
            json.dump(record.session, f, indent=1, allow_nan=False)
        writer.write_extras(result, figures=figures)
    except BaseException:
        writer.abort()
        raise
    return writer.commit()

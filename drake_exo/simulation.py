"""The one place that runs the diagram: ``simulate(scenario)``.

Drake's ``SimulatorConfig`` from the scenario (optionally overridden) goes through
``ApplySimulatorConfig``; a monitor stops the run on a barrier violation (Theorem 5) and
tracks ‖z1‖ at every accepted step; a progress line reports simulated time.
"""

import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import EventStatus

from drake_exo.diagram import LOG_SUFFIXES, ExoDiagram, build_diagram
from drake_exo.laws.blf import barrier_message
from drake_exo.laws.law_set import PAPER_LAWS, Laws
from drake_exo.scenario import Scenario

__all__ = ["ADAPTIVE_INPUTS", "ADAPTIVE_PORTS", "LOGGED_PORTS", "SENSOR_PORTS", "RunResult",
           "WallTimeExceededError", "log_periods", "logged_signals", "sensor_log_period",
           "simulate", "simulator_config"]

#: Exported ports of the Fig. 2 diagram that a run records.
#: (``x_d``, ``x_r``, ``q_r`` and ``qdot_r`` are taken from the logs of ``desired``,
#: ``reference`` and ``joint_reference``: the same values, and fewer output evaluations at
#: every sample.)
LOGGED_PORTS = ("state", "desired", "reference", "F_h", "F_measured", "tau",
                "tau_command", "tau_e", "f_dis", "diagnostics", "residual", "gap",
                "latch_time", "joint_reference", "control_points", "latched_force",
                "measured_state")  # the last only with faulty encoders
#: Also logged at every sample of the force sensor (as ``<name>_sensor``, times
#: ``t_sensor``): where the measured force changes, so the impedance model (8) and the
#: sensor model can be re-derived between its samples.
SENSOR_PORTS = ("F_h", "F_measured", "desired", "reference")
#: Logged every ``weights_log_period``, with the sample times ``t_adaptive`` (the last two
#: only with ``controller.update: sampled``: the latest sample's inputs, τ_k and x_k).
ADAPTIVE_PORTS = ("adaptive_state", "adaptive_state_derivative", "controller_sample",
                  "sample_adaptive_state")
#: Also logged at the adaptive samples, as ``<name>_adaptive``: what the controller saw at
#: the very instant its state and rate were logged. The two publish grids (k·0.01 s and
#: k·0.05 s in floating point) differ by an ulp, and update events (sensor samples, latches)
#: at the shared nominal time fall between them, so the 100 Hz samples are not that instant.
ADAPTIVE_INPUTS = ("state", "joint_reference", "tau_e", "tau", "tau_command", "f_dis",
                   "F_h", "diagnostics", "measured_state")  # the last with faulty encoders


class WallTimeExceededError(RuntimeError):
    """``simulate``'s wall-time budget ran out; ``sim_time`` [s] is how far the run got."""

    def __init__(self, message: str, sim_time: float):
        super().__init__(message)
        self.sim_time = sim_time


class _DeferredSignals:
    """Inside the block, SIGINT and SIGTERM (where Python handles them) are recorded and
    their handlers run at the next ``deliver()``, which the simulator's monitor calls at
    every step: the KeyboardInterrupt (or the CLI's termination) is raised there, at a step
    boundary, not inside whatever the signal interrupted (inside numba's dispatcher it
    surfaced as a SystemError). A signal still pending at the end is delivered then."""

    def __init__(self):
        self._handlers: dict = {}
        self._pending: list = []

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                handler = signal.getsignal(signum)
                if callable(handler):  # not SIG_IGN / SIG_DFL: a Python handler
                    self._handlers[signum] = handler
                    signal.signal(signum, lambda s, frame: self._pending.append((s, frame)))
        return self

    def deliver(self) -> None:
        if self._pending:
            signum, frame = self._pending[0]
            self._pending.clear()
            self._handlers[signum](signum, frame)

    def __exit__(self, *exc) -> None:
        for signum, handler in self._handlers.items():
            signal.signal(signum, handler)
        if exc[0] is None:
            self.deliver()


@dataclasses.dataclass
class RunResult:
    """Signals (``t`` and one array per logged port, samples × size) and run statistics."""

    scenario: Scenario
    signals: dict[str, np.ndarray]
    config: SimulatorConfig
    stats: dict
    max_z1_norm: float
    exo: ExoDiagram


class _Progress:
    """A one-line progress report in simulated time (a bar on a terminal, else 10 % lines)."""

    def __init__(self, duration: float, enabled: bool):
        self.duration, self.enabled = duration, enabled
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self.next_line = 0.1

    def update(self, t: float) -> None:
        if not self.enabled:
            return
        fraction = t / self.duration
        wall = time.perf_counter() - self.start
        text = (f"{t:6.2f}/{self.duration:.2f} s simulated, {wall:6.1f} s wall, "
                f"real-time factor {t / wall if wall > 0 else 0.0:5.2f}")
        if self.tty:
            bar = "#" * int(30 * fraction)
            print(f"\r[{bar:<30}] {text}", end="", file=sys.stderr, flush=True)
        elif fraction >= self.next_line - 1e-9:
            print(f"[{100 * fraction:3.0f}%] {text}", file=sys.stderr, flush=True)
            self.next_line += 0.1

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def sensor_log_period(scenario: Scenario) -> float:
    """The period of the ``<name>_sensor`` logs [s]: the force sensor's sample period (200 Hz
    by default; 0.005 s when it does not sample)."""
    sensor = scenario.human_force.sensor
    return 1.0 / sensor.sample_rate if sensor.enabled and sensor.sampled else 0.005


def simulator_config(scenario: Scenario) -> SimulatorConfig:
    """A copy of the scenario's SimulatorConfig (what ``ApplySimulatorConfig`` applies)."""
    return SimulatorConfig(**{f.name: getattr(scenario.simulator, f.name)
                              for f in SimulatorConfig.__fields__})


def log_periods(scenario: Scenario, log_period: float = 0.01,
                weights_log_period: float = 0.05) -> dict[str, float]:
    """What a run logs (``build_diagram``'s ``log_periods``): the ``LOGGED_PORTS`` every
    ``log_period``, the adaptive states and what the controller saw with them every
    ``weights_log_period``, the ``SENSOR_PORTS`` at the sensor's samples. ``simulate`` and
    the live session (``drake_exo.live``) log the same, so their folders read the same."""
    periods = dict.fromkeys(LOGGED_PORTS, log_period)
    periods.update(dict.fromkeys(ADAPTIVE_PORTS, weights_log_period))
    periods.update({f"{name}_adaptive": weights_log_period for name in ADAPTIVE_INPUTS})
    periods.update({f"{name}_sensor": sensor_log_period(scenario) for name in SENSOR_PORTS})
    return periods


def logged_signals(exo: ExoDiagram, context) -> dict[str, np.ndarray]:
    """The signals of a run from its root ``context``'s logs (``log_periods``): ``t`` and
    one array per logged name (samples × size), ``t_adaptive``/``t_sensor`` for the other
    periods, and the parts read from a wider log (``q_r``, ``qdot_r``, ``x_d``, ``x_r``)."""
    signals = {}
    for name, logged in exo.loggers.items():
        times, signals[name] = logged.samples(context)
        suffix = ("_adaptive" if name in ADAPTIVE_PORTS
                  else next((s for s in LOG_SUFFIXES if name.endswith(s)), ""))
        signals.setdefault(f"t{suffix}", times)
    signals["q_r"] = signals["joint_reference"][:, :2].copy()
    signals["qdot_r"] = signals["joint_reference"][:, 2:4].copy()
    signals["x_d"] = signals["desired"][:, :2].copy()
    signals["x_r"] = signals["reference"][:, :2].copy()
    return signals


def simulate(scenario: Scenario, *, log_period: float = 0.01,
             weights_log_period: float = 0.05, progress: bool = False,
             duration: float | None = None, on_barrier: str = "raise",
             on_advance: Callable[[float], None] | None = None,
             laws: Laws = PAPER_LAWS, wall_time_budget: float | None = None) -> RunResult:
    """Builds Fig. 2 for ``scenario`` and simulates it to ``duration`` (default: the
    scenario's). Signals are logged every ``log_period``; the controller's 1542 adaptive
    states and their rates every ``weights_log_period`` (as ``adaptive_state`` and
    ``adaptive_state_derivative`` with times ``t_adaptive``).

    ``on_barrier`` says what ‖z1‖ >= k_d at an accepted step does: "raise" (RuntimeError
    naming time and z1), "stop" (the run ends there and returns what it logged) or
    "continue" (the run goes on; for laws defined beyond the barrier, e.g. the PD
    baselines). With "stop" and "continue", ``stats["barrier_break"]`` holds the first
    violation's ``time`` and ``message`` (None if the barrier held). ``on_advance(t)`` is
    called after each of the 100 equal chunks of simulated time (e.g. to sample memory use).
    ``laws`` are the equations the blocks evaluate (``build_diagram``).
    ``wall_time_budget`` [s] (None: none) bounds the simulation's wall time: the monitor
    stops the run at the first step past it and ``WallTimeExceededError`` is raised (a campaign
    records it as a ``timeout``).
    """
    if on_barrier not in ("raise", "stop", "continue"):
        raise ValueError(f"on_barrier must be raise, stop or continue, got {on_barrier!r}")
    exo = build_diagram(scenario, log_periods(scenario, log_period, weights_log_period),
                        laws=laws)
    simulator = Simulator(exo.diagram)
    config = simulator_config(scenario)
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    plant_context = exo.plant.GetMyMutableContextFromRoot(context)
    exo.plant.SetPositions(plant_context, exo.q0 + np.asarray(scenario.initial_joint_error))
    exo.plant.SetVelocities(plant_context, np.zeros(2))

    plant, inverse = exo.plant, exo.kinematics.inverse
    task_reference = exo.impedance.position_reader(context)
    k_d = float(scenario.controller.k_d)
    controller_name = exo.controller.get_name()
    peak = {"z1": 0.0}
    broken: dict = {}
    succeeded = EventStatus.Succeeded()

    deferred = _DeferredSignals()
    deadline = {"at": math.inf, "hit": None}

    def monitor(root_context) -> EventStatus:
        deferred.deliver()  # a SIGINT or SIGTERM that arrived during the step raises here
        if time.perf_counter() > deadline["at"]:
            deadline["hit"] = (f"wall-time budget of {wall_time_budget:g} s exceeded at t = "
                               f"{root_context.get_time():.6f} s of {end:g} s simulated")
            return EventStatus.Failed(None, deadline["hit"])
        # Theorem 5's barrier at every accepted step; the controller words the failure.
        # z1 = q − q_r* with q_r* = Ω⁻¹(x_r), as JointReference computes it, but from the
        # impedance model's state: the controller's own z1 would cost a full evaluation of
        # the outer loop, since the integrator invalidates every cache at the next step.
        z1 = plant.GetPositions(plant_context) - inverse(task_reference())
        norm = math.sqrt(z1 @ z1)
        peak["z1"] = max(peak["z1"], norm)
        if norm < k_d:  # (NaN is not: it goes on to fail below)
            return succeeded
        message = barrier_message(root_context.get_time(), z1, k_d)
        if message is None:
            return succeeded
        message = f"{controller_name}: {message}"
        if not broken:
            broken.update(time=root_context.get_time(), message=message)
        if on_barrier == "continue":
            return succeeded
        # EventStatus.Failed(system, ...) with a Python LeafSystem segfaults in pydrake 1.51
        # when the Simulator formats the message: no system, the name is in the text.
        return EventStatus.Failed(None, message)

    simulator.set_monitor(monitor)
    end = scenario.duration if duration is None else duration
    report = _Progress(end, progress)
    wall_start = time.perf_counter()
    if wall_time_budget is not None:
        deadline["at"] = wall_start + float(wall_time_budget)
    try:
        simulator.Initialize()  # the monitor runs here too: a budget may run out already
    except RuntimeError:
        if deadline["hit"] is not None:
            raise WallTimeExceededError(deadline["hit"], context.get_time()) from None
        raise
    try:
        with deferred:
            for t in np.linspace(0.0, end, 101)[1:]:
                simulator.AdvanceTo(t)
                report.update(t)
                if on_advance is not None:
                    on_advance(t)
    except RuntimeError:
        if deadline["hit"] is not None:
            raise WallTimeExceededError(deadline["hit"], context.get_time()) from None
        if on_barrier != "stop" or not broken:
            raise
        end = context.get_time()  # stopped at the barrier: a result, not an error
    finally:
        report.close()
    wall = time.perf_counter() - wall_start

    integrator_ = simulator.get_integrator()
    stats = dict(
        name=config.integration_scheme, accuracy=config.accuracy,
        max_step_size=config.max_step_size,
        steps=integrator_.get_num_steps_taken(),
        derivative_evaluations=integrator_.get_num_derivative_evaluations(),
        step_shrinkages_from_error_control=(
            integrator_.get_num_step_shrinkages_from_error_control()),
        sim_time_s=end, wall_time_s=wall)
    if on_barrier != "raise":
        stats["barrier_break"] = dict(broken) or None
    return RunResult(scenario=scenario, signals=logged_signals(exo, context), config=config,
                     stats=stats, max_z1_norm=peak["z1"], exo=exo)

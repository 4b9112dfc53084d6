"""The inner-loop controller as a digital drive runs it (``controller.update: sampled``).

``SampledController`` wraps any continuous-time controller block of this package (the BLF
controller (43)-(48) or a baseline of ``blocks.baseline_controllers``) and runs it as a
sampled-data system, with the block's own laws (one copy of each: the wrapped system is
evaluated, nothing is rewritten):

- every T_s = ``sample_period`` it samples its inputs y_k = y(t_k) (measured [q; q̇], the
  joint reference, τ_e; f_dis with ``observer_error: oracle``) at t_k = k T_s;
- it evaluates the wrapped controller at (t_k, x_k, y_k): the command τ_k of (43) (or the
  baseline's law), the diagnostics and the rate f_k = ẋ(x_k, y_k) of its states
  ((44)-(48) and the filters for the BLF controller);
- it advances the states by ``discretization``:

      forward_euler      x_{k+1} = x_k + T_s f_k
      adams_bashforth2   x_{k+1} = x_k + T_s (3 f_k − f_{k−1}) / 2      (f_{−1} = f_0)

- the drives receive τ_k at t_k + d (d = ``compute_delay``, 0 <= d <= T_s) and hold it
  (zero-order hold) until τ_{k+1} arrives at t_{k+1} + d.

The states x are discrete state of this system (periodic discrete updates), so the closed
loop's integrator no longer carries them: on the default scenario it sees the plant, the
impedance model and the stops (9 states instead of 1,551). Before the first command arrives
(on [0, d)) the drives apply τ_0, as if the loop had been running at rest before t = 0. The
wrapped system's initialization events (the BLF's ẑ(0), v_f(0), u_f(0)) are run on its own
context at the initialization of this one.

Event order: Drake updates every discrete state at an instant from the values *before*
that instant, so at t_k the controller reads the plant's state exactly, the reference after
any latch at t_k (the reshaper's unrestricted update runs first), and the force sensor's and
delayed encoders' outputs of [t_{k−1}, t_k) (a sensor sample taken at t_k reaches the
controller at t_{k+1}).

Ports: the wrapped system's input ports (same names and sizes); outputs ``tau`` (the held
command the drives apply), ``diagnostics`` (of the latest sample), ``adaptive_state``
(the wrapped system's ``adaptive_state`` with x_{k+1}), and, for a controller with an
``adaptive_state_derivative`` port (the BLF): ``adaptive_state_derivative`` (f_k of the
latest sample) and ``sample_adaptive_state`` ([x_k] or [x_k; f_{k−1}] with
adams_bashforth2: the state the latest sample used); and for every controller
``controller_sample`` (``SAMPLE_FIELDS``: t_k, the sampled inputs, τ_k). All change together
in one update, so any one instant's values belong to one sample: verification re-derives the
laws in their discrete form from them.

A user controller takes part in either of two ways: a LeafSystem with continuous state whose
``tau`` and time derivatives depend only on its state, inputs and time is wrapped as above;
one that runs its own periodic discrete update declares ``SAMPLES_ITSELF = True`` (a class
attribute) and is used as it is (``sampled_if_configured``).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_exo.blocks.controller_config import DIAGNOSTICS, ControllerConfig

__all__ = ["SAMPLE_FIELDS", "SampledController", "sample_layout", "sampled_if_configured"]

_N = 2
#: Entries of the ``controller_sample`` output, in order (sizes for n = 2 joints): the
#: sample time t_k [s], the sampled ``state`` [q; q̇], ``reference`` [q_r*; q̇_r*; q̈_r*],
#: ``tau_e`` [N·m], ``f_dis`` [N·m] (zeros unless the controller reads it) and the command
#: τ_k [N·m] computed from them, and the number of samples taken so far (0: the
#: initialization's evaluation at t = 0, before the first sample).
SAMPLE_FIELDS = (("t", 1), ("state", 2 * _N), ("reference", 3 * _N), ("tau_e", _N),
                 ("f_dis", _N), ("tau", _N), ("count", 1))
#: Relative tolerance under which a delay counts as 0 or as a whole period.
_SNAP = 1e-9


def sample_layout() -> dict[str, slice]:
    """Name -> slice of ``controller_sample`` (``SAMPLE_FIELDS``)."""
    out, start = {}, 0
    for name, size in SAMPLE_FIELDS:
        out[name] = slice(start, start + size)
        start += size
    return out


class SampledController(LeafSystem):
    """``inner`` (a continuous-time controller LeafSystem) run as a sampled-data controller.

    Args:
        inner: the controller to sample: inputs ``state``, ``reference``, ``tau_e`` (and any
            other vector inputs, mirrored), outputs ``tau``, ``diagnostics``,
            ``adaptive_state`` (optionally ``adaptive_state_derivative``); continuous state
            only. It is not added to the diagram: this system evaluates it on a context of
            its own.
        period: T_s [s].
        delay: d [s], 0 <= d <= T_s.
        discretization: "forward_euler" or "adams_bashforth2".
    """

    def __init__(self, inner: LeafSystem, period: float, delay: float = 0.0,
                 discretization: str = "forward_euler"):
        LeafSystem.__init__(self)
        if discretization not in ("forward_euler", "adams_bashforth2"):
            raise ValueError(f"unknown discretization {discretization!r}")
        if not (period > 0 and 0 <= delay <= period * (1 + _SNAP)):
            raise ValueError(f"needs period > 0 and 0 <= delay <= period, got {period}, {delay}")
        self.inner = inner
        self.period = float(period)
        self.delay = 0.0 if delay <= _SNAP * period else (
            self.period if delay >= period * (1 - _SNAP) else float(delay))
        self.discretization = discretization
        self._ab2 = discretization == "adams_bashforth2"
        self._context = inner.CreateDefaultContext()
        self._x_default = self._context.get_continuous_state_vector().CopyToVector()
        self._n = n = self._x_default.size
        if self._context.num_discrete_state_groups() or self._context.num_abstract_states():
            raise ValueError(f"{inner.get_name() or type(inner).__name__} has discrete or "
                             "abstract state: only continuous state can be sampled (a "
                             "controller that samples itself sets SAMPLES_ITSELF = True)")

        # Inputs: the wrapped system's, mirrored; each fixed once on its own context.
        self._inputs = []
        for i in range(inner.num_input_ports()):
            port = inner.get_input_port(i)
            mine = self.DeclareVectorInputPort(port.get_name(), port.size())
            fixed = port.FixValue(self._context, np.zeros(port.size()))
            self._inputs.append((port.get_name(), mine, fixed))
        self._tau_port = inner.GetOutputPort("tau")
        self._diag_port = inner.GetOutputPort("diagnostics")
        self._adaptive_port = inner.GetOutputPort("adaptive_state")
        self._has_rate = inner.HasOutputPort("adaptive_state_derivative")
        #: Whether the wrapped ``adaptive_state`` is its continuous state (the BLF's): then
        #: the output is x_{k+1} itself, else the port evaluated at x_{k+1} (a baseline's).
        self._adaptive_is_x = self._is_state_output(self._adaptive_port)
        n_adaptive = 0 if self._adaptive_is_x else self._adaptive_port.size()

        # Discrete state groups.
        self._g_x = self.DeclareDiscreteState(self._x_default.copy())      # x_{k+1}
        self._g_rate = self.DeclareDiscreteState(n)                          # f_k
        self._g_used = self.DeclareDiscreteState((2 if self._ab2 else 1) * n)  # x_k (, f_{k−1})
        self._g_sample = self.DeclareDiscreteState(sum(s for _, s in SAMPLE_FIELDS))
        self._g_diag = self.DeclareDiscreteState(len(DIAGNOSTICS))
        self._g_adaptive = self.DeclareDiscreteState(n_adaptive)
        #: [τ applied; τ pending] (pending: the latest command, before its delay has passed).
        self._g_tau = self.DeclareDiscreteState(2 * _N)
        self._sl = sample_layout()

        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        if 0.0 < self.delay < self.period:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.delay, self._apply)

        self.DeclareVectorOutputPort(
            "tau", _N, lambda c, o: o.SetFromVector(
                c.get_discrete_state(self._g_tau).value()[:_N]),
            prerequisites_of_calc={self.discrete_state_ticket(self._g_tau)})
        self.DeclareStateOutputPort("diagnostics", self._g_diag)
        self.DeclareStateOutputPort("adaptive_state",
                                    self._g_x if self._adaptive_is_x else self._g_adaptive)
        self.DeclareStateOutputPort("controller_sample", self._g_sample)
        if self._has_rate:
            self.DeclareStateOutputPort("adaptive_state_derivative", self._g_rate)
            self.DeclareStateOutputPort("sample_adaptive_state", self._g_used)

    def __getattr__(self, name):
        # What a run inspects on its controller (``layout``, ``parameters``, ``k_d``, ...)
        # is the wrapped controller's. (Only reached when normal lookup fails.)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _is_state_output(self, port) -> bool:
        """Whether ``port`` of the wrapped system outputs its continuous state (checked on a
        scratch context with a state no other output could reproduce)."""
        n = self._n
        if n == 0 or port.size() != n:
            return False
        scratch = self.inner.CreateDefaultContext()
        probe = np.arange(1.0, n + 1.0) * np.pi
        scratch.get_mutable_continuous_state_vector().SetFromVector(probe)
        for i in range(self.inner.num_input_ports()):
            self.inner.get_input_port(i).FixValue(scratch, np.zeros(
                self.inner.get_input_port(i).size()))
        return bool(np.array_equal(port.Eval(scratch), probe))

    # -- the wrapped controller at one sample --------------------------------------------------

    def _evaluate(self, t: float, x: np.ndarray, inputs: dict[str, np.ndarray]):
        """(τ, diagnostics, ẋ) of the wrapped controller at (t, x, inputs)."""
        ctx = self._context
        ctx.SetTime(t)
        for name, _, fixed in self._inputs:
            fixed.GetMutableData().get_mutable_value().SetFromVector(inputs[name])
        if self._n:
            ctx.get_mutable_continuous_state_vector().SetFromVector(x)
        tau = self._tau_port.Eval(ctx)
        diagnostics = self._diag_port.Eval(ctx)
        rate = (self.inner.EvalTimeDerivatives(ctx).CopyToVector() if self._n
                else np.zeros(0))
        return np.array(tau), np.array(diagnostics), rate

    def _read_inputs(self, context) -> dict[str, np.ndarray]:
        return {name: mine.Eval(context) for name, mine, _ in self._inputs}

    def _record(self, t: float, inputs: dict, tau: np.ndarray, count: float) -> np.ndarray:
        rec = np.zeros(sum(s for _, s in SAMPLE_FIELDS))
        rec[self._sl["t"]] = t
        for name in ("state", "reference", "tau_e", "f_dis"):
            if name in inputs:
                rec[self._sl[name]] = inputs[name]
        rec[self._sl["tau"]] = tau
        rec[self._sl["count"]] = count  # (adams_bashforth2's first step is Euler's)
        return rec

    def _initialize(self, context, discrete_state) -> EventStatus:
        """x_0 from the wrapped controller's own initialization events; τ_0 held on [0, d)."""
        ctx = self._context
        ctx.SetTime(context.get_time())
        inputs = self._read_inputs(context)
        for name, _, fixed in self._inputs:
            fixed.GetMutableData().get_mutable_value().SetFromVector(inputs[name])
        if self._n:
            ctx.get_mutable_continuous_state_vector().SetFromVector(self._x_default)
        self.inner.ExecuteInitializationEvents(ctx)
        x0 = ctx.get_continuous_state_vector().CopyToVector() if self._n else np.zeros(0)
        tau, diagnostics, rate = self._evaluate(context.get_time(), x0, inputs)
        discrete_state.get_mutable_vector(self._g_x).SetFromVector(x0)
        discrete_state.get_mutable_vector(self._g_rate).SetFromVector(rate)
        discrete_state.get_mutable_vector(self._g_used).SetFromVector(
            np.concatenate((x0, rate)) if self._ab2 else x0)
        discrete_state.get_mutable_vector(self._g_sample).SetFromVector(
            self._record(context.get_time(), inputs, tau, 0.0))
        discrete_state.get_mutable_vector(self._g_diag).SetFromVector(diagnostics)
        if not self._adaptive_is_x:
            discrete_state.get_mutable_vector(self._g_adaptive).SetFromVector(
                self._adaptive_port.Eval(ctx))
        discrete_state.get_mutable_vector(self._g_tau).SetFromVector(
            np.concatenate((tau, tau)))
        return EventStatus.Succeeded()

    def _sample(self, context, discrete_state) -> None:
        """One sample at t_k: τ_k, f_k, x_{k+1} (module docstring)."""
        t = context.get_time()
        inputs = self._read_inputs(context)
        x = context.get_discrete_state(self._g_x).value().copy()
        count = context.get_discrete_state(self._g_sample).value()[self._sl["count"]][0]
        tau, diagnostics, rate = self._evaluate(t, x, inputs)
        h = self.period
        if self._ab2:
            previous = (context.get_discrete_state(self._g_rate).value().copy() if count > 0
                        else rate)
            x_next = x + h * (1.5 * rate - 0.5 * previous)
            used = np.concatenate((x, previous))
        else:
            x_next = x + h * rate
            used = x
        discrete_state.get_mutable_vector(self._g_x).SetFromVector(x_next)
        discrete_state.get_mutable_vector(self._g_rate).SetFromVector(rate)
        discrete_state.get_mutable_vector(self._g_used).SetFromVector(used)
        discrete_state.get_mutable_vector(self._g_sample).SetFromVector(
            self._record(t, inputs, tau, count + 1.0))
        discrete_state.get_mutable_vector(self._g_diag).SetFromVector(diagnostics)
        if not self._adaptive_is_x and self._adaptive_port.size():
            if self._n:
                self._context.get_mutable_continuous_state_vector().SetFromVector(x_next)
            discrete_state.get_mutable_vector(self._g_adaptive).SetFromVector(
                self._adaptive_port.Eval(self._context))
        held = context.get_discrete_state(self._g_tau).value()
        if self.delay == 0.0:          # applied at t_k
            applied = tau
        elif self.delay == self.period:  # τ_{k−1} arrives now; τ_k at t_{k+1}
            applied = held[_N:]
        else:                          # τ_k arrives at t_k + d (``_apply``)
            applied = held[:_N]
        discrete_state.get_mutable_vector(self._g_tau).SetFromVector(
            np.concatenate((applied, tau)))

    def _apply(self, context, discrete_state) -> None:
        """t_k + d (0 < d < T_s): the pending command reaches the drives."""
        held = context.get_discrete_state(self._g_tau).value()
        discrete_state.get_mutable_vector(self._g_tau).SetFromVector(
            np.concatenate((held[_N:], held[_N:])))


def sampled_if_configured(controller: LeafSystem, config: ControllerConfig) -> LeafSystem:
    """``controller`` itself for ``update: continuous`` or a controller that samples itself
    (``SAMPLES_ITSELF``); else the ``SampledController`` of ``config``'s period, delay and
    discretization around it."""
    if config.update != "sampled" or getattr(controller, "SAMPLES_ITSELF", False):
        return controller
    return SampledController(controller, config.sample_period, config.compute_delay,
                             config.discretization)

"""The force sensor at the handle: what the controller and the reshaper see of F_h [N].

A model of a 6-axis F/T sensor reduced to the two task axes (world x, z):

    u(t)          = F_true(t) + bias + n_k,        n_k ~ N(0, noise_std²), held on
                                                   [k T_s, (k+1) T_s), T_s = 1 / sample_rate
    τ ẏ           = u − y,                         τ = 1 / (2π cutoff_frequency)
    F_measured    = deadband(y)                    (y = u when there is no filter)

or, with ``sampled: true``, the same filter in discrete time at the sample rate, its output
held between samples (what a sampled sensor and its DSP deliver).

The noise samples n_k are a pure function of (seed, k): the k-th sample of a counter-based
stream, so a run is reproducible, the same seed gives the same signal, and the samples do not
depend on the integrator's steps. The held sample lives in the Context's discrete state and is
refreshed by a periodic discrete update; the filter output y is continuous state.

The deadband is continuous (an integrator with error control needs that): zero for
|F| <= δ, a ramp 2(|F| − δ) on δ < |F| < 2δ, the identity for |F| >= 2δ. Forces above 2δ
are read without the bias a plain soft threshold would leave.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_exo.config_io import ConfigError, check_nonnegative, check_positive

__all__ = ["ForceSensor", "ForceSensorConfig", "deadband", "filter_time_constant",
           "noise_samples"]

#: Stream id mixed into the seed so the sensor's noise is independent of other random
#: sources seeded by the same scenario seed.
_STREAM = 0x5E45
_BLOCK = 4096


@dataclasses.dataclass
class ForceSensorConfig:
    """Scenario section ``human_force.sensor``.

    Defaults are those of a small 6-axis F/T sensor at the handle (an ATI Mini45-class
    sensor after the usual gravity compensation): 0.2 N noise per axis sampled at 200 Hz,
    no bias, a 0.5 N deadband and a 20 Hz first-order low-pass filter. ``enabled: false``
    gives an ideal sensor (F_measured = F_true).
    """

    enabled: bool = True
    #: Standard deviation of the white noise samples, per task axis (x, z) [N].
    noise_std: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.2])
    #: Constant offset, per task axis [N].
    bias: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Deadband half-width δ [N]; 0 disables it.
    deadband: float = 0.5
    #: Cutoff of the first-order low-pass filter [Hz]; 0 disables the filter.
    cutoff_frequency: float = 20.0
    #: Rate at which the noise sample is refreshed [Hz] (noise is white up to half of it).
    sample_rate: float = 200.0
    #: False: the filter is continuous state (module docstring). True: a sampled sensor,
    #: the filter runs in discrete time at ``sample_rate``, y_k = a y_{k−1} + (1 − a) u(t_k)
    #: with a = exp(−T_s / τ) (the zero-order-hold pole; a = 0 without a filter), and
    #: F_measured = deadband(y_k) is held on [t_k, t_k + T_s). Noise driving a continuous 20 Hz
    #: filter makes error-controlled integrators take ~5 steps per sample; sampled costs one.
    sampled: bool = True

    def validate(self, source: str, prefix: str = "human_force.sensor") -> None:
        for name in ("noise_std", "bias"):
            values = getattr(self, name)
            if len(values) != 2:
                raise ConfigError(source, f"{prefix}.{name}",
                                  f"needs 2 entries (x, z), got {values}")
            if not np.all(np.isfinite(values)):
                raise ConfigError(source, f"{prefix}.{name}", f"must be finite, got {values}")
        check_nonnegative(source, f"{prefix}.noise_std", self.noise_std)
        check_nonnegative(source, f"{prefix}.deadband", self.deadband)
        # Above 10 kHz a continuous filter (sampled: false) would stall the integrator.
        check_nonnegative(source, f"{prefix}.cutoff_frequency", self.cutoff_frequency,
                          maximum=1e4, unit=" Hz")
        # Above 100 kHz the sensor's discrete updates would stall a run.
        check_positive(source, f"{prefix}.sample_rate", self.sample_rate, maximum=1e5,
                       unit=" Hz")
        for name in ("deadband", "cutoff_frequency"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(source, f"{prefix}.{name}", "must be finite")


def deadband(force: np.ndarray, width: float) -> np.ndarray:
    """The continuous deadband of the module docstring, per axis [N]."""
    f = np.asarray(force, dtype=float)
    if width <= 0.0:
        return f.copy()
    a = np.abs(f)
    return np.where(a >= 2.0 * width, f,
                    np.sign(f) * 2.0 * np.clip(a - width, 0.0, None))


def filter_time_constant(cutoff_frequency: float) -> float:
    """τ = 1 / (2π f_c) [s] of a first-order low-pass with cutoff f_c [Hz]."""
    return 1.0 / (2.0 * np.pi * cutoff_frequency)


def noise_samples(seed: int, first: int, count: int) -> np.ndarray:
    """Standard normal samples k = first .. first+count−1 of stream ``seed``, shape (count, 2).

    A pure function of its arguments (blocks of a PCG64 stream keyed by seed and block index).
    """
    out = np.empty((count, 2))
    k = first
    while k < first + count:
        block, offset = divmod(k, _BLOCK)
        n = min(_BLOCK - offset, first + count - k)
        rng = np.random.default_rng([_STREAM, int(seed), int(block)])
        out[k - first:k - first + n] = rng.standard_normal((_BLOCK, 2))[offset:offset + n]
        k += n
    return out


class ForceSensor(LeafSystem):
    """Input ``F_true`` (2) [N] -> output ``F_measured`` (2) [N]; seeded, reproducible.

    With a filter, or when ``sampled``, ``F_measured`` depends on state only (no direct
    feedthrough); with neither it feeds through from ``F_true``.
    """

    def __init__(self, config: ForceSensorConfig, seed: int = 0):
        super().__init__()
        config.validate("<ForceSensor>")
        self._seed = int(seed)
        self._std = np.asarray(config.noise_std, dtype=float)
        self._bias = np.asarray(config.bias, dtype=float)
        self._width = float(config.deadband)
        self._rate = float(config.sample_rate)
        self._noisy = bool(np.any(self._std > 0.0))
        self._tau = (filter_time_constant(config.cutoff_frequency)
                     if config.cutoff_frequency > 0.0 else None)
        self._sampled = bool(config.sampled)
        #: Memo of the pure function noise_samples (not state: any context may share it).
        self._blocks: dict[int, np.ndarray] = {}
        self._input = self.DeclareVectorInputPort("F_true", 2)
        period = 1.0 / self._rate

        if self._sampled:
            # Discrete state y_k = a y_{k−1} + (1 − a) u(t_k), a the ZOH pole of τ ẏ = u − y.
            self._a = math.exp(-period / self._tau) if self._tau is not None else 0.0
            self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
            self.DeclareVectorOutputPort("F_measured", 2, self._calc_held,
                                         prerequisites_of_calc={self.xd_ticket()})
            return

        # Discrete state: the held noise sample n_k.
        self.DeclareDiscreteState(self._noise_at(0))
        if self._noisy:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._refresh)
        if self._tau is not None:
            self.DeclareContinuousState(2)
            self.DeclareVectorOutputPort("F_measured", 2, self._calc_filtered,
                                         prerequisites_of_calc={self.xc_ticket()})
        else:
            self.DeclareVectorOutputPort(
                "F_measured", 2, self._calc_direct,
                prerequisites_of_calc={self._input.ticket(), self.xd_ticket()})

    @property
    def time_constant(self) -> float | None:
        """τ of the low-pass filter [s], or None without a filter."""
        return self._tau

    def _noise_at(self, k: int) -> np.ndarray:
        """Noise sample k (scaled) [N]."""
        if not self._noisy:
            return np.zeros(2)
        block, offset = divmod(k, _BLOCK)
        table = self._blocks.get(block)
        if table is None:
            table = noise_samples(self._seed, block * _BLOCK, _BLOCK)
            self._blocks[block] = table
        return self._std * table[offset]

    def _index(self, context) -> int:
        return round(context.get_time() * self._rate)

    def _refresh(self, context, discrete_state) -> None:
        discrete_state.set_value(self._noise_at(self._index(context)))

    def _sample(self, context, discrete_state) -> None:
        u = self._input.Eval(context) + self._bias + self._noise_at(self._index(context))
        y = context.get_discrete_state_vector().value()
        discrete_state.set_value(self._a * y + (1.0 - self._a) * u)

    def _raw(self, context) -> np.ndarray:
        return (self._input.Eval(context) + self._bias
                + context.get_discrete_state_vector().value())

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:
        if self._tau is None or self._sampled:
            return
        y = context.get_continuous_state_vector().CopyToVector()
        derivatives.get_mutable_vector().SetFromVector((self._raw(context) - y) / self._tau)

    def _calc_filtered(self, context, output: BasicVector) -> None:
        y = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(deadband(y, self._width))

    def _calc_held(self, context, output: BasicVector) -> None:
        output.SetFromVector(deadband(context.get_discrete_state_vector().value(),
                                      self._width))

    def _calc_direct(self, context, output: BasicVector) -> None:
        output.SetFromVector(deadband(self._raw(context), self._width))

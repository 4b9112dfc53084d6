"""The joint encoders: the q, q̇ that the controller and τ_e = Jᵀ F_h see [rad, rad/s].

    q_measured    = Δ · round(q(t − τ_m) / Δ) + n_q,k        Δ = ``quantization`` [rad per count]
    q̇_measured    = q̇(t − τ_m) + n_q̇,k

with n_k ~ N(0, σ²) per joint, a pure function of (seed, k) held on [k T_s, (k+1) T_s),
T_s = 1 / ``sample_rate`` (as the force sensor's noise). q̇ is not quantized: a drive's
velocity estimate is filtered, so its error is modelled as noise.

Measurement delay (``delay`` > 0, d = round(delay / T_s) whole samples, d >= 1): the encoders
then sample [q; q̇] every T_s and the output on [t_k, t_{k+1}) is the sample taken at
t_{k−d}, held (its age runs from d T_s to (d + 1) T_s). Without a delay the measurement is
the plant's state itself (continuous in time). Drake updates every discrete state at an
instant from the values before that instant, so ``measured_state`` at an encoder instant t_k
is still the previous sample's (t_{k−1−d}); ``measured_sample`` is the sample taken *at* the
present instant (t_{k−d}; between instants the held one, as ``measured_state``): what a
sampled controller reads at t_k ("sample, then compute", as the force sensor's
``F_sample``).

Off by default (every level 0): the diagram then wires the plant's state straight to the
controller, without this system, so disabled encoders cost nothing per evaluation. The
virtual human keeps reading the true state (its arm acts on the real handle); so does the
barrier monitor (Theorem 5 is a claim about the true q).
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from drake_exo.config_io import ConfigError, check_nonnegative, check_positive

__all__ = ["MAX_DELAY_SAMPLES", "EncoderConfig", "Encoders", "encoder_noise", "quantize"]

_STREAM = 0xE2C0
_BLOCK = 4096
#: Largest ``encoders.delay`` in samples (the history is discrete state of 4 per sample).
MAX_DELAY_SAMPLES = 10_000


@dataclasses.dataclass
class EncoderConfig:
    """Scenario section ``encoders``: faults of the joint measurements, off by default."""

    #: Encoder resolution Δ [rad per count]; 0: ideal (e.g. 2π / 2¹⁴ ≈ 3.8e-4 for 14 bits).
    quantization: float = 0.0
    #: Standard deviation of the noise on q, per joint (shoulder, elbow) [rad].
    noise_std_q: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Standard deviation of the noise on q̇, per joint [rad/s].
    noise_std_qdot: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: Rate at which the noise sample is refreshed, and the delayed state sampled [Hz]; the
    #: default is the force sensor's, so both refresh at the same instants and the
    #: integrator stops once per sample.
    sample_rate: float = 200.0
    #: Measurement delay of q, q̇ [s], rounded to whole samples of ``sample_rate`` (module
    #: docstring); 0: none. At most MAX_DELAY_SAMPLES samples.
    delay: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.quantization > 0 or any(self.noise_std_q) or any(self.noise_std_qdot)
                    or self.delay_samples > 0)

    @property
    def delay_samples(self) -> int:
        """d = round(delay · sample_rate), the delay in whole samples."""
        return round(self.delay * self.sample_rate)

    def validate(self, source: str, prefix: str = "encoders") -> None:
        check_nonnegative(source, f"{prefix}.quantization", self.quantization)
        for name in ("noise_std_q", "noise_std_qdot"):
            values = getattr(self, name)
            if len(values) != 2 or not np.all(np.isfinite(values)):
                raise ConfigError(source, f"{prefix}.{name}",
                                  f"needs 2 finite entries (shoulder, elbow), got {values}")
            check_nonnegative(source, f"{prefix}.{name}", values)
        check_positive(source, f"{prefix}.sample_rate", self.sample_rate)
        if not np.isfinite(self.quantization):
            raise ConfigError(source, f"{prefix}.quantization", "must be finite")
        check_nonnegative(source, f"{prefix}.delay", self.delay, maximum=1.0, unit=" s")
        if self.delay_samples > MAX_DELAY_SAMPLES:
            raise ConfigError(source, f"{prefix}.delay",
                              f"needs at most {MAX_DELAY_SAMPLES} samples of sample_rate "
                              f"({self.sample_rate} Hz), got {self.delay} s")
        if self.delay > 0 and self.delay_samples == 0:
            raise ConfigError(source, f"{prefix}.delay",
                              f"{self.delay} s is less than half a sample at sample_rate "
                              f"{self.sample_rate} Hz (it rounds to none): raise sample_rate")


def quantize(q: np.ndarray, resolution: float) -> np.ndarray:
    """Δ · round(q / Δ) [rad]; q itself when Δ = 0."""
    q = np.asarray(q, dtype=float)
    return q.copy() if resolution <= 0 else resolution * np.round(q / resolution)


def encoder_noise(seed: int, block: int) -> np.ndarray:
    """Standard normal samples of block ``block``, shape (_BLOCK, 4): (q, q̇) per joint."""
    return np.random.default_rng([_STREAM, int(seed), int(block)]).standard_normal((_BLOCK, 4))


class Encoders(LeafSystem):
    """Input ``state`` (4) [q; q̇] -> outputs ``measured_state`` (4) and ``measured_sample``
    (4, the sample taken at the present instant; module docstring); seeded, reproducible."""

    def __init__(self, config: EncoderConfig, seed: int = 0):
        super().__init__()
        self._delta = float(config.quantization)
        self._std = np.r_[config.noise_std_q, config.noise_std_qdot].astype(float)
        self._rate = float(config.sample_rate)
        self._seed = int(seed)
        self._blocks: dict[int, np.ndarray] = {}
        self._input = self.DeclareVectorInputPort("state", 4)
        self._noise_group = self._history_group = None
        d = self._delay = config.delay_samples
        # With a delay the output is the history's oldest sample; the input is read only
        # before the history is filled (the initialization events of other systems, which
        # Drake runs from the same pre-initialization context as this one's fill).
        prerequisites = {self._input.ticket()}
        if np.any(self._std > 0):
            self._noise_group = self.DeclareDiscreteState(self._noise(0))
            prerequisites.add(self.discrete_state_ticket(self._noise_group))
        if d:  # [s_k, s_{k−1}, ..., s_{k−d}]: d + 1 samples of [q; q̇], newest first; filled
            self._history_group = self.DeclareDiscreteState(4 * (d + 1) + 1)
            prerequisites.add(self.discrete_state_ticket(self._history_group))
            self.DeclareInitializationDiscreteUpdateEvent(self._fill)
        if self._noise_group is not None or d:
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self._rate, 0.0, self._refresh)
        self.DeclareVectorOutputPort("measured_state", 4, self._calc,
                                     prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort(
            "measured_sample", 4, lambda context, output: self._calc(context, output, True),
            prerequisites_of_calc=prerequisites | {self.time_ticket()})

    def _noise(self, k: int) -> np.ndarray:
        block, offset = divmod(k, _BLOCK)
        table = self._blocks.get(block)
        if table is None:
            table = self._blocks[block] = encoder_noise(self._seed, block)
        return self._std * table[offset]

    def _fill(self, context, discrete_state) -> EventStatus:
        """At initialization the history holds the initial state (the arm at rest before)."""
        discrete_state.get_mutable_vector(self._history_group).SetFromVector(
            np.concatenate((np.tile(self._input.Eval(context), self._delay + 1), [1.0])))
        return EventStatus.Succeeded()

    def _refresh(self, context, discrete_state) -> None:
        if self._noise_group is not None:
            discrete_state.get_mutable_vector(self._noise_group).SetFromVector(
                self._noise(round(context.get_time() * self._rate)))
        if self._delay:
            old = context.get_discrete_state(self._history_group).value()
            discrete_state.get_mutable_vector(self._history_group).SetFromVector(
                np.concatenate((self._input.Eval(context), old[:-5], [1.0])))

    def _samples_now(self, context) -> bool:
        """Whether the context's time is one of the encoders' instants k T_s."""
        k = context.get_time() * self._rate
        return abs(k - round(k)) <= 1e-9 * max(1.0, abs(k))

    def _calc(self, context, output: BasicVector, sample_now: bool = False) -> None:
        """``measured_state`` (the held values), or with ``sample_now`` at an encoder instant
        the values its update there is about to hold: sample t_{k−d} and noise n_k."""
        now = sample_now and self._samples_now(context)
        history = (context.get_discrete_state(self._history_group).value() if self._delay
                   else None)
        if history is not None and history[-1]:  # filled: the sample of t_{k−d}
            x = history[4 * (self._delay - 1):4 * self._delay] if now else history[-5:-1]
        else:
            x = self._input.Eval(context)
        y = np.array(x, dtype=float)  # (np.r_ cost ≈ 20 µs at every derivative evaluation)
        if self._delta > 0:
            y[:2] = quantize(x[:2], self._delta)
        if self._noise_group is not None:
            y += (self._noise(round(context.get_time() * self._rate)) if now
                  else context.get_discrete_state(self._noise_group).value())
        output.SetFromVector(y)

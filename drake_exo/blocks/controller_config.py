"""Scenario section ``controller``: the inner-loop controller's kind, gains and options, and the
layout of its ``diagnostics`` output (every controller kind writes the same).

``ControllerConfig.validate`` checks the conditions of Theorems 4 and 5 on the gains; the
numbers the controller runs on are derived from a valid config by
``laws.controller_parameters``.
"""

import dataclasses

import numpy as np

from drake_exo.blocks.plugins import check_kind
from drake_exo.config_io import ConfigError

__all__ = ["CONTROLLER_KINDS", "DIAGNOSTICS", "DISCRETIZATIONS", "MAX_FIT_SAMPLES",
           "MAX_RBF_CENTRES_Q", "MIN_SAMPLE_PERIOD", "UPDATE_MODES", "ControllerConfig",
           "diagnostic_index", "validate_gains", "validate_sampling"]

_N = 2
_JOINTS = ("shoulder", "elbow")

#: Values of ``controller.kind``: the paper's controller and the baselines
#: (``blocks.baseline_controllers``).
CONTROLLER_KINDS = ("blf_nn", "pd_gravity", "computed_torque", "blf_fixed")

#: Values of ``controller.update``: the paper's continuous-time controller, or the same
#: controller run as a digital drive runs it (``blocks.sampled_controller``).
UPDATE_MODES = ("continuous", "sampled")
#: Values of ``controller.discretization``: how a sampled controller advances its states
#: (``blocks.sampled_controller``).
DISCRETIZATIONS = ("forward_euler", "adams_bashforth2")
#: Smallest ``controller.sample_period`` [s] (100 kHz): a 20 s run is then 2·10⁶ samples,
#: each a Python callback of ≈ 0.1 ms; below it a run stalls.
MIN_SAMPLE_PERIOD = 1e-5

#: Entry names of the ``diagnostics`` output, in order.
DIAGNOSTICS = (
    *(f"z1_{j}" for j in _JOINTS),              # z1 = q − q_r* (30) [rad]
    *(f"z2_{j}" for j in _JOINTS),              # z2 = q̇ − α1 (31) [rad/s]
    "V1",                                       # BLF (32) [rad²]
    "barrier_ratio",                            # ‖z1‖ / k_d (uncapped), the barrier holds < 1
    "norm_W_D", "norm_W_C", "norm_W_G", "norm_W_d",  # Frobenius norms of the weights
    *(f"f_hat_{j}" for j in _JOINTS),           # observer estimate f̂ (44) [N·m]
    *(f"f_residual_{j}" for j in _JOINTS),      # torque residual r (f̃ surrogate) [N·m]
    *(f"qddot_filtered_{j}" for j in _JOINTS),  # q̈_f [rad/s²]
    *(f"alpha1_{j}" for j in _JOINTS),          # virtual control α1 (35) [rad/s]
)


def diagnostic_index(name: str) -> list[int]:
    """Columns of ``DIAGNOSTICS`` for ``name``: one for "V1", two (shoulder, elbow) for a
    per-joint entry such as "z1" or "f_hat"."""
    if name in DIAGNOSTICS:
        return [DIAGNOSTICS.index(name)]
    return [DIAGNOSTICS.index(f"{name}_{j}") for j in _JOINTS]


@dataclasses.dataclass
class ControllerConfig:
    """Scenario section ``controller``: the gains of (35)-(48) per joint (shoulder, elbow).

    Table II gives k_d, K2, Kr, Γ and θ. The rest are our choices:

    - K1 = 10 s⁻¹ (36): the rate at which z1 decays for z2 = 0. With K2 of Table II the
      static stiffness K2 K1 + 1 ≈ 34 / 22 N·m/rad; larger K1 stiffens tracking but makes
      α̇1 (and so the D-network law (45)) proportional to K1 ż1.
    - K_d = 10 s⁻¹ (44): observer bandwidth; Theorem 4 needs K_d − 2I > 0.
    - RBF lattices: 2 centres per input dimension (64 nodes for Z_D, Z_G, Z_d; 256 for Z_C),
      each input scaled to [−1, 1] over its range (joint limits for q, ±``qdot_max``,
      ±``qddot_max``, ±k_d for z1, ±effort limits for τ), centres at ±``rbf_centre_fraction``
      and width ``rbf_width`` in scaled units, so neighbouring nodes overlap
      (exp(−1) at the next centre) and features stay smooth over the whole range.
    - Initial weights: a least-squares fit of M, C (Christoffel form) and G = M_g + M_v of the
      *nominal* subject model (the prior the controller assumes) on samples of the lattice box
      (``initial_weights: nominal_fit``), or zero. Ŵ_d starts at zero. With Table II's K2
      the gravity torques (≈ 8 N·m shoulder, 3 N·m elbow on the first trajectory) would
      break the barrier at once from zero weights; the prior removes most of them.
    - Leakage θ toward zero as in (45)-(48): the priors then fade with time constant
      1/(Γθ) = 20 s unless z2 sustains them, and the observer takes over the lumped
      residual; ``leakage_target: initial`` keeps them (same proof, W* − Ŵ(0) in (64)).
    - sgn(z2) ≈ tanh(z2/ε), ε = 0.05 rad/s: below ε the robust term acts as a damping
      Kr/ε on z2, 6 N·m·s/rad (shoulder) and 10 N·m·s/rad (elbow) with Table II's Kr: more
      than Table II's K2 (3.3, 2.1), so for |z2| < ε the loop's damping is mostly the
      smoothed sign's (K2 + Kr/ε = 9.3, 12.1), not K2's. It does not stiffen the loop
      (a damping on z2, no spring), and for |z2| >> ε it is the bounded Kr of (43).
    - T_f = 0.01 s: the q̈ and torque filters at 100 rad/s, well above the ≈ 10 rad/s of the
      observer loop and slow enough not to limit explicit integrator steps.
    """

    #: Which inner-loop controller runs: "blf_nn" (the paper's), a baseline of
    #: ``blocks.baseline_controllers`` ("pd_gravity", "computed_torque", "blf_fixed"), or a
    #: user class, "package.module:ClassName" or "path/to/file.py:ClassName"
    #: (``blocks.controller_protocol``, README "Extending").
    kind: str = "blf_nn"
    #: Keyword arguments of a user class (``ClassName(setup, **options)``): numbers, lists of
    #: numbers, strings, booleans; built-in kinds take none.
    options: dict[str, list[float] | float | int | bool | str] = dataclasses.field(
        default_factory=dict)
    #: k_d, the barrier on ‖z1‖ [rad] (32).
    k_d: float = 0.3
    #: K1 (36) [1/s].
    K1: list[float] = dataclasses.field(default_factory=lambda: [10.0, 10.0])
    #: K2 (43) [N·m·s/rad]; Theorem 4 needs K2 − 0.5I > 0.
    K2: list[float] = dataclasses.field(default_factory=lambda: [3.3, 2.1])
    #: Kr, robust term of (43) [N·m].
    Kr: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.5])
    #: K_d, the disturbance observer gain (44) [1/s]; Theorem 4 needs K_d − 2I > 0.
    K_d: list[float] = dataclasses.field(default_factory=lambda: [10.0, 10.0])
    #: Adaptation gains Γ of (45)-(48) (Γ_i I for each joint).
    Gamma_D: list[float] = dataclasses.field(default_factory=lambda: [0.1, 0.1])
    Gamma_C: list[float] = dataclasses.field(default_factory=lambda: [0.1, 0.1])
    Gamma_G: list[float] = dataclasses.field(default_factory=lambda: [0.1, 0.1])
    Gamma_d: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.3])
    #: σ-modification gains θ of (45)-(48).
    theta_D: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5])  # noqa: N815
    theta_C: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5])  # noqa: N815
    theta_G: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5])  # noqa: N815
    theta_d: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.2])
    #: Width ε [rad/s] of sgn(z2) ≈ tanh(z2/ε) in (43); 0 selects the exact sign. For
    #: |z2| < ε it is a damping Kr/ε (6 and 10 N·m·s/rad by default, above K2's 3.3, 2.1).
    sign_width: float = 0.05
    #: Whether the observer (44), (48) runs; False holds f̂ = 0 and Ŵ_d still.
    observer: bool = True
    #: f̃ in (48): "residual" (measurable surrogate, see the module docstring) or "oracle"
    #: (reads the simulated f_dis from the input port ``f_dis``; for analysis only).
    observer_error: str = "residual"
    #: T_f [s] of the q̇ filter (q̈_f) and of the τ filter of the residual.
    filter_time_constant: float = 0.01
    #: "nominal_fit" (least squares on the nominal model) or "zero".
    initial_weights: str = "nominal_fit"
    #: Leakage target of θ in (45)-(48): "zero" (the paper) or "initial" (θ(Ŵ − Ŵ(0))).
    leakage_target: str = "zero"
    #: Lattice geometry in scaled units (see the class docstring).
    rbf_centre_fraction: float = 0.5
    rbf_width: float = 1.0
    #: Lattice points along each joint-angle input q of every network (the other inputs
    #: keep 2): 2 gives Table II's 64 / 256 nodes, 1 a quarter, 4 four times (benchmarks).
    rbf_centres_q: int = 2
    #: Ranges of the network inputs: ±qdot_max [rad/s], ±qddot_max [rad/s²].
    qdot_max: list[float] = dataclasses.field(default_factory=lambda: [2.0, 2.0])
    qddot_max: list[float] = dataclasses.field(default_factory=lambda: [5.0, 5.0])
    #: Range of q [rad]; None takes the nominal plant's joint limits.
    q_lower: list[float] | None = None
    q_upper: list[float] | None = None
    #: Actuator effort limits [N·m]; None takes the nominal plant's.
    effort_limits: list[float] | None = None
    #: Number of random samples of the least-squares fit of the initial weights.
    fit_samples: int = 3000
    #: How the controller runs: "continuous" (the paper's: its states are continuous state
    #: of the closed loop, τ a continuous function of them) or "sampled" (a digital drive:
    #: every ``sample_period`` it samples its inputs, computes τ_k and steps its states by
    #: ``discretization``; τ_k is held, applied ``compute_delay`` after the sample).
    update: str = "continuous"
    #: T_s [s] of ``update: sampled``; 0.005 (200 Hz) is the force sensor's period, so the
    #: integrator stops at the same instants for both.
    sample_period: float = 0.005
    #: Delay [s] from a sample t_k to the instant its τ_k reaches the drives (0 <= delay
    #: <= sample_period; ``update: sampled`` only: a continuous law has no sample instant).
    compute_delay: float = 0.0
    #: How ``update: sampled`` advances the controller's states x (weights, observer,
    #: filters) from the rate f_k = ẋ(x_k, y_k) of the laws at the sample:
    #: "forward_euler" x_{k+1} = x_k + T_s f_k (the default: what drive firmware does,
    #: stable for the filters up to T_s = 2 T_f, and the laws re-derive per sample in the
    #: simplest form), or "adams_bashforth2" x_{k+1} = x_k + T_s (3 f_k − f_{k−1})/2
    #: (second order, explicit and causal; stable only up to T_s = T_f; README, "The
    #: controller as the hardware runs it").
    discretization: str = "forward_euler"

    def validate(self, source: str) -> None:
        """Raises ConfigError(source, "controller.<field>", reason) on an invalid value."""
        validate_gains(self, source)
        validate_sampling(self, source)


#: Largest ``rbf_centres_q``: 6 gives 2,304 C nodes per joint; 40 crashed the weight fit.
MAX_RBF_CENTRES_Q = 6
#: Largest ``fit_samples`` (3,000 by default; 10⁸ ran for hours).
MAX_FIT_SAMPLES = 50_000


def _vector(source: str, name: str, value, size: int = _N) -> np.ndarray:
    v = np.asarray(value, dtype=float).ravel()
    if v.size != size:
        raise ConfigError(source, f"controller.{name}", f"needs {size} entries, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise ConfigError(source, f"controller.{name}", f"must be finite, got {value!r}")
    return v


def validate_gains(config: ControllerConfig, source: str = "<controller>") -> None:
    """Checks the conditions of Theorems 4 and 5 on the gains (diagonal matrices).

    K1 > 0, K2 − 0.5I > 0, K_d − 2I > 0, Kr > 0, every Γ > 0 and θ > 0, k_d > 0, and the
    filter, lattice and option fields. Raises ConfigError naming the gain and the inequality.
    """
    def need(name: str, value, bound: float, text: str) -> None:
        v = _vector(source, name, value)
        if not np.all(v > bound):
            raise ConfigError(source, f"controller.{name}", f"{text}, got {list(value)!r}")

    if not (np.isfinite(config.k_d) and config.k_d > 0):
        raise ConfigError(source, "controller.k_d", f"needs k_d > 0, got {config.k_d!r}")
    need("K1", config.K1, 0.0, "Theorem 4 needs K1 > 0 (positive definite)")
    need("K2", config.K2, 0.5, "Theorem 4 needs K2 − 0.5I > 0, i.e. every entry > 0.5")
    need("K_d", config.K_d, 2.0, "Theorem 4 needs K_d − 2I > 0, i.e. every entry > 2")
    need("Kr", config.Kr, 0.0, "(43) needs Kr > 0")
    for name in ("Gamma_D", "Gamma_C", "Gamma_G", "Gamma_d"):
        need(name, getattr(config, name), 0.0, f"(45)-(48) need {name} > 0")
    for name in ("theta_D", "theta_C", "theta_G", "theta_d"):
        need(name, getattr(config, name), 0.0, f"Theorem 4 needs {name} > 0")
    need("qdot_max", config.qdot_max, 0.0, "needs qdot_max > 0")
    need("qddot_max", config.qddot_max, 0.0, "needs qddot_max > 0")
    for name, value in (("sign_width", config.sign_width),):
        if not (np.isfinite(value) and value >= 0):
            raise ConfigError(source, f"controller.{name}", f"needs >= 0, got {value!r}")
    for name in ("filter_time_constant", "rbf_width"):
        value = getattr(config, name)
        if not (np.isfinite(value) and value > 0):
            raise ConfigError(source, f"controller.{name}", f"needs > 0, got {value!r}")
    if not (np.isfinite(config.rbf_centre_fraction) and config.rbf_centre_fraction >= 0):
        raise ConfigError(source, "controller.rbf_centre_fraction",
                          f"needs >= 0, got {config.rbf_centre_fraction!r}")
    if not (isinstance(config.rbf_centres_q, int)
            and 1 <= config.rbf_centres_q <= MAX_RBF_CENTRES_Q):
        raise ConfigError(source, "controller.rbf_centres_q",
                          f"needs an integer in [1, {MAX_RBF_CENTRES_Q}] (the C network has "
                          f"64·n² nodes and the weight fit a (64·n²)² matrix), got "
                          f"{config.rbf_centres_q!r}")
    if not 1 <= config.fit_samples <= MAX_FIT_SAMPLES:
        raise ConfigError(source, "controller.fit_samples",
                          f"needs an integer in [1, {MAX_FIT_SAMPLES}] (the fit evaluates the "
                          f"model once per sample in Python), got {config.fit_samples!r}")
    if not config.filter_time_constant >= 1e-4:
        raise ConfigError(source, "controller.filter_time_constant",
                          f"needs >= 1e-4 s (a faster filter stalls the integrator), got "
                          f"{config.filter_time_constant!r}")
    if not check_kind(source, "controller.kind", config.kind, CONTROLLER_KINDS) and (
            config.options):
        raise ConfigError(source, "controller.options", f"the built-in kind {config.kind!r} "
                          f"takes no options, got {config.options!r}")
    options = {"observer_error": ("residual", "oracle"),
               "initial_weights": ("nominal_fit", "zero"),
               "leakage_target": ("zero", "initial")}
    for name, allowed in options.items():
        if getattr(config, name) not in allowed:
            raise ConfigError(source, f"controller.{name}",
                              f"must be one of {', '.join(allowed)}, got "
                              f"{getattr(config, name)!r}")
    for name in ("q_lower", "q_upper", "effort_limits"):
        if getattr(config, name) is not None:
            _vector(source, name, getattr(config, name))
    if config.effort_limits is not None:
        need("effort_limits", config.effort_limits, 0.0, "needs effort_limits > 0")
    if config.q_lower is not None and config.q_upper is not None:
        if not np.all(np.asarray(config.q_upper) > np.asarray(config.q_lower)):
            raise ConfigError(source, "controller.q_upper", "needs q_upper > q_lower")


def validate_sampling(config: ControllerConfig, source: str = "<controller>") -> None:
    """Checks ``update``, ``sample_period``, ``compute_delay`` and ``discretization``: a
    known mode and scheme, MIN_SAMPLE_PERIOD <= T_s <= 1 s, 0 <= delay <= T_s, and no delay
    for a continuous controller. Raises ConfigError naming the field."""
    for name, allowed in (("update", UPDATE_MODES), ("discretization", DISCRETIZATIONS)):
        if getattr(config, name) not in allowed:
            raise ConfigError(source, f"controller.{name}",
                              f"must be one of {', '.join(allowed)}, got "
                              f"{getattr(config, name)!r}")
    period = config.sample_period
    if isinstance(period, bool) or not (np.isfinite(period) and period > 0):
        raise ConfigError(source, "controller.sample_period",
                          f"needs a sample period > 0 s, got {period!r}")
    if not MIN_SAMPLE_PERIOD <= period <= 1.0:
        raise ConfigError(source, "controller.sample_period",
                          f"needs {MIN_SAMPLE_PERIOD:g} s <= sample_period <= 1 s (100 kHz "
                          f"to 1 Hz), got {period!r}")
    delay = config.compute_delay
    if isinstance(delay, bool) or not (np.isfinite(delay) and delay >= 0):
        raise ConfigError(source, "controller.compute_delay",
                          f"needs a delay >= 0 s, got {delay!r}")
    if delay > period:
        raise ConfigError(source, "controller.compute_delay",
                          f"needs delay <= sample_period = {period!r} s (the command of a "
                          f"sample reaches the drives before the next one is computed), got "
                          f"{delay!r}")
    if delay > 0 and config.update != "sampled":
        raise ConfigError(source, "controller.compute_delay",
                          f"needs controller.update: sampled (a continuous controller has no "
                          f"sample instant to count the delay from; delay its measurements "
                          f"with encoders.delay), got compute_delay = {delay!r} with update: "
                          f"{config.update}")

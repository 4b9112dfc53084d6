"""Three blocks of Fig. 2 re-derived from what a run logged, with Drake's MultibodyPlant of
the scenario's subject (not ``laws.kinematics``, not the blocks):

- task -> joint (Sec. IV): Ω(q_r*) = x_r, J(q_r*) q̇_r* = ẋ_r, J q̈_r* + J̇ q̇_r* = ẍ_r;
- the interaction torque of (43): τ_e = J(q)ᵀ F_measured, with the q the controller sees;
- the actuators (``blocks.actuators`` docstring): τ = on(t) τ_a, T τ̇_a = sat(τ_command) − τ_a
  (τ_a = sat(τ_command) without a lag), saturation at the plant's effort limits.

Ω is the world (x, z) position of the ``HANDLE_BODY`` origin (where ``HandleForce`` applies
F_h), J its translational Jacobian with respect to q̇ and J̇q̇ Drake's
``CalcBiasTranslationalAcceleration``. Only the geometry of the plant matters here: the
subject's masses (and ``mass_scale``) do not enter.
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_exo.blocks.actuators import effective_torque_lag
from drake_exo.blocks.exoskeleton import HANDLE_BODY, AddExoskeletonPlant
from drake_exo.scenario import Scenario
from drake_exo.verification.claims import Claim, claim, not_available

__all__ = ["ACTUATOR_TOLERANCE", "LAG_TOLERANCE", "RECOVERY_LAGS", "ROUNDING_TOLERANCE",
           "HandleKinematics",
           "actuator_claims", "first_order", "interaction_claims", "joint_reference_claims",
           "lag_response", "relative_deviation"]

#: Tolerance of a quantity recomputed at the logged instant from the logged inputs (relative
#: to the largest logged value): oracle and block evaluate the same context, so only
#: floating-point rounding of O(10) operations on O(1) numbers separates them (Drake's
#: transforms against the blocks' closed forms; measured <= 4e-16 on the shipped scenarios).
ROUNDING_TOLERANCE = 1e-9
#: Saturation and loss without a lag are evaluated on the same sample: rounding only, as above.
ACTUATOR_TOLERANCE = ROUNDING_TOLERANCE
#: With a torque lag the 100 Hz log does not resolve τ_command between its samples: the
#: closed loop rings after the switch-on and after a loss (swings of several N m within
#: 10 ms) and τ_command steps at every 200 Hz sensor sample. ``lag_response`` interpolates it
#: linearly; relative to max |sat(τ_command)|, the re-derived τ then misses the logged one by
#: up to 0.108 (T = 5 ms), 0.084 (10 ms with a loss), 0.066 (10 ms with sensor faults), 0.052
#: (30 ms); below 0.012 outside those transients (4 s runs of subject 1). Logged at 1 kHz,
#: the same run gives 0.0025 (200 Hz: 0.020). A clipping by more than this fraction of the
#: peak command held over a few T, a missing or undeclared lag, or T wrong by 2× fails; a
#: lag shorter than half the log period cannot be resolved (n/a).
LAG_TOLERANCE = 0.15
#: After a loss of actuation the check restarts this many lags T later (``actuator_claims``).
RECOVERY_LAGS = 3.0

_X, _Z = 0, 2  # rows of the world frame's x and z in Drake's 3-vectors


def _vector(v: np.ndarray) -> str:
    return np.array2string(np.asarray(v), precision=6)


def relative_deviation(mine: np.ndarray, logged: np.ndarray, t: np.ndarray, unit: str,
                       scale: float | None = None, scale_name: str = "max |logged|"
                       ) -> tuple[float, str]:
    """max |mine − logged| / ``scale`` (default max |logged|) over samples and columns, and a
    detail naming the worst sample (its time and values). A zero scale compares in absolute
    terms."""
    mine, logged = np.atleast_2d(mine.T).T, np.atleast_2d(logged.T).T
    err = np.abs(mine - logged)
    worst = int(np.argmax(err.max(axis=1)))
    scale = float(np.max(np.abs(logged))) if scale is None else float(scale)
    measured = float(err[worst].max()) / (scale if scale > 0 else 1.0)
    detail = (f"worst at t = {t[worst]:.6g} s: re-derived {_vector(mine[worst])}, logged "
              f"{_vector(logged[worst])} {unit}; {scale_name} = {scale:.4g} {unit}; "
              f"{len(t)} samples")
    return measured, detail


class HandleKinematics:
    """Ω, J and J̇q̇ of the handle from a MultibodyPlant of a subject (one scratch context)."""

    def __init__(self, scenario: Scenario):
        exo = AddExoskeletonPlant(DiagramBuilder(), scenario.subject)
        self.plant = exo.plant
        self.context = self.plant.CreateDefaultContext()
        self.handle = self.plant.GetBodyByName(HANDLE_BODY).body_frame()
        self.world = self.plant.world_frame()

    def set(self, q: np.ndarray, qdot: np.ndarray | None = None) -> None:
        self.plant.SetPositions(self.context, q)
        if qdot is not None:
            self.plant.SetVelocities(self.context, qdot)

    def position(self) -> np.ndarray:
        """Ω(q): the handle's world (x, z) [m]."""
        p = self.plant.CalcPointsPositions(self.context, self.handle, np.zeros(3), self.world)
        return p[[_X, _Z], 0]

    def jacobian(self) -> np.ndarray:
        """J(q) (2 × 2) [m/rad], ẋ = J q̇."""
        J = self.plant.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kV, self.handle, np.zeros(3), self.world,
            self.world)
        return J[[_X, _Z], :]

    def bias(self) -> np.ndarray:
        """J̇(q, q̇) q̇ [m/s²] at the context's q, q̇."""
        a = self.plant.CalcBiasTranslationalAcceleration(
            self.context, JacobianWrtVariable.kV, self.handle, np.zeros(3), self.world,
            self.world)
        return a[[_X, _Z], 0]


_REFERENCE_IDS = ("joint_reference.position", "joint_reference.velocity",
                  "joint_reference.acceleration")


def joint_reference_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The logged joint reference [q_r*; q̇_r*; q̈_r*] (``joint_reference``) maps back, by
    Drake's kinematics, onto the logged task reference [x_r; ẋ_r; ẍ_r] (``reference``) of the
    same samples: Ω(q_r*) = x_r [m], J q̇_r* = ẋ_r [m/s], J q̈_r* + J̇ q̇_r* = ẍ_r [m/s²].
    Catches a wrong inverse, link length or Jacobian, or a J̇q̇ term left out; it cannot
    tell which of the elbow's two branches is meant (both map onto x_r)."""
    if "joint_reference" not in s or "reference" not in s:
        return [not_available(i, "joint reference maps onto the task reference", "Sec. IV",
                              "the run did not log joint_reference and reference")
                for i in _REFERENCE_IDS]
    arm = HandleKinematics(scenario)
    jr, ref = s["joint_reference"], s["reference"]
    mine = np.empty_like(ref)
    for k in range(len(jr)):
        q, qd, qdd = jr[k, :2], jr[k, 2:4], jr[k, 4:]
        arm.set(q, qd)
        J = arm.jacobian()
        mine[k] = np.concatenate((arm.position(), J @ qd, J @ qdd + arm.bias()))
    out = []
    for i, (cid, text, eq, unit) in enumerate((
            (_REFERENCE_IDS[0], "Ω(q_r*) = x_r", "Sec. IV, x = Ω(q)", "m"),
            (_REFERENCE_IDS[1], "J(q_r*) q̇_r* = ẋ_r", "Sec. IV, ẋ = J(q) q̇", "m/s"),
            (_REFERENCE_IDS[2], "J(q_r*) q̈_r* + J̇ q̇_r* = ẍ_r", "Sec. IV, ẍ = J q̈ + J̇ q̇",
             "m/s²"))):
        cols = slice(2 * i, 2 * i + 2)
        measured, detail = relative_deviation(mine[:, cols], ref[:, cols], s["t"], unit)
        out.append(claim(cid, f"the logged joint reference maps onto the logged task "
                         f"reference by Drake's kinematics: {text} (max |difference| / "
                         "max |logged|)", eq, measured, "<=", ROUNDING_TOLERANCE, "",
                         detail))
    return out


def interaction_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The logged τ_e [N m] equals J(q)ᵀ F_measured, q from the state the controller sees
    (the encoders' ``measured_state`` when they are faulty), F_measured [N] logged at the
    same sample; J from Drake. Catches J instead of Jᵀ, the true F_h or the true q where the
    measured ones belong, a wrong link length or sign."""
    cid = "interaction.tau_e"
    if any(k not in s for k in ("tau_e", "F_measured", "state")):
        return [not_available(cid, "τ_e = Jᵀ F_measured", "(43)",
                              "the run did not log tau_e, F_measured and state")]
    seen = s["measured_state"] if "measured_state" in s else s["state"]
    arm = HandleKinematics(scenario)
    mine = np.empty_like(s["tau_e"])
    for k in range(len(seen)):
        arm.set(seen[k, :2])
        mine[k] = arm.jacobian().T @ s["F_measured"][k]
    measured, detail = relative_deviation(mine, s["tau_e"], s["t"], "N m")
    which = "measured_state" if "measured_state" in s else "state"
    return [claim(cid, f"the logged τ_e equals J(q)ᵀ F_measured (q from {which}; "
                  "max |difference| / max |logged|)", "(43), Fig. 2: τ_e = Jᵀ F_h", measured,
                  "<=", ROUNDING_TOLERANCE, "", detail)]


def _on(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """1 where the drives act, 0 on [loss_start, loss_start + loss_duration) (ActuatorConfig)."""
    a = scenario.actuators
    if a.loss_duration <= 0:
        return np.ones_like(t)
    t0, t1 = a.loss_start, a.loss_start + a.loss_duration
    return np.where((t >= t0) & (t < t1), 0.0, 1.0)


def first_order(alpha: np.ndarray, forced: np.ndarray, hold: np.ndarray | None = None
                ) -> np.ndarray:
    """y_i = α_i y_{i−1} + forced_i from y_{−1} = 0 (rows: samples), y_i = y_{i−1} where
    ``hold``: the discrete response of a first-order lag."""
    y, out = np.zeros(forced.shape[1:]), np.empty_like(forced)
    for i in range(len(forced)):
        if hold is None or not hold[i]:
            y = alpha[i] * y + forced[i]
        out[i] = y
    return out


def lag_response(u: np.ndarray, t: np.ndarray, T: float,
                 initial: np.ndarray | None = None) -> np.ndarray:
    """τ_a [N m] at the samples t of T τ̇_a = u − τ_a, τ_a(t_0) = ``initial`` (0: the drives'
    switch-on), u (samples × joints) linearly interpolated between its samples: over
    [t_k, t_k + h] exactly τ_a ← α τ_a + (1 − α) u_k + (u_{k+1} − u_k)(1 − T (1 − α) / h),
    α = exp(−h / T). The logged τ enters only as ``initial``: the rest is propagated."""
    h = np.diff(t)[:, None]
    alpha = np.exp(-h / T)
    ramp = 1.0 - T * (1.0 - alpha) / np.where(h > 0, h, 1.0)
    forced = (1.0 - alpha) * u[:-1] + (u[1:] - u[:-1]) * ramp
    y0 = np.zeros(u.shape[1]) if initial is None else np.asarray(initial, float)
    if len(forced):
        forced[0] += alpha[0] * y0
    return np.vstack((y0[None, :], first_order(alpha, forced)))


def actuator_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """The applied τ [N m] against the commanded τ_command through the declared actuator
    model (``blocks.actuators``): sat = clip at the plant's effort limits (Drake's
    ``GetEffortLower/UpperLimits``, in actuation order), the torque lag ``torque_lag`` and the
    loss interval. Without a lag both are logged at the same instant: rounding only. With a
    lag, ``lag_response`` between the 100 Hz samples, and ``LAG_TOLERANCE``. A torque
    clipped, delayed or cut off without the scenario saying so fails."""
    cid = "actuators.applied"
    if "tau" not in s or "tau_command" not in s:
        return [not_available(cid, "applied τ through the actuator model", "ActuatorConfig",
                              "the run did not log tau and tau_command")]
    plant = HandleKinematics(scenario).plant
    lower, upper = plant.GetEffortLowerLimits(), plant.GetEffortUpperLimits()
    t, tau = s["t"], s["tau"]
    u = np.clip(s["tau_command"], lower, upper)
    on = _on(scenario, t)
    # The lag as built: algebraic below its threshold (``actuators.effective_torque_lag``).
    T = effective_torque_lag(scenario.actuators, scenario.loop_time_scale())
    h = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if 0 < T < 0.5 * h - 1e-12:
        return [not_available(cid, "applied τ through the actuator model", "ActuatorConfig",
                              f"torque_lag T = {T:g} s is shorter than half the {h:g} s log "
                              "period: the log cannot resolve the lag's input")]
    recovery = ""
    if T > 0:
        mine = on[:, None] * lag_response(u, t, T)
        back = np.flatnonzero(on[1:] > on[:-1])  # the drives back on after the loss
        if len(back):
            # The arm falls during the loss and is caught after it: τ_command swings by
            # N m within a log period, which the log cannot resolve. The check skips
            # RECOVERY_LAGS lags after the loss and restarts from the logged τ_a there.
            end = t[back[0] + 1]
            k = int(np.searchsorted(t, end + RECOVERY_LAGS * T))
            skipped = slice(back[0] + 1, k)
            mine[skipped] = tau[skipped]
            if k < len(t):
                mine[k:] = lag_response(u[k:], t[k:], T, tau[k])
            recovery = (f"; {k - back[0] - 1} samples in the {RECOVERY_LAGS:g} T after the "
                        "loss not compared")
        bound, model = LAG_TOLERANCE, f"lag T = {T:g} s (interpolated between samples)"
    else:
        mine, bound, model = on[:, None] * u, ACTUATOR_TOLERANCE, (
            f"torque_lag {scenario.actuators.torque_lag:g} s below the algebraic threshold: "
            "no lag" if scenario.actuators.torque_lag > 0 else "no lag")
    scale = float(np.max(np.abs(u)))
    measured, detail = relative_deviation(mine, tau, t, "N m", scale, "max |sat(τ_command)|")
    clipped = int(np.count_nonzero(np.any(u != s["tau_command"], axis=1)))
    a = scenario.actuators
    loss = (f"loss on [{a.loss_start:g}, {a.loss_start + a.loss_duration:g}) s"
            if a.loss_duration > 0 else "no loss")
    detail = (f"{detail}; limits ±{_vector(upper)} N m, {clipped} "
              f"samples clipped; {model}; {loss}{recovery}")
    return [claim(cid, "the applied τ equals the declared actuator model applied to the "
                  "logged τ_command (max |difference| / max |sat(τ_command)|)",
                  "blocks.actuators: sat, T τ̇_a = sat − τ_a, loss", measured, "<=", bound,
                  "", detail)]


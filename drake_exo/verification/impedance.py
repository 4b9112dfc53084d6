"""The impedance model (8) re-derived from what a run logged at every sensor sample:
M(ẍ_r − ẍ_d) + D(ẋ_r − ẋ_d) + K(x_r − x_d) = F, with F the measured force it is driven by and
M, D, K of the scenario's ``impedance`` section (independent of ``laws.impedance``).

- ``impedance.model_8``: ẍ_r of the logged reference against (8) evaluated on the logged
  x_r, ẋ_r, x_d, ẋ_d, ẍ_d and F at the same instant (an algebraic identity: rounding only).
- ``impedance.integration``: the logged x_r, ẋ_r against the exact solution of (8) from the
  first sample through the whole run. In the error e = x_r − x_d, (8) reads
  M ë + D ė + K e = F whatever x_d does (x_d is C¹ at every event, ``reference``), so e, ė
  at t_0 and the force give e, ė at every sample in closed form: a matrix exponential per
  axis and interval, F held over it (a sampled sensor holds its value, logged at t_k+1
  because a sample records the state before the update at its instant) or linear between
  samples (an unsampled sensor: an O(h² F̈) interpolation error). Over the whole run, not
  per interval: a defect in the integration (a kinematic row scaled by 1 %) moves e by
  O(1 %) over the run but only O(h) of that in one interval. The solution restarts from the
  logged state at the first sample after each latch: there the new window's network rises
  within about a millisecond, a transient the closed loop's integrator follows only to its
  own accuracy (absolute, up to 4e-4 m/s in ė on ``virtual_human`` at 1e-3), not to this
  claim's.
"""

import numpy as np
import scipy.linalg

from drake_exo.results.reader import latch_times
from drake_exo.scenario import Scenario
from drake_exo.verification.claims import Claim, claim, not_available

__all__ = ["INTEGRATION_FACTOR", "INTEGRATION_FLOOR", "MODEL_TOLERANCE", "impedance_claims"]

#: (8) evaluated on one instant's logged values: rounding of a few operations.
MODEL_TOLERANCE = 1e-9
#: The closed-form solution against the logged one, relative to max |e|, |ė| over the run
#: (or the reference's own motion, when larger: without a push e is the integration error
#: of x_r alone, not a deflection to scale by), is the closed loop's own global integration
#: error. Error control bounds the local error of each step by ``simulator.accuracy``
#: (relative); the global error it accumulates is a few times that, and proportional to it:
#: the bound is this factor times the accuracy. A defect in (8) of 1 % moves it by O(1e-2).
INTEGRATION_FACTOR = 10.0
#: The floor for tight accuracies (rounding).
INTEGRATION_FLOOR = 1e-6


def _propagators(m: float, d: float, k: float, h: float, held: bool
                 ) -> tuple[np.ndarray, np.ndarray]:
    """[e; ė](t + h) = Φ [e; ė](t) + Γ u for m ë + d ė + k e = F on one axis: u = F (held)
    or [F(t); F(t + h)] (linear between them)."""
    A = np.array([[0.0, 1.0], [-k / m, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    if held:
        aug = np.zeros((3, 3))
        aug[:2, :2], aug[:2, 2:] = A, B
        E = scipy.linalg.expm(aug * h)
        return E[:2, :2], E[:2, 2:]
    # F(t + s) = F0 + s/h (F1 − F0): states [z; F0 + s·slope; slope].
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2:3], aug[2, 3] = A, B, 1.0
    E = scipy.linalg.expm(aug * h)
    to_u0, to_slope = E[:2, 2], E[:2, 3]
    return E[:2, :2], np.stack([to_u0 - to_slope / h, to_slope / h], axis=1)


def impedance_claims(scenario: Scenario, s: dict) -> list[Claim]:
    """``impedance.model_8`` and ``impedance.integration`` (module docstring) on the logs at
    the sensor's samples (``*_sensor``); with the model disabled, the reference is x_d."""
    cfg = scenario.impedance
    needed = ("t_sensor", "F_measured_sensor", "desired_sensor", "reference_sensor")
    if any(k not in s for k in needed):
        return [not_available(i, "impedance model (8)", "(8)", "the run did not log the "
                              "sensor-rate signals (a results folder of an older version)")
                for i in ("impedance.model_8", "impedance.integration")]
    t, F = s["t_sensor"], s["F_measured_sensor"]
    des, ref = s["desired_sensor"], s["reference_sensor"]
    if not cfg.enabled:
        err = float(np.max(np.abs(ref - des)))
        return [claim("impedance.model_8", "impedance disabled: the reference [x_r; ẋ_r; ẍ_r] "
                      "equals [x_d; ẋ_d; ẍ_d]", "(8), ImpedanceConfig.enabled", err, "<=",
                      0.0, "")]
    M, D, K = (np.asarray(getattr(cfg, f), float) for f in ("inertia", "damping", "stiffness"))
    e, edot = ref[:, :2] - des[:, :2], ref[:, 2:4] - des[:, 2:4]
    xddot_r = des[:, 4:] + (F - D * edot - K * e) / M                           # (8)
    scale = float(np.max(np.abs(ref[:, 4:])))
    model_err = float(np.max(np.abs(xddot_r - ref[:, 4:]))) / max(scale, 1e-300)
    sensor = scenario.human_force.sensor
    held = sensor.enabled and sensor.sampled
    smooth = not sensor.enabled  # F_measured = F_h, smooth between samples
    steps = np.diff(t)
    h = float(np.median(steps))
    uniform = bool(np.all(np.abs(steps - h) <= 1e-9))
    worst, at = 0.0, 0.0
    if uniform and len(t) > 1 and (held or smooth):
        z = np.stack([e, edot], axis=1)                                  # (K, [e, ė], axes)
        motion = np.stack([ref[:, :2] - ref[0, :2], ref[:, 2:4]], axis=1)  # x_r − x_r(0), ẋ_r
        anchor = np.zeros(len(t), dtype=bool)  # the first sample after each latch
        if "latch_time" in s:
            for t_i in latch_times(s["latch_time"]):
                after = np.flatnonzero(t > t_i + 1e-9)
                if len(after):
                    anchor[after[0]] = True
        scale_z = np.maximum(np.max(np.abs(np.concatenate([z, motion])), axis=(0, 2)),
                             1e-12)                                     # per e, ė
        for axis in range(2):
            Phi, Gam = _propagators(M[axis], D[axis], K[axis], h, held)
            u = F[1:, axis:axis + 1] if held else np.stack([F[:-1, axis], F[1:, axis]], 1)
            drive = u @ Gam.T
            predicted = np.empty((len(t), 2))
            predicted[0] = z[0, :, axis]
            for k in range(len(t) - 1):
                predicted[k + 1] = (z[k + 1, :, axis] if anchor[k + 1]
                                    else Phi @ predicted[k] + drive[k])
            err = np.max(np.abs(predicted - z[:, :, axis]) / scale_z, axis=1)
            k = int(np.argmax(err))
            if err[k] > worst:
                worst, at = float(err[k]), float(t[k])
    tolerance = max(INTEGRATION_FACTOR * float(scenario.simulator.accuracy), INTEGRATION_FLOOR)
    force = "held between samples" if held else "linear between samples"
    if not (held or smooth):
        why = ("an unsampled sensor's filtered, noisy F_measured between its samples is not "
               "in the log")
    elif not uniform:
        why = "the sensor-rate log is not uniformly sampled"
    else:
        why = (f"worst at t = {at:.4f} s; h = {h:.4g} s; "
               f"bound = {INTEGRATION_FACTOR:g} × simulator.accuracy")
    return [
        claim("impedance.model_8", "ẍ_r of the logged reference equals (8) on the logged x_r, "
              "ẋ_r, x_d, ẋ_d, ẍ_d and F_measured with the scenario's M, D, K (max |difference| "
              "/ max |ẍ_r|, every sensor sample)", "(8)", model_err, "<=", MODEL_TOLERANCE, "",
              f"max |ẍ_r| = {scale:.4g} m/s²; {len(t)} samples"),
        claim("impedance.integration", "the logged e = x_r − x_d, ė at every sensor sample "
              "equal the exact solution of (8) through the run from the first sample "
              f"(F {force}; max |difference| / the larger of max |e|, |ė| and the reference's "
              "own motion, max |x_r − x_r(0)|, |ẋ_r|)", "(8)",
              worst if uniform and (held or smooth) else None, "<=", tolerance, "", why),
    ]

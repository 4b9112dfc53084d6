"""The built-in reshapers of ``reshaping.kind`` against independent sources: ``exact_qp``
against Clarabel on the QP (19)-(21) written here from the paper, ``closed_form`` against
the formula H = √N R⁻¹/‖R⁻¹‖₂ and Drake's BezierCurve, ``none`` against ``enabled: false``,
and the PDNN's waypoints against ``exact_qp``'s on the default run (Theorem 3)."""

import dataclasses

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import BezierCurve, PiecewisePolynomial

from drake_exo.blocks.latched_reshaper import LatchedReshaper
from drake_exo.blocks.reshaper_protocol import ReshaperSetup
from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
from drake_exo.laws.desired_trajectory import DesiredTrajectory, DesiredTrajectoryConfig
from drake_exo.scenario import load_scenario
from drake_exo.simulation import simulate

DESIRED = DesiredTrajectory(DesiredTrajectoryConfig())
N = 11
PINNED = [0, 1, N - 2, N - 1]


def third_difference(n: int) -> np.ndarray:
    """A of (12), written from the paper: column j holds 1, −3, 3, −1 from row j."""
    A = np.zeros((n + 3, n))
    for j in range(n):
        A[j:j + 4, j] = (1.0, -3.0, 3.0, -1.0)
    return A


def clarabel_optimum(x_d: np.ndarray, f_h: float, alpha: float, lower: float,
                     upper: float) -> np.ndarray:
    """x̃_d* of (19)-(21) for one axis by Clarabel: min ½ x̃ᵀ(R/α)x̃ + cᵀx̃ with
    c = −(R x_d/α + 1 f_h), B x̃ = B x_d (15), ξ⁻ <= x̃ <= ξ⁺ (21) widened at the pinned
    waypoints to contain x_d there; the objective multiplied by α (the same minimizer: the
    unscaled one leaves Clarabel at 2e-4)."""
    R = third_difference(len(x_d)).T @ third_difference(len(x_d))
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(x_d))
    prog.AddQuadraticCost(R, -(R @ x_d + alpha * f_h * np.ones(len(x_d))), x, is_convex=True)
    B = np.zeros((4, len(x_d)))
    B[np.arange(4), PINNED] = 1.0
    prog.AddLinearEqualityConstraint(B, B @ x_d, x)
    lo, hi = np.full(len(x_d), lower), np.full(len(x_d), upper)
    lo[PINNED] = np.minimum(lo[PINNED], x_d[PINNED])
    hi[PINNED] = np.maximum(hi[PINNED], x_d[PINNED])
    prog.AddBoundingBoxConstraint(lo, hi, x)
    options = SolverOptions()
    for name, value in (("tol_gap_abs", 1e-14), ("tol_gap_rel", 1e-14), ("tol_feas", 1e-14),
                        ("tol_ktratio", 1e-12)):
        options.SetOption(ClarabelSolver.id(), name, value)
    result = ClarabelSolver().Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(x)


def run_isolated(kind: str, config: ReshapingConfig, times, forces, end: float):
    """The reshaper alone, fed a zero-order-hold force profile; every window it latched
    (its memory right after the latch) and the reshaper with its context."""
    builder = DiagramBuilder()
    reshaper = builder.AddNamedSystem(
        "reshaper", LatchedReshaper(ReshaperSetup(config, DESIRED, 20.0), kind))
    profile = PiecewisePolynomial.ZeroOrderHold(times, np.asarray(forces, float).T)
    source = builder.AddNamedSystem("force", TrajectorySource(profile))
    builder.Connect(source.get_output_port(), reshaper.GetInputPort("F_h"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    context = reshaper.GetMyContextFromRoot(simulator.get_context())
    windows = []
    for t in np.arange(0.005, end, config.check_period):
        simulator.AdvanceTo(t)
        memory = reshaper.memory(context)
        if memory.active and (not windows or windows[-1].t_i != memory.t_i):
            windows.append(memory)
    return windows, reshaper, simulator


#: Pushes that latch, re-latch on top of a live window (composition) and latch again.
PUSHES = ([0.0, 0.2, 1.0, 1.5, 2.4, 9.0],
          [[0, 0], [-9.0, -4.0], [0, 0], [-7.0, 6.0], [0, 0], [0, 0]])


@pytest.mark.parametrize("lower, bound_binds", [((0.10, -0.50), False),
                                                 ((0.29, -0.50), True)])
def test_exact_qp_is_the_qp_optimum_of_every_window(lower, bound_binds):
    """Every window's control points equal Clarabel's x̃_d* − x_d on the free waypoints
    (≤ 1e-9 of the deformation), the pinned ones are 0 and P is held through the window;
    the segment is x_d* plus the frozen curves (Drake's BezierCurve) at the waypoints."""
    config = ReshapingConfig(kind="exact_qp", lower_bound=list(lower))
    windows, reshaper, _ = run_isolated("exact_qp", config, *PUSHES, end=3.0)
    assert [round(w.t_i, 2) for w in windows] == [0.2, 0.7, 1.5, 2.0]
    assert [len(w.frozen) for w in windows] == [0, 1, 1, 1]  # each re-latched on a live one
    binding = 0
    for w in windows:
        times = w.t_i + config.delta * np.arange(N)
        base = np.array([DESIRED(t)[0] for t in times]).T
        for t0, t1, P in w.frozen:
            curve = BezierCurve(t0, t1, P)
            base += np.array([curve.value(t)[:, 0] if t0 <= t <= t1 else np.zeros(2)
                              for t in times]).T
        np.testing.assert_allclose(w.x_d, base, rtol=0, atol=1e-12)
        for axis in range(2):
            phi = clarabel_optimum(w.x_d[axis], w.f_h[axis], config.alpha,
                                   config.lower_bound[axis], config.upper_bound[axis])
            phi -= w.x_d[axis]
            assert np.all(w.points[axis, PINNED] == 0.0)
            error = np.max(np.abs(w.points[axis] - phi)) / np.max(np.abs(phi))
            assert error <= 1e-9, (w.t_i, axis, error)
            binding += int(np.any(np.isclose(w.x_d[axis] + phi, config.lower_bound[axis],
                                             rtol=0, atol=1e-9)[2:-2]))
    assert (binding > 0) == bound_binds
    assert reshaper.latch_statistics()["windows"] == 4


def test_closed_form_is_the_formula_on_a_bezier_curve():
    """P = α √N R⁻¹1 f_h / ‖R⁻¹‖₂ (pinned waypoints 0, no box: a box the formula leaves is
    ignored), the reference x_d* + Bezier(P) as Drake's BezierCurve evaluates it, its rates
    included, and nothing of the window after it ends."""
    config = ReshapingConfig(kind="closed_form", upper_bound=[0.5, -0.30])
    times, forces = [0.0, 0.2, 0.4, 5.0], [[0, 0], [12.0, 8.0], [0, 0], [0, 0]]
    windows, reshaper, simulator = run_isolated("closed_form", config, times, forces, end=0.6)
    (w,) = windows
    R_inv = np.linalg.inv(third_difference(N).T @ third_difference(N))
    H = np.sqrt(N) * R_inv / np.linalg.norm(R_inv, 2)
    expected = config.alpha * np.outer(w.f_h, H @ np.ones(N))
    np.testing.assert_array_equal(w.f_h, [12.0, 8.0])
    expected[:, PINNED] = 0.0
    np.testing.assert_allclose(w.points, expected, rtol=1e-12, atol=0)
    assert np.max(w.x_d[1] + expected[1]) > config.upper_bound[1]  # leaves the box (21)
    curve = BezierCurve(w.t_i, w.t_f, expected)
    context = reshaper.GetMyContextFromRoot(simulator.get_context())
    for t in (0.61, 0.83, 1.05):
        simulator.AdvanceTo(t)
        out = reshaper.GetOutputPort("desired").Eval(context).reshape(3, 2)
        want = DESIRED.values(t) + np.array([curve.value(t)[:, 0],
                                             curve.EvalDerivative(t, 1)[:, 0],
                                             curve.EvalDerivative(t, 2)[:, 0]])
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-12)
        cp = reshaper.GetOutputPort("control_points").Eval(context).reshape(3, 2, N)
        np.testing.assert_array_equal(cp[0], w.points)
        assert not cp[1:].any()  # Ṗ = P̈ = 0: held through the window
    simulator.AdvanceTo(w.t_f + 0.02)
    np.testing.assert_array_equal(reshaper.GetOutputPort("x_d").Eval(context),
                                  DESIRED(w.t_f + 0.02)[0])


SHORT = ["controller.kind=pd_gravity", "controller.fit_samples=400",
         "human_force.pulses=[{onset: 0.1, duration: 0.3, amplitude: [10.0, 5.0], "
         "rise_time: 0.05}]", "reshaping.past_end_policy=run_past"]


def test_none_is_enabled_false():
    """kind: none runs exactly what enabled: false runs (every logged signal bit for bit),
    and x_d is x_d*."""
    runs = [simulate(load_scenario("subject1", [*SHORT, change]), duration=0.4)
            for change in ("reshaping.kind=none", "reshaping.enabled=false")]
    for name in runs[1].signals:
        np.testing.assert_array_equal(runs[0].signals[name], runs[1].signals[name], name)
    t = runs[0].signals["t"]
    np.testing.assert_array_equal(runs[0].signals["x_d"], DESIRED.sample(t))


#: The default scenario up to just after its first push's third window (3.17, 3.67, 4.17 s).
DEFAULT_HORIZON = 4.4


@pytest.fixture(scope="module")
def default_runs():
    return {kind: simulate(load_scenario("subject1", [f"reshaping.kind={kind}"]),
                           duration=DEFAULT_HORIZON).signals
            for kind in ("pdnn", "exact_qp")}


def _windows(s: dict) -> list[tuple[float, np.ndarray]]:
    """(t_i, sample indices of the window while it is the live one) of every latch."""
    lt, t = s["latch_time"][:, 0], s["t"]
    return [(t_i, np.flatnonzero((lt == t_i) & (t > t_i + 1e-9)))
            for t_i in np.unique(lt[lt >= 0])]


def test_pdnn_converges_to_exact_qps_waypoints_on_the_default_run(default_runs):
    """Theorem 3 against exact_qp: the same latches and forces; within 2 % of exact_qp's
    control points after the settling time (0.02 s), within 1e-6 at the window's last live
    sample; exact_qp's first window is Clarabel's optimum of its segment x_d*."""
    pdnn, exact = default_runs["pdnn"], default_runs["exact_qp"]
    windows = _windows(pdnn)
    assert [round(t_i, 2) for t_i, _ in windows] == [3.17, 3.67, 4.17]
    assert [t_i for t_i, _ in _windows(exact)] == [t_i for t_i, _ in windows]
    config = ReshapingConfig()
    for t_i, sel in windows:
        cp, ref = (s["control_points"][sel].reshape(len(sel), 3, 2, N)[:, 0]
                   for s in (pdnn, exact))
        np.testing.assert_array_equal(pdnn["latched_force"][sel], exact["latched_force"][sel])
        assert np.ptp(ref, axis=0).max() == 0.0  # exact_qp holds P
        # the relative gap of ReshapingConfig.settling_time: ‖P − P*‖ / ‖P*‖ (both axes)
        gap = np.linalg.norm(cp - ref, axis=(1, 2)) / np.linalg.norm(ref[0])
        settled = pdnn["t"][sel] > t_i + config.settling_time + 1e-9
        assert gap[settled].max() <= 0.02 and gap[0] > 0.02, (t_i, gap[:4])
        assert gap[-1] <= 1e-6, (t_i, gap[-1])
    t_i, sel = windows[0]
    x_d = np.array([DESIRED(t_i + config.delta * k)[0] for k in range(N)]).T
    phi = np.array([clarabel_optimum(x_d[a], exact["latched_force"][sel[0], a], config.alpha,
                                     config.lower_bound[a], config.upper_bound[a]) - x_d[a]
                    for a in range(2)])
    got = exact["control_points"][sel[0]].reshape(3, 2, N)[0]
    assert np.max(np.abs(got - phi)) <= 1e-9 * np.max(np.abs(phi))


def test_exact_qp_config_needs_no_network():
    """exact_qp and closed_form run without the PDNN: no gap, no residual."""
    config = dataclasses.replace(ReshapingConfig(), kind="exact_qp")
    windows, reshaper, simulator = run_isolated("exact_qp", config, *PUSHES, end=0.4)
    context = reshaper.GetMyContextFromRoot(simulator.get_context())
    assert windows and reshaper.num_continuous_states() == 0
    assert reshaper.GetOutputPort("gap").Eval(context)[0] == 0.0
    assert not reshaper.HasAnyDirectFeedthrough()

"""Benchmarks of the closed loop and its parts (issues 7 and 12): B1-B6.

Library code for ``analysis/benchmarks.py``. Every timed run executes in a fresh child
process (``run_isolated``), so that its peak memory is its own: ``peak_rss_mb`` is the
child's ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` (the peak resident set size of the
whole process, Python, Drake and numpy included), and a run that exceeds its wall-time cap
is stopped and reported as such (with the simulated time it reached), never silently
dropped.

- B1 ``closed_loop``: the default scenario through ``drake_exo.simulation.simulate`` (what
  ``drake-exo simulate`` runs) beside a *floor*: the same plant
  (``exoskeleton.AddExoskeletonPlant``) under a trivial Python PD ``LeafSystem``, with the
  same integrator, accuracy, maximum step and horizon. Fidelity checks of the closed-loop run:
  the barrier, the reshaper's settling criterion per latched window, and the joint
  trajectories against a tight reference run.
- B2 ``work_precision``: wall time against error (joint trajectories and NN weights) relative
  to a tight reference run, per integrator and accuracy.
- B3 ``reshaping_solves``: one reshaping solve by the exact dense KKT solve, OSQP, Clarabel
  and the PDNN (to 2 % and to 1e-4) in µs, beside the paper's 0.018 s and 0.3 s; and the
  per-window network integration (``window_cost``: ms, steps, evaluations per window, both
  axes) per implicit integrator, against the budget of 100 ms (aim 20 ms).
- B4 ``scaling``: wall time against the number of waypoints N and of RBF nodes.
- B5 ``lower_bound``: what sets the closed loop's wall time now that the network is integrated
  per window: the steps the sensor's samples and the reshaper's checks force
  (``event_floor_run``, C++ only, and with the real event systems), the C++ cost of an RK3
  step per state (``integrator_overhead_run``), the Python cost of one derivative evaluation,
  of the monitor and of a publish (``evaluation_cost_run``), and a cost model of B1's run.
  (``reshaper_run`` measures the inline network's stiff steps, the former floor.)
- B6 ``flat_peer`` (with B1, ``closed_loop(flat_methods=...)``): the same closed loop as one
  flat ODE (``drake_exo.flat_closed_loop``) with scipy's ``solve_ivp``, per method and event
  handling: wall time, agreement with the diagram, and a tight cross-check of the wiring.
"""

from __future__ import annotations

import math
import multiprocessing
import resource
import time
import traceback

import numpy as np

__all__ = [
    "FLAT_METHODS",
    "PAPER_SECONDS",
    "SETTLING",
    "closed_loop",
    "evaluation_cost_run",
    "event_floor_run",
    "flat_peer",
    "flat_run",
    "floor_run",
    "integrator_overhead_run",
    "lower_bound",
    "q_difference",
    "reshaper_run",
    "reshaping_solves",
    "run_isolated",
    "scaling",
    "settling_report",
    "trajectory_errors",
    "window_cost",
    "work_precision",
]

#: The paper's solve times (Remark 1): the PDNN and a "traditional" solver [s].
PAPER_SECONDS = {"pdnn": 0.018, "traditional": 0.3}
#: The reshaper's settling criterion: relative gap <= 2 % from the settling time after each
#: latch on (the scenario's ``reshaping.settling_time``, default 0.02 s, the paper's speed),
#: and <= 1e-4 at steady state (checked at the end of windows that last their full Δt);
#: ``pdnn_max_gap`` (``results.pdnn_max_gap``) <= 2 % over the run.
SETTLING = {"gap_within": 0.02, "within_s": 0.02, "steady_gap": 1e-4}


# --- isolation --------------------------------------------------------------------------------

def _child(conn, progress, fn, kwargs):
    try:
        result = fn(progress=progress, **kwargs)
        result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        result.setdefault("status", "ok")
        conn.send(result)
    except BaseException as e:  # reported to the parent, not swallowed
        conn.send({"status": "error", "error": f"{type(e).__name__}: {e}",
                   "traceback": traceback.format_exc()})
    finally:
        conn.close()


def run_isolated(fn, timeout: float | None = None, **kwargs) -> dict:
    """Runs ``fn(progress=Value, **kwargs) -> dict`` in a fresh (spawned) process.

    ``progress`` is a shared double the function may set to the simulated time it has
    reached. Returns fn's dict plus ``peak_rss_mb``; on a timeout the child is terminated
    and the result is ``{"status": "timeout", "timeout_s", "reached_t"}``.
    """
    ctx = multiprocessing.get_context("spawn")
    progress = ctx.Value("d", 0.0)
    parent, child = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_child, args=(child, progress, fn, kwargs), daemon=True)
    start = time.perf_counter()
    process.start()
    child.close()
    result = None
    if parent.poll(timeout):
        try:
            result = parent.recv()
        except EOFError:
            result = None
    process.join(None if result is not None else 1.0)
    if process.is_alive():
        process.terminate()
        process.join()
    if result is None:
        if time.perf_counter() - start >= (timeout or math.inf):
            result = {"status": "timeout", "timeout_s": timeout}
        else:
            result = {"status": "error", "error": f"child exited with {process.exitcode}"}
        result["reached_t"] = progress.value
    return result


# --- B1 --------------------------------------------------------------------------------------

def _load(scenario: str | None, overrides: list[str], integrator: str | None = None,
          accuracy: float | None = None):
    """The scenario with ``overrides``, and the integrator and accuracy if given."""
    from drake_exo.scenario import load_scenario

    extra = ([f"simulator.integration_scheme={integrator}"] if integrator else []) + (
        [f"simulator.accuracy={float(accuracy)!r}"] if accuracy is not None else [])
    return load_scenario(scenario, [*overrides, *extra])


def settling_report(t: np.ndarray, gap: np.ndarray, latches: list[tuple[float, float]],
                    within_s: float = SETTLING["within_s"]) -> list[dict]:
    """The settling criterion per latched window from logged gap samples.

    ``latches`` are (t_i, end, full) triples: the latch time (from the ``latch_time``
    signal), when the window ended (its t_f, or the next latch) and whether it lasted its full
    Δt within the run. Per window: the largest gap on (t_i + within_s, end) (must be <= 2 %;
    a window re-latched sooner is judged at its last sample) and, if it lasted, the gap at
    its last sample (must be <= 1e-4). ``within_s`` [s] is the settling time.
    """
    rows = []
    step = float(np.min(np.diff(t))) if len(t) > 1 else 0.0
    for t_i, end, full in latches:
        # From the settling time after the latch, or (a window re-latched sooner) its last
        # sample.
        start = min(t_i + within_s + 1e-6, end - step)
        settled = (t >= start - 1e-9) & (t < end - 1e-9)
        row = dict(t_i=t_i, end=end, full_window=full, within_s=within_s,
                   max_gap_after_settling=float(gap[settled].max()) if settled.any() else None)
        if full:
            last = np.flatnonzero((t < end - 1e-9) & (t >= t_i))
            row["final_gap"] = float(gap[last[-1]]) if len(last) else None
        row["ok"] = ((row["max_gap_after_settling"] is None
                      or row["max_gap_after_settling"] <= SETTLING["gap_within"])
                     and (not full or row["final_gap"] is None
                          or row["final_gap"] <= SETTLING["steady_gap"]))
        rows.append(row)
    return rows


def _windows_from_run(t, gap, window, latch_times):
    """(t_i, end, lasted its full window within the run) per latch."""
    out = []
    for k, t_i in enumerate(latch_times):
        t_f = t_i + window
        nxt = latch_times[k + 1] if k + 1 < len(latch_times) else math.inf
        end = min(t_f, nxt, float(t[-1]) + 1e-9)
        out.append((float(t_i), float(end), bool(nxt >= t_f - 1e-9 and t_f <= t[-1] + 1e-9)))
    return out


def _sim_run(progress, scenario, overrides, integrator, accuracy, duration):
    """One closed-loop run through ``simulate`` (child process body)."""
    from drake_exo.results.reader import latch_times
    from drake_exo.results.writer import summarize
    from drake_exo.simulation import simulate

    sc = _load(scenario, overrides, integrator, accuracy)
    start, cpu = time.perf_counter(), time.process_time()
    result = simulate(sc, duration=duration)
    wall_total, cpu_total = time.perf_counter() - start, time.process_time() - cpu
    # The run's own peak (the child's ``peak_rss_mb`` also counts this post-processing).
    run_peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    progress.value = result.stats["sim_time_s"]
    summary = summarize(result)
    s = result.signals
    gap = s["gap"][:, 0]
    latches = latch_times(s["latch_time"])
    report = settling_report(s["t"], gap, _windows_from_run(s["t"], gap,
                                                            sc.reshaping.window, latches),
                             within_s=sc.reshaping.settling_time)
    stats = dict(result.stats)
    return dict(
        stats=stats, wall_s=stats["wall_time_s"], wall_with_build_s=wall_total,
        cpu_with_build_s=cpu_total,
        # CPU time of the timed part, estimated with the whole child's CPU / wall ratio
        # (simulate times its own wall only); below wall_s when the machine is contended.
        cpu_s=stats["wall_time_s"] * cpu_total / wall_total,
        real_time_factor=stats["sim_time_s"] / stats["wall_time_s"],
        max_z1_norm=result.max_z1_norm, k_d=sc.controller.k_d,
        barrier_ok=bool(result.max_z1_norm < sc.controller.k_d),
        human_effort=summary["human_effort"], pdnn_max_gap=summary["pdnn_max_gap"],
        pdnn_max_gap_ok=bool(summary["pdnn_max_gap"] <= SETTLING["gap_within"]),
        settling_time=sc.reshaping.settling_time, windows=len(latches),
        settling=report, settling_ok=all(r["ok"] for r in report),
        latch_times_list=[float(x) for x in latches], run_peak_rss_mb=run_peak_rss_mb,
        # arrays (not lists: a list of the weights alone cost the child ~20 MB more)
        t=s["t"].copy(), q=s["state"][:, :2].copy(), t_adaptive=s["t_adaptive"].copy(),
        weights=s["adaptive_state"][:, :result.exo.controller.layout.num_weights].copy())


class _PD:
    """Factory of the floor's trivial PD controller (built in the child process)."""

    @staticmethod
    def build(kinematics, desired, kp, kd):
        from pydrake.systems.framework import LeafSystem

        class PDController(LeafSystem):
            """τ = K_p (q_d*(t) − q) − K_d q̇, q_d* = IK of x_d*(t): a trivial Python PD."""

            def __init__(self):
                super().__init__()
                self._state = self.DeclareVectorInputPort("state", 4)
                self.DeclareVectorOutputPort("tau", 2, self._calc)

            def _calc(self, context, output):
                s = self._state.Eval(context)
                q_d = kinematics.inverse(desired.values(context.get_time())[0])
                output.SetFromVector(kp * (q_d - s[:2]) - kd * s[2:])

        return PDController()


def floor_run(progress=None, scenario=None, overrides=(), integrator=None, accuracy=None,
              duration=None) -> dict:
    """The floor of B1: the scenario's plant with a trivial Python PD controller (gravity
    left to the PD), the scenario's SimulatorConfig (or the overrides), same horizon."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_exo.blocks.exoskeleton import AddExoskeletonPlant
    from drake_exo.laws.desired_trajectory import DesiredTrajectory
    from drake_exo.laws.kinematics import ArmKinematics
    from drake_exo.simulation import simulator_config

    sc = _load(scenario, overrides, integrator, accuracy)
    config = simulator_config(sc)
    end = sc.duration if duration is None else duration
    builder = DiagramBuilder()
    exo = AddExoskeletonPlant(builder, sc.subject)
    kinematics = ArmKinematics(*exo.geometry.lengths)
    desired = DesiredTrajectory(sc.desired_trajectory)
    pd = builder.AddNamedSystem("pd", _PD.build(kinematics, desired, np.array([60.0, 40.0]),
                                                np.array([6.0, 4.0])))
    builder.Connect(exo.plant.get_state_output_port(), pd.get_input_port())
    builder.Connect(pd.get_output_port(), exo.plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config, simulator)
    plant_context = exo.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    exo.plant.SetPositions(plant_context, kinematics.inverse(desired.values(0.0)[0]))
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(end)
    wall = time.perf_counter() - start
    integ = simulator.get_integrator()
    return dict(wall_s=wall, real_time_factor=end / wall, sim_time_s=end,
                stats=dict(name=config.integration_scheme, accuracy=config.accuracy,
                           steps=integ.get_num_steps_taken(),
                           derivative_evaluations=integ.get_num_derivative_evaluations()))


def trajectory_errors(run: dict, reference: dict) -> dict:
    """Max |q − q_ref| [rad] on common sample times, and max ‖W − W_ref‖/‖W_ref‖ over the
    weight samples, of a run against a reference run (dicts of ``_sim_run``/``_grid_run``)."""
    t, q = np.asarray(run["t"]), np.asarray(run["q"])
    t_ref, q_ref = np.asarray(reference["t"]), np.asarray(reference["q"])
    n = min(len(t), len(t_ref))
    if n == 0:
        return dict(q_max_error=None, weights_max_rel_error=None, compared_until=0.0)
    if not np.allclose(t[:n], t_ref[:n], atol=1e-9):
        raise ValueError("runs are not sampled on the same times")
    out = dict(q_max_error=float(np.max(np.abs(q[:n] - q_ref[:n]))),
               compared_until=float(t[n - 1]))
    w, w_ref = np.asarray(run["weights"]), np.asarray(reference["weights"])
    m = min(len(w), len(w_ref))
    out["weights_max_rel_error"] = float(np.max(
        np.linalg.norm(w[:m] - w_ref[:m], axis=1) / np.linalg.norm(w_ref[:m], axis=1)))
    return out


def q_difference(run: dict, other: dict) -> dict:
    """Max |q − q_other| [rad] over the common sample times of two runs (dicts with ``t``
    and ``q``), and when it occurs."""
    t, q = np.asarray(run["t"]), np.asarray(run["q"])
    t_o, q_o = np.asarray(other["t"]), np.asarray(other["q"])
    n = min(len(t), len(t_o))
    if n == 0:
        return dict(q_max_difference=None, at_t=None, compared_until=0.0)
    if not np.allclose(t[:n], t_o[:n], atol=1e-9):
        raise ValueError("runs are not sampled on the same times")
    err = np.max(np.abs(q[:n] - q_o[:n]), axis=1)
    k = int(np.argmax(err))
    return dict(q_max_difference=float(err[k]), at_t=float(t[k]),
                compared_until=float(t[n - 1]))


def closed_loop(scenario=None, overrides=(), duration=None, reference_accuracy=1e-7,
                reference_integrator=None, timeout=None, flat_methods=(),
                flat_tolerance=1e-4, flat_tight_tolerance=1e-9, flat_cap=None) -> dict:
    """B1: the closed loop, its floor and their ratio, with the fidelity checks; and B6
    (``flat_methods`` non-empty): the flat ODE peer in the same run (``flat_peer``)."""
    run = run_isolated(_sim_run, timeout, scenario=scenario, overrides=list(overrides),
                       integrator=None, accuracy=None, duration=duration)
    floor = run_isolated(floor_run, timeout, scenario=scenario, overrides=list(overrides),
                         duration=duration)
    out = dict(closed_loop=run, floor=floor)
    if run.get("status") == "ok" and floor.get("status") == "ok":
        out["wall_ratio_to_floor"] = run["wall_s"] / floor["wall_s"]
    ref = None
    if reference_accuracy:
        ref = run_isolated(_sim_run, timeout, scenario=scenario, overrides=list(overrides),
                           integrator=reference_integrator, accuracy=reference_accuracy,
                           duration=duration)
        if run.get("status") == "ok" and ref.get("status") == "ok":
            out["errors_vs_reference"] = trajectory_errors(run, ref)
    if flat_methods:
        out["B6"] = flat_peer(run, ref, scenario=scenario, overrides=overrides,
                              duration=duration, methods=flat_methods,
                              tolerance=flat_tolerance, tight_tolerance=flat_tight_tolerance,
                              cap=flat_cap, timeout=timeout)
    if ref is not None:
        out["reference"] = {k: v for k, v in ref.items()
                            if k not in ("t", "q", "t_adaptive", "weights")}
    for r in (run,):
        for k in ("t", "q", "t_adaptive", "weights"):
            r.pop(k, None)
    return out


# --- B7 --------------------------------------------------------------------------------------

#: B7's sampled controller (issue 23): 200 Hz, on the force sensor's own sample instants.
SAMPLED_200HZ = ("controller.update=sampled", "controller.sample_period=0.005")


def sampled_vs_continuous(scenario=None, overrides=(), duration=None, repeats: int = 2,
                          timeout=None) -> dict:
    """B7: the default (continuous) closed loop and the same scenario with the controller
    sampled at 200 Hz (``SAMPLED_200HZ``), each ``repeats`` times, alternating (C S C S:
    the machine's drift falls on both), every run a fresh child. The ratio is the median
    continuous wall over the median sampled wall; also the steps, the evaluations and the
    largest |q_sampled − q_continuous| of the first pair."""
    runs = {"continuous": [], "sampled_200hz": []}
    for _ in range(repeats):
        for name, extra in (("continuous", ()), ("sampled_200hz", SAMPLED_200HZ)):
            runs[name].append(run_isolated(_sim_run, timeout, scenario=scenario,
                                           overrides=[*overrides, *extra], integrator=None,
                                           accuracy=None, duration=duration))
    out = dict(repeats=repeats)
    ok = all(r.get("status", "ok") == "ok" and "wall_s" in r for v in runs.values() for r in v)
    if ok:
        out["q_difference"] = q_difference(runs["sampled_200hz"][0], runs["continuous"][0])
    for name, rs in runs.items():
        out[name] = [{k: v for k, v in r.items() if k not in ("t", "q", "t_adaptive",
                                                              "weights", "settling")}
                     for r in rs]
    if ok:
        median = {name: float(np.median([r["wall_s"] for r in rs])) for name, rs in runs.items()}
        out["median_wall_s"] = median
        out["speedup"] = median["continuous"] / median["sampled_200hz"]
    return out


# --- B6 --------------------------------------------------------------------------------------

#: B6's variants of the flat ODE (``drake_exo.flat_closed_loop``): (scipy method, event
#: handling mode, sparse Jacobian for BDF). "pieces" restarts solve_ivp at every event
#: instant; "through" integrates once through the (precomputed) discontinuous inputs.
FLAT_METHODS = (("RK45", "pieces", False), ("LSODA", "pieces", False),
                ("BDF", "pieces", False), ("RK45", "through", False),
                ("LSODA", "through", False), ("BDF", "through", True))


def flat_run(progress=None, scenario=None, overrides=(), method="RK45", rtol=1e-4,
             atol=1e-4, duration=None, wall_cap=None, mode="pieces",
             sparse_jacobian=False) -> dict:
    """One run of the flat ODE (``FlatClosedLoop.simulate``; child process body)."""
    from bench.flat_closed_loop import FlatClosedLoop

    sc = _load(scenario, overrides)
    start = time.perf_counter()
    flat = FlatClosedLoop(sc)
    build = time.perf_counter() - start
    cpu = time.process_time()
    result = flat.simulate(method, rtol=rtol, atol=atol, duration=duration,
                           progress=progress, wall_cap=wall_cap, mode=mode,
                           sparse_jacobian=sparse_jacobian)
    cpu = time.process_time() - cpu
    st = result.stats
    evals = st["rhs_evaluations"]
    return dict(stats=st, wall_s=st["wall_s"], cpu_s=cpu, build_s=build,
                real_time_factor=st["real_time_factor"],
                complete=bool(st["reached_t"] >= st["sim_time_s"] - 1e-9),
                us_per_evaluation=1e6 * st["wall_s"] / evals if evals else None,
                latch_times=result.latch_times, max_z1_norm=result.max_z1_norm,
                t=result.t.tolist(), q=result.q.tolist())


def _same_latches(flat: dict, diagram: dict) -> bool:
    """Whether the flat run latched its windows at the diagram run's times."""
    a, b = flat["latch_times"], diagram.get("latch_times_list", [])
    return len(a) == len(b) and bool(np.allclose(a, b, atol=1e-9))


def flat_peer(diagram_run: dict, reference_run: dict | None, scenario=None, overrides=(),
              duration=None, methods=FLAT_METHODS, tolerance=1e-4, tight_tolerance=1e-9,
              cap=None, timeout=None) -> dict:
    """B6: the flat ODE per variant of ``methods`` (``FLAT_METHODS``) at rtol = atol =
    ``tolerance`` (the diagram's accuracy), wall time and max |q_diagram − q_flat|; and the
    wiring cross-check: a flat
    RK45 run at ``tight_tolerance`` against the diagram's tight reference run (B1's, accuracy
    1e-7), where integration error no longer hides a wiring difference. ``cap`` [s] stops a
    variant's run early (reported with the time it reached: BDF in "pieces" restarts at
    every 5 ms piece with a fresh finite-difference Jacobian of 1,551 evaluations). Ratio of
    the diagram's wall time to the best complete variant's."""
    have_diagram = diagram_run.get("status") == "ok"
    tight = cross = None
    if tight_tolerance:
        tight = run_isolated(flat_run, timeout, scenario=scenario, overrides=list(overrides),
                             method="RK45", rtol=tight_tolerance, atol=tight_tolerance,
                             duration=duration)
        cross = dict(method="RK45", tolerance=tight_tolerance, status=tight.get("status"))
        if tight.get("status") == "ok":
            cross.update(wall_s=tight["wall_s"], steps=tight["stats"]["steps"],
                         latch_times=tight["latch_times"])
            if reference_run is not None and reference_run.get("status") == "ok":
                cross["reference_accuracy"] = reference_run["stats"]["accuracy"]
                cross["vs_diagram_reference"] = q_difference(reference_run, tight)
                cross["same_latches"] = _same_latches(tight, reference_run)
            if have_diagram:
                cross["vs_diagram"] = q_difference(diagram_run, tight)
        else:
            cross["error"] = tight.get("error")
    rows = []
    for method, mode, sparse in methods:
        # "pieces" stops itself at the cap (and reports how far it got); "through" is one
        # solve_ivp call, stopped by the child's timeout (with the time it reached).
        r = run_isolated(flat_run, cap if mode == "through" else timeout, scenario=scenario,
                         overrides=list(overrides), method=method, rtol=tolerance,
                         atol=tolerance, duration=duration,
                         wall_cap=cap if mode == "pieces" else None, mode=mode,
                         sparse_jacobian=sparse)
        row = dict(method=method, mode=mode, sparse_jacobian=sparse, tolerance=tolerance,
                   status=r.get("status"))
        if r.get("status") == "ok":
            row.update({k: r[k] for k in ("wall_s", "cpu_s", "build_s", "real_time_factor",
                                          "complete",
                                          "us_per_evaluation", "max_z1_norm", "peak_rss_mb")})
            row.update({k: r["stats"][k] for k in ("reached_t", "pieces", "steps", "nfev",
                                                   "njev", "nlu", "rhs_evaluations")})
            row["latch_times"] = r["latch_times"]
            if have_diagram:
                row["vs_diagram"] = q_difference(diagram_run, r)
                row["same_latches"] = _same_latches(r, diagram_run)
            if tight is not None and tight.get("status") == "ok":
                # Its own integration error: against the flat ODE at the tight tolerance.
                row["vs_flat_tight"] = q_difference(tight, r)
        else:
            row.update(error=r.get("error"), reached_t=r.get("reached_t"),
                       cap_s=cap if mode == "through" else timeout)
        rows.append(row)
    out = dict(rows=rows, tolerance=tolerance)
    complete = [row for row in rows if row.get("complete")]
    if have_diagram and complete:
        best = min(complete, key=lambda row: row["wall_s"])
        out.update(best_method=f"{best['method']} ({best['mode']})", best_wall_s=best["wall_s"],
                   diagram_wall_s=diagram_run["wall_s"],
                   diagram_to_best_flat_wall_ratio=diagram_run["wall_s"] / best["wall_s"],
                   diagram_to_best_flat_cpu_ratio=diagram_run["cpu_s"] / best["cpu_s"])
    if cross is not None:
        out["cross_check"] = cross
    return out


# --- B2 --------------------------------------------------------------------------------------

def _grid_run(progress, scenario, overrides, integrator, accuracy, duration,
              sample_period=0.01, weights_period=0.05) -> dict:
    """Closed loop advanced on a sample grid, recording q and the weights (child body).

    Like ``simulate`` but without loggers, so a run stopped by its cap still reports the
    simulated time it reached (``progress``).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from drake_exo.diagram import build_diagram
    from drake_exo.simulation import simulator_config

    sc = _load(scenario, overrides, integrator, accuracy)
    config = simulator_config(sc)
    exo = build_diagram(sc)
    simulator = Simulator(exo.diagram)
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    plant_context = exo.plant.GetMyMutableContextFromRoot(context)
    exo.plant.SetPositions(plant_context, exo.q0 + np.asarray(sc.initial_joint_error))
    ctrl_context = exo.controller.GetMyContextFromRoot(context)
    n_w = exo.controller.layout.num_weights
    end = sc.duration if duration is None else duration
    times = np.arange(0.0, end + 1e-9, sample_period)
    every = round(weights_period / sample_period)
    t_out, q_out, tw_out, w_out = [], [], [], []
    start = time.perf_counter()
    simulator.Initialize()
    for k, t in enumerate(times):
        simulator.AdvanceTo(float(t))
        t_out.append(float(t))
        q_out.append(exo.plant.GetPositions(plant_context).tolist())
        if k % every == 0:
            tw_out.append(float(t))
            w_out.append(ctrl_context.get_continuous_state_vector().CopyToVector()[:n_w]
                         .tolist())
        progress.value = float(t)
    wall = time.perf_counter() - start
    integ = simulator.get_integrator()
    return dict(wall_s=wall, sim_time_s=end, real_time_factor=end / wall,
                steps=integ.get_num_steps_taken(),
                derivative_evaluations=integ.get_num_derivative_evaluations(),
                t=t_out, q=q_out, t_adaptive=tw_out, weights=w_out)


def work_precision(scenario=None, overrides=(), duration=4.0,
                   integrators=("runge_kutta3", "runge_kutta5", "bogacki_shampine3",
                                "implicit_euler", "radau3"),
                   accuracies=(1e-2, 1e-3, 1e-4, 1e-5),
                   reference=("runge_kutta5", 1e-9), timeout=300.0,
                   implicit_timeout=120.0) -> dict:
    """B2: per integrator and accuracy, wall time and error against a tight reference run.

    Each run is capped at ``timeout`` s of wall time (``implicit_timeout`` for the implicit
    schemes, whose finite-difference Jacobians cost one full evaluation per state); a capped
    run reports the simulated time it reached, and no error.
    """
    ref = run_isolated(_grid_run, None, scenario=scenario, overrides=list(overrides),
                       integrator=reference[0], accuracy=reference[1], duration=duration)
    if ref.get("status") != "ok":
        raise RuntimeError(f"B2 reference run failed: {ref}")
    rows = []
    for name in integrators:
        cap = implicit_timeout if name in ("implicit_euler", "radau3") else timeout
        for acc in accuracies:
            r = run_isolated(_grid_run, cap, scenario=scenario, overrides=list(overrides),
                             integrator=name, accuracy=acc, duration=duration)
            row = dict(integrator=name, accuracy=acc, status=r.get("status"),
                       cap_s=cap)
            if r.get("status") == "ok":
                row.update({k: r[k] for k in ("wall_s", "real_time_factor", "steps",
                                              "derivative_evaluations", "peak_rss_mb")})
                row.update(trajectory_errors(r, ref))
            else:
                row.update(reached_t=r.get("reached_t"), error=r.get("error"))
            rows.append(row)
    return dict(duration=duration, reference=dict(integrator=reference[0],
                                                  accuracy=reference[1],
                                                  wall_s=ref["wall_s"], steps=ref["steps"]),
                rows=rows)


# --- B3 --------------------------------------------------------------------------------------

def _median_us(fn, repeats: int) -> float:
    samples = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        fn()
        samples[k] = time.perf_counter() - start
    return 1e6 * float(np.median(samples))


#: Budget and aim for one window's network integration, both axes [ms] (issue 12).
WINDOW_BUDGET_MS = {"budget": 100.0, "aim": 20.0}


def reshaping_solves(repeats: int = 2000, f_h=(10.0, -6.0), t_i: float = 3.0,
                     window_integrators=("closed_form", "radau3", "radau1", "implicit_euler"),
                     window_repeats: int = 3) -> dict:
    """B3: one reshaping solve (a window of the default scenario's first trajectory, no bound
    active) by each solver, median over ``repeats`` [µs], and each one's error [m]; and the
    per-window network integration (``window_cost``) at the default settling time, both
    axes, by its closed form (what the reshaper uses where no bound binds) and by each
    integrator (its path where one binds), beside the exact solve and the paper's 0.018 s."""
    from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
    from drake_exo.laws import reshaping_qp as rq
    from drake_exo.laws.desired_trajectory import DesiredTrajectory, DesiredTrajectoryConfig

    cfg = ReshapingConfig()
    n = cfg.num_waypoints
    desired = DesiredTrajectory(DesiredTrajectoryConfig())
    x_d = desired.sample(t_i + cfg.delta * np.arange(n)).T  # (2, N)
    qp = rq.ScaledReshapingQp(n, cfg.alpha)
    lam = qp.lambda_for(cfg.settling_time)
    lo = np.asarray(cfg.lower_bound)
    hi = np.asarray(cfg.upper_bound)
    mus = [qp.mu(f) for f in f_h]
    exact = [x_d[a] + qp.kkt_solve(mus[a])[:n] for a in range(2)]

    def kkt_axis():
        return qp.kkt_solve(mus[0])

    def kkt_window():
        # What a latch does per window: μ, the bounds and the KKT solve for both axes.
        for a in range(2):
            mu = qp.mu(f_h[a])
            qp.bounds(x_d[a], lo[a], hi[a])
            qp.kkt_solve(mu)

    rows = [dict(solver="exact KKT (one axis)", us=_median_us(kkt_axis, repeats),
                 error_m=float(np.max(np.abs(x_d[0] + kkt_axis()[:n] - exact[0])))),
            dict(solver="exact KKT (window: μ, bounds, both axes)",
                 us=_median_us(kkt_window, repeats), error_m=0.0)]
    for name in ("osqp", "clarabel"):
        solver = rq.QpSolver(n, cfg.alpha, name)

        def solve(solver=solver):
            solver.update(x_d[0], f_h[0], lo[0], hi[0])
            return solver.solve()

        rows.append(dict(solver=f"{name} (one axis, MathematicalProgram)",
                         us=_median_us(solve, max(repeats // 10, 20)),
                         error_m=float(np.max(np.abs(solve() - exact[0])))))
    lower, upper = qp.bounds(x_d[0], lo[0], hi[0])
    phi_opt = exact[0] - x_d[0]
    for tol in (SETTLING["gap_within"], SETTLING["steady_gap"]):
        steps, network_t, v = rq.pdnn_rk3_solve(qp, mus[0], lower, upper, lam, phi_opt, tol)

        def pdnn(tol=tol):
            rq.pdnn_rk3_solve(qp, mus[0], lower, upper, lam, phi_opt, tol)

        rows.append(dict(solver=f"PDNN to {tol:g} (fixed-step RK3, one axis)",
                         us=_median_us(pdnn, 5), network_time_s=network_t, steps=steps,
                         error_m=float(np.max(np.abs(v[:n] - phi_opt)))))
    mu_w = np.array(mus)
    bounds = [qp.bounds(x_d[a], lo[a], hi[a]) for a in range(2)]
    lower_w, upper_w = (np.array([b[k] for b in bounds]) for k in (0, 1))
    phi_w = np.array([exact[a] - x_d[a] for a in range(2)])
    window = [window_cost(qp, lam, name, cfg.pdnn_accuracy, cfg.window, mu_w, lower_w,
                          upper_w, phi_w, cfg.settling_time, window_repeats)
              for name in window_integrators]
    return dict(rows=rows, window_rows=window, paper_s=PAPER_SECONDS, lam=lam,
                settling_time=cfg.settling_time, window_s=cfg.window,
                window_budget_ms=WINDOW_BUDGET_MS)


def window_cost(qp, lam: float, integrator: str, accuracy: float, duration: float,
                mu: np.ndarray, lower: np.ndarray, upper: np.ndarray, phi_opt: np.ndarray,
                settling_time: float, repeats: int = 3) -> dict:
    """B3: the per-window PDNN integration (``WindowIntegrator.integrate``, both axes, a
    window of ``duration`` [s]) by its closed form (``integrator`` "closed_form") or
    numerically with one integrator: median wall [ms] over ``repeats`` (a
    fresh integrator, as the reshaper builds one, plus ``repeats`` calls), steps and field
    evaluations; and its accuracy against the exact optimum ``phi_opt`` (2, N): the relative
    gap at ``settling_time`` and at the window's end, and when the gap last exceeds 2 %
    (on a 0.1 ms grid of the spline)."""
    from drake_exo.blocks.pdnn_network import WindowIntegrator

    closed = integrator == "closed_form"
    wi = WindowIntegrator(qp, lam, "radau3" if closed else integrator, accuracy,
                          closed_form=closed)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        trajectory = wi.integrate(duration, mu, lower, upper)
        samples.append(time.perf_counter() - start)
    n = phi_opt.shape[1]
    scale = 1.0 / float(np.linalg.norm(phi_opt))

    def gap(t):
        return float(np.linalg.norm(trajectory.evaluate(t)[0][:, :n] - phi_opt)) * scale

    grid = np.arange(0.0, duration + 1e-12, 1e-4)
    gaps = np.array([gap(t) for t in grid])
    above = np.flatnonzero(gaps > SETTLING["gap_within"])
    return dict(integrator=integrator, accuracy=accuracy, ms=1e3 * float(np.median(samples)),
                ms_all=[1e3 * x for x in samples], steps=wi.last_steps, path=wi.last_path,
                evaluations=wi.last_evaluations, gap_at_settling_time=gap(settling_time),
                final_gap=gap(duration),
                settled_2pct_at_s=float(grid[above[-1] + 1]) if len(above) else 0.0)


# --- B4 --------------------------------------------------------------------------------------

def scaling(duration: float = 5.0, waypoints=(7, 11, 21, 41), rbf_centres_q=(1, 2, 4),
            window: float = 1.0, timeout: float = 300.0) -> dict:
    """B4: wall time of the default scenario (first ``duration`` s, which hold the first
    push; advanced on the 0.01 s sample grid of ``_grid_run``, so a capped run reports the
    simulated time it reached) against N (δ = window / (N − 1), so Δt stays ``window``) and
    against the RBF lattice (``controller.rbf_centres_q`` points along each joint-angle
    input: 1, 2, 4 give a quarter, Table II's and four times the nodes). Also the PDNN's RK3
    stability step, which sets the explicit steps per second while a window is live."""
    from drake_exo.blocks.trajectory_reshaper import ReshapingConfig
    from drake_exo.laws import reshaping_qp as rq

    base = ReshapingConfig()
    rows_n = []
    for n in waypoints:
        delta = window / (n - 1)
        qp = rq.ScaledReshapingQp(n, base.alpha)
        lam = qp.lambda_for(base.settling_time)
        overrides = [f"reshaping.num_waypoints={n}", f"reshaping.delta={delta!r}"]
        r = run_isolated(_grid_run, timeout, scenario=None, overrides=overrides,
                         integrator=None, accuracy=None, duration=duration)
        row = dict(N=n, delta=delta, lam=lam,
                   pdnn_rk3_steps_per_s=1.0 / rq.rk3_stable_step(qp.H, lam),
                   status=r.get("status"))
        row.update(_scaling_fields(r))
        rows_n.append(row)
    rows_rbf = []
    for p in rbf_centres_q:
        r = run_isolated(_grid_run, timeout, scenario=None,
                         overrides=[f"controller.rbf_centres_q={p}"], integrator=None,
                         accuracy=None, duration=duration)
        row = dict(rbf_centres_q=p, nodes_DGd=p * p * 16, nodes_C=p * p * 64,
                   status=r.get("status"))
        row.update(_scaling_fields(r))
        rows_rbf.append(row)
    return dict(duration=duration, waypoints=rows_n, rbf=rows_rbf)


def _scaling_fields(r: dict) -> dict:
    if r.get("status") != "ok":
        return dict(reached_t=r.get("reached_t"), error=r.get("error"))
    return {k: r[k] for k in ("wall_s", "real_time_factor", "steps", "derivative_evaluations",
                              "peak_rss_mb")}


# --- B5 --------------------------------------------------------------------------------------

def _integrator_stand_ins(builder, sc) -> list[tuple[str, int]]:
    """Adds, per leaf system of ``sc``'s diagram with continuous state, a C++ ``Integrator``
    of the same size fed by a constant (the integrator's own cost, no Python); returns the
    (name, size) pairs."""
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    from drake_exo.diagram import build_diagram

    sizes = [(s.get_name(), s.num_continuous_states())
             for s in _leaf_systems(build_diagram(sc).diagram)
             if s.num_continuous_states() > 0]
    for name, n in sizes:
        source = builder.AddNamedSystem(f"{name}_input", ConstantVectorSource(np.ones(n)))
        integrator = builder.AddNamedSystem(name, Integrator(n))
        builder.Connect(source.get_output_port(), integrator.get_input_port())
    return sizes


def _leaf_systems(diagram):
    """The leaf systems of ``diagram``, nested diagrams flattened, in insertion order."""
    from pydrake.systems.framework import Diagram

    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from _leaf_systems(system)
        else:
            yield system


def _advance(simulator, end: float, progress) -> None:
    """AdvanceTo ``end`` in 100 equal chunks, as ``simulate`` does, reporting progress."""
    for t in np.linspace(0.0, end, 101)[1:]:
        simulator.AdvanceTo(float(t))
        if progress is not None:
            progress.value = float(t)


def reshaper_run(progress=None, scenario=None, overrides=(), duration=None) -> dict:
    """B5 (a): the TrajectoryReshaper alone, fed the scenario's measured human force.

    The human force and its sensor are built by ``AddHumanForce`` as ``diagram._build_human``
    does, and the sensor's ``F_measured`` drives the reshaper's ``F_h``; the run uses the
    scenario's SimulatorConfig (``simulation.simulator_config``) to ``duration`` (default:
    the scenario's) and builds the reshaper with the scenario's duration, as ``build_diagram``
    does. Its steps are what the stiff PDNN alone forces on any explicit integrator: a floor
    on the closed loop's steps. Not applicable (``applicable`` False) when the force needs the
    arm's state (the virtual human), since the reshaper's input would then depend on the arm.

    The timed run has no monitor; a second, identical run with a per-step monitor counts the
    *live* steps (a window latched and not yet settled, so v̇ ≠ 0). Returns ``steps``,
    ``derivative_evaluations``, ``wall_s`` [s] (the timed run), ``live_steps``,
    ``live_time_s`` [s], ``median_live_step_s`` [s], ``windows`` (t_i, t_f, settled_at [s]),
    the closed-form RK3 stability step of the PDNN ``rk3_stable_step_s`` [s] and
    ``live_time_s / rk3_stable_step_s`` (``stable_limit_steps``).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder, EventStatus

    from drake_exo.blocks.exoskeleton import AddExoskeletonPlant
    from drake_exo.blocks.human_force import AddHumanForce
    from drake_exo.blocks.trajectory_reshaper import TrajectoryReshaper
    from drake_exo.laws.desired_trajectory import DesiredTrajectory
    from drake_exo.laws.kinematics import ArmKinematics
    from drake_exo.laws.reshaping_qp import rk3_stable_step
    from drake_exo.simulation import simulator_config

    sc = _load(scenario, overrides)
    config = simulator_config(sc)
    end = sc.duration if duration is None else duration
    desired = DesiredTrajectory(sc.desired_trajectory)
    # The arm's link lengths for ArmKinematics, as build_diagram takes them.
    geometry = AddExoskeletonPlant(DiagramBuilder(), sc.subject).geometry
    kinematics = ArmKinematics(*geometry.lengths)

    def build():
        builder = DiagramBuilder()
        force = AddHumanForce(builder, sc.human_force, desired, kinematics, sc.seed,
                              sc.source)
        reshaper = builder.AddNamedSystem(
            "trajectory_reshaper",
            TrajectoryReshaper(sc.reshaping, desired, sc.duration))
        builder.Connect(force.F_measured, reshaper.GetInputPort("F_h"))
        return builder.Build(), reshaper, force.state_input is not None

    diagram, reshaper, needs_state = build()
    out = dict(duration=end, integrator=config.integration_scheme, accuracy=config.accuracy,
               max_step_size=config.max_step_size, human_force=sc.human_force.kind)
    if needs_state:
        return dict(out, applicable=False,
                    reason=f"human_force.kind {sc.human_force.kind!r} depends on the arm state")
    h_stable = rk3_stable_step(reshaper.qp.H, reshaper.lam)

    simulator = Simulator(diagram)
    ApplySimulatorConfig(config, simulator)
    start = time.perf_counter()
    simulator.Initialize()
    _advance(simulator, end, progress)
    wall = time.perf_counter() - start
    integ = simulator.get_integrator()
    steps = integ.get_num_steps_taken()
    evals = integ.get_num_derivative_evaluations()

    # The same run again, with a monitor that classifies every accepted step.
    diagram, reshaper, _ = build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config, simulator)
    live = dict(prev=None, steps=0, time=0.0)
    live_steps_s: list[float] = []
    windows: list[dict] = []

    def monitor(root_context):
        t = root_context.get_time()
        window = reshaper.latched_window(reshaper.GetMyContextFromRoot(root_context))
        # Events at t run at the start of the next step: this is the step's own window.
        if window.active and (not windows or windows[-1]["t_i"] != window.t_i):
            windows.append(dict(t_i=window.t_i, t_f=window.t_f, settled_at=None))
        if window.active and window.settled and windows[-1]["settled_at"] is None:
            windows[-1]["settled_at"] = float(window.settled_at)
        if live["prev"] is not None and window.active and not window.settled:
            live["steps"] += 1
            live["time"] += t - live["prev"]
            live_steps_s.append(t - live["prev"])
        live["prev"] = t
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    _advance(simulator, end, None)
    monitored_steps = simulator.get_integrator().get_num_steps_taken()
    return dict(
        out, applicable=True, continuous_states=diagram.num_continuous_states(),
        steps=steps, derivative_evaluations=evals, wall_s=wall,
        real_time_factor=end / wall, monitored_steps=monitored_steps,
        live_steps=live["steps"], live_time_s=live["time"],
        live_steps_per_s=live["steps"] / live["time"] if live["time"] > 0 else None,
        median_live_step_s=float(np.median(live_steps_s)) if live_steps_s else None,
        windows=windows, lam=reshaper.lam, rk3_stable_step_s=float(h_stable),
        stable_limit_steps=float(live["time"] / h_stable))


def integrator_overhead_run(progress=None, scenario=None, overrides=(), max_step_size=2e-4,
                            steps=5000, repeats=3) -> dict:
    """B5 (b): µs per RK3 step of Drake's own machinery at the closed loop's state sizes.

    One C++ ``Integrator`` primitive per leaf system of ``build_diagram(scenario)`` that has
    continuous state, of that size, each driven by a ``ConstantVectorSource`` (so every
    derivative evaluation is a cached copy and the embedded error estimate is exactly 0: the
    integrator takes ``max_step_size`` [s] steps). Same SimulatorConfig as the scenario but
    for ``max_step_size``. After a 100-step warm-up, ``repeats`` timed stretches of ``steps``
    steps each; ``us_per_step`` is their median [µs] (``us_per_step_all`` each one). No
    Python runs in a step: this is the C++ integrator and Diagram overhead alone, a floor on
    the cost of one closed-loop step whatever its per-evaluation cost.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_exo.simulation import simulator_config

    sc = _load(scenario, overrides)
    builder = DiagramBuilder()
    sizes = _integrator_stand_ins(builder, sc)
    diagram = builder.Build()
    config = simulator_config(sc)
    config.max_step_size = max_step_size
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config, simulator)
    integ = simulator.get_integrator()
    simulator.Initialize()
    t = 100 * max_step_size
    simulator.AdvanceTo(t)
    per_step, taken, evals = [], 0, 0
    for _ in range(repeats):
        n0, e0 = integ.get_num_steps_taken(), integ.get_num_derivative_evaluations()
        t += steps * max_step_size
        start = time.perf_counter()
        simulator.AdvanceTo(t)
        wall = time.perf_counter() - start
        n = integ.get_num_steps_taken() - n0
        per_step.append(1e6 * wall / n)
        taken += n
        evals += integ.get_num_derivative_evaluations() - e0
        if progress is not None:
            progress.value = t
    us = float(np.median(per_step))
    total = sum(n for _, n in sizes)
    return dict(sizes=sizes, continuous_states=total, integrator=config.integration_scheme,
                accuracy=config.accuracy, max_step_size=max_step_size, steps=taken,
                derivative_evaluations_per_step=evals / taken, us_per_step=us,
                us_per_step_all=per_step, us_per_state_step=us / total)


def event_floor_run(progress=None, scenario=None, overrides=(), duration=None,
                    real_events: bool = False) -> dict:
    """B5 (a): the steps the closed loop's discrete events and maximum step force on any
    integrator, and their C++ cost at its state sizes.

    The closed loop's continuous states as C++ ``Integrator`` primitives (one per leaf
    system with continuous state, of its size, driven by a ``ConstantVectorSource``: every
    error estimate is 0) beside C++ ``ZeroOrderHold`` s at the force sensor's sample period
    and the reshaper's check period (the diagram's periodic updates, without their Python),
    with the scenario's SimulatorConfig (so ``max_step_size`` too), advanced in the 100 chunks
    ``simulate`` uses. ``steps`` is then the floor no error control can go below, and
    ``wall_s`` [s] their cost with no Python at all. With ``real_events`` the holds are
    replaced by the scenario's own human force, force sensor and trajectory reshaper (as
    ``reshaper_run`` builds them): the same steps, now with the events' Python and every
    window's network integration (``windows``), still without a derivative evaluation in
    Python. Needs a force that does not depend on the arm (not the virtual human).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

    from drake_exo.simulation import simulator_config

    sc = _load(scenario, overrides)
    end = sc.duration if duration is None else duration
    builder = DiagramBuilder()
    sizes = _integrator_stand_ins(builder, sc)
    periods = {}
    if sc.human_force.sensor.enabled and sc.human_force.sensor.sampled:
        periods["force_sensor"] = 1.0 / sc.human_force.sensor.sample_rate
    if sc.reshaping.enabled:
        periods["reshaper_check"] = sc.reshaping.check_period
    reshaper = None
    if real_events:
        from drake_exo.blocks.exoskeleton import AddExoskeletonPlant
        from drake_exo.blocks.human_force import AddHumanForce
        from drake_exo.blocks.trajectory_reshaper import TrajectoryReshaper
        from drake_exo.laws.desired_trajectory import DesiredTrajectory
        from drake_exo.laws.kinematics import ArmKinematics

        desired = DesiredTrajectory(sc.desired_trajectory)
        geometry = AddExoskeletonPlant(DiagramBuilder(), sc.subject).geometry
        force = AddHumanForce(builder, sc.human_force, desired,
                              ArmKinematics(*geometry.lengths), sc.seed, sc.source)
        if force.state_input is not None:
            raise ValueError(f"human_force.kind {sc.human_force.kind!r} depends on the arm")
        reshaper = builder.AddNamedSystem(
            "trajectory_reshaper",
            TrajectoryReshaper(sc.reshaping, desired, sc.duration))
        builder.Connect(force.F_measured, reshaper.GetInputPort("F_h"))
    else:
        for name, period in periods.items():
            source = builder.AddNamedSystem(f"{name}_input", ConstantVectorSource(np.ones(2)))
            hold = builder.AddNamedSystem(name, ZeroOrderHold(period, 2))
            builder.Connect(source.get_output_port(), hold.get_input_port())
    diagram = builder.Build()
    config = simulator_config(sc)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config, simulator)
    windows = [0, -math.inf]
    if reshaper is not None:
        def count(root_context):
            t_i = reshaper.latched_window(reshaper.GetMyContextFromRoot(root_context)).t_i
            if t_i != windows[1]:
                windows[:] = [windows[0] + 1, t_i]
        # A latch is seen at the step after it; one Python call per step is part of the cost.
        simulator.set_monitor(count)
    start, cpu = time.perf_counter(), time.process_time()
    simulator.Initialize()
    _advance(simulator, end, progress)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    integ = simulator.get_integrator()
    steps = integ.get_num_steps_taken()
    total = sum(n for _, n in sizes)
    return dict(duration=end, sizes=sizes, continuous_states=total, event_periods=periods,
                real_events=real_events, windows=windows[0] if reshaper is not None else None,
                cpu_s=cpu,
                integrator=config.integration_scheme, accuracy=config.accuracy,
                max_step_size=config.max_step_size, steps=steps,
                derivative_evaluations=integ.get_num_derivative_evaluations(), wall_s=wall,
                us_per_step=1e6 * wall / steps, us_per_state_step=1e6 * wall / steps / total)


def evaluation_cost_run(progress=None, scenario=None, overrides=(), at_t: float = 3.3,
                        repeats: int = 300) -> dict:
    """B5 (c): µs per derivative evaluation of the whole diagram, Python included.

    The default scenario simulated to ``at_t`` [s] (inside the first push's window, so the
    reshaper evaluates its Bezier and network trajectory), then ``repeats`` calls of
    ``CalcTimeDerivatives`` on the root context, each after setting its time and touching its
    continuous state so that every cache is recomputed, as at an integrator stage; median
    [µs]. Also the median cost of evaluating only the controller's ``tau`` (everything
    upstream of it and its own cache: nearly the whole diagram) and the reshaper's
    ``desired`` output after the same invalidation.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from drake_exo.diagram import build_diagram
    from drake_exo.laws.blf import barrier_message
    from drake_exo.simulation import LOGGED_PORTS, simulator_config

    sc = _load(scenario, overrides)
    periods = dict.fromkeys(LOGGED_PORTS, 0.01)
    periods["adaptive_state"] = 0.05
    exo = build_diagram(sc, periods)  # with simulate's loggers, to time one publish
    simulator = Simulator(exo.diagram)
    ApplySimulatorConfig(simulator_config(sc), simulator)
    context = simulator.get_mutable_context()
    plant_context = exo.plant.GetMyMutableContextFromRoot(context)
    exo.plant.SetPositions(plant_context, exo.q0 + np.asarray(sc.initial_joint_error))
    simulator.Initialize()
    simulator.AdvanceTo(at_t)
    if progress is not None:
        progress.value = at_t
    derivatives = exo.diagram.AllocateTimeDerivatives()
    x = context.get_continuous_state_vector()
    x0 = x.GetAtIndex(0)
    ctrl_context = exo.controller.GetMyContextFromRoot(context)
    reshaper_context = exo.reshaper.GetMyContextFromRoot(context)
    tau = exo.controller.GetOutputPort("tau")
    desired = exo.reshaper.GetOutputPort("desired")

    t = context.get_time()

    def touch():
        context.SetTime(t)
        context.get_mutable_continuous_state_vector().SetAtIndex(0, x0)

    def timed(fn):
        samples = np.empty(repeats)
        for k in range(repeats):
            touch()
            start = time.perf_counter()
            fn()
            samples[k] = time.perf_counter() - start
        return 1e6 * float(np.median(samples))

    full = timed(lambda: exo.diagram.CalcTimeDerivatives(context, derivatives))
    controller = timed(lambda: tau.Eval(ctrl_context))
    reshaper = timed(lambda: desired.Eval(reshaper_context))
    # simulate's monitor (z1 = q − Ω⁻¹(x_r) and the barrier check), once per step.
    plant, inverse = exo.plant, exo.kinematics.inverse
    plant_ctx = exo.plant.GetMyContextFromRoot(context)

    def monitor():
        z1 = plant.GetPositions(plant_ctx) - inverse(exo.impedance.position(context))
        barrier_message(t, z1, sc.controller.k_d)

    # One publish of the log sinks (what a 0.01 s log instant costs, the 0.05 s weights
    # logger included), after the same invalidation: every logged output is recomputed.
    publish = timed(lambda: exo.diagram.ForcedPublish(context))
    return dict(at_t=at_t, repeats=repeats, us_per_evaluation=full,
                us_controller_tau=controller, us_reshaper_desired=reshaper,
                us_monitor=timed(monitor), us_publish=publish,
                window_active=bool(exo.reshaper.latched_window(reshaper_context).active),
                continuous_states=exo.diagram.num_continuous_states())


def lower_bound(scenario=None, overrides=(), duration=None, max_step_size=2e-4,
                overhead_steps=5000, repeats=3, timeout=None, closed_loop_run=None,
                window_ms=None) -> dict:
    """B5: what sets the closed loop's wall time now that the network is integrated per
    window (it no longer pins the step).

    (a) ``event_floor_run``: the steps the 200 Hz sensor samples, the reshaper's checks and
    the maximum step force, and their C++ cost; ``wall_floor_s`` [s] = that run's wall, the
    floor no optimization of the Python can beat, and ``max_real_time_factor`` its cap.
    (b) ``integrator_overhead_run``: the C++ cost of one RK3 step per continuous state.
    (c) ``evaluation_cost_run``: µs per full derivative evaluation (Python included).
    With ``closed_loop_run`` (B1's run), the split of its steps into event-forced and
    error-control-forced, and a cost model steps × (b) + evaluations × (c) + windows ×
    ``window_ms`` (B3's per-window network cost) against its measured wall.
    """
    events = run_isolated(event_floor_run, timeout, scenario=scenario,
                          overrides=list(overrides), duration=duration)
    real = run_isolated(event_floor_run, timeout, scenario=scenario,
                        overrides=list(overrides), duration=duration, real_events=True)
    overhead = run_isolated(integrator_overhead_run, timeout, scenario=scenario,
                            overrides=list(overrides), max_step_size=max_step_size,
                            steps=overhead_steps, repeats=repeats)
    evaluation = run_isolated(evaluation_cost_run, timeout, scenario=scenario,
                              overrides=list(overrides))
    out = dict(events=events, real_events=real, overhead=overhead, evaluation=evaluation,
               duration=events.get("duration", duration))
    if events.get("status") == "ok":
        out.update(event_steps=events["steps"], wall_floor_s=events["wall_s"],
                   max_real_time_factor=events["duration"] / events["wall_s"])
    run = closed_loop_run or {}
    if (run.get("status") == "ok" and events.get("status") == "ok"
            and overhead.get("status") == "ok" and evaluation.get("status") == "ok"):
        steps = run["stats"]["steps"]
        evals = run["stats"]["derivative_evaluations"]
        windows = run.get("windows", 0)
        duration_run = run["stats"]["sim_time_s"]
        parts = dict(cpp_steps_s=steps * overhead["us_per_step"] * 1e-6,
                     evaluations_s=evals * evaluation["us_per_evaluation"] * 1e-6,
                     monitor_s=steps * evaluation["us_monitor"] * 1e-6,
                     publishes_s=(math.floor(duration_run / 0.01 + 1e-9) + 1)
                     * evaluation["us_publish"] * 1e-6,
                     windows_s=windows * (window_ms or 0.0) * 1e-3)
        if real.get("status") == "ok":
            # The events' own Python: the real-events run minus the C++-only run.
            parts["event_python_s"] = (real["cpu_s"] - events["cpu_s"]
                                       - (real.get("windows") or 0) * (window_ms or 0.0) * 1e-3)
        out["closed_loop"] = dict(
            steps=steps, evaluations=evals, windows=windows,
            event_forced_steps=events["steps"],
            error_control_steps=steps - events["steps"],
            evaluations_per_step=evals / steps, wall_s=run["wall_s"],
            cpu_s=run.get("cpu_s"), model_parts_s=parts, model_s=sum(parts.values()),
            wall_to_floor=run["wall_s"] / events["wall_s"])
    return out

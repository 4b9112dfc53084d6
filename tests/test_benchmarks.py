"""Smoke tests of the benchmark library on tiny horizons: correctness facts, never timings."""

import numpy as np
from bench import benchmarks as bm


def test_floor_run_in_a_child_process_reports_its_own_statistics():
    r = bm.run_isolated(bm.floor_run, None, duration=0.2)
    assert r["status"] == "ok", r
    assert r["sim_time_s"] == 0.2 and r["wall_s"] > 0
    assert r["stats"]["name"] == "runge_kutta3" and r["stats"]["accuracy"] == 1e-3
    assert r["stats"]["steps"] >= 20  # max_step_size 0.01 over 0.2 s
    assert r["stats"]["derivative_evaluations"] >= r["stats"]["steps"]
    assert r["peak_rss_mb"] > 0


def test_errors_in_the_child_are_reported_not_raised():
    r = bm.run_isolated(bm.floor_run, None, scenario="no_such_scenario")
    assert r["status"] == "error" and "no such scenario file" in r["error"]


def test_trajectory_errors_are_zero_against_itself_and_see_a_shift():
    t = np.arange(0.0, 1.0, 0.01)
    run = dict(t=t, q=np.c_[np.sin(t), np.cos(t)], weights=np.ones((5, 3)))
    same = bm.trajectory_errors(run, run)
    assert same["q_max_error"] == 0.0 and same["weights_max_rel_error"] == 0.0
    shifted = dict(run, q=run["q"] + 1e-3, weights=run["weights"] * 1.01)
    err = bm.trajectory_errors(shifted, run)
    assert np.isclose(err["q_max_error"], 1e-3) and np.isclose(err["weights_max_rel_error"],
                                                                0.01)


def test_settling_report_applies_the_two_thresholds():
    t = np.arange(0.0, 3.0, 0.01)
    gap = np.where(t < 1.0, 1.0, 0.0)
    gap[(t >= 1.0) & (t < 1.5)] = 0.015  # <= 2 % after 0.5 s ...
    gap[(t >= 1.5) & (t < 2.0)] = 5e-5   # ... and <= 1e-4 at the end of the full window
    ok = bm.settling_report(t, gap, [(0.5, 2.0, True)], within_s=0.5)
    assert ok[0]["ok"] and ok[0]["final_gap"] == 5e-5
    # Judged from the default settling time (0.02 s) on, the gap of 1 before t = 1 fails.
    assert bm.SETTLING["within_s"] == 0.02
    assert not bm.settling_report(t, gap, [(0.5, 2.0, True)])[0]["ok"]
    assert bm.settling_report(t, gap, [(0.98, 2.0, True)])[0]["ok"]
    gap[(t >= 1.5) & (t < 2.0)] = 3e-4
    assert not bm.settling_report(t, gap, [(0.5, 2.0, True)], within_s=0.5)[0]["ok"]
    # A window cut short by a re-latch needs only the 2 % criterion.
    assert bm.settling_report(t, gap, [(0.5, 2.0, False)], within_s=0.5)[0]["ok"]


def test_q_difference_finds_the_largest_joint_deviation():
    t = np.arange(0.0, 1.0, 0.01)
    run = dict(t=t, q=np.c_[np.sin(t), np.cos(t)])
    other = dict(t=t[:50], q=run["q"][:50].copy())
    other["q"][20, 1] += 3e-6
    d = bm.q_difference(run, other)
    assert np.isclose(d["q_max_difference"], 3e-6) and np.isclose(d["at_t"], 0.2)
    assert np.isclose(d["compared_until"], 0.49)


def test_reshaping_solves_agree_with_the_exact_optimum():
    b3 = bm.reshaping_solves(repeats=3, window_integrators=("closed_form", "radau3"),
                             window_repeats=1)
    rows = {r["solver"].split(" (")[0]: r for r in b3["rows"]}
    assert rows["osqp"]["error_m"] < 1e-8 and rows["clarabel"]["error_m"] < 1e-8
    pdnn = [r for r in b3["rows"] if r["solver"].startswith("PDNN")]
    assert len(pdnn) == 2 and pdnn[1]["network_time_s"] > pdnn[0]["network_time_s"]
    assert pdnn[0]["network_time_s"] <= b3["settling_time"] + 0.01  # settles as designed
    assert b3["paper_s"] == {"pdnn": 0.018, "traditional": 0.3}
    # The per-window network (both axes), by its closed form and numerically, settles to 2 %
    # at the settling time and converges to the exact optimum by the window's end.
    closed, numerical = b3["window_rows"]
    assert closed["path"] == "closed_form" and closed["steps"] == 0
    assert numerical["path"] == "projected" and numerical["integrator"] == "radau3"
    assert numerical["steps"] > 10 and numerical["evaluations"] >= numerical["steps"]
    for window in (closed, numerical):
        assert abs(window["settled_2pct_at_s"] - b3["settling_time"]) <= 0.002
        assert window["final_gap"] < 1e-6 and window["gap_at_settling_time"] < 0.03


def test_reshaper_alone_inline_runs_at_its_rk3_stability_limit():
    # The inline network (the per-window mode's cross-check) at the former 0.4 s settling
    # time, pushed from t = 0 so a window is live within 0.5 s (the scenario keeps its 20 s
    # duration, so the 1 s windows fit and are latched).
    push = "human_force.pulses=[{onset: 0.0, duration: 1.0, amplitude: [10.0, 0.0], " \
           "rise_time: 0.1}]"
    overrides = [push, "reshaping.pdnn_integration=inline", "reshaping.settling_time=0.4"]
    r = bm.run_isolated(bm.reshaper_run, None, overrides=overrides, duration=0.5)
    assert r["status"] == "ok", r
    assert r["applicable"] and r["windows"] and r["windows"][0]["t_i"] < 0.1
    assert r["live_time_s"] > 0.35 and r["monitored_steps"] == r["steps"]
    # Stiff: the error-controlled RK3 cannot step past the PDNN's linear stability limit, so
    # the live window costs at least ~live time / h_stable steps (~5,700 per second).
    assert r["live_steps"] >= 0.9 * r["live_time_s"] / r["rk3_stable_step_s"]
    assert r["live_steps"] > 20 * r["live_time_s"] / r["max_step_size"]


def test_event_floor_is_the_sensor_sampling_at_the_closed_loops_state_size():
    r = bm.run_isolated(bm.event_floor_run, None, duration=0.5)
    assert r["status"] == "ok", r
    assert r["continuous_states"] == 1551  # 1,542 controller, 4 plant, 4 impedance, 1 stops
    assert r["event_periods"] == {"force_sensor": 0.005, "reshaper_check": 0.01}
    # Zero error estimates: one step per 5 ms sample (checks and the 0.01 s maximum step
    # coincide with samples), a few more where the 100 chunks of _advance end off the grid.
    assert 100 <= r["steps"] <= 110

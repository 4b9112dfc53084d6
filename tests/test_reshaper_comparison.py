"""analysis/reshaper_comparison.py on a short run: its tables, plots and controllers' table,
and its metrics against the formulas of the deformations (independent of the reshapers)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.trajectories import BezierCurve

from drake_exo.laws.reshaping_qp import null_space_optimum

REPO = Path(__file__).resolve().parents[1]
N, ALPHA, T = 11, 1.5e-4, 1.0
PINNED = [0, 1, N - 2, N - 1]
#: One push, one window (run_past: it outlives the 0.8 s run), the cheap PD controller.
ARGS = ["--scenarios", "subject1", "--duration", "0.8", "--set",
        "human_force.pulses=[{onset: 0.1, duration: 0.4, amplitude: [12.0, 6.0], "
        "rise_time: 0.1}]", "--set", "reshaping.past_end_policy=run_past", "--set",
        "controller.kind=pd_gravity", "--controllers", "pd_gravity,example",
        "--controller-duration", "0.3", "--controller-scenarios", "subject1"]


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    spec = importlib.util.spec_from_file_location(
        "reshaper_comparison", REPO / "analysis" / "reshaper_comparison.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path_factory.mktemp("cmp") / "out"
    assert module.main(["--out", str(out), *ARGS]) == 0
    rows = {r["reshaper"]: r for r in json.loads((out / "reshapers.json").read_text())["rows"]}
    return module, out, rows


def _shapes() -> dict[str, np.ndarray]:
    """Per unit force: the QP's optimum without bounds (pinned 0) and the closed form
    α √N R⁻¹1/‖R⁻¹‖₂ with its pinned waypoints set to 0, as the README states them."""
    A = np.zeros((N + 3, N))
    for j in range(N):
        A[j:j + 4, j] = (1.0, -3.0, 3.0, -1.0)
    R_inv = np.linalg.inv(A.T @ A)
    closed = ALPHA * np.sqrt(N) * R_inv.sum(axis=1) / np.linalg.norm(R_inv, 2)
    closed[PINNED] = 0.0
    return {"exact_qp": null_space_optimum(np.zeros(N), 1.0, ALPHA), "closed_form": closed}


def test_writes_both_tables_and_a_plot_per_metric(comparison):
    module, out, rows = comparison
    assert list(rows) == ["pdnn", "exact_qp", "closed_form", "none"]
    text = (out / "reshapers.md").read_text()
    assert "## subject1" in text and "| closed_form |" in text
    assert {p.stem for p in (out / "figures").glob("*.png")} == set(module.METRICS)
    controllers = json.loads((out / "controllers" / "baselines.json").read_text())["rows"]
    assert [(r["controller"], r["reshaping"]) for r in controllers] == [
        ("pd_gravity", True), ("pd_gravity", False), ("example", True), ("example", False)]
    assert all(r["status"] == "ok" for r in controllers)
    assert "| example | on |" in (out / "controllers" / "baselines.md").read_text()


def test_metrics_follow_from_the_formulas(comparison):
    _, _, rows = comparison
    # scripted force: the same effort whatever the reshaper; none never leaves x_d*
    efforts = [r["human_effort"] for r in rows.values()]
    assert max(efforts) - min(efforts) <= 1e-9 * max(efforts)
    assert rows["none"]["max_deviation"] == 0.0 and rows["none"]["deformation_jerk"] == 0.0
    assert rows["none"]["windows"] is None and rows["none"]["return_time"] == 0.0
    # one window, latched at the same instant with the same force by every window reshaper
    (latch,) = rows["exact_qp"]["latches"]
    assert all(r["latches"] == [latch] for k, r in rows.items() if k != "none")
    t_i, force = latch[0], np.array(latch[1:])
    shapes = _shapes()
    times = np.arange(round(t_i / 0.01) + 1, 81) * 0.01  # the 100 Hz samples in the window
    for kind, shape in shapes.items():
        curve = BezierCurve(t_i, t_i + T, np.outer(force, shape))
        peak = max(np.linalg.norm(curve.value(t)[:, 0]) for t in times)
        assert rows[kind]["max_deviation"] == pytest.approx(peak, rel=1e-9), kind
    # the jerk of a fixed deformation: ∫‖B'''P‖² over the window's smooth part (Simpson)
    curve = BezierCurve(t_i, t_i + T, np.outer(force, shapes["exact_qp"]))
    grid = np.linspace(t_i, 0.8, 2001)
    jerk = np.array([np.sum(curve.EvalDerivative(t, 3) ** 2) for t in grid])
    h = grid[1] - grid[0]
    exact = h / 3 * (jerk[0] + jerk[-1] + 4 * jerk[1:-1:2].sum() + 2 * jerk[2:-1:2].sum())
    assert rows["exact_qp"]["deformation_jerk"] == pytest.approx(exact, rel=1e-3)
    # the replay reproduces each run's logged reference; the PDNN's rise is its own jerk
    assert all(r["jerk_source"] == "replay" and r["replay_error"] <= 1e-12
               for r in rows.values())
    assert rows["pdnn"]["rise_jerk"] > 10 * rows["exact_qp"]["rise_jerk"]
    assert rows["exact_qp"]["settle_time"] == 0.0 and rows["pdnn"]["settle_time"] > 0.0

"""One run of a campaign, in a Dask worker process: rebuild the scenario from the task's
overrides (pydrake objects do not pickle), simulate, verify, and return a small JSON record."""

import tempfile
import time
import traceback
from pathlib import Path

from drake_exo.results.writer import summarize
from drake_exo.scenario import load_scenario
from drake_exo.simulation import WallTimeExceededError, simulate
from drake_exo.verification.report import write_and_verify

__all__ = ["run_one"]


def _scenario_file(task: dict, scratch: Path) -> str:
    """The scenario path on this worker: the task's own if it holds the same text (relative
    paths in it then resolve as on the client), else a copy written to ``scratch``."""
    path = Path(task["scenario"])
    if path.is_file() and path.read_text() == task["scenario_text"]:
        return str(path)
    copy = scratch / path.name
    copy.write_text(task["scenario_text"])
    return str(copy)


def run_one(task: dict) -> dict:
    """Simulates and verifies one run (in a worker process). Returns a JSON-able record
    (index, key, overrides, status, claims, message, wall time, and for a completed run
    ``metrics``: RMS z1, peak |τ|, real-time factor, simulation wall time); never raises.
    A simulation
    past the task's ``time_budget`` [s] is stopped: status "timeout"."""
    start = time.perf_counter()
    record = dict(index=task["index"], key=task["key"], overrides=task["overrides"],
                  status="ok", claims={}, message="")
    with tempfile.TemporaryDirectory(prefix="drake_exo_run_") as scratch:
        try:
            scenario = load_scenario(_scenario_file(task, Path(scratch)), [
                *task["overrides"], f"duration={float(task['duration'])!r}"])
            folder = Path(task["out"]) if task.get("out") else Path(scratch) / "run"
            try:
                result = simulate(scenario, progress=False,
                                  wall_time_budget=task.get("time_budget"))
            except WallTimeExceededError as e:  # the budget ran out: a record, and move on
                record.update(status="timeout", message=str(e), sim_time_s=e.sim_time)
                return record
            except RuntimeError as e:  # the barrier monitor stopped the run
                record.update(status="barrier_broken", message=str(e))
                record["claims"]["theorem5.barrier"] = dict(status="fail", margin=None,
                                                            measured=None, bound=None)
                return record
            v = write_and_verify(result, folder)
            record["claims"] = {c.id: dict(status=c.status, margin=c.margin,
                                           measured=c.measured, bound=c.bound)
                                for c in v.claims}
            record["max_z1_norm"] = result.max_z1_norm
            summary = summarize(result)  # the run's metrics (as in its summary.json)
            record["metrics"] = {k: summary[k] for k in (
                "rms_error_rad", "max_abs_torque", "real_time_factor", "wall_time_s")}
            record["status"] = "ok" if v.passed else "claim_failed"
            if not v.passed:
                record["message"] = "failed: " + ", ".join(
                    c.id for c in v.claims if c.status == "fail")
        except Exception as e:  # report, do not kill the campaign
            record.update(status="error", message=f"{type(e).__name__}: {e}\n"
                          f"{traceback.format_exc(limit=3)}")
        finally:
            record["wall_time_s"] = time.perf_counter() - start
    return record

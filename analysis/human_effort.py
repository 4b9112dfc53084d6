"""Human effort with trajectory reshaping on and off: the paper's claim, measured.

    python analysis/human_effort.py [SCENARIO] [--duration T]

Runs SCENARIO (default: the virtual human, whose force answers the robot's motion) twice,
with ``reshaping.enabled`` true and false, and prints ∫‖F_h‖² dt [N² s] for each.
"""

import argparse
import json
import sys

from drake_exo.cli import run_guarded
from drake_exo.results.writer import summarize
from drake_exo.scenario import load_scenario, option_override
from drake_exo.simulation import simulate


def load(scenario_name: str, reshaping: bool, duration: float | None):
    """The scenario ``scenario_name`` with reshaping on or off (``duration`` [s] overrides
    the scenario's, as ``--duration``: errors name that option)."""
    overrides = [f"reshaping.enabled={str(reshaping).lower()}"]
    if duration is not None:
        overrides.append(option_override("duration", duration, f"--duration {duration:g}"))
    return load_scenario(scenario_name, overrides)


def human_effort(scenario) -> dict:
    """∫‖F_h‖² dt and the tracking figures of one run of ``scenario``."""
    summary = summarize(simulate(scenario))
    return {key: summary[key] for key in ("human_effort", "rms_error_rad", "max_z1_norm",
                                          "real_time_factor")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="virtual_human")
    parser.add_argument("--duration", type=float, default=None)
    args = parser.parse_args(argv)

    def run() -> int:
        scenarios = [load(args.scenario, on, args.duration) for on in (True, False)]
        on, off = (human_effort(scenario) for scenario in scenarios)
        # No force at all with reshaping off (no push within --duration): no ratio.
        ratio = on["human_effort"] / off["human_effort"] if off["human_effort"] > 0 else None
        if ratio is None:
            print("human_effort: note: the human applied no force with reshaping off, so "
                  "the ratio is undefined (null); is there a push within the run?",
                  file=sys.stderr)
        print(json.dumps({"reshaping_on": on, "reshaping_off": off,
                          "effort_ratio_on_over_off": ratio}, indent=1))
        return 0

    return run_guarded(run, "human_effort")


if __name__ == "__main__":
    raise SystemExit(main())

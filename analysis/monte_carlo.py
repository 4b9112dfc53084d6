"""Monte-Carlo campaign over subject mass, disturbance, force pulses and initial error.

Seeded runs of one scenario (``drake_exo.campaign``), in parallel local processes; writes
OUT/campaign.md (pass rates and worst margins per claim), OUT/campaign.json, OUT/runs.csv
and one results folder per run, and prints the table.

    python analysis/monte_carlo.py --out DIR [--overwrite] [--runs 50] [--duration 3] [--seed 0]
"""

import argparse
import sys
from pathlib import Path

from drake_exo.campaign import CampaignSpec, run_campaign
from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError


def main(argv: list[str] | None = None) -> int:
    d = CampaignSpec()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=d.scenario)
    parser.add_argument("--out", default="monte_carlo",
                        help="output folder (new or empty; an earlier one with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    parser.add_argument("--runs", type=int, default=d.runs)
    parser.add_argument("--duration", type=float, default=d.duration)
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--workers", type=int, default=None, help="default: all cores")
    parser.add_argument("--mass-spread", type=float, default=d.mass_scale_spread)
    parser.add_argument("--disturbance", type=float, default=d.disturbance_amplitude,
                        help="largest disturbance amplitude per joint [N·m]")
    parser.add_argument("--onset", type=float, nargs=2, default=d.pulse_onset)
    parser.add_argument("--force", type=float, nargs=2, default=d.pulse_force)
    parser.add_argument("--initial-error", type=float, default=d.initial_error_fraction,
                        help="largest ‖z1(0)‖ as a fraction of k_d")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="an override applied to every run (FIELD=VALUE)")
    args = parser.parse_args(argv)
    spec = CampaignSpec(scenario=args.scenario, runs=args.runs, duration=args.duration,
                        seed=args.seed, mass_scale_spread=args.mass_spread,
                        disturbance_amplitude=args.disturbance, pulse_onset=tuple(args.onset),
                        pulse_force=tuple(args.force),
                        initial_error_fraction=args.initial_error,
                        extra_overrides=(*d.extra_overrides, *args.overrides))
    options = {"runs": "--runs", "duration": "--duration", "seed": "--seed",
               "mass_scale_spread": "--mass-spread", "disturbance_amplitude": "--disturbance",
               "pulse_onset": "--onset", "pulse_force": "--force",
               "initial_error_fraction": "--initial-error"}

    def run() -> int:
        try:
            spec.validate()
        except ConfigError as e:  # name the option that gave the value
            raise ConfigError(COMMAND_LINE, options.get(e.field, e.field), e.reason) from None
        run_campaign(spec, args.out, workers=args.workers, overwrite=args.overwrite)
        print((Path(args.out) / "campaign.md").read_text())
        return 0

    return run_guarded(run, "monte_carlo")


if __name__ == "__main__":
    sys.exit(main())

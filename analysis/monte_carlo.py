"""Monte-Carlo campaign over subject mass, disturbance, force pulses, initial error and faults.

Seeded runs of one scenario (``drake_exo.campaign``) on Dask: on an existing cluster with
``--scheduler tcp://HOST:8786``, else on a local cluster of one single-threaded worker
process per core (``--workers N``). Each finished run is appended to OUT/runs.jsonl at once;
``--resume`` reruns only the runs without a record (matched by a hash of their overrides).
At the end writes OUT/campaign.md (pass rates with Wilson 95 % intervals, worst margins,
the failing runs' messages), OUT/campaign.json, OUT/runs.csv, OUT/margins.png and one
results folder per run, and prints the table. Ctrl-C keeps the finished runs (exit 130).

    python analysis/monte_carlo.py --out DIR [--runs 50] [--duration 3] [--seed 0]
        [--scheduler ADDRESS | --workers N] [--resume] [--draw FIELD=LOW,HIGH ...]
"""

import argparse
import sys
from pathlib import Path

from drake_exo.campaign.runner import run_campaign
from drake_exo.campaign.scheduler import add_cluster_arguments
from drake_exo.campaign.spec import CampaignSpec
from drake_exo.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated, run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError

#: The option of each field of CampaignSpec (errors name the option, not the field).
OPTIONS = {"runs": "--runs", "duration": "--duration", "seed": "--seed",
           "mass_scale_spread": "--mass-spread", "disturbance_amplitude": "--disturbance",
           "pulse_count": "--pulses", "pulse_onset": "--onset", "pulse_force": "--force",
           "initial_error_fraction": "--initial-error", "scenario": "--scenario"}


def parse_draw(text: str) -> tuple[str, float, float]:
    """``FIELD=LOW,HIGH`` -> (FIELD, LOW, HIGH); the values are checked by
    ``campaign.spec.check_draw`` (finite, ordered, a numeric field)."""
    field, sep, rng = text.partition("=")
    try:
        low, high = (float(v) for v in rng.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--draw {text!r}: expected FIELD=LOW,HIGH") from None
    if not sep or not field.strip():
        raise argparse.ArgumentTypeError(f"--draw {text!r}: expected FIELD=LOW,HIGH")
    return field.strip(), low, high


def make_parser(d: CampaignSpec) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=d.scenario)
    parser.add_argument("--out", type=Path, default=Path("monte_carlo"))
    parser.add_argument("--runs", type=int, default=d.runs)
    parser.add_argument("--duration", type=float, default=d.duration)
    parser.add_argument("--seed", type=int, default=d.seed)
    add_cluster_arguments(parser)
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo campaign folder")
    parser.add_argument("--resume", action="store_true",
                        help="continue the campaign in OUT: skip runs already recorded")
    parser.add_argument("--no-run-folders", action="store_true",
                        help="keep only the records, not each run's results folder "
                             "(use it with remote workers that do not share OUT)")
    parser.add_argument("--no-figures", action="store_true", help="skip margins.png")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--mass-spread", type=float, default=d.mass_scale_spread)
    parser.add_argument("--disturbance", type=float, nargs="+",
                        default=[d.disturbance_amplitude],
                        help="largest disturbance amplitude [N·m]: one value, or one per joint")
    parser.add_argument("--pulses", type=int, default=d.pulse_count,
                        help="random pushes per run")
    parser.add_argument("--onset", type=float, nargs=2, default=d.pulse_onset)
    parser.add_argument("--force", type=float, nargs=2, default=d.pulse_force)
    parser.add_argument("--initial-error", type=float, default=d.initial_error_fraction,
                        help="largest ‖z1(0)‖ as a fraction of k_d")
    parser.add_argument("--draw", type=parse_draw, action="append", default=[],
                        metavar="FIELD=LOW,HIGH",
                        help="draw a scalar scenario field ~ U[LOW, HIGH] per run, e.g. "
                             "--draw actuators.torque_lag=0,0.02 (repeatable)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="an override applied to every run (FIELD=VALUE)")
    return parser


def spec_from_args(args, d: CampaignSpec) -> CampaignSpec:
    amplitude = args.disturbance[0] if len(args.disturbance) == 1 else tuple(args.disturbance)
    return CampaignSpec(scenario=args.scenario, runs=args.runs, duration=args.duration,
                        seed=args.seed, mass_scale_spread=args.mass_spread,
                        disturbance_amplitude=amplitude, pulse_count=args.pulses,
                        pulse_onset=tuple(args.onset), pulse_force=tuple(args.force),
                        initial_error_fraction=args.initial_error, uniform=tuple(args.draw),
                        extra_overrides=(*d.extra_overrides, *args.overrides))


def run(spec: CampaignSpec, args) -> int:
    """Runs the campaign; 0 when it completes. Bad input raises ConfigError (exit 2 through
    ``run_guarded``); Ctrl-C and SIGTERM keep the finished runs and exit 130 and 143."""
    try:
        spec.validate()
    except ConfigError as e:  # name the option that gave the value
        raise ConfigError(COMMAND_LINE, OPTIONS.get(e.field, e.field), e.reason) from None
    try:
        run_campaign(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                     overwrite=args.overwrite, resume=args.resume,
                     keep_runs=not args.no_run_folders, figures=not args.no_figures,
                     progress=not args.quiet, connect_timeout=args.connect_timeout)
    except (KeyboardInterrupt, Terminated) as e:
        what = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        print(f"\nmonte_carlo: {what}; the finished runs are in {args.out / 'runs.jsonl'}: "
              "rerun with --resume to complete the campaign", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
    print((args.out / "campaign.md").read_text())
    return 0


def main(argv: list[str] | None = None) -> int:
    d = CampaignSpec()
    args = make_parser(d).parse_args(argv)

    def guarded() -> int:
        if len(args.disturbance) not in (1, 2):
            raise ConfigError(COMMAND_LINE, "--disturbance", f"takes one value or two (one "
                              f"per joint), got {len(args.disturbance)}")
        return run(spec_from_args(args, d), args)

    return run_guarded(guarded, "monte_carlo")


if __name__ == "__main__":
    sys.exit(main())

"""Stress campaign: ≥ 500 short runs under model error, disturbance, pushes and faults.

Each run of ``subject1`` (default 3 s) draws (drake_exo.campaign, seeded):

- subject mass ±30 % (the controller keeps its nominal prior);
- disturbance amplitude up to 2× the shipped one per joint ([2.0, 1.0] N·m), random phase;
- two random pushes (onset U[0.2, 2.0] s, 5–15 N in a random direction, 0.8 s each);
- initial error ‖z1(0)‖ up to 0.5 k_d;
- every fault at a moderate level, each U[0, level]: sensor spikes (≤ 2 /s of ≤ 10 N),
  dropouts (≤ 1 /s of ≤ 50 ms), bias drift (≤ 0.5 N/s per axis, either sign), transport delay
  (≤ 20 ms); encoder quantization (≤ 1e-3 rad/count) and noise (q ≤ 5e-4 rad,
  q̇ ≤ 0.02 rad/s); torque lag (≤ 20 ms) and one loss of actuation (≤ 50 ms, starting in
  [0.5, 2.5] s).

Runs go through the Dask path (``--scheduler ADDRESS`` or a local cluster), stream to
OUT/runs.jsonl, and are never retried: a run whose barrier breaks is counted and its message
kept. Writes OUT/campaign.md (barrier pass rate with its Wilson 95 % interval, worst margin,
every claim's pass rate, the failing runs' messages), OUT/stress.md (that, plus wall time,
workers and the pass rates by fault level: where the controller fails), OUT/margins.png.

    python analysis/stress_campaign.py --out DIR [--runs 500] [--duration 3]
        [--scheduler tcp://HOST:8786 | --workers N] [--resume]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

from drake_exo.campaign.report import breakdown_by_draw
from drake_exo.campaign.runner import run_campaign
from drake_exo.campaign.scheduler import add_cluster_arguments
from drake_exo.campaign.spec import CampaignSpec
from drake_exo.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated, run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError

FAULTS = "human_force.sensor.faults."
#: The draw spec: (FIELD, low, high), FIELD ~ U[low, high] per run.
DRAWS = (
    (f"{FAULTS}spike_rate", 0.0, 2.0),            # [1/s]
    (f"{FAULTS}spike_amplitude", 0.0, 10.0),      # [N]
    (f"{FAULTS}dropout_rate", 0.0, 1.0),          # [1/s]
    (f"{FAULTS}dropout_duration", 0.0, 0.05),     # [s]
    (f"{FAULTS}bias_drift[2]", -0.5, 0.5),        # [N/s] per axis
    (f"{FAULTS}delay", 0.0, 0.02),                # [s]
    ("encoders.quantization", 0.0, 1e-3),         # [rad/count]
    ("encoders.noise_std_q[2]", 0.0, 5e-4),       # [rad]
    ("encoders.noise_std_qdot[2]", 0.0, 0.02),    # [rad/s]
    ("actuators.torque_lag", 0.0, 0.02),          # [s]
    ("actuators.loss_start", 0.5, 2.5),           # [s]
    ("actuators.loss_duration", 0.0, 0.05),       # [s]
)


#: The pushes start in [FIRST_ONSET, ONSET_FRACTION · duration] s (at most 2 s).
FIRST_ONSET, ONSET_FRACTION = 0.2, 0.7
#: The option of each field of CampaignSpec that this script sets from one.
OPTIONS = {"runs": "--runs", "duration": "--duration", "seed": "--seed"}


def stress_spec(runs: int, duration: float, seed: int) -> CampaignSpec:
    """The stress campaign of the module docstring. Raises ConfigError naming --duration
    for a horizon too short for its pushes."""
    if duration < FIRST_ONSET / ONSET_FRACTION:
        raise ConfigError(COMMAND_LINE, "--duration", f"the stress campaign's pushes start "
                          f"in [{FIRST_ONSET:g} s, {ONSET_FRACTION:g} × duration]: needs >= "
                          f"{FIRST_ONSET / ONSET_FRACTION:.3g} s, got {duration:g}")
    return CampaignSpec(scenario="subject1", runs=runs, duration=duration, seed=seed,
                        mass_scale_spread=0.3, disturbance_amplitude=(2.0, 1.0),
                        pulse_count=2,
                        pulse_onset=(FIRST_ONSET, min(2.0, ONSET_FRACTION * duration)),
                        pulse_force=(5.0, 15.0), initial_error_fraction=0.5, uniform=DRAWS)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=int, default=500)
    parser.add_argument("--duration", type=float, default=3.0, help="per run [s]")
    parser.add_argument("--seed", type=int, default=0)
    add_cluster_arguments(parser)
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo campaign folder")
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--no-run-folders", action="store_true",
                        help="keep only the records (remote workers without a shared OUT)")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "stress_campaign")


def _run(args) -> int:
    spec = stress_spec(args.runs, args.duration, args.seed)
    try:
        spec.validate()
    except ConfigError as e:  # name the option that gave the value
        raise ConfigError(COMMAND_LINE, OPTIONS.get(e.field, e.field), e.reason) from None
    start = time.perf_counter()
    try:
        summary = run_campaign(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                               overwrite=args.overwrite, resume=args.resume,
                               keep_runs=not args.no_run_folders,
                               figures=not args.no_figures,
                               connect_timeout=args.connect_timeout)
    except (KeyboardInterrupt, Terminated) as e:
        what = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        print(f"\nstress_campaign: {what}; the finished runs are in {args.out}/runs.jsonl: "
              "rerun with --resume", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
    wall = time.perf_counter() - start
    records = json.loads((args.out / "campaign.json").read_text())["runs"]
    executor = summary["executor"]
    text = "\n".join([
        f"# Stress campaign: {args.runs} runs of {args.duration} s (seed {args.seed})", "",
        f"Wall time {wall / 60:.1f} min on {executor['workers']} Dask workers "
        f"({executor['scheduler']}); the runs' own wall times add up to "
        f"{sum(r['wall_time_s'] for r in records) / 60:.1f} worker-minutes.", "",
        (args.out / "campaign.md").read_text().split("\n", 2)[2],
        "## Pass rates by fault level", "",
        breakdown_by_draw(records, DRAWS)])
    _write_atomic(args.out / "stress.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

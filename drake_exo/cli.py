"""The ``drake-exo`` command: simulate, render the diagram, verify, replay, list scenarios,
and interact (a live session in the browser).

The subcommands import what they run when they run (``--help`` and ``--version`` stay fast:
the blocks load scipy and compiled kernels, a few seconds).
"""

import argparse
import json
import signal
import sys
import threading
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from pydrake.systems.analysis import GetIntegrationSchemes

from drake_exo import __version__
from drake_exo.config_io import ConfigError
from drake_exo.laws.kinematics import WorkspaceError
from drake_exo.resources import SCENARIOS_DIR

__all__ = ["Terminated", "main", "run_guarded"]

EXIT_FAILED = 1  # the run or a verified claim failed
EXIT_BAD_INPUT = 2  # a bad scenario, file or argument
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_TERMINATED = 143  # SIGTERM (128 + SIGTERM)


class Terminated(BaseException):
    """Raised by the SIGTERM handler, so the same cleanup runs as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", default=None,
        help="a scenario file, or the name of a shipped one "
             f"({', '.join(p.stem for p in sorted(SCENARIOS_DIR.glob('*.yaml')))}); "
             "default: subject1")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
        help="override one scenario field, e.g. --set controller.k_d=0.25 (repeatable)")


def _simulate(args) -> int:
    from drake_exo.results.writer import ResultsWriter, summarize  # lazy: keeps --help fast
    from drake_exo.scenario import load_scenario, option_override  # lazy: keeps --help fast
    from drake_exo.simulation import simulate  # lazy: keeps --help fast

    # The options that stand for a --set: errors about their fields name the option.
    overrides = list(args.overrides)
    if args.duration is not None:
        overrides.append(option_override("duration", args.duration,
                                         f"--duration {args.duration:g}"))
    if args.integrator is not None:
        overrides.append(option_override("simulator.integration_scheme", args.integrator,
                                         f"--integrator {args.integrator}"))
    if args.accuracy is not None:
        overrides.append(option_override("simulator.accuracy", args.accuracy,
                                         f"--accuracy {args.accuracy:g}"))
    scenario = load_scenario(args.scenario, overrides)
    writer = ResultsWriter(args.out, overwrite=args.overwrite)
    try:
        print(f"simulating {scenario.source} for {scenario.duration} s "
              f"-> {writer.out}", file=sys.stderr)
        result = simulate(scenario, progress=not args.quiet)
        summary = summarize(result)
        writer.write(result, summary)
        writer.write_extras(result, figures=not args.no_figures, replay=args.replay)
    except BaseException:
        writer.abort()
        raise
    out = writer.commit()
    print(json.dumps({k: summary[k] for k in ("real_time_factor", "max_z1_norm", "k_d",
                                              "rms_error_rad", "human_effort",
                                              "pdnn_max_gap")}, indent=1))
    print(f"results written to {out}", file=sys.stderr)
    return 0


def _output_file(text: str, suffixes: tuple[str, ...], what: str, kind: str,
                 overwrite: bool) -> Path:
    """The ``--out`` FILE of a command that writes one file (``results.folder``'s rules for
    files: one of ``suffixes``, which picks the format; not a folder; an existing file only
    if it is an earlier output of ours or with ``overwrite``). Raises ConfigError naming
    --out."""
    from drake_exo.results.folder import check_output_file  # lazy: keeps --help fast

    return check_output_file(text, kind, suffixes, overwrite=overwrite, what=what)


def _diagram(args) -> int:
    from drake_exo.diagram import build_diagram  # lazy: keeps --help fast
    from drake_exo.results.rendering import render_diagram  # lazy: keeps --help fast
    from drake_exo.scenario import load_scenario  # lazy: keeps --help fast

    _output_file(args.out, (".svg", ".png"), "the diagram (the suffix picks the format)",
                 "diagram", args.overwrite)
    scenario = load_scenario(args.scenario, args.overrides)
    path = render_diagram(build_diagram(scenario).diagram, args.out, args.depth,
                          overwrite=args.overwrite)
    print(f"diagram written to {path}", file=sys.stderr)
    return 0


def _verify(args) -> int:
    from drake_exo.verification.report import run_verification  # lazy: keeps --help fast

    return run_verification(args.results, args.out, overwrite=args.overwrite)


def _replay(args) -> int:
    from drake_exo.results.replay import replay_results  # lazy: keeps --help fast

    _output_file(args.out, (".html",), "the replay", "replay", args.overwrite)
    path = replay_results(args.results, args.out, args.overwrite, force_scale=args.force_scale,
                          frame_rate=args.frame_rate)
    print(f"replay written to {path}", file=sys.stderr)
    return 0


def _interact(args) -> int:
    from drake_exo.live.command import InteractOptions, interact  # lazy: keeps --help fast

    return interact(InteractOptions(
        scenario=args.scenario, overrides=args.overrides, out=args.out,
        overwrite=args.overwrite, port=args.port, duration=args.duration,
        realtime_rate=args.realtime_rate, wait=not args.no_wait, figures=not args.no_figures))


def _list(args) -> int:
    from drake_exo.scenario import load_scenario  # lazy: keeps --help fast

    for path in sorted(SCENARIOS_DIR.glob("*.yaml")):
        print(f"{path.stem:24s} {load_scenario(path).description}")
    return 0


def _versions() -> str:
    """drake_exo's version and the installed Drake's."""
    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "not installed as a Python package"
    return f"drake-exo {__version__} (drake {drake})"


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-exo",
        description="Trajectory reshaping and BLF adaptive control of an upper-limb "
                    "exoskeleton (Fig. 2 of the paper) on Drake.")
    parser.add_argument("--version", action="version", version=_versions())
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser("simulate", help="run a scenario and write a results folder")
    _add_scenario_arguments(sim)
    sim.add_argument("--out", required=True,
                     help="results folder to write: a new or empty folder, or an earlier "
                          "results folder with --overwrite (nothing else is ever replaced)")
    sim.add_argument("--overwrite", action="store_true",
                     help="replace OUT if it is an earlier drake-exo results folder")
    sim.add_argument("--integrator", default=None, choices=GetIntegrationSchemes(),
                     metavar="NAME",
                     help="Drake integration scheme (stands for --set "
                          "simulator.integration_scheme=NAME): one of "
                          f"{', '.join(GetIntegrationSchemes())}")
    sim.add_argument("--accuracy", default=None, type=float,
                     help="integrator accuracy (stands for --set simulator.accuracy=A)")
    sim.add_argument("--duration", default=None, type=float,
                     help="simulated time [s] (stands for --set duration=T)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--quiet", action="store_true", help="no progress line")
    sim.add_argument("--replay", action="store_true",
                     help="also write replay.html (a 3D replay in the browser)")
    sim.set_defaults(run=_simulate)

    dia = commands.add_parser("diagram", help="render the diagram with Graphviz")
    _add_scenario_arguments(dia)
    dia.add_argument("--out", required=True, help="FILE.svg or FILE.png")
    dia.add_argument("--overwrite", action="store_true",
                     help="replace --out even if it is not an earlier diagram of drake-exo")
    dia.add_argument("--depth", type=int, default=2, choices=(1, 2),
                     help="1: top-level blocks only; 2: one level deeper (default)")
    dia.set_defaults(run=_diagram)

    ver = commands.add_parser(
        "verify", help="check the paper's stability claims on a results folder "
                       "(exit 1 if any claim fails)")
    ver.add_argument("results", type=Path, help="a folder written by 'drake-exo simulate'")
    ver.add_argument("--out", default=None,
                     help="where to write verification.json, the report and plots "
                          "(default: RESULTS/verification, replaced at each verify); a new "
                          "or empty folder, or an earlier report with --overwrite")
    ver.add_argument("--overwrite", action="store_true",
                     help="replace --out if it is an earlier drake-exo output folder")
    ver.set_defaults(run=_verify)

    rep = commands.add_parser(
        "replay", help="write a standalone HTML 3D replay (Meshcat) of a results folder")
    rep.add_argument("results", type=Path, help="a folder written by 'drake-exo simulate'")
    rep.add_argument("--out", required=True,
                     help="the FILE.html to write (an existing file only if it is an "
                          "earlier replay of drake-exo, or with --overwrite)")
    rep.add_argument("--overwrite", action="store_true",
                     help="replace --out even if it is not an earlier replay of drake-exo")
    rep.add_argument("--force-scale", type=float, default=0.02,
                     help="length of the F_h arrow per newton [m/N] (default 0.02)")
    rep.add_argument("--frame-rate", type=float, default=50.0,
                     help="recorded frames per simulated second (default 50)")
    rep.set_defaults(run=_replay)

    live = commands.add_parser(
        "interact", help="push the exoskeleton yourself: a live session in the browser "
                         "(Meshcat), saved as a results folder on quit")
    _add_scenario_arguments(live)
    live.add_argument("--out", default=None,
                      help="results folder written when the session ends (default: "
                           "results/live-DATE-TIME); rules as for simulate --out")
    live.add_argument("--overwrite", action="store_true",
                      help="replace OUT if it is an earlier drake-exo results folder")
    live.add_argument("--port", type=int, default=None,
                      help="Meshcat's port on localhost (default: the first free one from "
                           "7000)")
    live.add_argument("--duration", default=None, type=float,
                      help="longest simulated time [s] (stands for --set duration=T); the "
                           "session also ends at Quit, Ctrl-C or SIGTERM, saving what ran")
    live.add_argument("--realtime-rate", type=float, default=1.0,
                      help="simulated seconds per wall-clock second (default 1; 0: as fast "
                           "as it goes); the status shows the rate achieved")
    live.add_argument("--no-wait", action="store_true",
                      help="start at once instead of when a browser connects")
    live.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    live.set_defaults(run=_interact)

    lst = commands.add_parser("list", help="list the shipped scenarios")
    lst.set_defaults(run=_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The command; returns its exit code: 0, 1 (the run or a claim failed), 2 (bad input),
    130 (Ctrl-C) or 143 (SIGTERM). Interrupted runs leave nothing behind."""
    try:
        args = make_parser().parse_args(argv)
    except SystemExit as e:  # argparse's usage errors (exit 2) and --help (exit 0)
        return e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    return run_guarded(lambda: args.run(args))


def run_guarded(run, prog: str = "drake-exo") -> int:
    """Calls ``run()`` and turns user errors and interrupts into one line on stderr and an
    exit code (see ``main``); also used by the scripts in analysis/. SIGTERM is handled like
    Ctrl-C for the duration of the call, so staging folders are removed."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None
    try:
        return run()
    except (ConfigError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (RuntimeError, WorkspaceError) as e:
        print(f"{prog}: the run failed: {e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted (Ctrl-C); nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print(f"{prog}: terminated (SIGTERM); nothing was written", file=sys.stderr)
        return EXIT_TERMINATED
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)

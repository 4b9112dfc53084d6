"""Lyapunov and boundedness verification over every shipped scenario.

Simulates each scenario of ``models/scenarios`` into OUT/<name> (or takes existing results
folders ROOT/<name> with ``--results-root``), runs ``drake_exo.verification`` on each
(report in <folder>/verification) and prints one table row per scenario.

    python analysis/lyapunov_boundedness.py --out DIR [--overwrite] [--duration T] [--set F=V]
    python analysis/lyapunov_boundedness.py --results-root DIR
"""

import argparse
import json
import sys
from pathlib import Path

from drake_exo.cli import run_guarded
from drake_exo.results.folder import StagedFolder
from drake_exo.results.reader import load_results
from drake_exo.results.writer import ResultsWriter, summarize
from drake_exo.scenario import SCENARIOS_DIR, load_scenario, option_override
from drake_exo.simulation import simulate
from drake_exo.verification.report import write_report
from drake_exo.verification.verify import verify

_COLUMNS = ("theorem5.barrier", "theorem4.kappa", "(62)", "theorem3.rate_match", "laws.tau",
            "proof.V2dot_53", "reference.rates", "reference.end_steps",
            "impedance.integration", "joint_reference.acceleration", "interaction.tau_e",
            "actuators.applied", "sensor.measured", "prior.G")


def _simulate(path: Path, out: Path, duration: float | None, overrides: list[str]) -> Path:
    if duration is not None:
        overrides = [*overrides, option_override("duration", duration,
                                                 f"--duration {duration:g}")]
    scenario = load_scenario(path, overrides)
    writer = ResultsWriter(out)
    try:
        result = simulate(scenario, progress=True)
        writer.write(result, summarize(result))
    except BaseException:
        writer.abort()
        raise
    return writer.commit()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="lyapunov_results",
                        help="output folder (new or empty; an earlier one with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier drake-exo output folder")
    parser.add_argument("--results-root", type=Path, default=None,
                        help="take ROOT/<scenario> results folders instead of simulating "
                             "(each report goes to ROOT/<scenario>/verification)")
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--scenarios", nargs="*", default=None,
                        help="scenario names (default: all shipped)")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "lyapunov_boundedness")


def _run(args) -> int:
    names = args.scenarios or [p.stem for p in sorted(SCENARIOS_DIR.glob("*.yaml"))]
    if args.results_root is not None:
        return _verify_all(args, names, args.results_root)
    with StagedFolder(args.out, "lyapunov_boundedness", args.overwrite) as folder:
        return _verify_all(args, names, folder.path)


def _verify_all(args, names: list[str], root: Path) -> int:
    rows, failed = [], False
    for name in names:
        if args.results_root is not None:
            folder = args.results_root / name
        else:
            print(f"simulating {name}", file=sys.stderr)
            folder = _simulate(SCENARIOS_DIR / f"{name}.yaml", root / name,
                               args.duration, args.overrides)
        scenario, signals = load_results(folder)
        v = verify(scenario, signals)
        write_report(v, folder, folder / "verification")
        claims = {c.id: c for c in v.claims}
        failed |= not v.passed
        counted = [c for c in v.claims if c.status != "n/a"]
        held = sum(c.status == "pass" for c in counted)
        rows.append([name, f"{'PASS' if v.passed else 'FAIL'} {held}/{len(counted)}",
                     *(f"{claims[c].status} ({claims[c].measured:.3g})"
                       if c in claims and claims[c].measured is not None else
                       claims.get(c).status if c in claims else "—" for c in _COLUMNS),
                     " ".join(c.id for c in v.claims if c.status == "fail")])
    header = ["scenario", "all", *_COLUMNS, "failed claims"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    table = root / "lyapunov_boundedness.json"
    tmp = table.with_name(f".{table.name}.tmp")
    tmp.write_text(json.dumps(dict(header=header, rows=rows), indent=1))
    tmp.replace(table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

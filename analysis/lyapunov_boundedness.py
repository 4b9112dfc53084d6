"""Lyapunov and boundedness verification over every shipped scenario.

Simulates each scenario of ``models/scenarios`` into OUT/<name> (or takes existing results
folders ROOT/<name> with ``--results-root``), runs ``drake_exo.verification`` on each
(report in <folder>/verification) and prints one table row per scenario.

    python analysis/lyapunov_boundedness.py --out DIR [--duration T] [--set FIELD=VALUE]
    python analysis/lyapunov_boundedness.py --results-root DIR
"""

import argparse
import json
import sys
from pathlib import Path

from drake_exo.results import ResultsWriter, summarize
from drake_exo.scenario import SCENARIOS_DIR, load_scenario
from drake_exo.simulation import simulate
from drake_exo.verification import load_results, verify, write_report

_COLUMNS = ("theorem5.barrier", "theorem4.kappa", "(62)", "omega.z1", "theorem3.settle",
            "theorem3.residual", "reshape.window", "laws.tau", "proof.V2dot_53")


def _simulate(path: Path, out: Path, duration: float | None, overrides: list[str]) -> Path:
    scenario = load_scenario(path, overrides)
    if duration is not None:
        scenario.duration = duration
        scenario.validate()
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
    parser.add_argument("--out", type=Path, default=Path("lyapunov_results"))
    parser.add_argument("--results-root", type=Path, default=None,
                        help="take ROOT/<scenario> results folders instead of simulating")
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--scenarios", nargs="*", default=None,
                        help="scenario names (default: all shipped)")
    args = parser.parse_args(argv)
    names = args.scenarios or [p.stem for p in sorted(SCENARIOS_DIR.glob("*.yaml"))]
    rows, failed = [], False
    for name in names:
        if args.results_root is not None:
            folder = args.results_root / name
        else:
            print(f"simulating {name}", file=sys.stderr)
            folder = _simulate(SCENARIOS_DIR / f"{name}.yaml", args.out / name,
                               args.duration, args.overrides)
        scenario, signals = load_results(folder)
        v = verify(scenario, signals)
        write_report(v, folder, folder / "verification")
        claims = {c.id: c for c in v.claims}
        failed |= not v.passed
        rows.append([name, "PASS" if v.passed else "FAIL",
                     *(f"{claims[c].status} ({claims[c].measured:.3g})"
                       if c in claims and claims[c].measured is not None else
                       claims.get(c).status if c in claims else "—" for c in _COLUMNS),
                     " ".join(c.id for c in v.claims if c.status == "fail")])
    header = ["scenario", "all", *_COLUMNS, "failed claims"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    (args.results_root or args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.results_root or args.out) / "lyapunov_boundedness.json").write_text(
        json.dumps(dict(header=header, rows=rows), indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

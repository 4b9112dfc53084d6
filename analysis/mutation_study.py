"""Mutation study: does ``drake-exo verify`` catch a wrong controller or reshaper?

Each defect of ``drake_exo.verification.mutations.DEFECTS`` replaces one law of the set the
blocks evaluate (``simulate(..., laws=...)``; the scenario keeps documenting the correct
law), is simulated briefly
(controller defects: ``subject1`` with reshaping off; reshaping defects: one early push
with reshaping on), verified, and reported with the claims that flagged it and their
margins. The correct code is run the same two ways first: it must raise no alarm.

    python analysis/mutation_study.py --out DIR [--duration 1.5] [--only flip_45,...]

Writes DIR/<defect>/ (results folders with their verification), DIR/mutation_study.json and
DIR/mutation_study.md (the table); prints the table. Exit status 1 if a defect went
unflagged or the correct code raised an alarm. DIR follows the rules of every ``--out``
(``drake_exo.results.folder``): a new or empty folder, or an earlier mutation study with
``--overwrite``; it is staged and appears only when the study is complete.
"""

import argparse
import json
import sys
from pathlib import Path

from drake_exo.cli import run_guarded
from drake_exo.config_io import COMMAND_LINE, ConfigError, check_positive
from drake_exo.results.folder import StagedFolder
from drake_exo.scenario import MAX_DURATION, load_scenario
from drake_exo.verification.mutations import DEFECTS, run_defect


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.3g}"


def table(records: list[dict]) -> str:
    lines = ["| defect | law replaced | reshaping | flagged by (measured relation bound, margin) |",
             "|---|---|---|---|"]
    for r in records:
        if r["failed"]:
            text = "; ".join(f"`{cid}` ({_fmt(m)} {rel} {_fmt(b)}, margin {_fmt(mg)})"
                             for cid, m, rel, b, mg in r["failed"])
        else:
            text = "**none**"
        law = DEFECTS[r["name"]].replaces if r["name"] in DEFECTS else "—"
        lines.append(f"| {r['name']} | `{law}` | {'on' if r['reshaping'] else 'off'} | "
                     f"{text} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True,
                        help="output folder (new or empty; an earlier one with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out if it is an earlier mutation study")
    parser.add_argument("--scenario", default="subject1")
    parser.add_argument("--duration", type=float, default=1.5,
                        help="simulated time per controller-defect run [s]")
    parser.add_argument("--reshaping-duration", type=float, default=2.0,
                        help="simulated time per reshaping-defect run [s]")
    parser.add_argument("--only", default=None, help="comma-separated defect names")
    args = parser.parse_args(argv)
    return run_guarded(lambda: _run(args), "mutation_study")


def _run(args) -> int:
    names = list(DEFECTS) if args.only is None else [n.strip() for n in args.only.split(",")]
    unknown = [n for n in names if n not in DEFECTS]
    if unknown or not names:
        raise ConfigError(COMMAND_LINE, "--only", f"unknown defect(s) "
                          f"{', '.join(unknown) or repr(args.only)}; known: "
                          f"{', '.join(DEFECTS)}")
    for option, value in (("--duration", args.duration),
                          ("--reshaping-duration", args.reshaping_duration)):
        check_positive(COMMAND_LINE, option, value, maximum=MAX_DURATION, unit=" s")
    load_scenario(args.scenario)  # a bad scenario fails before any run
    with StagedFolder(args.out, "mutation_study", args.overwrite) as folder:
        return _study(args, names, folder.path)


def _study(args, names: list[str], out: Path) -> int:
    """Every defect of ``names`` and the correct code, each into ``out``/<name>; the table
    into ``out``."""
    records = []
    for reshaping in sorted({DEFECTS[n].reshaping for n in names}):
        # The correct code, run the way this kind of defect is: no alarm allowed.
        label = "none_reshaping" if reshaping else "none_controller"
        print(f"{label}: the correct code ...", flush=True)
        duration = args.reshaping_duration if reshaping else args.duration
        record = run_defect(None, args.scenario, duration, out / label, reshaping)
        record["name"] = label
        records.append(record)
    for n in names:
        d = DEFECTS[n]
        duration = args.reshaping_duration if d.reshaping else args.duration
        print(f"defect {n}: {d.description} ...", flush=True)
        records.append(run_defect(n, args.scenario, duration, out / n))
    defects = [r for r in records if not r["name"].startswith("none")]
    caught = sum(bool(r["failed"]) for r in defects)
    false_alarms = [r for r in records if r["name"].startswith("none") and r["failed"]]
    md = "\n".join([
        f"# Mutation study ({args.scenario}; controller defects {args.duration} s with "
        f"reshaping off, reshaping defects {args.reshaping_duration} s with one push)", "",
        f"**{caught}/{len(defects)} defects flagged ({100 * caught / max(len(defects), 1):.0f} "
        f"%)**; false alarms on the correct code: {len(false_alarms)}.", "",
        table(records), "",
        "Rows `none_*`: the correct code, run as the defects are. \"Law replaced\" is the "
        "field of `drake_exo.laws.law_set.Laws` the defect swaps.", ""])
    (out / "mutation_study.md").write_text(md)
    (out / "mutation_study.json").write_text(json.dumps(
        dict(records=records, caught=caught, defects=len(defects),
             false_alarms=len(false_alarms)), indent=1, default=str))
    print(md)
    return 0 if caught == len(defects) and not false_alarms else 1


if __name__ == "__main__":
    sys.exit(main())

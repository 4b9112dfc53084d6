"""A campaign's summary: pass rates with Wilson 95 % intervals, worst margins, failing runs'
messages (campaign.md, runs.csv) and margin histograms (margins.png).

The Wilson score interval for k successes in n trials at z = 1.96 (95 %),

    p̂ = k/n,   centre = (p̂ + z²/2n) / (1 + z²/n),
    half-width = z/(1 + z²/n) · sqrt(p̂(1 − p̂)/n + z²/4n²),

stays inside [0, 1] and is not degenerate at k = 0 or k = n (where the normal
approximation gives a zero-width interval): a campaign whose runs all pass still says how
many runs that pass rate rests on.
"""

import csv
import math
from pathlib import Path

from drake_exo.campaign.spec import draw_values
from drake_exo.verification.premises import READINGS, is_premise, run_reading

__all__ = ["STATUSES", "Z95", "breakdown_by_draw", "markdown", "plot_margins", "summarize_runs",
           "wilson_interval", "write_csv"]

#: Two-sided 95 % standard normal quantile.
Z95 = 1.959963984540054
STATUSES = ("ok", "claim_failed", "barrier_broken", "error", "timeout")
BARRIER = "theorem5.barrier"


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of a binomial proportion k/n (module docstring); None if n = 0."""
    if n <= 0:
        return None
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z / d * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize_runs(records: list[dict]) -> dict:
    """Pass rate of the runs (every claim pass or n/a) and, per claim, pass/fail/n/a counts,
    pass rate with its Wilson 95 % interval, and the worst margin with the run it came from."""
    claims: dict[str, dict] = {}
    for r in records:
        for cid, c in r["claims"].items():
            e = claims.setdefault(cid, dict(passed=0, failed=0, na=0, worst_margin=None,
                                            worst_run=None, margins=[]))
            e[{"pass": "passed", "fail": "failed"}.get(c["status"], "na")] += 1
            m = c["margin"]
            if m is not None:
                e["margins"].append(m)
                if e["worst_margin"] is None or m < e["worst_margin"]:
                    e["worst_margin"], e["worst_run"] = m, r["index"]
    for e in claims.values():
        evaluated = e["passed"] + e["failed"]
        e["pass_rate"] = e["passed"] / evaluated if evaluated else None
        e["wilson95"] = wilson_interval(e["passed"], evaluated)
    ok = sum(r["status"] == "ok" for r in records)
    n = len(records)
    read = [run_reading({cid: c["status"] for cid, c in r["claims"].items()})
            for r in records if r["claims"]]
    readings = {k: dict(runs=read.count(k), wilson95=wilson_interval(read.count(k), len(read)))
                for k in READINGS}
    return dict(runs=n, passed=ok, pass_rate=ok / n if n else None,
                wilson95=wilson_interval(ok, n),
                statuses={s: sum(r["status"] == s for r in records) for s in STATUSES},
                claims=claims, readings=readings)


def _rate(rate, interval) -> str:
    if rate is None:
        return "—"
    return f"{100 * rate:.1f} % [{100 * interval[0]:.1f}, {100 * interval[1]:.1f}]"


def markdown(summary: dict, title: str, records: list[dict]) -> str:
    """The campaign table: overall and per-claim pass rates (Wilson 95 %), worst margins,
    then every run that did not pass, with its message (nothing retried or hidden)."""
    lines = [f"# {title}", "",
             f"Runs with every claim holding: {summary['passed']}/{summary['runs']}, "
             f"{_rate(summary['pass_rate'], summary['wilson95'])} (Wilson 95 %); "
             f"statuses {summary['statuses']}.", "",
             f"Timeouts (stopped at the per-run wall-time budget): "
             f"{summary['statuses'].get('timeout', 0)}.", ""]
    if BARRIER in summary["claims"]:
        b = summary["claims"][BARRIER]
        worst = "—" if b["worst_margin"] is None else f"{b['worst_margin']:.4g} rad"
        lines += [f"Barrier ‖z1‖ < k_d (Theorem 5): {b['passed']}/{b['passed'] + b['failed']}"
                  f" runs, {_rate(b['pass_rate'], b['wilson95'])}; worst margin {worst} "
                  f"(run {b['worst_run']}).", ""]
    judged = sum(v["runs"] for v in summary["readings"].values())
    lines += [f"Reading of the {judged} verified runs (a premise of the theorems — Ω0, Theorem "
              "4's gain conditions, the fit of W* and Kr against its error (61) — that fails "
              "is not a broken guarantee; a conclusion or a re-derived block that fails with "
              "every premise met is a violation):", ""]
    lines += [f"- {k}: {v['runs']}, {_rate(v['runs'] / judged if judged else None, v['wilson95'])}"
              for k, v in summary["readings"].items()]
    lines += ["", "| claim | role | pass | fail | n/a | pass rate [Wilson 95 %] | worst margin "
              "| worst run |", "|---|---|---|---|---|---|---|---|"]
    for cid, e in summary["claims"].items():
        margin = "—" if e["worst_margin"] is None else f"{e['worst_margin']:.4g}"
        role = "premise" if is_premise(cid) else "conclusion"
        lines.append(f"| `{cid}` | {role} | {e['passed']} | {e['failed']} | {e['na']} | "
                     f"{_rate(e['pass_rate'], e['wilson95'])} | {margin} | {e['worst_run']} |")
    failing = [r for r in records if r["status"] != "ok"]
    if failing:
        lines += ["", "## Runs that did not pass", "",
                  "| run | key | status | message | overrides |", "|---|---|---|---|---|"]
        for r in failing:
            message = (r["message"].strip().splitlines() or [""])[0].replace("|", "\\|")
            lines.append(f"| {r['index']} | `{r['key']}` | {r['status']} | {message} | "
                         f"`{' '.join(r['overrides'])}` |")
    return "\n".join(lines) + "\n"


def breakdown_by_draw(records: list[dict], draws) -> str:
    """Where the runs fail: for each drawn field (FIELD, low, high), the barrier's and all
    claims' pass rates (Wilson 95 %) among runs whose level — the largest |value| drawn for
    the field — is below, or at and above, half the largest possible level."""
    lines = ["| drawn field | level | runs | barrier holds [Wilson 95 %] | "
             "every claim holds [Wilson 95 %] |", "|---|---|---|---|---|"]
    for field, low, high in draws:
        mid = 0.5 * max(abs(low), abs(high))
        levels = [(r, max(abs(v) for v in draw_values(r, field) or [0.0])) for r in records]
        for label, group in ((f"< {mid:.3g}", [r for r, v in levels if v < mid]),
                             (f">= {mid:.3g}", [r for r, v in levels if v >= mid])):
            n = len(group)
            barrier = sum(r["claims"].get(BARRIER, {}).get("status") == "pass" for r in group)
            ok = sum(r["status"] == "ok" for r in group)
            lines.append(f"| `{field}` | {label} | {n} | "
                         f"{_rate(barrier / n if n else None, wilson_interval(barrier, n))} | "
                         f"{_rate(ok / n if n else None, wilson_interval(ok, n))} |")
    return "\n".join(lines) + "\n"


def write_csv(records: list[dict], path: Path) -> None:
    """One row per run: index, key, status, wall time, failed claims, message, overrides."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "key", "status", "wall_time_s", "failed_claims", "message",
                    "overrides"])
        for r in records:
            failed = [c for c, v in r["claims"].items() if v["status"] == "fail"]
            w.writerow([r["index"], r["key"], r["status"], f"{r['wall_time_s']:.1f}",
                        " ".join(failed), (r["message"].strip().splitlines() or [""])[0],
                        " ".join(r["overrides"])])


def plot_margins(summary: dict, path: Path) -> Path:
    """Histograms of the margin of the barrier (first, larger) and of every claim with a
    numeric margin; runs whose barrier broke (no margin) are counted in the barrier's title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    claims = {cid: e for cid, e in summary["claims"].items() if e["margins"]}
    others = [cid for cid in claims if cid != BARRIER]
    cols = 5
    rows = 2 + math.ceil(len(others) / cols)
    fig = plt.figure(figsize=(3.2 * cols, 2.4 * rows), constrained_layout=True)
    grid = fig.add_gridspec(rows, cols)
    if BARRIER in summary["claims"]:
        b = summary["claims"][BARRIER]
        ax = fig.add_subplot(grid[:2, :])
        if b["margins"]:
            ax.hist(b["margins"], bins=max(10, min(60, len(b["margins"]) // 5)),
                    color="tab:red")
        ax.axvline(0.0, color="k", lw=1)
        broken = summary["statuses"].get("barrier_broken", 0)
        ax.set_title(f"barrier margin k_d − max‖z1‖ [rad]: {len(b['margins'])} runs"
                     + (f", {broken} broken (no margin)" if broken else ""))
        ax.set_ylabel("runs")
    for i, cid in enumerate(others):
        ax = fig.add_subplot(grid[2 + i // cols, i % cols])
        margins = claims[cid]["margins"]
        lo, hi = min(margins), max(margins)
        pad = 0.0 if hi > lo else max(abs(lo) * 0.05, 1e-12)  # all equal: a visible bar
        ax.hist(margins, bins=20, range=(lo - pad, hi + pad), color="tab:blue")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(cid, fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"Claim margins over {summary['runs']} runs (≥ 0 holds)")
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path

"""The report of ``drake-exo verify``: ``verification.json``, ``verification.md`` and plots of a
``Verification``, written atomically into a report folder; and ``run_verification``, the
command itself (read a results folder, verify it, write the report, exit 1 on a failed
claim)."""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from drake_exo.config_io import COMMAND_LINE, ConfigError
from drake_exo.results.folder import StagedFolder, check_output_folder
from drake_exo.results.reader import load_results
from drake_exo.results.writer import ResultsWriter, summarize
from drake_exo.verification.claims import Verification
from drake_exo.verification.consistency import summary_claims
from drake_exo.verification.reshaping import FINE_TOLERANCE, SETTLE_TOLERANCE
from drake_exo.verification.verify import verify

__all__ = ["plot", "run_verification", "to_json", "to_markdown", "write_and_verify",
           "write_report"]


def run_verification(results: Path, out: Path | None = None, plots: bool = True,
                     overwrite: bool = False) -> int:
    """Verifies a results folder; writes OUT/verification.json, verification.md and plots
    (default OUT = RESULTS/verification, replaced each time). An explicit ``out`` follows
    the rules of ``results.folder`` (``overwrite`` to replace an earlier report). Returns 0
    if every claim passes, else 1."""
    results = Path(results)
    default = out is None
    out = results / "verification" if default else out
    scenario, signals, summary = load_results(results, with_summary=True)
    try:
        target = Path(out).expanduser().resolve()
    except (RuntimeError, OSError):  # a loop of links, ~nosuchuser: worded below
        target = None
    if target == results.resolve():  # a folder above it: the rules below refuse it
        raise ConfigError(COMMAND_LINE, "--out", f"{out} would replace the results folder "
                          f"{results} being verified; name a new folder")
    # Links resolved; only an earlier report is replaced (a results folder or a campaign
    # that RESULTS/verification or --out points to is refused, untouched).
    check_output_folder(out, overwrite or default, kind="verification")
    with StagedFolder(out, "verification", overwrite=overwrite or default) as folder:
        v = verify(scenario, signals)
        v.claims += summary_claims(scenario, signals, summary, str(results / "summary.json"))
        _write_files(v, results, folder.path, plots,
                     f"{Path(str(summary['scenario'].get('source', ''))).stem}: "
                     f"{summary['scenario'].get('description', '')} ({results})"
                     if isinstance(summary.get("scenario"), dict) else str(results))
    out = folder.out
    failed = [c for c in v.claims if c.status == "fail"]
    for c in failed:
        print(f"FAILED {c.id}: {c.statement}: {c.measured!r} {c.relation} {c.bound!r} "
              f"({c.equation}) {c.detail}")
    print(f"{len(v.claims) - len(failed)}/{len(v.claims)} claims hold or are n/a; "
          f"report in {out}")
    return 0 if v.passed else 1


def to_json(v: Verification, results: Path) -> str:
    """verification.json text."""
    def clean(x):
        if isinstance(x, dict):
            return {k: clean(y) for k, y in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(y) for y in x]
        if isinstance(x, (np.floating, float)):
            return float(x) if np.isfinite(x) else None
        if isinstance(x, np.integer):
            return int(x)
        return x

    return json.dumps(clean(dict(results=str(results), passed=v.passed,
                                 claims=[c.as_dict() for c in v.claims],
                                 quantities=v.quantities)), indent=2, allow_nan=False)


def _fmt(x) -> str:
    if x is None:
        return "—"
    return f"{x:.4g}"


def to_markdown(v: Verification, results: Path) -> str:
    """verification.md: one table row per claim, then the constants of (63)-(64)."""
    q = v.quantities
    lines = [f"# Verification of {results}", "",
             f"**{'PASS' if v.passed else 'FAIL'}**: "
             f"{sum(c.status == 'pass' for c in v.claims)} pass, "
             f"{sum(c.status == 'fail' for c in v.claims)} fail, "
             f"{sum(c.status == 'n/a' for c in v.claims)} n/a.", "",
             "| claim | status | measured | bound | margin | equation | statement / detail |",
             "|---|---|---|---|---|---|---|"]
    for c in v.claims:
        text = c.statement + (f" — {c.detail}" if c.detail else "")
        text = text.replace("|", r"\|")  # a literal | inside a Markdown table cell
        lines.append(f"| `{c.id}` | {c.status.upper()} | {_fmt(c.measured)} {c.unit} | "
                     f"{c.relation} {_fmt(c.bound)} | {_fmt(c.margin)} | {c.equation} | "
                     f"{text} |")
    lines += ["", "## Constants", ""]
    if "kappa" in q:
        lines.append("κ (63): " + ", ".join(f"{k} = {_fmt(x)}" for k, x in q["kappa"].items()))
        lines.append("")
        lines.append("Z (64): " + ", ".join(f"{k} = {_fmt(x)}" for k, x in q["Z"].items()))
        lines.append("")
        b = q["bounds_estimated"]
        lines.append(f"Unknown bounds of (64), estimated from the signals: {b['how']}: "
                     f"f* = {_fmt(b['f_star'])}, f_M* = {_fmt(b['f_M_star'])}, "
                     f"ε_d* = {_fmt(b['eps_d_star'])}, ‖K_a‖ = {_fmt(b['norm_K_a'])}.")
        lines.append("")
        lines.append(f"λmin(M) = {_fmt(q['lambda_min_M'])}, λmax(M) = "
                     f"{_fmt(q['lambda_max_M'])} kg·m² (true plant); V3(0) = "
                     f"{_fmt(q['V3_0'])}, max V3 = {_fmt(q['V3_max'])}, D1 = "
                     f"{_fmt(q.get('D1'))}; actuators saturated on "
                     f"{100 * q['saturated_fraction']:.1f} % of the samples.")
        lines += ["", "W* fits (ground truth, controller's lattices):", ""]
        for n, st in q["fits"].items():
            lines.append(f"- {n}: relative RMS ε {_fmt(st['relative_rms'])}, RMS "
                         f"{_fmt(st['rms'])}, max {_fmt(st['max_abs'])}, ‖W*‖ "
                         f"{_fmt(st['norm_W'])} ({st['samples']} samples, {st['nodes']} nodes)")
    pr = q.get("proof") or {}
    if pr:
        lines += ["", "Proof steps (slacks and terms not claimed): " + ", ".join(
            f"{k} = {_fmt(x)}" for k, x in pr.items()) + ". `young_min_slack`: the smallest "
            "slack of the four Young inequalities of (60) -> (62) (>= 0 by construction); "
            "`paper_K1_step_worst`: z1ᵀK1z1 − 2λmin(K1)V1 (< 0: the step fails with the "
            "paper's κ term); `surrogate_uncancelled_max`: K_d(f̃ − f̃_surrogate)ᵀW̃_dᵀS_d; "
            "`smooth_sign_excess_max`: −z2ᵀK_r tanh(z2/ε) + z2ᵀε (> 0 where the smooth sign "
            "is weaker than (61) needs); `norm_I_minus_Minv_max`: ‖I − M⁻¹‖ of K_a (59)."]
    p = q.get("pdnn", {})
    if p:
        lines += ["", f"PDNN: λ = {_fmt(p['lambda_'])} 1/s, ρ = σ_min(H)² = {_fmt(p['rho'])}, "
                  f"λρ = {_fmt(p['lambda_rho'])} 1/s, exact linear rate "
                  f"{_fmt(p['linear_rate'])} 1/s, 1e-4 time {_fmt(p['fine_time'])} s.", "",
                  "| t_i [s] | length [s] | gap at T_s | max gap after T_s | max gap after "
                  "1e-4 time | gap at end | r(end)/r(t_i) | rate [1/s] |",
                  "|---|---|---|---|---|---|---|---|"]
        for w in p["windows"]:
            lines.append(f"| {w['t_i']:.2f} | {w['length']:.2f} | "
                         f"{_fmt(w['gap_at_settling_time'])} | {_fmt(w['gap_after_settling'])}"
                         f" | {_fmt(w['gap_after_fine'])} | {_fmt(w['gap_end'])} | "
                         f"{_fmt(w['residual_end'] / w['residual_start'])} | "
                         f"{_fmt(w['rate'])} |")
    return "\n".join(lines) + "\n"


def plot(v: Verification, out: Path, title: str = "") -> list[Path]:
    """barrier.png, lyapunov.png, pdnn.png; ``title`` (the scenario) heads each. Fixed
    margins, not ``tight_layout`` (which renders each figure once more: 1.3 s of verify)."""
    paths = []
    b = v.series["barrier"]
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(b["t"], b["z1_norm"], label="‖z1‖")
    ax.axhline(b["k_d"], color="r", ls="--", label="k_d (32)")
    ax.set(xlabel="t [s]", ylabel="rad", title="Theorem 5: barrier")
    ax.legend()
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.16, top=0.82)
    paths.append(out / "barrier.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    L = v.series["lyapunov"]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for name in ("V1", "V2", "V3"):
        a1.semilogy(L["t"], np.maximum(L[name], 1e-12), label=name)
    if "comparison" in L:
        a1.semilogy(L["t"], L["comparison"], "k--",
                    label=r"$(V_3(0) - Z/\kappa)\,e^{-\kappa t} + Z/\kappa$ (66)")
    a1.set(ylabel="V", title="Lyapunov functions (32), (38), (54)")
    a1.legend(fontsize=8, ncol=2, framealpha=0.9)
    a2.plot(L["t"], L["V3dot"])
    a2.set(ylabel=r"$\dot V_3$ [1/s]",
           title=r"$\dot V_3$, the derivative of the logged $V_3$ (not the formula under test)")
    # The bound −κV3 + Z sits orders of magnitude above V̇3 (README, "Verification"): on V̇3's
    # axis it is off scale, so (62) gets its own panel, the slack −κV3 + Z − V̇3 against 0.
    if np.isfinite(L["kappa"]) and np.all(np.isfinite(L["V3"])):
        slack = L["Z"] - L["kappa"] * L["V3"] - L["V3dot"]
        a3.plot(L["t"], slack, "g", label=r"slack $-\kappa V_3 + Z - \dot V_3$")
        a3.axhline(0.0, color="r", ls="--", lw=1, label="(62) fails below")
        top = float(np.nanmax(slack, initial=0.0))
        a3.set_ylim(min(float(np.nanmin(slack, initial=0.0)), 0.0) - 0.05 * abs(top),
                    1.1 * max(top, 0.0) + 1e-12)
        a3.set_title(rf"(62): $\dot V_3 \leq -\kappa V_3 + Z$; min slack "
                     rf"{np.nanmin(slack):.3g} 1/s")
        a3.legend(fontsize=8, loc="center right")
    else:
        a3.set_title("(62): κ or V3 not finite, slack not shown")
    a3.set(xlabel="t [s]", ylabel="slack [1/s]")
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.06, top=0.92, hspace=0.3)
    paths.append(out / "lyapunov.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    P = v.series["pdnn"]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for w in P["windows"]:
        sel = (P["t"] > w["t_i"] + 1e-9) & (P["t"] <= w["t_i"] + w["length"] + 1e-9)
        ax.semilogy(P["t"][sel] - w["t_i"], np.maximum(P["gap"][sel], 1e-12), lw=1,
                    label=rf"gap, $t_i$ = {w['t_i']:.2f} s")
    tt = np.linspace(0.0, max([w["length"] for w in P["windows"]], default=1.0), 50)
    ax.semilogy(tt, np.exp(-P["linear_rate"] * tt), "k:",
                label=r"$e^{-\lambda r t}$, $r$ = slowest rate of $(I+H^T)H$")
    ax.semilogy(tt, np.exp(-P["lambda_rho"] * tt), "k--",
                label=r"$e^{-\lambda \rho t}$ (Theorem 3)")
    ax.axhline(SETTLE_TOLERANCE, color="r", lw=0.8)
    ax.axhline(FINE_TOLERANCE, color="r", lw=0.8)
    ax.axvline(P["settling_time"], color="g", lw=0.8)
    ax.axvline(P["fine_time"], color="g", lw=0.8)
    ax.set(xlabel=r"$t - t_i$ [s]", ylabel="relative gap", title="Theorem 3: PDNN (27)",
           ylim=(1e-7, 2))
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.14, top=0.84)
    paths.append(out / "pdnn.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _write_files(v: Verification, results: Path, out: Path, plots: bool,
                 title: str = "") -> None:
    (out / "verification.json").write_text(to_json(v, results))
    (out / "verification.md").write_text(to_markdown(v, results))
    if plots:
        plot(v, out, title)


def write_and_verify(result, folder: Path) -> Verification:
    """Writes ``result`` (a `simulation.RunResult`) as the results folder ``folder``,
    verifies it as ``drake-exo verify`` would (from the folder, not from memory) and writes
    the report without plots into ``folder/verification``: one run of a campaign or of the
    mutation study."""
    writer = ResultsWriter(folder)
    writer.write(result, summarize(result))
    writer.commit()
    scenario, signals = load_results(Path(folder))
    v = verify(scenario, signals)
    write_report(v, Path(folder), Path(folder) / "verification", plots=False)
    return v


def write_report(v: Verification, results: Path, out: Path, plots: bool = True,
                 overwrite: bool = True) -> Path:
    """Writes the report into ``out`` atomically (``results.folder.StagedFolder``): an earlier
    report of ours there is replaced (unless ``overwrite`` is False), anything else is
    refused."""
    with StagedFolder(out, "verification", overwrite=overwrite) as folder:
        _write_files(v, results, folder.path, plots)
    return folder.out

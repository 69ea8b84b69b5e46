"""The near-miss benchmark's report: Markdown and PNG from the windows and their IRR scores.

    irr-jax nearmiss --out data/nm ... --policy assets/policies/visual_pi0 --bank positive=BANK --report docs/results/nm
    write_report(windows, summary["irr"], scores, "docs/results/nm", command="irr-jax nearmiss ...")

Writes OUT/report.md (per category and bank: windows, verified successes, failures accepted with the FPR's Wilson
95 % interval, successes accepted; the AUC of r_T over all windows; the command), OUT/fpr_bars.png (FPR per category
and bank with Wilson intervals, and sensitivity where a category has successes), OUT/roc.png (ROC of r_T over all
windows, one curve per bank, each bank's eta marked) and OUT/grid.png (the last window frame of up to `per_row`
windows per category: failures for near-miss categories, successes for all-success ones, labelled by the
simulator). `scores` comes from `score_irr(..., scores_out=scores)`.
"""

from __future__ import annotations

import pathlib

import numpy as np

from irr_jax.rewards.metrics import roc_curve
from irr_jax.stats import wilson_interval


def _cell(k: int, n: int) -> str:
    return f"{k}/{n}" if n else "—"


def _accepted(windows: dict, scores: dict, bank: str, category: str) -> tuple[int, int, int, int]:
    """(failures accepted, failures, successes accepted, successes) of one category under one bank's eta."""
    y = windows[category]["success"].astype(bool)
    r, eta = scores[bank][category]
    acc = r >= eta
    return int((acc & ~y).sum()), int((~y).sum()), int((acc & y).sum()), int(y.sum())


def report_table(windows: dict, irr: dict, scores: dict) -> list[str]:
    """The Markdown table: one row per category, per bank 'failures accepted (Wilson) · successes accepted'."""
    banks = list(scores)
    head = "| category | windows | verified successes | " + " | ".join(
        f"{b}: failures accepted (FPR, Wilson 95 %) · successes accepted" for b in banks) + " |"
    lines = [head, "| --- | ---: | ---: | " + " | ".join("---:" for _ in banks) + " |"]
    for c in irr["categories"]:
        cells = []
        for b in banks:
            acc_f, f, acc_s, s = _accepted(windows, scores, b, c)
            lo, hi = wilson_interval(acc_f, f) if f else (0.0, 0.0)
            fpr = f"{_cell(acc_f, f)} ({100 * acc_f / f:.0f} %, {100 * lo:.1f}–{100 * hi:.1f})" if f else "—"
            cells.append(f"{fpr} · {_cell(acc_s, s)}")
        lines.append(f"| {c.replace('_', ' ')} | {f + s} | {s} | " + " | ".join(cells) + " |")
    def with_ci(value, ci):
        return f"{value:.3f}" + (f" ({ci[0]:.3f}–{ci[1]:.3f})" if ci else "")

    aucs = " · ".join(f"{b} {with_ci(irr[f'{b}_auc'], irr.get(f'{b}_auc_ci95'))}" for b in banks
                      if irr.get(f"{b}_auc") is not None)
    lines += ["", f"AUC of r_T over all {sum(len(w['success']) for w in windows.values())} windows (95 % bootstrap "
              f"interval over windows): {aucs or '—'}."]
    for b in banks:  # the controls: the same layouts with the cube taken out or moved onto the table
        for c, p in irr.get(f"{b}_paired", {}).items():
            same = f", the same decision on {100 * p['same_decision']:.0f} % of layouts" if "same_decision" in p else ""
            lines.append(f"Control {c} ({b}): r_T of the success minus r_T without the cube in place, over "
                         f"{p['pairs']} layouts: median {p['median']:+.3f} (the successes' spread: "
                         f"{p['success_r_T_std']:.3f}); higher with the cube on {100 * p['success_scores_higher']:.0f} "
                         f"%{same}: {'moves with the object' if p['moves_with_object'] else 'BLIND to the object'}.")
    tasks = sorted({t for b in banks for t in irr.get(f"{b}_auc_by_task", {})}, key=int)
    for t in tasks:  # within one task: the ranking a task's own bank is judged by
        per = " · ".join(f"{b} {with_ci(irr[f'{b}_auc_by_task'][t], irr.get(f'{b}_auc_by_task_ci95', {}).get(t))}"
                         for b in banks if t in irr.get(f"{b}_auc_by_task", {}))
        lines.append(f"AUC within task {t}'s windows: {per}.")
    return lines


def write_report(windows: dict, irr: dict, scores: dict, out, command: str = "", per_row: int = 6) -> pathlib.Path:
    """Write report.md, fpr_bars.png, roc.png and grid.png into `out` (created); returns out/report.md."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not scores:
        raise ValueError("write_report needs the per-window scores: score_irr(..., scores_out=scores)")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cats, banks = list(irr["categories"]), list(scores)

    fig, (ax_f, ax_s) = plt.subplots(2, 1, figsize=(max(6.0, 0.7 * len(cats)), 6.5), sharex=True)
    width = 0.8 / len(banks)
    for j, b in enumerate(banks):
        x = np.arange(len(cats)) + (j - (len(banks) - 1) / 2) * width
        for ax, key, sel in ((ax_f, "fpr", False), (ax_s, "sensitivity", True)):
            vals, errs = [], [[], []]
            for c in cats:
                acc_f, f, acc_s, s = _accepted(windows, scores, b, c)
                k, n = (acc_s, s) if sel else (acc_f, f)
                v = k / n if n else np.nan
                lo, hi = wilson_interval(k, n) if n else (np.nan, np.nan)
                vals.append(v)
                errs[0].append(max(v - lo, 0.0) if n else 0.0)  # >= 0: Wilson's bounds can round past v
                errs[1].append(max(hi - v, 0.0) if n else 0.0)
            ax.bar(x, vals, width, yerr=errs, capsize=2, label=b)
            ax.set_ylabel(f"{key} (Wilson 95 %)")
            ax.set_ylim(0, 1.05)
    ax_f.axhline(0.02, color="k", lw=0.8, ls="--")
    ax_f.text(len(cats) - 0.5, 0.03, "2 %", fontsize=7, ha="right")
    ax_s.axhline(0.9, color="k", lw=0.8, ls="--")
    ax_s.set_xticks(np.arange(len(cats)), [c.replace("_", " ") for c in cats], rotation=40, ha="right", fontsize=8)
    ax_f.legend(fontsize=7)
    ax_f.set_title("positive-only IRR per near-miss category: failures accepted (top), successes accepted (bottom)",
                   fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fpr_bars.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    y = np.concatenate([windows[c]["success"] for c in cats]).astype(bool)
    for b in banks:
        r = np.concatenate([scores[b][c][0] for c in cats])
        eta = np.concatenate([scores[b][c][1] for c in cats])
        fpr, tpr, _ = roc_curve(r, y)
        auc = irr.get(f"{b}_auc")
        line = ax.plot(fpr, tpr, label=f"{b} (AUC {auc:.3f})" if auc is not None else b)[0]
        acc = r >= eta
        if (~y).any() and y.any():
            ax.plot([acc[~y].mean()], [acc[y].mean()], "o", color=line.get_color())
    ax.plot([0, 1], [0, 1], color="0.7", lw=0.8)
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("sensitivity")
    ax.set_title("ROC of r_T over all windows (dot: the bank's eta)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "roc.png", dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(len(cats), per_row, figsize=(1.4 * per_row, 1.45 * len(cats)), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for i, c in enumerate(cats):
        y = windows[c]["success"].astype(bool)
        pick = np.where(y if y.mean() > 0.9 else ~y)[0][:per_row]  # near misses show failures
        for k, e in enumerate(pick):
            ax = axes[i, k]
            ax.imshow(windows[c]["images"][e, -1])
            ax.set_title("success" if y[e] else "failure", fontsize=6)
        axes[i, 0].text(-0.1, 0.5, c.replace("_", " "), fontsize=7, ha="right", va="center",
                        transform=axes[i, 0].transAxes)
    fig.suptitle("last window frame per category (labels from the simulator)", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "grid.png", dpi=55)
    plt.close(fig)

    lines = ["# Near-miss benchmark: IRR per category, one column per bank (its τ and η as the bank holds them)", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += report_table(windows, irr, scores)
    lines += ["", "![FPR and sensitivity per category](fpr_bars.png)", "", "![ROC](roc.png)", "",
              "![last window frames](grid.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path

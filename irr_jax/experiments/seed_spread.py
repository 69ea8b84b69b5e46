"""RQ2 across training seeds: one condition (a reward) run with several learner seeds, summarized together.

`rq2_report` groups its runs by name: `--run oracle=runs/o_s0 --run oracle=runs/o_s1 ...` are two seeds of one
condition. For each condition with more than one run this gives, on the evaluation layouts (each run's one final
report), the selected and final combined controllers' success per seed, their mean and sample standard deviation
over seeds, the pooled count with its Wilson interval, each seed's exact paired test against the base (the same
layouts and base-noise seeds: `irr_jax.stats.paired_exact_test`), and the mean validation curve with the seeds'
range. Against the oracle condition with the same residual inputs: the ratio of mean gains over the base at the same
env steps.
"""

from __future__ import annotations

import numpy as np

from irr_jax.stats import p_text, paired_exact_test, wilson_interval

_EVALS = ("selected_eval", "final_eval")


def group_runs(runs: list[tuple[str, list[dict], dict]]) -> dict[str, list[tuple[list[dict], dict]]]:
    """name -> [(progress rows, summary), ...] in the order given."""
    groups: dict[str, list] = {}
    for name, rows, summary in runs:
        groups.setdefault(name, []).append((rows, summary))
    return groups


def validation_rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r.get("success") is not None]


def validation_curve(rows: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(env steps, wall s, success) of the validation evaluations (the first is the base alone)."""
    pts = validation_rows(rows)
    return (np.array([r["env_steps"] for r in pts], float), np.array([r["wall_s"] for r in pts], float),
            np.array([r["success"] for r in pts], float))


def mean_curve(members: list[tuple[list[dict], dict]]) -> dict:
    """The seeds' validation success at the env steps all of them logged: mean, min and max per point."""
    curves = [validation_curve(rows)[::2] for rows, _ in members]  # (env steps, success)
    common = sorted(set.intersection(*(set(s.tolist()) for s, _ in curves)))
    at = np.array([[succ[list(steps).index(x)] for x in common] for steps, succ in curves])
    return {"env_steps": [int(x) for x in common], "mean": at.mean(0).tolist(), "min": at.min(0).tolist(),
            "max": at.max(0).tolist()}


def _on_gpu(summary: dict) -> bool:
    """Whether the run's summary names an accelerator (its `device`), where the base's floating point may differ
    from run to run."""
    return str(summary.get("device", "cpu")).lower() not in ("cpu", "")


def condition_summary(name: str, members: list[tuple[list[dict], dict]]) -> dict:
    """Seed spread and pooled counts of one condition on the evaluation layouts (summaries without a final
    report count only in the validation curve)."""
    seeds = []
    for rows, summ in members:
        row = {"seed": summ.get("seed"), "env_steps": summ.get("env_steps", validation_curve(rows)[0][-1]),
               "wall_s": summ.get("wall_s")}
        base = summ.get("base_eval")
        for key in _EVALS:
            if key in summ:
                ev = summ[key]
                row[key] = {k: ev[k] for k in ("successes", "episodes", "success_rate") if k in ev}
                if "step" in ev:
                    row[key]["step"] = ev["step"]
                if base is not None and "outcomes" in ev and "outcomes" in base:
                    row[key]["paired_vs_base"] = paired_exact_test(base["outcomes"], ev["outcomes"])
        if base is not None:
            row["base_eval"] = {k: base[k] for k in ("successes", "episodes", "success_rate")}
        seeds.append(row)
    out = {"condition": name, "runs": len(members), "seeds": seeds, "validation": mean_curve(members)}
    bases = [(s["base_eval"]["successes"], s["base_eval"]["episodes"]) for s in seeds if "base_eval" in s]
    if len(set(bases)) > 1 and not all(_on_gpu(summ) for _, summ in members):
        # on a CPU every run reports the same base on the same layouts and seeds: a mismatch is a bug
        raise ValueError(f"condition {name!r}: the runs' base evaluations differ ({sorted(set(bases))}): not the same "
                         "layouts or base-noise seeds")
    for key in _EVALS:
        have = [s for s in seeds if key in s]
        if len(have) < 2:
            continue
        rates = np.array([s[key]["success_rate"] for s in have])
        k, n = sum(s[key]["successes"] for s in have), sum(s[key]["episodes"] for s in have)
        agg = {"seeds": len(have), "mean": float(rates.mean()), "sd": float(rates.std(ddof=1)),
               "min": float(rates.min()), "max": float(rates.max()), "pooled_successes": k,
               "pooled_episodes": n, "pooled_wilson95": list(wilson_interval(k, n))}
        if all("base_eval" in s for s in have):  # each seed against its own run's base: paired, layout by layout
            own = np.array([s["base_eval"]["success_rate"] for s in have])
            agg["gain_mean"] = float((rates - own).mean())
            agg["seeds_better_than_base"] = int((rates > own).sum())
        out[key] = agg
    if bases:
        bk, bn = (sum(b[0] for b in bases), sum(b[1] for b in bases)) if len(set(bases)) > 1 else bases[0]
        out["base_eval"] = {"successes": bk, "episodes": bn, "success_rate": bk / bn,
                            "wilson95": list(wilson_interval(bk, bn))}
        if len(set(bases)) > 1:  # pooled over the runs, each seed's gain against its own run's base
            out["base_eval"]["per_run"] = [f"{k}/{n}" for k, n in bases]
            out["base_eval"]["note"] = ("the base's evaluation differs between runs on a GPU (its floating point "
                                        "is not reproducible from process to process, and a closed loop amplifies "
                                        "the rounding); each seed's gain is against its own run's base")
    return out


def gain_ratio_over_seeds(cond: dict, oracle: dict) -> dict:
    """Mean gain over the base of a condition against the oracle condition's, per evaluation (selected, final),
    and on validation at the last env steps both curves logged."""
    out = {}
    for key in _EVALS:
        if key in cond and key in oracle and "gain_mean" in cond[key]:
            g, o = cond[key]["gain_mean"], oracle[key]["gain_mean"]
            out[key] = {"gain": g, "oracle_gain": o, "ratio": g / o if o > 0 else None}
    vc, vo = cond["validation"], oracle["validation"]
    common = sorted(set(vc["env_steps"]) & set(vo["env_steps"]))
    if common:
        x = common[-1]
        g = vc["mean"][vc["env_steps"].index(x)] - vc["mean"][0]
        o = vo["mean"][vo["env_steps"].index(x)] - vo["mean"][0]
        out["validation"] = {"env_steps": x, "gain": g, "oracle_gain": o, "ratio": g / o if o > 0 else None}
    return out


def seeds_markdown(conds: list[dict]) -> list[str]:
    """The seed table's Markdown lines."""
    lines = ["", "## Across training seeds (evaluation layouts, each seed's one final report)", "",
             "| condition | residual inputs | seeds | selected: mean ± sd (min–max) | pooled (Wilson 95 %) | "
             "final: mean ± sd | base | seeds above base | paired p per seed (selected vs base) |",
             "| --- | --- | ---: | --- | --- | --- | --- | ---: | --- |"]
    for c in conds:
        sel, fin, base = c.get("selected_eval"), c.get("final_eval"), c.get("base_eval")
        if sel is None:
            continue
        tests = [s["selected_eval"]["paired_vs_base"] for s in c["seeds"]
                 if "paired_vs_base" in s.get("selected_eval", {})]
        ps = ", ".join(f"{t['improved']}↑{t['worsened']}↓ {p_text(t['p_value'], sep='')}" for t in tests)
        lo, hi = sel["pooled_wilson95"]
        lines.append(
            f"| {c['condition']} | {c.get('inputs') or '—'} | {sel['seeds']} | "
            f"{100 * sel['mean']:.1f} ± {100 * sel['sd']:.1f} "
            f"({100 * sel['min']:.0f}–{100 * sel['max']:.0f}) | {sel['pooled_successes']}/{sel['pooled_episodes']} "
            f"({100 * lo:.1f}–{100 * hi:.1f}) | "
            + (f"{100 * fin['mean']:.1f} ± {100 * fin['sd']:.1f}" if fin else "—") + " | "
            + (f"{100 * base['success_rate']:.1f} %" if base else "—")
            + (f" (per run: {', '.join(base['per_run'])})" if base and "per_run" in base else "")
            + f" | {sel.get('seeds_better_than_base', '—')} | {ps or '—'} |")
    ratios = [c for c in conds if "gain_vs_oracle" in c]
    if ratios:
        lines += ["", "Gain over the base against the oracle condition's with the same residual inputs (mean over "
                  "seeds, same env steps):", ""]
        for c in ratios:
            parts = []
            for key, label in (("selected_eval", "selected"), ("final_eval", "final"), ("validation", "validation")):
                g = c["gain_vs_oracle"].get(key)
                if g:
                    r = "n/a" if g["ratio"] is None else f"{g['ratio']:.2f}"
                    parts.append(f"{label} {100 * g['gain']:+.1f} / {100 * g['oracle_gain']:+.1f} points = {r}")
            ref = f" (against {c['oracle_condition']})" if c.get("oracle_condition") else ""
            lines.append(f"- **{c['condition']}**{ref}: " + "; ".join(parts))
    return lines

"""RQ2's report from the residual runs' own logs: learning curves, the gain over the base, IRR's agreement.

    irr-jax report --run oracle=runs/cpu --run irr=runs/irr_cpu --out docs/results/rq2_cpu

Each --run is NAME=DIR (an `irr-jax train --out` directory: progress.jsonl and summary.json) or
NAME=FILE.jsonl (a progress log; a summary.json of the same stem, `X_progress.jsonl` -> `X_summary.json`, is read if
present). Each run's gain ratio and reward cost are taken against the oracle run (reward `oracle` in its
config.json, or named `oracle`; the same learner seed where there is one, else the first) with the same residual
inputs (config.json's `--features` and `--feature-pooling`: privileged sim-only state, or the exportable z_t), so
privileged and exportable runs share one report and are never compared across settings. Runs that share a name are
training seeds of one condition (they must share their inputs): the report adds their spread, pooled counts and
paired tests against the base (`irr_jax.experiments.seed_spread`; OUT/seeds.png). Writes OUT/report.md,
OUT/curves.png and OUT/agreement.png (when any run logged eq. 6's decisions) and prints the table as JSON.

What each number is: validation success is the combined controller (base + residual) on the 50 validation layouts,
one base-noise seed, as logged during training (what selection saw); the evaluation-layout numbers are each run's
one final report (summary.json: pooled over its --final-seeds). The gain ratio compares, at the env steps the run
reached, its validation gain over the base with the oracle's at the same env steps (linear interpolation between
the oracle's evaluation points). Training-episode columns come from the learner's own episodes (exploration
noise included): verified successes, the mean terminal reward (r_T: eq. 5 for IRR, 0/1 for the oracle), and for
IRR the eq. 6 decisions ŷ = [r_T >= eta] against verified success (false positives: accepted failures).
"""

from __future__ import annotations

import collections
import json
import pathlib

import numpy as np

from irr_jax.experiments.reward_preparation import load_preparation, preparation_markdown
from irr_jax.experiments.seed_spread import (
    condition_summary,
    gain_ratio_over_seeds,
    group_runs,
    seeds_markdown,
    validation_curve,
    validation_rows,
)
from irr_jax.stats import wilson_interval


def load_run(spec: str) -> tuple[str, list[dict], dict]:
    """NAME=PATH -> (name, progress rows, summary or {})."""
    if "=" not in spec:
        raise ValueError(f"--run must be NAME=PATH, got {spec!r}")
    name, path = spec.split("=", 1)
    p = pathlib.Path(path)
    if p.is_dir():
        prog, summ = p / "progress.jsonl", p / "summary.json"
    else:
        prog = p
        summ = p.with_name(p.name.replace("progress.jsonl", "summary.json"))
    if not prog.is_file():
        raise FileNotFoundError(f"run {name!r}: no progress log at {prog}")
    rows = [json.loads(line) for line in prog.read_text().splitlines() if line.strip()]
    if not rows or "success" not in rows[0]:
        raise ValueError(f"run {name!r}: {prog} does not start with the base policy's validation row")
    summary = json.loads(summ.read_text()) if summ.is_file() and summ != prog else {}
    config = prog.with_name("config.json")
    if p.is_dir() and config.is_file():  # the learner seed (seed table), reward and residual inputs (references)
        flags = json.loads(config.read_text()).get("flags", {})
        summary.setdefault("seed", flags.get("seed"))
        if flags.get("reward") is not None:
            summary.setdefault("reward", flags["reward"])
        summary.setdefault("inputs", residual_inputs(flags))
        summary.setdefault("preparation", load_preparation(p, flags))
    return name, rows, summary


def residual_inputs(flags: dict) -> str | None:
    """What the residual read, from a run's `irr-jax train` flags: 'privileged' (sim-only state) or
    'exportable: z_t POOLING' (the image embedding that goes to hardware); None when the flags do not say."""
    features = flags.get("features")
    if features is None:
        return None
    if features == "privileged":
        return "privileged"
    return f"exportable: z_t {flags.get('feature_pooling') or 'default'}" if features == "image" else str(features)


def is_oracle(name: str, summary: dict) -> bool:
    return summary.get("reward", name) == "oracle"


def oracle_for(summary: dict, runs: list[tuple[str, list[dict], dict]]):
    """The oracle run with the same residual inputs as `summary`'s run (the same learner seed where there is one,
    else the first), or None."""
    same = [(n, r, s) for n, r, s in runs if is_oracle(n, s) and s.get("inputs") == summary.get("inputs")]
    return next((o for o in same if o[2].get("seed") == summary.get("seed")), same[0] if same else None)


def validation_wilson(rows: list[dict]) -> np.ndarray:
    """[n, 2]: the Wilson 95 % interval the learner logged with each validation evaluation."""
    return np.array([r["wilson95"] for r in validation_rows(rows)], float)


def epoch_rows(rows: list[dict]) -> list[dict]:
    """The training epochs' rows of a progress log (those that count the learner's own episodes)."""
    return [r for r in rows if r.get("episodes") is not None and "wall_s" in r]


def training_windows(rows: list[dict], per: int = 10) -> list[dict]:
    """The learner's own episodes summed over `per` consecutive epochs: success rate, mean r_T, eq. 6 counts."""
    ep = epoch_rows(rows)
    out = []
    for i in range(0, len(ep) - per + 1, per):
        chunk = ep[i:i + per]
        n = sum(r["episodes"] for r in chunk)
        if n == 0:
            continue
        s = sum(r.get("successes", 0) for r in chunk)
        row = {"env_steps": chunk[-1]["env_steps"], "episodes": int(n), "successes": int(s),
               "success_rate": s / n}
        if all("terminal_reward_sum" in r and r["terminal_reward_sum"] is not None for r in chunk):
            row["mean_r_T"] = sum(r["terminal_reward_sum"] for r in chunk) / n
        if all("accepted" in r for r in chunk):
            acc = sum(r["accepted"] for r in chunk)
            acc_s = sum(r["accepted_successes"] for r in chunk)
            row.update(accepted=int(acc), accepted_successes=int(acc_s), false_positives=int(acc - acc_s),
                       failures=int(n - s),
                       fpr=(acc - acc_s) / (n - s) if n > s else None, sensitivity=acc_s / s if s else None)
        out.append(row)
    return out


def epoch_cost(rows: list[dict]) -> dict | None:
    """Median wall time of a training epoch (no evaluation inside it) and its mean number of episodes."""
    dt, eps = [], []
    for prev, row in zip(rows, rows[1:], strict=False):
        if prev.get("success") is None and row.get("success") is None and prev["env_steps"] > 0:
            dt.append(row["wall_s"] - prev["wall_s"])
            eps.append(row.get("episodes", 0))
    if not dt:
        return None
    return {"epoch_s": float(np.median(dt)), "episodes_per_epoch": float(np.mean(eps)),
            "env_steps_per_epoch": float(rows[-1]["env_steps"] - rows[-2]["env_steps"])}


def gain_ratio(run: tuple[np.ndarray, np.ndarray], oracle: tuple[np.ndarray, np.ndarray]) -> dict:
    """The run's final validation gain over the base against the oracle's at the same env steps."""
    (steps, succ), (o_steps, o_succ) = run, oracle
    at = float(steps[-1])
    if at > o_steps[-1]:
        return {"env_steps": at, "note": f"the oracle's log ends at {int(o_steps[-1])} env steps"}
    base = float(succ[0])
    o_at = float(np.interp(at, o_steps, o_succ))
    gain, o_gain = float(succ[-1]) - base, o_at - float(o_succ[0])
    return {"env_steps": at, "success": float(succ[-1]), "oracle_success_interp": o_at, "gain": gain,
            "oracle_gain": o_gain, "ratio": gain / o_gain if o_gain > 0 else None}


def _add_reward_cost(cost: dict | None, oracle_cost: dict | None) -> None:
    """What the reward adds to the same learner (rendering + phi + kNN of the window frames): the run's epoch against
    the same-inputs oracle's, per episode and as a share of the epoch, written into `cost`."""
    if not (cost and oracle_cost and cost["epoch_s"] > 0):
        return
    cost["oracle_epoch_s"] = oracle_cost["epoch_s"]
    extra = cost["epoch_s"] - oracle_cost["epoch_s"]
    if extra < 0:  # a reward cannot cost less than none: the two runs' epochs ran under different CPU load
        cost["reward_ms_per_episode"] = cost["reward_share_of_epoch"] = None
        return
    cost["reward_ms_per_episode"] = 1e3 * extra / max(1.0, cost["episodes_per_epoch"])
    cost["reward_share_of_epoch"] = extra / cost["epoch_s"]


def report(runs: list[tuple[str, list[dict], dict]], out: pathlib.Path, rates=None) -> dict:
    """The report of the module docstring, with the human-effort ledger (`irr_jax.experiments.effort_ledger`, at
    `rates`: OperatorSeconds) as OUT/ledger.json and a table of report.md."""
    from irr_jax.experiments.effort_ledger import ledger, ledger_markdown

    out.mkdir(parents=True, exist_ok=True)
    table = []
    for name, rows, summary in runs:
        steps, wall, succ = validation_curve(rows)
        several = summary.get("seed") is not None and len(group_runs(runs)[name]) > 1
        row = {"run": f"{name} (seed {summary['seed']})" if several else name, "name": name,
               "reward": summary.get("reward", name), "inputs": summary.get("inputs"), "env_steps": int(steps[-1]),
               "wall_s": float(wall[-1]), "base_validation": float(succ[0]), "final_validation": float(succ[-1]),
               "final_validation_wilson95": validation_wilson(rows)[-1].tolist(),
               "best_validation": float(succ.max()), "training": training_windows(rows)}
        for key in ("final_eval", "selected_eval", "base_eval"):
            if key in summary:
                ev = summary[key]
                row[key] = {k: ev[k] for k in ("successes", "episodes", "success_rate", "wilson95") if k in ev}
        row["cost"] = epoch_cost(rows)
        if summary.get("preparation"):
            row["preparation"] = dict(summary["preparation"])
            if is_oracle(name, summary):  # its labels: one verified outcome per training episode it learned from
                row["preparation"]["labels"] = sum(int(r["episodes"]) for r in epoch_rows(rows))
        if not is_oracle(name, summary):
            ref = oracle_for(summary, runs)
            if ref is None:
                row["gain_vs_oracle"] = {"note": "no oracle run with these inputs"}
            else:
                row["oracle_run"] = ref[0] if ref[2].get("seed") is None else f"{ref[0]} (seed {ref[2]['seed']})"
                row["gain_vs_oracle"] = gain_ratio((steps, succ), validation_curve(ref[1])[::2])
                _add_reward_cost(row["cost"], epoch_cost(ref[1]))
        table.append(row)
    groups = group_runs(runs)
    conds = []
    for n, members in groups.items():
        if len(members) < 2:
            continue
        inputs = {s.get("inputs") for _, s in members}
        if len(inputs) > 1:  # seeds of one condition read the same inputs: a mix is two conditions under one name
            raise ValueError(f"condition {n!r}: its runs' residual inputs differ ({sorted(map(str, inputs))}): "
                             "give each setting its own name")
        c = condition_summary(n, members)
        c["inputs"], c["oracle"] = inputs.pop(), is_oracle(n, members[0][1])
        conds.append(c)
    for c in conds:
        ref = next((o for o in conds if o["oracle"] and o["inputs"] == c["inputs"]), None)
        if ref is not None and not c["oracle"]:
            c["oracle_condition"] = ref["condition"]
            c["gain_vs_oracle"] = gain_ratio_over_seeds(c, ref)
    _plot_curves(runs, out / "curves.png")
    if conds:
        _plot_seed_curves(conds, out / "seeds.png")
    if any(w.get("fpr") is not None for r in table for w in r["training"]):
        _plot_agreement(table, out / "agreement.png")
    effort = ledger(runs, rates)
    (out / "report.md").write_text(_markdown(table, out, conds) + "\n".join(ledger_markdown(effort)) + "\n")
    (out / "ledger.json").write_text(json.dumps(effort, indent=2) + "\n")
    result = {"runs": table, "conditions": conds, "ledger": effort}
    (out / "report.json").write_text(json.dumps(result, indent=2))
    return result


def _condition_colours(names) -> dict:
    """One colour per condition (a run's name; seeds of one condition share it), in the order they first appear."""
    import matplotlib.pyplot as plt

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    order = list(dict.fromkeys(names))
    return {n: cycle[i % len(cycle)] for i, n in enumerate(order)}


def _legend_below(fig, colours: dict, extra=(), ncol: int = 6) -> None:
    """One legend for the figure under its axes: a line per condition (and `extra` handles, e.g. line styles)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, marker="o", ms=3, label=n) for n, c in colours.items()] + list(extra)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), ncol), fontsize=8)


def _plot_curves(runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    seeds = collections.Counter(name for name, _, _ in runs)  # runs per condition, in first-appearance order
    colours = _condition_colours(seeds)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.8), layout="constrained")
    for name, rows, _ in runs:
        c = colours[name]
        steps, wall, succ = validation_curve(rows)
        lo, hi = validation_wilson(rows).T
        for a, x in ((ax[0], steps), (ax[1], wall)):
            a.plot(x, succ, marker="o", ms=3, lw=1.2, color=c)
            if seeds[name] == 1:  # one seed: its Wilson band; several: the lines themselves are the spread
                a.fill_between(x, lo, hi, alpha=0.12, color=c)
        tw = training_windows(rows)
        if tw and "mean_r_T" in tw[0]:
            ax[2].plot([w["env_steps"] for w in tw], [w["mean_r_T"] for w in tw], color=c, lw=1)
        ax[2].plot([w["env_steps"] for w in tw], [w["success_rate"] for w in tw], ls="--", color=c, lw=1)
    base = validation_curve(runs[0][1])[2][0]
    for a, xl in ((ax[0], "env steps"), (ax[1], "wall clock (s)")):
        a.axhline(base, color="gray", ls=":", lw=1)
        a.set(xlabel=xl, ylabel="validation success (50 layouts, combined)", ylim=(0, 1))
    ax[2].set(xlabel="env steps", ylabel="training episodes (exploring)", ylim=(0, 1))
    _legend_below(fig, {f"{n} ({seeds[n]} seeds)" if seeds[n] > 1 else n: c for n, c in colours.items()},
                  (Line2D([], [], color="gray", ls=":", label="base alone (validation)"),
                   Line2D([], [], color="k", lw=1, label="training: mean r_T"),
                   Line2D([], [], color="k", lw=1, ls="--", label="training: verified success")))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_seed_curves(conds, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for c in conds:
        v = c["validation"]
        (line,) = ax.plot(v["env_steps"], v["mean"], marker="o", ms=3, label=f"{c['condition']} ({c['runs']} seeds)")
        ax.fill_between(v["env_steps"], v["min"], v["max"], alpha=0.15, color=line.get_color())
    ax.axhline(conds[0]["validation"]["mean"][0], color="gray", ls="--", lw=1, label="base alone")
    ax.set(xlabel="env steps", ylabel="validation success: seeds' mean (band: min-max)", ylim=(0, 1))
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_agreement(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    shown = [r for r in table if any(w.get("fpr") is not None for w in r["training"])]
    colours = _condition_colours(r["name"] for r in shown)
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    for r in shown:
        tw = [w for w in r["training"] if w.get("fpr") is not None]
        x = [w["env_steps"] for w in tw]
        ax.plot(x, [w["fpr"] for w in tw], color=colours[r["name"]], lw=1)
        ax.plot(x, [w["sensitivity"] for w in tw], ls="--", color=colours[r["name"]], lw=1)
    ax.set(xlabel="env steps", ylabel="eq. 6 against verified success", ylim=(0, 1.02))
    _legend_below(fig, colours, (Line2D([], [], color="k", lw=1, label="FPR (accepted failures)"),
                                 Line2D([], [], color="k", lw=1, ls="--", label="sensitivity")), ncol=3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pct(ev):
    return f"{ev['successes']}/{ev['episodes']} = {100 * ev['success_rate']:.1f} % " \
           f"({100 * ev['wilson95'][0]:.1f}–{100 * ev['wilson95'][1]:.1f})"


def _markdown(table, out, conds=()) -> str:
    lines = ["# RQ2: residual learning from each reward (written by `irr-jax report`)", "",
             "Combined controller (base + residual). Validation: 50 layouts, one seed, logged during training;",
             "evaluation layouts: each run's one final report, pooled over its seeds.", "",
             "Each run's gain and reward cost are against the oracle run with the same residual inputs (and learner "
             "seed, where there is one).", "",
             "| run | residual inputs | env steps | wall (s) | validation: base → final (best) | "
             "gain / oracle's at same steps | evaluation layouts: final | selected on validation | base |",
             "| --- | --- | ---: | ---: | --- | --- | --- | --- | --- |"]
    for r in table:
        g = r.get("gain_vs_oracle", {})
        if g.get("ratio") is not None:
            ratio = f"{g['gain']:+.2f} / {g['oracle_gain']:+.2f} = {g['ratio']:.2f}"
        elif "gain" in g:
            ratio = f"{g['gain']:+.2f} / {g['oracle_gain']:+.2f} (no oracle gain yet)"
        else:
            ratio = g.get("note", "—")
        lines.append(f"| {r['run']} | {r.get('inputs') or '—'} | {r['env_steps']:,} | {r['wall_s']:.0f} | "
                     f"{r['base_validation']:.2f} → "
                     f"{r['final_validation']:.2f} ({r['best_validation']:.2f}) | {ratio} | "
                     f"{_pct(r['final_eval']) if 'final_eval' in r else '—'} | "
                     f"{_pct(r['selected_eval']) if 'selected_eval' in r else '—'} | "
                     f"{_pct(r['base_eval']) if 'base_eval' in r else '—'} |")
    for r in table:
        tw = [w for w in r["training"] if w.get("fpr") is not None]
        if tw:
            acc = sum(w["false_positives"] for w in tw)
            fails = sum(w["failures"] for w in tw)
            succ = sum(w["successes"] for w in tw)
            sens = sum(w["accepted_successes"] for w in tw)
            lo, hi = wilson_interval(acc, fails) if fails else (0.0, 1.0)
            lines += ["", f"**{r['run']}**: eq. 6 (ŷ = [r_T ≥ η]) over its {sum(w['episodes'] for w in tw):,} "
                      f"training episodes: FPR {acc}/{fails} = {100 * acc / max(1, fails):.1f} % "
                      f"(Wilson {100 * lo:.1f}–{100 * hi:.1f}), sensitivity {sens}/{succ}."]
    costs = [r for r in table if r["cost"] and "reward_ms_per_episode" in r["cost"]]
    if costs:
        lines += ["", "Reward cost against the oracle run's epochs (same learner and envs; median epoch without an "
                  "evaluation, from the logs' wall clock):", "",
                  "| run | s per epoch | oracle's | episodes per epoch | reward ms per episode | share of the epoch |",
                  "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for r in costs:
            c = r["cost"]
            ms, share = ("— (faster than the oracle's: timed under other CPU load)", "—") \
                if c["reward_ms_per_episode"] is None else \
                (f"{c['reward_ms_per_episode']:.0f}", f"{100 * c['reward_share_of_epoch']:.0f} %")
            lines.append(f"| {r['run']} | {c['epoch_s']:.1f} | {c['oracle_epoch_s']:.1f} | "
                         f"{c['episodes_per_epoch']:.1f} | {ms} | {share} |")
    lines += preparation_markdown(table)
    if conds:
        lines += seeds_markdown(conds) + ["", "![seeds](seeds.png)"]
    lines += ["", "![curves](curves.png)"]
    if (out / "agreement.png").exists():
        lines += ["", "![agreement](agreement.png)"]
    return "\n".join(lines) + "\n"

"""The evaluation protocol: N fixed layouts, success with a 95 % Wilson interval, termination-cause counts.

    irr-jax eval-base --policy imperfect                      # the 50 evaluation layouts, JSON + table
    irr-jax eval-base --policy imperfect --split validation   # the 50 validation layouts

Evaluation layouts report a final policy once; validation layouts (another seed, no layout in common) are for
tuning and checkpoint selection. The seed's imitation baseline (section 3) is 28/50 success, 20/50 time limit,
2/50 singularity / emergency stop; the simulated imperfect base gives 28/50 on the evaluation layouts (19 time
limits, 1 singularity abort, 2 table collisions: docs/benchmarks.md). The JSON goes to standard output alone; the
table to standard error.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import jax
import numpy as np

from irr_jax.envs import make
from irr_jax.envs.assets import load_layouts
from irr_jax.envs.layouts import validate_layouts
from irr_jax.envs.rollout import EpisodeResult, rollout_episodes
from irr_jax.envs.termination import TerminationCause
from irr_jax.stats import wilson_interval

__all__ = ["evaluate", "evaluate_seeds", "summarize", "wilson_interval"]


def summarize(result: EpisodeResult) -> dict:
    """Success rate, Wilson interval, cause counts, completion time among successes (s) and the per-episode
    outcomes ("outcomes": one character per episode in layout order, "1" success): two controllers run on the same
    layouts and seeds compare episode by episode (`irr_jax.stats.paired_exact_test`)."""
    success = np.asarray(result.success)
    cause = np.asarray(result.cause)
    times = np.asarray(result.completion_time)[success]
    n, k = int(success.size), int(success.sum())
    lo, hi = wilson_interval(k, n)
    return {
        "episodes": n,
        "successes": k,
        "success_rate": k / n,
        "wilson95": [lo, hi],
        "causes": {c.name.lower(): int((cause == c).sum()) for c in TerminationCause if c != 0},
        "completion_time_s": {"mean": float(times.mean()) if k else None,
                              "std": float(times.std(ddof=1)) if k > 1 else None},
        "clipped_fraction": float(np.asarray(result.clipped_fraction).mean()),
        "outcomes": "".join("1" if v else "0" for v in success.reshape(-1)),
    }


def evaluate(policy: Callable, task: str = "cube_to_container", backend: str = "mujoco", seed: int = 0,
             layouts: np.ndarray | None = None, execute: int = 2, residual: Callable | None = None, env=None,
             residual_params=None, split: str = "evaluation", **env_overrides) -> dict:
    """Run the protocol on the fixed layouts of `split` ("evaluation" or "validation"; `layouts` overrides) and
    summarize it.

    With `residual` (see `rollout_episodes`), the report is of the combined controller (base + residual). An
    image-conditioned residual runs through the same call: the observations carry the image when the env renders.
    """
    env = env if env is not None else make(task, backend=backend, **env_overrides)
    task = env.config.task
    layouts_given = layouts is not None
    layouts = load_layouts(task, split) if layouts is None else np.asarray(layouts, np.float32)
    validate_layouts(layouts, env.config)
    start = time.perf_counter()
    result = rollout_episodes(env, policy, jax.numpy.asarray(layouts), jax.random.PRNGKey(seed), execute=execute,
                              residual=residual, residual_params=residual_params)
    jax.block_until_ready(result.cause)
    summary = summarize(result)
    summary.update({"task": task, "backend": env.config.backend, "seed": seed, "execute": execute,
                    "layouts": "given" if layouts_given else split,
                    "controller": "combined controller (base policy + residual)" if residual else "base policy",
                    "wall_s": time.perf_counter() - start})
    return summary


def evaluate_seeds(policy: Callable, seeds, **kwargs) -> dict:
    """`evaluate` once per base-policy seed (new draws of its noise on the same layouts), pooled.

    Returns {"seeds": [per-seed summary: seed, episodes, successes, success_rate, causes], "pooled": {successes,
    episodes, success_rate, wilson95, causes, outcomes (the seeds' outcome strings in seed order)}}; kwargs go to
    `evaluate` (env, residual, residual_params, ...).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate_seeds needs at least one seed")
    keep = ("seed", "episodes", "successes", "success_rate", "causes", "outcomes")
    rows = [{k: v for k, v in evaluate(policy, seed=seed, **kwargs).items() if k in keep} for seed in seeds]
    k, n = sum(r["successes"] for r in rows), sum(r["episodes"] for r in rows)
    causes = {c: sum(r["causes"][c] for r in rows) for c in rows[0]["causes"]}
    return {"seeds": rows, "pooled": {"successes": k, "episodes": n, "success_rate": k / n,
                                      "wilson95": list(wilson_interval(k, n)), "causes": causes,
                                      "outcomes": "".join(r["outcomes"] for r in rows)}}


def summary_text(summary: dict) -> str:
    """The summary as a rich table's text (what `irr-jax eval-base` shows on a terminal)."""
    import io

    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{summary['policy']} on {summary['task']} ({summary['episodes']} {summary['layouts']} "
                    f"layouts, {summary['backend']} backend)")
    t.add_column("measure")
    t.add_column("value", justify="right")
    lo, hi = summary["wilson95"]
    t.add_row("success", f"{summary['successes']}/{summary['episodes']} = {summary['success_rate']:.0%}")
    t.add_row("95 % Wilson interval", f"{lo:.1%} .. {hi:.1%}")
    for name, count in summary["causes"].items():
        if count:
            t.add_row(f"  {name}", str(count))
    ct = summary["completion_time_s"]
    if ct["mean"] is not None:
        t.add_row("completion time (successes)", f"{ct['mean']:.2f} ± {ct['std'] or 0:.2f} s")
    buf = io.StringIO()
    Console(file=buf, width=100).print(t)
    return buf.getvalue().rstrip("\n")

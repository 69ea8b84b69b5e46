"""Evaluate a checkpointed residual (combined controller) on the 50 layouts over several base-policy seeds.

    irr-jax eval runs/cpu_t1/ckpt --seeds 0,1,2,3          # newest checkpoint
    irr-jax eval runs/cpu_t1/ckpt --best --seeds 0,1,2,3   # best-so-far (selection-biased)


The base policy is stochastic (per-query perception noise, hesitation), so each seed is a new draw of the
protocol on the same layouts; the residual is the deterministic B * tanh(mean). Prints a table on a terminal, JSON
when piped (or IRR_JAX_JSON=1; also in --out): per seed success
and causes, the pooled success with its 95 % Wilson interval, and the base policy's pooled figure on the same
seeds. The env is the default cell with the checkpoint's timing fields (a mismatch is an error). The base is the
one the residual trained over (the checkpoint's meta names it: the imperfect scripted base, or a visual pi_0 whose
weights must hash as they did then).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from irr_jax.agents.trained import (  # noqa: F401  (re-exported: the loader's old home)
    TIMING,
    TrainedResidual,
    TrainedResidualError,
    load_trained_residual,
    z_t_embedding,
)
from irr_jax.cli_support import emit_summary, int_list
from irr_jax.evaluation import evaluate_seeds


def _table(out: dict) -> str:
    """Pooled success of the combined controller and of the base alone, then each seed's (a terminal's view)."""
    fmt = lambda p: (f"{p['successes']}/{p['episodes']} = {100 * p['success_rate']:.1f} % "  # noqa: E731
                     f"(Wilson 95 % {100 * p['wilson95'][0]:.1f}-{100 * p['wilson95'][1]:.1f})")
    lines = [f"{out['controller']}, {out['checkpoint']} ({out['which']})", f"  combined   {fmt(out['pooled'])}"]
    if "base" in out:
        lines.append(f"  base alone {fmt(out['base']['pooled'])}")
    lines += [f"  seed {r['seed']}: {r['successes']}/{r['episodes']}" for r in out["seeds"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="the ckpt/ directory of a training run")
    pick = ap.add_mutually_exclusive_group()
    pick.add_argument("--step", type=int, help="checkpoint step (default: newest)")
    pick.add_argument("--best", action="store_true", help="the best-so-far checkpoint")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated base-policy seeds")
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"], help="physics: MuJoCo C or MJX")
    ap.add_argument("--no-base", action="store_true", help="skip the base policy's evaluation")
    ap.add_argument("--phi", help="a residual on z_t: the visual policy whose encoder made it (default: the one the "
                    "checkpoint's meta names); its spec must equal the one the residual trained on")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "eval")
    if refused_output(args.out, args.overwrite, "file", "an evaluation"):
        return 2
    try:
        seeds = list(int_list(args.seeds, "--seeds", minimum=0, nonempty=True))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        trained = load_trained_residual(args.checkpoint, args.step, args.best, args.backend, args.phi)
    except TrainedResidualError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    base, env, sac, params, cfg = trained.base, trained.env, trained.sac, trained.params, trained.config
    res = evaluate_seeds(base.policy, seeds, env=env, residual=sac.residual_apply, residual_params=params)
    out = {"controller": f"combined controller ({base.description} + residual)", "checkpoint": args.checkpoint,
           "which": "best" if args.best else (args.step or "newest"), "sim_only_features": cfg.sim_only_features,
           **res}
    if not args.no_base:
        out["base"] = evaluate_seeds(base.policy, seeds, env=env)
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    emit_summary(out, table=_table)
    return 0


if __name__ == "__main__":
    sys.exit(main())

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
import dataclasses
import json
import pathlib
import sys

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.sac import Normalizer, ResidualSAC, config_from_dict
from irr_jax.cli_support import emit_summary, int_list
from irr_jax.envs import make
from irr_jax.evaluation import evaluate_seeds
from irr_jax.policies.base_choice import base_from_record

TIMING = ("ctrl_dt", "sim_dt", "episode_time", "window_steps", "retreat_steps")


def _table(out: dict) -> str:
    """Pooled success of the combined controller and of the base alone, then each seed's (a terminal's view)."""
    fmt = lambda p: (f"{p['successes']}/{p['episodes']} = {100 * p['success_rate']:.1f} % "  # noqa: E731
                     f"(Wilson 95 % {100 * p['wilson95'][0]:.1f}-{100 * p['wilson95'][1]:.1f})")
    lines = [f"{out['controller']}, {out['checkpoint']} ({out['which']})", f"  combined   {fmt(out['pooled'])}"]
    if "base" in out:
        lines.append(f"  base alone {fmt(out['base']['pooled'])}")
    lines += [f"  seed {r['seed']}: {r['successes']}/{r['episodes']}" for r in out["seeds"]]
    return "\n".join(lines)


def z_t_embedding(cfg, meta: dict, phi_dir=None):
    """image -> z_t for a residual trained on z_t (None for privileged features): phi from `phi_dir` or the
    checkpoint's meta["phi"], with the pooling of the spec it trained on (meta["encoder"]); a phi whose spec differs
    (other weights, size or preprocessing) is refused."""
    if cfg.sim_only_features:
        return None
    spec = meta.get("encoder")
    phi_dir = phi_dir or meta.get("phi")
    if not spec or not phi_dir:
        raise ValueError("the residual reads z_t, but the checkpoint names no phi or no encoder spec: pass --phi")
    from irr_jax.policies.visual import VisualPolicy

    phi = VisualPolicy.load(phi_dir)
    pooling = spec["pooling"]
    got = dataclasses.asdict(phi.embedding_spec(pooling))
    if got != spec:
        raise ValueError(f"phi {phi_dir} embeds with {got}, but the residual trained on z_t from {spec}")
    return lambda img: phi.embed(img[None], pooling)[0]


class TrainedResidualError(ValueError):
    """A checkpoint that cannot be put back on its base: the message names the checkpoint and the stage."""


@dataclasses.dataclass(frozen=True)
class TrainedResidual:
    """A checkpointed residual rebuilt with what it trained over: `sac.residual_apply(params, ...)` is its
    deterministic combined controller on `env` over `base`."""

    base: object  # BaseChoice
    env: object
    sac: ResidualSAC
    params: dict
    config: object  # SACConfig
    meta: dict


def load_trained_residual(checkpoint, step: int | None = None, best: bool = False, backend: str = "mujoco",
                          phi_dir=None) -> TrainedResidual:
    """The policy of checkpoint `step` (newest by default; best-so-far with best=True) with its base (weights hash
    checked), the default cell with the checkpoint's timing (a mismatch is refused) and, for a z_t residual, phi
    (`z_t_embedding`). Raises TrainedResidualError."""
    try:
        policy, config, meta = Checkpoints(checkpoint).restore_policy(step=step, best=best)
        cfg = config_from_dict(config)
    except (CheckpointError, ValueError, TypeError, FileNotFoundError) as e:
        raise TrainedResidualError(f"cannot load {checkpoint}: {e}") from e
    try:
        base = base_from_record(meta.get("base_policy"))
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: its base policy: {e}") from e
    env = make("cube_to_container", backend=backend, **base.env_overrides)
    saved = meta.get("env_config") or {}
    bad = {k: (saved[k], getattr(env.config, k)) for k in TIMING if k in saved and saved[k] != getattr(env.config, k)}
    if bad:
        raise TrainedResidualError(f"the checkpoint's env differs from the default cell (saved, default): {bad}")
    try:
        embed = z_t_embedding(cfg, meta, phi_dir)
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: {e}") from e
    sac = ResidualSAC(env, base.policy, dataclasses.replace(cfg, devices=1), embed=embed)
    params = {"actor": policy["actor"], "normalizer": Normalizer(**policy["normalizer"])}
    return TrainedResidual(base, env, sac, params, cfg, meta)


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="the ckpt/ directory of a training run")
    pick = ap.add_mutually_exclusive_group()
    pick.add_argument("--step", type=int, help="checkpoint step (default: newest)")
    pick.add_argument("--best", action="store_true", help="the best-so-far checkpoint")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated base-policy seeds")
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    ap.add_argument("--no-base", action="store_true", help="skip the base policy's evaluation")
    ap.add_argument("--phi", help="a residual on z_t: the visual policy whose encoder made it (default: the one the "
                    "checkpoint's meta names); its spec must equal the one the residual trained on")
    ap.add_argument("--out", help="also write the JSON here")
    args = parse_args(ap, argv, "eval")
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

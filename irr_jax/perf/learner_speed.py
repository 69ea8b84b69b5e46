"""Learner speed of the residual SAC: gradient updates/s at given batch sizes and env steps/s of the
whole compiled iteration (step every env + insert + updates). Prints JSON.

    irr-jax bench learner --backend mjx --envs 2048 --batches 4096,8192      # GPU
    irr-jax bench learner --quick                                           # CPU, same keys
    irr-jax bench learner --base visual --base-checkpoint assets/policies/visual_pi0_dagger \
        --features image --envs 64 --batches 256 --utd 8 --iterations 10 --skip-updates   # a visual base, z_t

With --base visual the env renders the base's views every step; --features image adds z_t, phi = the base's own
encoder, from the base's encoder pass (--z-pass shared, what `irr-jax train` does) or from a second pass (own).

Updates are timed on a replay buffer filled with random transitions of the real feature size (49: privileged
17 + proprio 20 + task 4 + clock 1 + a0 7), so they measure the networks and the sampling, not the env. The
config is train_residual.py's recipe (n-step 5, UTD 2 in the iteration); --utd changes the iteration's ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import jax
import jax.numpy as jnp

from irr_jax.agents.row_gather import default_row_chunk
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.envs import make
from irr_jax.perf.timing import best_chained_seconds, emit
from irr_jax.policies import imperfect_policy
from irr_jax.policies.base_choice import load_base, shared_encoder_pass


def update_speed(env, cfg: SACConfig, n_updates: int) -> dict:
    sac = ResidualSAC(env, imperfect_policy, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    keys = iter(jax.random.split(jax.random.PRNGKey(1), 64))
    data = {k: (jax.random.normal(next(keys), v.shape, v.dtype) if jnp.issubdtype(v.dtype, jnp.floating) else v)
            for k, v in ts.replay.data.items()}
    ts = ts.replace(replay=ts.replay.replace(data=data, size=jnp.int32(ts.replay.slots)))
    run = jax.jit(lambda t: jax.lax.scan(lambda s, _: sac._update(s), t, None, length=n_updates))
    sec, _ = best_chained_seconds(run, ts)  # chained: the buffer stays past its warm-up
    # one update = 16 network forward passes' worth of matmuls (critic: next-action actor pass, 2 target critics,
    # 2 critics forward + backward; actor: forward + backward, 2 critics forward + input gradient), 2 FLOP per MAC
    feat = int(ts.normalizer.mean.shape[0])
    macs = sum(a * b for a, b in zip((feat + 6,) + cfg.hidden, cfg.hidden + (12,), strict=True))
    flops = 16 * 2 * cfg.batch_size * macs
    return {"batch": cfg.batch_size, "hidden": list(cfg.hidden), "features": feat, "updates_per_s": n_updates / sec,
            "approx_flops_per_update": flops, "achieved_flops_per_s": flops * n_updates / sec}


def iteration_speed(env, cfg: SACConfig, base=imperfect_policy, embed=None, base_with_embedding=None,
                    warm_epochs: int = 0) -> dict:
    """warm_epochs: untimed epochs first, so that the envs' episodes have ended and desynchronized (all envs start
    together: in the first ~100 steps no episode ends and no reset runs)."""
    sac = ResidualSAC(env, base, cfg, embed=embed, base_with_embedding=base_with_embedding)
    init, epoch = sac.compiled()  # data-parallel over cfg.devices when > 1 (irr_jax.perf.scaling)
    ts = init(jax.random.PRNGKey(0))
    for _ in range(warm_epochs):
        ts, _ = epoch(ts)
    sec, ts = best_chained_seconds(epoch, ts, reps=2)  # chained: past the replay warm-up, every update runs
    _, info = epoch(ts)  # one more epoch for its episode count (the resets an epoch runs)
    n = cfg.num_envs * cfg.iterations_per_epoch
    return {"envs": cfg.num_envs, "batch": cfg.batch_size, "utd": cfg.updates_per_iteration,
            "reset_chunk": cfg.reset_chunk or default_row_chunk(cfg.num_envs), "episodes": int(info["episodes"]),
            "env_steps_per_s": n / sec, "updates_per_s": cfg.iterations_per_epoch * cfg.updates_per_iteration / sec,
            "physics_steps_per_s": n * env.config.n_substeps / sec}


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    ap.add_argument("--envs", type=int, default=2048)
    ap.add_argument("--batches", default="4096,8192")
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--utd", type=int, default=2, help="gradient updates per iteration (all envs stepped once)")
    ap.add_argument("--base", default="imperfect", choices=["imperfect", "visual"], help="the base policy")
    ap.add_argument("--base-checkpoint", help="--base visual: its policy directory (default: the shipped pi_0)")
    ap.add_argument("--features", default="privileged", choices=["privileged", "image"],
                    help="the residual's inputs: sim poses, or z_t (phi = the visual base's encoder, mean pooling)")
    ap.add_argument("--z-pass", default="shared", choices=["shared", "own"],
                    help="--features image: z_t from the base's encoder pass, or from a second pass")
    ap.add_argument("--hidden", default="256,256", help="hidden widths of the actor and critic MLPs")
    ap.add_argument("--reset-chunk", type=int, default=0,
                    help="envs reset per loop iteration (0: N/32; N: every env whenever one finishes)")
    ap.add_argument("--warm-epochs", type=int, default=0,
                    help="untimed epochs before the iteration is timed (episodes end and resets run)")
    ap.add_argument("--skip-updates", action="store_true", help="time the whole iteration only")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out")
    args = parse_args(ap, argv, "bench learner")
    batches = [int(b) for b in args.batches.split(",")]
    if args.quick:
        args.envs, batches, args.updates, args.iterations = 8, [64], 10, 4
    if args.features == "image" and args.base != "visual":
        raise ValueError("--features image here takes phi from the visual base: pass --base visual")
    choice = load_base(args.base, args.base_checkpoint)
    env = make("cube_to_container", backend=args.backend, **choice.env_overrides)
    embed = shared = None
    if args.features == "image":
        policy = choice.policy
        embed = lambda img: policy.embed(img[None], "mean")[0]  # noqa: E731
        if args.z_pass == "shared":
            shared = shared_encoder_pass(choice, policy, "mean")
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(), "backend": args.backend,
              "base_policy": choice.record, "features": args.features,
              "z_pass": args.z_pass if args.features == "image" else None, "updates": [], "iteration": []}
    hidden = tuple(int(h) for h in args.hidden.split(","))
    base = SACConfig(num_envs=args.envs, hidden=hidden, layer_norm=True, n_step=5, time_feature=True,
                     updates_per_iteration=args.utd, buffer_capacity=max(args.envs * 64, max(batches)),
                     actor_warmup_updates=0, sim_only_features=args.features == "privileged",
                     reset_chunk=args.reset_chunk)
    for b in [] if args.skip_updates else batches:
        report["updates"].append(update_speed(env, dataclasses.replace(base, batch_size=b), args.updates))
        print(json.dumps(report["updates"][-1]), file=sys.stderr, flush=True)  # progress: one row per case
    for b in batches[:1]:
        cfg = dataclasses.replace(base, batch_size=b, iterations_per_epoch=args.iterations)
        report["iteration"].append(iteration_speed(env, cfg, choice.policy, embed, shared, args.warm_epochs))
        print(json.dumps(report["iteration"][-1]), file=sys.stderr, flush=True)  # progress: one row per case
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

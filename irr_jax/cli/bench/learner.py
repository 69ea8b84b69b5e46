"""`irr-jax bench_learner`: the command line of `irr_jax.perf.learner_speed`, the library that does the work: learner
speed of the residual SAC: gradient updates/s at given batch sizes and env steps/s of the."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import jax

from irr_jax.agents.sac import SACConfig
from irr_jax.cli.bench import emit
from irr_jax.envs import make
from irr_jax.perf.learner_speed import iteration_speed, update_speed
from irr_jax.policies.base_choice import load_base, shared_encoder_pass


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"], help="physics: MuJoCo C or MJX")
    ap.add_argument("--envs", type=int, default=2048, help="parallel envs of the iteration")
    ap.add_argument("--batches", default="4096,8192", help="update batch sizes timed, comma-separated")
    ap.add_argument("--updates", type=int, default=200, help="gradient updates timed per batch size")
    ap.add_argument("--iterations", type=int, default=20, help="iterations per timed epoch")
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
    ap.add_argument("--quick", action="store_true", help="small shapes: a smoke run with the same keys in seconds")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench learner")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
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

"""`irr-jax bench_scaling`: the command line of `irr_jax.perf.scaling`, the library that does the work: data-parallel
scaling of the env and of the residual learner over the devices of one host, printed as JSON."""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax

from irr_jax.agents.sac import SACConfig
from irr_jax.cli.bench import emit
from irr_jax.perf import scaling as library  # its docstring is the command's --help
from irr_jax.perf.scaling import (
    TARGETS,
    device_counts,
    env_rate,
    learner_rates,
    meets_targets,
    scaling_efficiency,
    task_env,
)


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=library.__doc__.split("\n\n")[0])
    ap.add_argument("--devices", default="all", help="device counts, e.g. 1,2,4,8 ('all': powers of two up to all)")
    ap.add_argument("--task", default="cube_to_container", help="an env name, or toy-reach (compiles in seconds)")
    ap.add_argument("--backend", default="mjx", choices=["mjx", "mujoco"], help="physics of the cell's env")
    ap.add_argument("--per-device-envs", type=int, default=2048, help="envs per device (weak scaling)")
    ap.add_argument("--per-device-batch", type=int, default=4096, help="update batch per device")
    ap.add_argument("--utd", type=int, default=2, help="gradient updates per iteration")
    ap.add_argument("--iterations", type=int, default=20, help="iterations per timed learner epoch")
    ap.add_argument("--env-steps", type=int, default=20, help="control steps per timed env run (0: skip the env)")
    ap.add_argument("--hidden", default="256,256", help="hidden widths of the actor and critic MLPs")
    ap.add_argument("--quick", action="store_true", help="tiny shapes on the toy task: the JSON's keys in seconds")
    ap.add_argument("--out", help="write the JSON here too")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench scaling")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    if args.quick:
        args.task, args.per_device_envs, args.per_device_batch, args.iterations = "toy-reach", 8, 16, 4
        args.hidden, args.env_steps = "16", 0
    if min(args.per_device_envs, args.per_device_batch, args.iterations, args.utd) < 1 or args.env_steps < 0:
        raise ValueError(f"--per-device-envs, --per-device-batch, --iterations, --utd >= 1 and --env-steps >= 0 "
                         f"expected, got {args.per_device_envs}, {args.per_device_batch}, {args.iterations}, "
                         f"{args.utd}, {args.env_steps}")
    counts = device_counts(args.devices, len(jax.devices()))
    env, base = task_env(args.task, args.backend)
    toy = args.task == "toy-reach"
    hidden = tuple(int(h) for h in args.hidden.split(","))
    rows = []
    for n in counts:
        cfg = SACConfig(num_envs=n * args.per_device_envs, batch_size=n * args.per_device_batch, hidden=hidden,
                        layer_norm=True, n_step=5, updates_per_iteration=args.utd, iterations_per_epoch=args.iterations,
                        buffer_capacity=max(n * args.per_device_envs * 64, 2 * n * args.per_device_batch),
                        actor_warmup_updates=0, execute=1 if toy else 2, time_feature=not toy, devices=n)
        row = {"devices": n, "envs": cfg.num_envs, "batch": cfg.batch_size}
        if args.env_steps and not toy:
            row["env_steps_per_s"] = env_rate(env, n, args.per_device_envs, args.env_steps)
        row.update(learner_rates(env, base, cfg))
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)  # progress: one row per device count
    rows = scaling_efficiency(rows)
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
              "devices_available": len(jax.devices()), "processes": jax.process_count(), "jax": jax.__version__,
              "task": args.task, "backend": None if toy else args.backend, "per_device_envs": args.per_device_envs,
              "per_device_batch": args.per_device_batch, "utd": args.utd, "hidden": list(hidden),
              "collectives_env": {k: v for k, v in sorted(os.environ.items()) if k.startswith(("NCCL_", "XLA_FLAGS"))},
              "rows": rows, "targets": {str(k): v for k, v in TARGETS.items()},
              "meets_targets": meets_targets(rows),
              "note": ("forced host devices share one CPU's cores: efficiencies here test the plumbing, not speed"
                       if jax.default_backend() == "cpu" and len(counts) > 1 else None)}
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

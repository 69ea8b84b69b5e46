"""brax's SAC (`brax.training.agents.sac`) on the Racer 3 cell, no base policy and no residual: the peer
baseline that the residual learner's wall clock is compared with. Prints JSON.

    python scripts/brax_sac_baseline.py --backend mjx --envs 2048 --steps 2000000 --out runs/brax_sac.json  # GPU
    python scripts/brax_sac_baseline.py --quick                                                            # CPU

Same env, same oracle terminal reward, same 60 s episodes; brax learns the whole 7-D action from scratch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(__file__))
from irr_jax.cli.bench import emit  # noqa: E402


def _jax_compat() -> None:
    """brax 0.14 still calls jax.device_put_replicated, which jax >= 0.10 removed: the documented drop-in is a
    stack along a new leading device axis (what pmap consumes)."""
    try:
        jax.device_put_replicated  # noqa: B018 - raises AttributeError where removed
    except AttributeError:
        jax.device_put_replicated = lambda x, devices: jax.tree.map(
            lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200_000, help="env steps (control steps, all envs)")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--utd", type=int, default=1, help="gradient updates per batched env step")
    ap.add_argument("--evals", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.quick:
        args.envs, args.steps, args.batch, args.evals = 4, 64, 16, 1
    _jax_compat()
    from brax.training.agents.sac import train as sac

    from irr_jax.envs import make

    env = make("cube_to_container", backend=args.backend)
    episode = env.config.max_episode_steps
    curve = []
    t0 = time.perf_counter()

    def progress(step, metrics):
        curve.append({"env_steps": int(step), "wall_s": time.perf_counter() - t0,
                      "eval_success": float(metrics.get("eval/episode_reward", float("nan")))})
        print(json.dumps(curve[-1]), flush=True)

    _, _, metrics = sac.train(
        environment=env, num_timesteps=args.steps, episode_length=episode, num_envs=args.envs,
        num_eval_envs=min(args.envs, 128), batch_size=args.batch, grad_updates_per_step=args.utd,
        min_replay_size=max(args.batch, 2 * args.envs), max_replay_size=max(10 * args.batch, 1_000_000),
        num_evals=args.evals, discounting=0.99, learning_rate=3e-4, normalize_observations=True,
        deterministic_eval=True, progress_fn=progress, seed=0)
    wall = time.perf_counter() - t0
    report = {"peer": "brax.training.agents.sac (no residual, learns the full action)",
              "device": str(jax.devices()[0].device_kind), "backend": args.backend, "envs": args.envs,
              "env_steps": args.steps, "batch": args.batch, "utd": args.utd, "wall_s": wall,
              "env_steps_per_s": args.steps / wall, "curve": curve,
              "final_eval_success": curve[-1]["eval_success"] if curve else None}
    emit(report, args.out)


if __name__ == "__main__":
    main()

"""Train the residual SAC on the Racer 3 cell over the imperfect base policy; evaluate the combined controller.

    python scripts/train_residual.py --backend mjx --envs 1024 --utd 8 --batch 4096 --out runs/residual  # GPU
    python scripts/train_residual.py --envs 64 --batch 512 --time-budget 1800 --out runs/cpu              # CPU
    python scripts/train_residual.py --envs 16 --epochs 2 --iterations 20 --out runs/smoke               # smoke
    python scripts/train_residual.py ... --resume                                                        # continue

Reward: the oracle terminal reward (1 for verified success on the window; stands for the paper's human
outcome reward) or the dense geometric window reward (--reward geometric). Features: privileged poses
(sim-only, flagged), proprio, task, the attempt clock (unless --no-time-feature) and a0.
Writes progress.jsonl (env steps, wall clock, training metrics, evaluation success with its Wilson interval),
curve.png (success vs env steps and vs wall clock), summary.json (with `final_eval`: the final policy pooled
over --final-seeds draws of the base's noise, the figure to report), and orbax checkpoints in ckpt/ after every
evaluation (periodic + best-so-far by success; the replay buffer too unless --no-replay-ckpt).
It runs `ResidualSAC.epoch` itself (as `irr_jax.agents.sac.train` does) so it can evaluate between epochs.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

from irr_jax.agents.checkpoint import Checkpoints
from irr_jax.agents.residual import ResidualConfig
from irr_jax.agents.rewards import geometric_reward
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.envs import make
from irr_jax.evaluation import evaluate, evaluate_seeds
from irr_jax.policies import imperfect_policy


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=100, help="iterations per compiled epoch")
    ap.add_argument("--utd", type=int, default=2)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--eval-every", type=int, default=5, help="epochs between evaluations on the 50 layouts")
    ap.add_argument("--n-step", type=int, default=5)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--devices", type=int, default=1, help="data-parallel devices (0 = all)")
    ap.add_argument("--reward", default="oracle", choices=["oracle", "geometric"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init-log-std", type=float, default=-2.0,
                    help="pre-tanh exploration std at the start (exp(-1) noise halves the base's training success)")
    ap.add_argument("--residual-l2", type=float, default=0.1, help="actor penalty lambda |delta|^2")
    ap.add_argument("--warmup", type=int, default=500, help="critic-only updates before the actor moves")
    ap.add_argument("--no-time-feature", action="store_true", help="leave the attempt clock out of the features")
    ap.add_argument("--bound-translation", type=float, default=ResidualConfig.translation, help="B, m per step")
    ap.add_argument("--bound-rotation", type=float, default=ResidualConfig.rotation, help="B, rad per step")
    ap.add_argument("--time-budget", type=float, default=0.0,
                    help="seconds: stop after the epoch that crosses it (then evaluate and write the summary)")
    ap.add_argument("--final-seeds", default="0,1,2,3",
                    help="base-policy seeds of the final evaluation (pooled over the 50 layouts each; '' = skip)")
    ap.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in OUT/ckpt")
    ap.add_argument("--no-replay-ckpt", action="store_true", help="checkpoints without the replay buffer")
    ap.add_argument("--out", default="runs/residual")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = make("cube_to_container", backend=args.backend)
    cfg = SACConfig(num_envs=args.envs, epochs=1, iterations_per_epoch=args.iterations,
                    updates_per_iteration=args.utd, batch_size=args.batch,
                    buffer_capacity=max(args.batch, 4 * args.envs, 1_000_000 // max(1, args.envs) * args.envs),
                    residual=ResidualConfig(args.bound_translation, args.bound_rotation),
                    n_step=args.n_step, gamma=args.gamma, devices=args.devices,
                    seed=args.seed, init_log_std=args.init_log_std, actor_warmup_updates=args.warmup,
                    residual_l2=args.residual_l2, time_feature=not args.no_time_feature)
    start = time.perf_counter()
    reward = geometric_reward() if args.reward == "geometric" else None  # None: the env's own oracle reward
    sac = ResidualSAC(env, imperfect_policy, cfg, reward=reward)
    init, epoch = sac.compiled()
    ts = init(jax.random.PRNGKey(cfg.seed))
    ckpt = Checkpoints(out / "ckpt", save_replay=not args.no_replay_ckpt)
    resume = args.resume and ckpt.latest_step() is not None
    if resume:  # the base policy's evaluation is row 0 of the run's progress log
        ts = ckpt.restore(like=ts)
        rows = [json.loads(line) for line in open(out / "progress.jsonl")]
        start -= rows[-1]["wall_s"]
    else:
        base = evaluate(imperfect_policy, env=env)
        rows = [{"env_steps": 0, "wall_s": 0.0, "success": base["success_rate"], "wilson95": base["wilson95"]}]
    log = open(out / "progress.jsonl", "a" if resume else "w")
    if not resume:
        log.write(json.dumps(rows[-1]) + "\n")
    meta = {"env_config": env.config, "env": "cube_to_container", "base_policy": "imperfect_policy",
            "reward": args.reward, "encoder": None}
    for e in range(args.epochs):
        ts, info = epoch(ts)
        row = {"env_steps": int(ts.env_steps), "wall_s": time.perf_counter() - start, **jax.tree.map(float, info)}
        last = e + 1 == args.epochs or (args.time_budget > 0 and row["wall_s"] > args.time_budget)
        if (e + 1) % args.eval_every == 0 or last:
            ev = evaluate(imperfect_policy, env=env, residual=sac.residual_apply,
                          residual_params=sac.policy_params(ts))
            row.update({"success": ev["success_rate"], "wilson95": ev["wilson95"], "causes": ev["causes"]})
            row["best"] = ckpt.save(int(ts.env_steps), ts, cfg, meta=meta, metrics={"success": ev["success_rate"]})
        rows.append(row)
        log.write(json.dumps(row) + "\n")
        log.flush()
        print(json.dumps(row), flush=True)
        if last:
            break
    log.close()
    final = rows[-1]
    summary = {"controller": "combined controller (imperfect base + residual)", "sim_only_features": True,
               "reward": args.reward, "n_step": args.n_step, "utd": args.utd, "time_feature": cfg.time_feature,
               "B": {"translation_m": cfg.residual.translation, "rotation_rad": cfg.residual.rotation},
               "envs": args.envs, "batch": args.batch,
               "device": str(jax.devices()[0].device_kind), "best_success": ckpt.best_value(),
               "base_success": rows[0]["success"], "final_success": final.get("success"),
               "final_wilson95": final.get("wilson95"), "env_steps": int(ts.env_steps), "updates": int(ts.updates),
               "wall_s": time.perf_counter() - start,
               "env_steps_per_s": int(ts.env_steps) / max(1e-9, final["wall_s"])}
    seeds = [int(v) for v in args.final_seeds.split(",") if v.strip()]
    if seeds:  # the final policy on several draws of the base's noise: the figure to report, not the best row
        summary["final_eval"] = evaluate_seeds(imperfect_policy, seeds, env=env, residual=sac.residual_apply,
                                               residual_params=sac.policy_params(ts))["pooled"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(rows, out / "curve.png")
    print(json.dumps(summary, indent=2))


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [r for r in rows if "success" in r]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for a, key, label in ((ax[0], "env_steps", "env steps"), (ax[1], "wall_s", "wall clock (s)")):
        a.plot([r[key] for r in pts], [r["success"] for r in pts], marker="o")
        a.fill_between([r[key] for r in pts], [r["wilson95"][0] for r in pts], [r["wilson95"][1] for r in pts],
                       alpha=0.2)
        a.axhline(rows[0]["success"], color="gray", ls="--", lw=1, label="base policy alone")
        a.axhline(0.9, color="green", ls=":", lw=1, label="90 % target")
        a.set(xlabel=label, ylabel="success (50 layouts, combined controller)", ylim=(0, 1))
        a.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()

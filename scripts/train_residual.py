"""Train the residual SAC on the Racer 3 cell over the imperfect base policy; evaluate the combined controller.

    python scripts/train_residual.py --backend mjx --envs 2048 --epochs 40 --out runs/residual     # GPU
    python scripts/train_residual.py --envs 16 --epochs 2 --iterations 20 --out runs/smoke         # CPU smoke

Reward: the env's oracle terminal reward (1 for verified success at the end of the window), standing in for
the paper's human outcome reward. Features: privileged poses (sim-only, flagged). Writes progress.jsonl
(env steps, wall clock, training metrics, evaluation success with its Wilson interval), curve.png (success vs
env steps and vs wall clock) and summary.json. It runs `ResidualSAC.epoch` itself (as `irr_jax.agents.sac.train`
does) so it can evaluate between epochs.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

from irr_jax.agents.residual import ResidualConfig
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.envs import make
from irr_jax.evaluation import evaluate
from irr_jax.policies import imperfect_policy


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=100, help="iterations per compiled epoch")
    ap.add_argument("--utd", type=int, default=1)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--eval-every", type=int, default=5, help="epochs between evaluations on the 50 layouts")
    ap.add_argument("--out", default="runs/residual")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = make("cube_to_container", backend=args.backend)
    cfg = SACConfig(num_envs=args.envs, epochs=1, iterations_per_epoch=args.iterations,
                    updates_per_iteration=args.utd, batch_size=args.batch,
                    buffer_capacity=max(args.batch, 1_000_000 // max(1, args.envs) * args.envs),
                    residual=ResidualConfig())
    start = time.perf_counter()
    log = open(out / "progress.jsonl", "w")
    base = evaluate(imperfect_policy, env=env)
    rows = [{"env_steps": 0, "wall_s": 0.0, "success": base["success_rate"], "wilson95": base["wilson95"]}]
    log.write(json.dumps(rows[-1]) + "\n")
    sac = ResidualSAC(env, imperfect_policy, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(cfg.seed))
    epoch = jax.jit(sac.epoch)
    for e in range(args.epochs):
        ts, info = epoch(ts)
        row = {"env_steps": int(ts.env_steps), "wall_s": time.perf_counter() - start, **jax.tree.map(float, info)}
        if (e + 1) % args.eval_every == 0 or e + 1 == args.epochs:
            ev = evaluate(imperfect_policy, env=env, residual=sac.residual_policy(ts))
            row.update({"success": ev["success_rate"], "wilson95": ev["wilson95"], "causes": ev["causes"]})
        rows.append(row)
        log.write(json.dumps(row) + "\n")
        log.flush()
        print(json.dumps(row), flush=True)
    log.close()
    final = rows[-1]
    summary = {"controller": "combined controller (imperfect base + residual)", "sim_only_features": True,
               "base_success": base["success_rate"], "final_success": final.get("success"),
               "final_wilson95": final.get("wilson95"), "env_steps": int(ts.env_steps), "updates": int(ts.updates),
               "wall_s": time.perf_counter() - start,
               "env_steps_per_s": int(ts.env_steps) / max(1e-9, final["wall_s"])}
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
        a.set(xlabel=label, ylabel="success (50 layouts, combined controller)", ylim=(0, 1))
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()

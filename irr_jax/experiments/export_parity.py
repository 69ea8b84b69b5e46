"""A trained residual's export against the training code, on the run's own closed-loop observations, as JSON.

    irr-jax export-parity runs/rq2v_img_dec/ckpt --best --out runs/rq2v_img_dec/parity.json

Rebuilds what `irr-jax eval` rebuilds from the checkpoint (`load_trained_residual`: the env, the base it trained over,
phi for z_t), exports the policy (`irr_jax.agents.export.export_checkpoint`), then drives the combined controller in
JAX on the first --layouts validation layouts for --steps control steps, recording each step's z_t, p_t, task, clock,
a0 and the command a0 + B * tanh(mean). The NumPy runtime (`irr_jax.runtime.ResidualController`, what the robot PC
runs) then gets the same inputs, one fresh controller per env with increasing time stamps, and the JSON gives the
largest |difference| of its command (before S, as the learner's) and how many steps it refused. The seed's bound for
the runtime is 1e-5. A residual that is exactly zero (untrained) is refused, and `within_bound` also needs the
residual to have moved the command (`max_residual_correction` > 0): a comparison that cannot fail is no check.
"""

from __future__ import annotations

import pathlib
import tempfile

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.agents.sac import ResidualSAC
from irr_jax.agents.trained import load_trained_residual
from irr_jax.envs.assets import load_layouts

BOUND = 1e-5  # the seed's parity bound for the exported runtime


def closed_loop_inputs(sac: ResidualSAC, params: dict, base, env, layouts, steps: int, rng, execute: int = 2):
    """Per step t and env: the residual's inputs (z or None, proprio, task, time, a0) and the JAX command, from the
    combined controller run closed-loop on `layouts` (a chunk of the base's every `execute` steps)."""
    n = layouts.shape[0]
    states = jax.jit(jax.vmap(env.reset_to_layout))(layouts, jax.random.split(rng, n))
    observe = jax.jit(jax.vmap(env.policy_obs))
    query = jax.jit(jax.vmap(base))
    embed = jax.jit(jax.vmap(sac.embed)) if sac.embed is not None else None
    command = jax.jit(jax.vmap(lambda o, a0: sac.residual_apply(params, o, a0, None)))
    step = jax.jit(jax.vmap(env.step))
    rows = []
    chunk = None
    for t in range(steps):  # a verification tool, not a hot path: a handful of steps, one env batch
        obs = observe(states)
        if t % execute == 0:
            chunk = query(obs, jax.random.split(jax.random.fold_in(rng, t), n))
        a0 = chunk[:, t % execute]
        z = embed(obs["image"]) if embed is not None else None
        cmd = command(obs if z is None else {**obs, "z": z}, a0)
        rows.append({"z": None if z is None else np.asarray(z), "proprio": np.asarray(obs["proprio"]),
                     "task": np.asarray(obs["task"]), "time": np.asarray(obs["time"]), "a0": np.asarray(a0),
                     "cmd": np.asarray(cmd)})
        states = step(states, cmd)
    return rows


def runtime_differences(rows: list[dict], runtimes: list, spec: dict | None, env_config) -> tuple:
    """(largest |runtime command - JAX command|, the refused steps, the largest |JAX command - a0|) over `rows`
    (`closed_loop_inputs`), runtimes[i] (a fresh `ResidualController` per env) fed env i's inputs in order."""
    worst, refused, moved = 0.0, [], 0.0
    for t, r in enumerate(rows):
        for i, ctrl in enumerate(runtimes):
            _, info = ctrl(None if r["z"] is None else r["z"][i], r["proprio"][i], r["task"][i], r["a0"][i],
                           stamp=1.0 + t * env_config.ctrl_dt, encoder=spec,
                           elapsed=float(r["time"][i, 0]) * env_config.episode_time)
            if not info["used_residual"]:
                refused.append({"step": t, "env": i, "reason": info["reason"]})
                continue
            worst = max(worst, float(np.abs(np.asarray(info["a_cmd"]) - r["cmd"][i]).max()))
            moved = max(moved, float(np.abs(r["cmd"][i] - r["a0"][i]).max()))
    return worst, refused, moved




def parity(args) -> dict:
    """The command's work from its parsed flags (`irr-jax export-parity --help`): the summary (also in args.out);
    `within_bound` and `refused_count` say whether it passed."""
    import json

    from irr_jax.agents.export import export_checkpoint
    from irr_jax.runtime import ResidualController

    if not 1 <= args.layouts <= 50 or args.steps < 1:
        raise ValueError(f"--layouts must be in 1..50 and --steps >= 1, got {args.layouts} and {args.steps}")
    trained = load_trained_residual(args.checkpoint, best=args.best, phi_dir=args.phi)
    out = trained.params["actor"]["params"]["mlp"]["out"]  # its first 6 outputs are the mean (then log std)
    if not (np.any(np.asarray(out["kernel"])[:, :6]) or np.any(np.asarray(out["bias"])[:6])):
        raise ValueError(f"{args.checkpoint}: the residual is exactly zero (untrained: its output layer starts at "
                         "zero), so the runtime's command is a0 whatever it computes and parity cannot fail there; "
                         "check a trained checkpoint")
    cfg, meta, base, env, sac, params = (trained.config, trained.meta, trained.base, trained.env, trained.sac,
                                         trained.params)
    if cfg.sim_only_features:
        raise ValueError(f"{args.checkpoint}: the residual reads privileged sim poses and cannot be exported")
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = pathlib.Path(args.export_dir or tmp)
        export_checkpoint(args.checkpoint, out_dir, best=args.best, onnx=False)
        runtimes = [ResidualController.load(out_dir) for _ in range(args.layouts)]
    layouts = jnp.asarray(load_layouts("cube_to_container", "validation")[: args.layouts])
    rows = closed_loop_inputs(sac, params, base.policy, env, layouts, args.steps, jax.random.PRNGKey(args.seed),
                              cfg.execute)
    spec = meta["encoder"]
    worst, refused, moved = runtime_differences(rows, runtimes, spec, env.config)
    out = {"checkpoint": args.checkpoint, "which": "best" if args.best else "newest",
           "base_policy": base.record, "encoder": spec, "layouts": args.layouts, "steps": args.steps,
           "compared": args.layouts * args.steps - len(refused), "refused": refused[:10],
           "refused_count": len(refused), "max_abs_diff": worst, "bound": BOUND,
           "within_bound": worst <= BOUND and moved > 0,
           "max_residual_correction": moved, "device": str(jax.devices()[0].device_kind)}
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return out

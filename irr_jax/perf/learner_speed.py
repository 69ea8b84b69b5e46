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

import jax
import jax.numpy as jnp

from irr_jax.agents.row_gather import default_row_chunk
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.perf.timing import best_chained_seconds
from irr_jax.policies import imperfect_policy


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

"""Env throughput: control and physics steps/s and compile time, MJX vs MuJoCo C, printed as JSON.

    irr-jax bench env --quick            # tiny CPU version (< 1 min), same keys
    irr-jax bench env                     # GPU: 1024 / 4096 / 8192 / 16384 envs, MJX + MuJoCo C

Workload: every env runs the scripted expert (chunks of 5, 2 executed) from the home pose of its own
training layout for `--steps` control steps, so approach, grasp and lift contacts are all in the timing.
Physics steps = control steps x substeps x envs. The floor of one MJX physics step comes from XLA's own
cost analysis of the compiled step (FLOPs and bytes accessed), over the device's measured rates.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import make
from irr_jax.envs.layouts import sample_layout
from irr_jax.envs.rollout import _step_frozen
from irr_jax.policies import scripted_expert


def _runner(env, steps: int, execute: int = 2):
    def run(state, rng):
        def chunk(carry, key):
            state = carry
            obs = jax.vmap(env.policy_obs)(state)
            acts = jax.vmap(scripted_expert)(obs, jax.random.split(key, state.done.shape[0]))
            state, _ = jax.lax.scan(lambda s, a: (_step_frozen(env, s, a), None), state,
                                    jnp.swapaxes(acts[:, :execute], 0, 1))
            return state, None

        state, _ = jax.lax.scan(chunk, state, jax.random.split(rng, steps // execute))
        return state

    return jax.jit(run)


def _initial(env, n: int, seed: int = 0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    layouts = jax.vmap(lambda k: sample_layout(k, env.config))(keys)
    return jax.jit(jax.vmap(env.reset_to_layout))(layouts, keys)


def bench(backend: str, n: int, steps: int, **overrides) -> dict:
    env = make("cube_to_container", backend=backend, **overrides)
    state = _initial(env, n)
    run = _runner(env, steps)
    t0 = time.perf_counter()
    out = run(state, jax.random.PRNGKey(1))
    jax.block_until_ready(out.obs)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = run(state, jax.random.PRNGKey(2))
    jax.block_until_ready(out.obs)
    wall = time.perf_counter() - t0
    ctrl = n * steps / wall
    cause = np.asarray(out.pipeline_state.cause)
    return {"backend": backend, "envs": n, "control_steps": steps, "substeps": env.config.n_substeps,
            "wall_s": wall, "compile_s": compile_s, "control_steps_per_s": ctrl,
            "physics_steps_per_s": ctrl * env.config.n_substeps,
            "invalid_episodes": int((cause == 9).sum()), "overrides": overrides}


def step_cost(n: int, compiled: bool = True, **overrides) -> dict:
    """XLA cost analysis of one batched MJX physics step (flops, bytes accessed) for n envs.

    compiled=True analyses the optimized (fused) program: its bytes are what the kernels move. The lowered
    program (compiled=False, no second compile: --quick) counts every intermediate and overstates bytes.
    """
    from mujoco import mjx

    env = make("cube_to_container", backend="mjx", **overrides)
    state = _initial(env, n)
    f = jax.jit(jax.vmap(lambda d: mjx.step(env.mjx_model, d)))
    lowered = f.lower(state.pipeline_state.data)
    cost = lowered.compile().cost_analysis() if compiled else lowered.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return {"envs": n, "flops": float(cost.get("flops", 0.0)), "bytes": float(cost.get("bytes accessed", 0.0)),
            "analysis": "compiled" if compiled else "lowered"}


def device_ceilings() -> dict:
    """Measured fp32 matmul rate and device copy bandwidth (one quick run each)."""
    x = jax.random.normal(jax.random.PRNGKey(0), (4096, 4096), jnp.float32)
    mm = jax.jit(lambda a: a @ a)
    jax.block_until_ready(mm(x))
    t0 = time.perf_counter()
    for _ in range(10):
        y = mm(x)
    jax.block_until_ready(y)
    flops = 10 * 2 * 4096**3 / (time.perf_counter() - t0)
    big = jnp.ones((64 * 1024 * 1024,), jnp.float32)
    cp = jax.jit(lambda a: a * 1.0001)
    jax.block_until_ready(cp(big))
    t0 = time.perf_counter()
    for _ in range(10):
        z = cp(big)
    jax.block_until_ready(z)
    bw = 10 * 2 * big.nbytes / (time.perf_counter() - t0)
    return {"fp32_matmul_flops_per_s": flops, "copy_bytes_per_s": bw}


def peak_memory_bytes() -> int | None:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")

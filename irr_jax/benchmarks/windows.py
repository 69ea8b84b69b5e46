"""Terminal observation windows of whole episodes: roll out, then render only the m window frames.

    result = rollout_windows(env, policy, layouts, rng)        # EpisodeResult with window_qpos and final_state
    images = render_windows(env, result, batch=32)             # uint8 [N, m, H, W, 3]

The rollout keeps the window frames' joint positions (the arm is held still, the cube may still move), never
their images; the camera renders them afterwards from those positions, the final state's mocap poses and its
per-episode scene, in fixed-size batches. The env needs a camera (`camera=True` or `render=True`).
Labels come from the simulator's verdict on every window frame (`result.success`, `result.cause`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs.rollout import EpisodeResult, rollout_episodes


def rollout_windows(env, policy, layouts: jax.Array, rng: jax.Array, execute: int = 2, residual=None,
                    residual_params=None) -> EpisodeResult:
    """`rollout_episodes` with the window frames' qpos and the final states (one compiled loop)."""
    if getattr(env, "renderer", None) is None:
        raise ValueError("rendering the windows needs the env's camera: make(..., camera=True)")
    return rollout_episodes(env, policy, jnp.asarray(layouts), rng, execute=execute, residual=residual,
                            residual_params=residual_params, windows=True)


def render_windows(env, result: EpisodeResult, batch: int = 32) -> np.ndarray:
    """uint8 [N, m, H, W, 3]: each episode's window frames rendered from their recorded qpos."""
    if result.window_qpos is None or result.final_state is None:
        raise ValueError("the result has no window frames: use rollout_windows (windows=True)")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    cs = result.final_state.pipeline_state
    n, m, _ = result.window_qpos.shape
    frames = _frames_fn(env)
    out = []
    flat_q = result.window_qpos.reshape(n * m, -1)
    rows = np.repeat(np.arange(n), m)
    for i in range(0, n * m, batch):
        idx = rows[i:i + batch]
        pad = batch - len(idx)
        sel = np.concatenate([np.arange(i, i + len(idx)), np.full(pad, i + len(idx) - 1)]).astype(int)
        data, scene = _take((cs.data, cs.scene), jnp.asarray(rows[sel]))
        out.append(np.asarray(frames(flat_q[jnp.asarray(sel)], data, scene))[: len(idx)])
    return np.concatenate(out).reshape(n, m, *out[0].shape[1:])


@functools.lru_cache(maxsize=8)
def _frames_fn(env):
    """Compiled once per env (every category and control rendered by it shares the compile): qpos [B, nq], one
    window frame per env of the batch, with each env's data and scene -> rgb [B, H, W, 3]."""
    @jax.jit
    def frames(qpos, data, scene):
        d = data.replace(qpos=qpos)
        return jax.vmap(lambda dd, sc: env.renderer(dd, sc)["rgb"])(d, scene)

    return frames


def _take(tree, rows: jax.Array):
    return jax.tree.map(lambda v: v[rows], tree)


def sample_layouts(config, rng: jax.Array, n: int, outside_margin_m: float = 0.0) -> jax.Array:
    """n training layouts [n, LAYOUT_SIZE] of `config` (an EnvConfig), or with `outside_margin_m` > 0 (RQ4's layout
    shift) n layouts from the training region grown by that margin on every side whose cube or container lies
    outside the training region (drawn in batches, the first n that qualify: a pure function of the key)."""
    import dataclasses

    from irr_jax.envs.layouts import sample_layout

    if outside_margin_m <= 0:
        return jax.vmap(lambda k: sample_layout(k, config))(jax.random.split(rng, n))
    lc = config.layout
    lo, hi = np.asarray(lc.region_low), np.asarray(lc.region_high)
    wide = dataclasses.replace(config, layout=dataclasses.replace(
        lc, region_low=tuple(lo - outside_margin_m), region_high=tuple(hi + outside_margin_m)))
    picked, round_ = [], 0
    while sum(len(p) for p in picked) < n:
        if round_ >= 20:
            raise ValueError(f"no {n} layouts outside the training region within {outside_margin_m} m of it")
        cand = np.asarray(jax.vmap(lambda k: sample_layout(k, wide))(
            jax.random.split(jax.random.fold_in(rng, round_), 4 * n)))
        outside = lambda xy: np.any((xy < lo) | (xy > hi), axis=1)  # noqa: E731
        picked.append(cand[outside(cand[:, 0:2]) | outside(cand[:, 3:5])])
        round_ += 1
    return jnp.asarray(np.concatenate(picked)[:n])

"""The reward's records of the envs on a window frame, rendering only those envs when the env does not render.

The learner calls `window_frame_records` at every env step; only the rows of envs whose new state is a window frame
are kept. Where the observation carries no image (a camera-only env, `make(..., camera=True)`) the camera renders
just those envs, gathered into a fixed-size batch: the smallest rung of the ladder 1, ..., N/32, N/8, N/2 (factors
of 4, see `gather_sizes`) that holds them, all N envs in a step with more, nothing in a step with none (one
`lax.switch`: each branch is compiled once, one runs). A few envs end their episode in any one step, so the rungs
of one and two rows do most of the work: the renders per window frame stay near one.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def gather_sizes(n: int) -> list[int]:
    """The fixed batch sizes (rows rendered) below N: N/2, N/8, N/32, ... and 1, ascending."""
    sizes, k = {1}, n // 2
    while k >= 1:
        sizes.add(k)
        k //= 4
    return sorted(sizes - {n})


def window_frame_records(frame_fn: Callable, env, stepped, obs: dict, frame: jax.Array, needs_image: bool):
    """frame_fn: one env's observation dict -> record (the reward's `frame`); stepped: the envs' new states [N];
    obs: their observations [N]; frame: bool [N], which envs are on a window frame. Returns the records [N, ...]
    (rows of envs not on a window frame are unspecified)."""
    f = jax.vmap(frame_fn)
    if not needs_image or "image" in obs:
        return f(obs)
    n = frame.shape[0]
    render = jax.vmap(lambda st: env.render(st)["rgb"])
    shape = jax.eval_shape(lambda: f({**obs, "image": render(stepped)}))
    sizes = gather_sizes(n)

    def gathered(k):
        def run(_):
            idx = jnp.nonzero(frame, size=k, fill_value=0)[0]  # padding repeats env 0: the same record
            sub = jax.tree.map(lambda v: v[idx], (stepped, obs))
            rec = f({**sub[1], "image": render(sub[0])})
            return jax.tree.map(lambda r: jnp.zeros((n,) + r.shape[1:], r.dtype).at[idx].set(r), rec)
        return run

    branches = [lambda _: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shape)]
    branches += [gathered(k) for k in sizes] + [lambda _: f({**obs, "image": render(stepped)})]
    count = jnp.sum(frame)
    index = jnp.where(count == 0, 0, 1 + jnp.searchsorted(jnp.asarray(sizes, jnp.int32), count))
    return jax.lax.switch(index, branches, None)

"""The reward's records of the envs on a window frame, rendering (or embedding) only those envs.

The learner calls `window_frame_records` at every env step; only the rows of envs whose new state is a window frame
are kept. Where the observation carries no image (a camera-only env, `make(..., camera=True)`) the camera renders
just those envs, `chunk` rows at a time: their indices are gathered to the front, and a loop whose trip count is
ceil(frames / chunk) renders and records one chunk per iteration (nothing in a step with no window frame). The
render and the reward's frame function (phi's encoder for IRR) are compiled once, for one chunk, whatever the
number of envs. A few envs end their episode in any one step, so with the default chunk (N/32, at least 1) most
steps with a frame run one iteration and the renders per window frame stay near one. Where the observation does
carry the image (a rendering env: a visual base policy, image features), the same gather skips the render and runs
only the reward's frame function (phi's encoder) on those rows, not on every env at every step.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def default_chunk(n: int) -> int:
    """Rows rendered per loop iteration for N envs: N/32 (at least 1)."""
    return max(1, n // 32)


def window_frame_records(frame_fn: Callable, env, stepped, obs: dict, frame: jax.Array, needs_image: bool,
                         chunk: int | None = None):
    """frame_fn: one env's observation dict -> record (the reward's `frame`); stepped: the envs' new states [N];
    obs: their observations [N]; frame: bool [N], which envs are on a window frame; chunk: rows rendered per
    iteration (default `default_chunk(N)`). Returns the records [N, ...] (rows of envs not on a window frame are
    unspecified)."""
    f = jax.vmap(frame_fn)
    if not needs_image:
        return f(obs)
    rendered = "image" in obs  # the observation carries the image: gather it instead of rendering
    n = frame.shape[0]
    k = default_chunk(n) if chunk is None else int(chunk)
    if not 1 <= k <= n:
        raise ValueError(f"chunk must be in 1..{n} (the number of envs), got {k}")
    render = jax.vmap(lambda st: env.render(st)["rgb"])
    image_of = (lambda sub_state, sub_obs: sub_obs["image"]) if rendered else (  # noqa: E731
        lambda sub_state, sub_obs: render(sub_state))
    first = lambda v: v[:k]  # noqa: E731
    shape = jax.eval_shape(lambda: f({**jax.tree.map(first, obs), "image": image_of(
        jax.tree.map(first, stepped), jax.tree.map(first, obs))}))
    slots = -(-n // k) * k
    # the frame envs first, then padding that repeats env 0 (its own record: a duplicate write of one value)
    order = jnp.nonzero(frame, size=slots, fill_value=0)[0]
    count = jnp.sum(frame.astype(jnp.int32))

    def body(i, out):
        idx = jax.lax.dynamic_slice(order, (i * k,), (k,))
        sub_state, sub_obs = jax.tree.map(lambda v: v[idx], (stepped, obs))
        rec = f({**sub_obs, "image": image_of(sub_state, sub_obs)})
        return jax.tree.map(lambda o, r: o.at[idx].set(r), out, rec)

    empty = jax.tree.map(lambda s: jnp.zeros((n,) + s.shape[1:], s.dtype), shape)
    return jax.lax.fori_loop(0, (count + k - 1) // k, body, empty)

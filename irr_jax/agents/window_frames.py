"""The reward's records of the envs on a window frame, rendering (or embedding) only those envs.

The learner calls `window_frame_records` at every env step; only the rows of envs whose new state is a window frame
are kept. Where the observation carries no image (a camera-only env, `make(..., camera=True)`) the camera renders just
those envs, `chunk` rows at a time: their indices are gathered to the front, and a loop whose trip count is
ceil(frames / chunk) renders and records one chunk per iteration (`irr_jax.agents.row_gather.replace_rows`; nothing in
a step with no window frame). The render and the reward's frame function (phi's encoder for IRR) are compiled once,
for one chunk, whatever the number of envs. A few envs end their episode in any one step, so with the default chunk
(N/32, at least 1) most steps with a frame run one iteration and the renders per window frame stay near one. Where the
observation does carry the image (a rendering env: a visual base policy, image features), the same gather skips the
render and runs only the reward's frame function (phi's encoder) on those rows, not on every env at every step.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from irr_jax.agents.row_gather import default_row_chunk as default_chunk  # rows per iteration: N/32, at least 1
from irr_jax.agents.row_gather import replace_rows


def window_frame_records(frame_fn: Callable, env, stepped, obs: dict, frame: jax.Array, needs_image: bool,
                         chunk: int | None = None):
    """frame_fn: one env's observation dict -> record (the reward's `frame`); stepped: the envs' new states [N];
    obs: their observations [N]; frame: bool [N], which envs are on a window frame; chunk: rows rendered per
    iteration (default `default_chunk(N)`). Returns the records [N, ...] (rows of envs not on a window frame are
    zeros)."""
    f = jax.vmap(frame_fn)
    if not needs_image:
        return f(obs)
    rendered = "image" in obs  # the observation carries the image: gather it instead of rendering
    n = frame.shape[0]
    k = default_chunk(n) if chunk is None else int(chunk)
    render = jax.vmap(lambda st: env.render(st)["rgb"])
    image_of = (lambda sub_state, sub_obs: sub_obs["image"]) if rendered else (  # noqa: E731
        lambda sub_state, sub_obs: render(sub_state))
    records = lambda rows: f({**rows[1], "image": image_of(*rows)})  # noqa: E731
    first = lambda v: v[: min(k, n)]  # noqa: E731
    shape = jax.eval_shape(records, jax.tree.map(first, (stepped, obs)))
    empty = jax.tree.map(lambda s: jnp.zeros((n,) + s.shape[1:], s.dtype), shape)
    return replace_rows(records, frame, (stepped, obs), empty, k)  # refuses a chunk outside 1..N

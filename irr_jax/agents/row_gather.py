"""Run a batched function on the selected rows of a batch only, a fixed-size chunk of rows at a time.

The learner steps N envs at once, but some work concerns only a few of them in any one step: the envs whose episode
just ended need a fresh episode (a reset, which renders its first observation when the env renders). Computing it
for all N and keeping a few rows wastes N / (rows kept) of it. `replace_rows` gathers the selected rows' indices to
the front and runs `fn` on `chunk` of them per iteration of a loop whose trip count is ceil(selected / chunk): no
iteration in a step with none selected, and `fn` is compiled once, for one chunk, whatever N is. The result equals
`where(mask, fn(all rows), base)` row for row.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def default_row_chunk(n: int) -> int:
    """Rows per loop iteration for a batch of N: N/32 (at least 1); a few envs finish in any one step."""
    return max(1, n // 32)


def replace_rows(fn: Callable, mask: jax.Array, inputs, base, chunk: int | None = None):
    """`base` [N, ...] (a pytree) with each row i where mask[i] replaced by row i of fn(inputs), computing fn only
    on the selected rows. fn: a batched function, inputs [k, ...] -> a pytree shaped like `base`'s rows [k, ...]
    (it must not mix rows: row j of its output depends on row j of its input only). mask: bool [N]. inputs: a
    pytree of [N, ...] arrays. chunk: rows per iteration (default `default_row_chunk(N)`)."""
    n = mask.shape[0]
    k = default_row_chunk(n) if chunk is None else int(chunk)
    if not 1 <= k <= n:
        raise ValueError(f"chunk must be in 1..{n} (the batch size), got {k}")
    for leaf in jax.tree.leaves((inputs, base)):
        if leaf.shape[:1] != (n,):
            raise ValueError(f"every input and base leaf must have {n} rows (the mask's), got shape {leaf.shape}")
    slots = -(-n // k) * k
    order = jnp.nonzero(mask, size=slots, fill_value=n)[0]  # selected rows first, then n: out of bounds
    count = jnp.sum(mask.astype(jnp.int32))

    def body(i, out):
        idx = jax.lax.dynamic_slice(order, (i * k,), (k,))
        rows = jax.tree.map(lambda v: v[jnp.minimum(idx, n - 1)], inputs)  # padding reads row n-1, writes nothing
        new = fn(rows)
        return jax.tree.map(lambda o, r: o.at[idx].set(r.astype(o.dtype), mode="drop"), out, new)

    return jax.lax.fori_loop(0, (count + k - 1) // k, body, base)

"""A replay buffer on the device: a ring of pytrees with a fixed capacity, inserted and sampled in jit.

Each field of a transition is stored as [capacity, ...]. Fields named in `bf16_fields` (e.g. image embeddings)
are stored in bfloat16 and returned as float32. Insertion takes a batch [n, ...] (one row per env) and wraps;
sampling is uniform over the rows written so far.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayState:
    data: dict  # field -> [capacity, ...]
    position: jax.Array  # int32: next row to write
    size: jax.Array  # int32: rows written (<= capacity)
    bf16_fields: tuple[str, ...] = struct.field(pytree_node=False, default=())

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def replay_init(example: dict, capacity: int, bf16_fields: tuple[str, ...] = ()) -> ReplayState:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis)."""
    if capacity < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    unknown = set(bf16_fields) - set(example)
    if unknown:
        raise ValueError(f"bf16_fields {sorted(unknown)} are not transition fields {sorted(example)}")

    def alloc(name, x):
        x = jnp.asarray(x)
        dtype = jnp.bfloat16 if name in bf16_fields else x.dtype
        return jnp.zeros((capacity,) + x.shape, dtype)

    data = {k: alloc(k, v) for k, v in example.items()}
    return ReplayState(data, jnp.int32(0), jnp.int32(0), tuple(bf16_fields))


def replay_insert(state: ReplayState, batch: dict) -> ReplayState:
    """Write n transitions (each field [n, ...]) at the ring position."""
    if set(batch) != set(state.data):
        raise ValueError(f"transition fields {sorted(batch)} differ from the buffer's {sorted(state.data)}")
    n = jax.tree.leaves(batch)[0].shape[0]
    idx = (state.position + jnp.arange(n)) % state.capacity
    data = {k: state.data[k].at[idx].set(batch[k].astype(state.data[k].dtype)) for k in state.data}
    return state.replace(data=data, position=(state.position + n) % state.capacity,
                         size=jnp.minimum(state.size + n, state.capacity))


def replay_sample(state: ReplayState, rng: jax.Array, batch_size: int) -> dict:
    """batch_size transitions drawn uniformly from the rows written (float32 for bf16-stored fields)."""
    idx = jax.random.randint(rng, (batch_size,), 0, jnp.maximum(state.size, 1))
    return {k: (v[idx].astype(jnp.float32) if k in state.bf16_fields else v[idx]) for k, v in state.data.items()}

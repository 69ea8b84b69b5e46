"""A replay buffer on the device: a ring of pytrees laid out [slot, env], inserted and sampled inside jit.

Each field of a transition is stored as [slots, width, ...]: one slot per batched env step, one column per env
(width = number of envs, capacity = slots * width transitions). Fields named in `bf16_fields` (e.g. image
embeddings) are stored in bfloat16 and returned as float32.

Sampling is uniform over the written slots and stratified over envs (every env column contributes equally,
which is uniform over transitions since each step writes one transition per env). Because the env axis is a
batch axis of every gather, a buffer sharded over envs (multi-device training) samples without communication.

n-step returns (`n_step > 1`) follow each sampled column forward in time and stop at the first `done`:

    R = sum_{k<m} gamma^k r_{t+k},   next_obs = s'_{t+m-1},   terminal = terminal_{t+m-1},   discount = gamma^m

with m <= n the steps up to and including the episode end, so truncations still bootstrap (terminal = 0) and
true terminals do not. Only slots with n - 1 written successors are sampled.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayState:
    data: dict  # field -> [slots, width, ...]
    position: jax.Array  # int32: next slot to write
    size: jax.Array  # int32: slots written (<= slots)
    bf16_fields: tuple[str, ...] = struct.field(pytree_node=False, default=())

    @property
    def slots(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]

    @property
    def width(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[1]

    @property
    def capacity(self) -> int:
        return self.slots * self.width


def replay_init(example: dict, capacity: int, width: int = 1, bf16_fields: tuple[str, ...] = ()) -> ReplayState:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis).

    capacity: transitions held (rounded down to a multiple of width); width: transitions per insert (envs)."""
    if width < 1 or capacity < width:
        raise ValueError(f"capacity ({capacity}) must be >= width ({width}) >= 1")
    unknown = set(bf16_fields) - set(example)
    if unknown:
        raise ValueError(f"bf16_fields {sorted(unknown)} are not transition fields {sorted(example)}")
    slots = capacity // width

    def alloc(name, x):
        x = jnp.asarray(x)
        dtype = jnp.bfloat16 if name in bf16_fields else x.dtype
        return jnp.zeros((slots, width) + x.shape, dtype)

    data = {k: alloc(k, v) for k, v in example.items()}
    return ReplayState(data, jnp.int32(0), jnp.int32(0), tuple(bf16_fields))


def replay_insert(state: ReplayState, batch: dict) -> ReplayState:
    """Write one slot: `width` transitions (each field [width, ...]) at the ring position."""
    if set(batch) != set(state.data):
        raise ValueError(f"transition fields {sorted(batch)} differ from the buffer's {sorted(state.data)}")
    n = jax.tree.leaves(batch)[0].shape[0]
    if n != state.width:
        raise ValueError(f"insert {n} transitions per call into a buffer of width {state.width}")
    data = {k: state.data[k].at[state.position].set(batch[k].astype(state.data[k].dtype)) for k in state.data}
    return state.replace(data=data, position=(state.position + 1) % state.slots,
                         size=jnp.minimum(state.size + 1, state.slots))


def replay_ready(state: ReplayState, batch_size: int, n_step: int = 1) -> jax.Array:
    """Whether `replay_sample(state, _, batch_size, n_step)` has enough written slots."""
    return (state.size >= n_step) & (state.size * state.width >= batch_size)


def _gather(arr: jax.Array, t: jax.Array, width: int, batch_size: int) -> jax.Array:
    """arr [S, W, ...] at slots t -> [B, ...]; columns are fixed by the layout (see _columns)."""
    if batch_size >= width:  # t [W, B / W]: every env column gives B / W rows
        return jax.vmap(lambda col, ti: col[ti], in_axes=(1, 0))(arr, t).reshape((batch_size,) + arr.shape[2:])
    g = width // batch_size  # t [B], j [B]: row b comes from column b * g + j
    t, j = t
    grouped = arr.reshape((arr.shape[0], batch_size, g) + arr.shape[2:])
    return jax.vmap(lambda col, ti, ji: col[ti, ji], in_axes=(1, 0, 0))(grouped, t, j)


def _columns(rng, slots_valid, base, slots, width, batch_size):
    """Random slot offsets (and group members when B < W), shaped for _gather."""
    k_t, k_j = jax.random.split(rng)
    if batch_size >= width:
        if batch_size % width:
            raise ValueError(f"batch_size ({batch_size}) must be a multiple of the env count ({width}) or divide it")
        u = jax.random.randint(k_t, (width, batch_size // width), 0, jnp.maximum(slots_valid, 1))

        def shift(t, k):  # k: an int, or per-row steps [B] in the batch's order (row b = column b // (B / W))
            return (t + (jnp.reshape(k, t.shape) if jnp.ndim(k) else k)) % slots

        return (base + u) % slots, shift
    if width % batch_size:
        raise ValueError(f"batch_size ({batch_size}) must be a multiple of the env count ({width}) or divide it")
    u = jax.random.randint(k_t, (batch_size,), 0, jnp.maximum(slots_valid, 1))
    j = jax.random.randint(k_j, (batch_size,), 0, width // batch_size)
    return ((base + u) % slots, j), lambda t, k: ((t[0] + k) % slots, t[1])


def replay_sample(state: ReplayState, rng: jax.Array, batch_size: int, n_step: int = 1,
                  gamma: float = 0.99) -> dict:
    """batch_size transitions [B, ...] (float32 for bf16-stored fields).

    With n_step > 1 the fields `reward`, `next_obs`, `terminal` are the n-step ones (module docstring), needing
    `done` (terminal or truncated) and `terminal` fields; `discount` [B] (gamma^m) is added either way."""
    slots, width = state.slots, state.width
    valid = state.size - (n_step - 1)
    t, shift = _columns(rng, valid, state.position - state.size, slots, width, batch_size)
    get = lambda name, tt: _gather(state.data[name], tt, width, batch_size)
    out = {k: get(k, t) for k in state.data}
    if n_step > 1:
        alive = jnp.ones(batch_size)
        ret, steps = jnp.zeros(batch_size), jnp.zeros(batch_size, jnp.int32)
        for k in range(n_step):
            tk = shift(t, k)
            ret = ret + alive * gamma**k * get("reward", tk).astype(jnp.float32)
            steps = steps + alive.astype(jnp.int32)
            alive = alive * (1.0 - get("done", tk).astype(jnp.float32))
        end = shift(t, steps - 1)  # per row: the slot of the last step included (steps >= 1)
        out.update(reward=ret, next_obs=get("next_obs", end), terminal=get("terminal", end),
                   discount=gamma ** steps.astype(jnp.float32))
    else:
        out["discount"] = jnp.full(batch_size, gamma, jnp.float32)
    return {k: (v.astype(jnp.float32) if k in state.bf16_fields else v) for k, v in out.items()}

"""Data-parallel placement of a residual SAC run over devices (GSPMD: one program, sharded arrays).

Envs are split over the mesh axis "data" (env state, base-policy chunks, window records: axis 0; replay
buffer: its env axis 1), so each device steps its own envs and samples its own replay columns; networks,
optimizer states, temperature and normalizer are replicated, and XLA averages the gradients of the sharded
batch (an all-reduce). The same program on one device gives the same numbers up to reduction order.
Multi-host: call `jax.distributed.initialize()` first; `data_mesh()` then spans every host's devices.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

ENV_FIELDS = ("env_state", "obs", "chunk", "chunk_index", "window", "window_count")


def data_mesh(devices: int | None = None) -> Mesh:
    """A 1-D mesh named "data" over the first `devices` devices (all of them when None or 0)."""
    avail = jax.devices()
    n = len(avail) if not devices else devices
    if n > len(avail):
        raise ValueError(f"asked for {n} devices, have {len(avail)}: {avail}")
    return Mesh(np.array(avail[:n]), ("data",))


def state_shardings(ts, mesh: Mesh):
    """A TrainState-shaped pytree of NamedShardings for `ts` (see the module docstring)."""
    rep, env = NamedSharding(mesh, P()), NamedSharding(mesh, P("data"))
    fields = {f: jax.tree.map(lambda _: env, getattr(ts, f)) for f in ENV_FIELDS}
    replicated = jax.tree.map(lambda _: rep, ts.replace(**{f: None for f in ENV_FIELDS}, replay=None))
    replay = ts.replay.replace(data=jax.tree.map(lambda _: NamedSharding(mesh, P(None, "data")), ts.replay.data),
                               position=rep, size=rep)
    return replicated.replace(replay=replay, **fields)


def constrain(x, mesh: Mesh | None, spec: P):
    """with_sharding_constraint on every leaf of x (no-op without a mesh)."""
    if mesh is None:
        return x
    return jax.tree.map(lambda v: jax.lax.with_sharding_constraint(v, NamedSharding(mesh, spec)), x)

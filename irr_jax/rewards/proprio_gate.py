"""A positive-only proprioceptive gate on eq. 5's validity factor q_T (the seed's "where a task requires
proprioception", section 5).

    gate = fit_proprio_gate(states, tasks, dims=("gripper.width",), margin=0.002)  # the bank's success windows
    ok = gate_passes(proprio [m, 20], valid [m], low [D], high [D], dims)             # bool [], in jit

Some near misses look like a success to a frozen image encoder but not to the robot's own joints: a cube held
closed-fingered just above the container (the near-miss benchmark's `held_above`, accepted 51 % of the time by
the 4 x 4 grid at the positive-only eta) fills the image as a placed cube does, yet every one of the demos'
successful endpoints has the gripper open. The gate records, per task, the range [min - margin, max + margin] of
chosen proprioceptive dimensions over the successful demos' window frames (no failure is looked at: positive-only,
like eta) and sets q_T = 0 for a window with any frame outside it. What it costs: D floats per window frame.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

# p_t's layout (irr_jax.envs.pick_place): joint angles, joint velocities, TCP position, TCP quaternion, gripper
PROPRIO_NAMES = (tuple(f"joint{i}.pos" for i in range(1, 7)) + tuple(f"joint{i}.vel" for i in range(1, 7))
                 + ("tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz", "gripper.width"))


def proprio_dims(names) -> tuple[int, ...]:
    """Indices into p_t of the named dimensions (see `PROPRIO_NAMES`); unknown names are an error."""
    names = tuple(names)
    bad = [n for n in names if n not in PROPRIO_NAMES]
    if bad or not names:
        raise ValueError(f"unknown proprioceptive dimension(s) {bad or names!r}; choose from {PROPRIO_NAMES}")
    if len(set(names)) != len(names):
        raise ValueError(f"a proprioceptive dimension is named twice: {names!r}")
    return tuple(PROPRIO_NAMES.index(n) for n in names)


@dataclasses.dataclass(frozen=True)
class ProprioGate:
    names: tuple[str, ...]  # dimensions of p_t (PROPRIO_NAMES)
    low: tuple[tuple[float, ...], ...]  # per task, per dimension (p_t's units: m, rad, rad/s); NaN: no references
    high: tuple[tuple[float, ...], ...]
    margin: float  # added on both sides of the observed range (the dimensions' units)

    @property
    def dims(self) -> tuple[int, ...]:
        return proprio_dims(self.names)

    def to_json(self) -> dict:
        return {"names": list(self.names), "low": [list(v) for v in self.low], "high": [list(v) for v in self.high],
                "margin": self.margin}

    @staticmethod
    def from_json(d: dict) -> ProprioGate:
        gate = ProprioGate(tuple(d["names"]), tuple(tuple(float(x) for x in v) for v in d["low"]),
                           tuple(tuple(float(x) for x in v) for v in d["high"]), float(d["margin"]))
        proprio_dims(gate.names)  # checks the names
        if len(gate.low) != len(gate.high) or any(len(v) != len(gate.names) for v in gate.low + gate.high):
            raise ValueError(f"proprio gate: low/high must be [tasks][{len(gate.names)}], got {d['low']}, {d['high']}")
        return gate

    def arrays(self) -> tuple[jax.Array, jax.Array]:
        """(low [T, D], high [T, D]) float32; a task without references gets an empty range (never passes)."""
        low = np.nan_to_num(np.asarray(self.low, np.float32), nan=np.inf)
        high = np.nan_to_num(np.asarray(self.high, np.float32), nan=-np.inf)
        return jnp.asarray(low), jnp.asarray(high)


def fit_proprio_gate(states, tasks, num_tasks: int, names=("gripper.width",), margin: float = 0.002) -> ProprioGate:
    """Positive-only ranges from the successful windows' states [n, m, 20] (float) with their task ids [n]."""
    s = np.asarray(states, np.float64)
    t = np.asarray(tasks, int)
    if s.ndim != 3 or s.shape[-1] != len(PROPRIO_NAMES):
        raise ValueError(f"states must be [n, m, {len(PROPRIO_NAMES)}] (p_t of each window frame), got {s.shape}")
    if t.shape != (s.shape[0],):
        raise ValueError(f"tasks must be [{s.shape[0]}], got {t.shape}")
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0 (the dimensions' units), got {margin}")
    if not np.all(np.isfinite(s)):
        raise ValueError("window states contain NaN or inf")
    dims = list(proprio_dims(names))
    low, high = [], []
    for g in range(num_tasks):
        sel = s[t == g][:, :, dims].reshape(-1, len(dims))
        if len(sel):
            low.append(tuple(float(v) - margin for v in sel.min(0)))
            high.append(tuple(float(v) + margin for v in sel.max(0)))
        else:
            low.append((float("nan"),) * len(dims))
            high.append((float("nan"),) * len(dims))
    return ProprioGate(tuple(names), tuple(low), tuple(high), float(margin))


def gate_passes(proprio: jax.Array, valid: jax.Array, low: jax.Array, high: jax.Array) -> jax.Array:
    """bool []: every valid window frame's gated dimensions (proprio [m, D], already selected) lie in [low, high]
    ([D] each); a window with no valid frame fails."""
    inside = jnp.all((proprio >= low) & (proprio <= high), axis=-1)
    return jnp.all(inside | ~valid) & jnp.any(valid)

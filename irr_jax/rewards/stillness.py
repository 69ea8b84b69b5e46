"""A positive-only stillness gate on eq. 5's validity factor q_T: the window must not change while it is watched.

    motion = window_motion(z [n, m, d], valid [n, m])                  # [n]: phi's largest frame-to-frame change
    delta = fit_stillness(motion_of_successes, tasks, num_tasks, margin=0.005)   # per task, from the demos
    ok = motion <= delta[g]                                             # in jit: q_T = 0 otherwise

Eq. 5's persistence takes the minimum score over the m window frames, so a window passes when every frame looks
like a success. A cube that rests inside and then leaves can still pass. On the last frame it is in flight just
above the container, and that frame scores like the others. This is the near-miss benchmark's `transient`
category: positive-only IRR accepted 27–32 of its 100 windows (on the CPU and the H100). A success's window is
still, because the arm is held and the cube at rest. In φ's embedding its consecutive frames lie within the video
codec's noise of each other: at most 0.020 apart (grid 4×4, L2-normalized) over the shipped demos' 241 successful
windows, and at most 0.0001 apart in freshly rendered ones. A transient's frames lie at least 0.035 apart. The gate
records, per task, the largest frame-to-frame distance over the bank's successful demo windows plus `margin`. It
sets q_T = 0 for a window that moves more, and it looks at no failure, like η and the proprioceptive gate. It costs
m - 1 distances per window, on embeddings the reward computes anyway.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def window_motion(z: jax.Array, valid: jax.Array) -> jax.Array:
    """[...]: the largest L2 distance between consecutive valid frames' embeddings z [..., m, d] (valid [..., m]);
    0 for a window with fewer than two valid consecutive frames."""
    if z.ndim < 2 or valid.shape != z.shape[:-1]:
        raise ValueError(f"z must be [..., m, d] and valid [..., m], got {z.shape} and {valid.shape}")
    step = jnp.linalg.norm(jnp.diff(z, axis=-2), axis=-1)  # [..., m - 1]
    both = valid[..., 1:] & valid[..., :-1]
    return jnp.max(jnp.where(both, step, 0.0), axis=-1, initial=0.0)


def fit_stillness(motion, tasks, num_tasks: int, margin: float = 0.005) -> tuple[float, ...]:
    """Per task, the largest motion [n] of its successful windows (task ids [n]) plus margin (embedding-distance
    units); NaN for a task without windows (such a task never passes: see `stillness_limits`)."""
    mo, t = np.asarray(motion, np.float64), np.asarray(tasks, int)
    if mo.ndim != 1 or t.shape != mo.shape:
        raise ValueError(f"motion and tasks must be [n] each, got {mo.shape} and {t.shape}")
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    if not np.all(np.isfinite(mo)) or np.any(mo < 0):
        raise ValueError("window motions must be finite and >= 0")
    return tuple(float(mo[t == g].max()) + margin if np.any(t == g) else float("nan") for g in range(num_tasks))


def stillness_limits(delta) -> jax.Array:
    """float32 [T] for use in jit; a task without references (NaN) gets -inf: nothing passes."""
    return jnp.asarray(np.nan_to_num(np.asarray(delta, np.float32), nan=-np.inf))

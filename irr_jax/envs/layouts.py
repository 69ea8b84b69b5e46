"""The placement protocol: where the cube and the containers start.

A layout is a float32 vector [LAYOUT_SIZE]:
  [cube_x, cube_y, cube_yaw, c0_x, c0_y, c0_yaw, c1_x, c1_y, c1_yaw, target]
positions in m on the table (z = 0 plane, base frame), yaws in rad, `target` the index (0 or 1) of the
correct container (always 0 for cube_to_container, where container 1 is unused and zero, or holds the distractor
cube's x, y, yaw with `EnvConfig.distractor`). For cube_to_fixture, slot 0 is the fixture (yaw uniform in
+-fixture_yaw_range) and slot 1 the blue container (the wrong place); the target is always 0.

Training layouts: `sample_layout(rng, config)`: cube and container centres uniform in the region
`LayoutConfig.region_low..region_high`, cube yaw uniform in +-cube_yaw_range, container yaw uniform in
+-container_yaw_range, minimum centre distances enforced by drawing `_CANDIDATES` candidates and keeping the first
valid one (a pure function of the key: same seed, same layout). The target container of
cube_to_target_container is a fair coin.

Fixed layout sets per task, written once by `scripts/make_layouts.py` from this sampler and never regenerated:
- evaluation (`assets/racer3/eval_layouts.json`, 50, seed `EVAL_SEED`): reports a final policy, once;
- validation (`assets/racer3/validation_layouts.json`, 50, seed `VALIDATION_SEED`): tuning and checkpoint selection;
- evaluation200 (`assets/racer3/eval200_layouts.json`, 200) and validation100
  (`assets/racer3/validation100_layouts.json`, 100): the larger protocol (a Wilson interval about +-7 points wide
  at 200 instead of +-14 at 50); the 50-layout sets stay for continuity. Report on evaluation200, tune on
  validation100.
No two sets share a layout (`tests/test_env.py`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from irr_jax.envs.config import TASK_IDS, EnvConfig

LAYOUT_SIZE = 10
EVAL_SEED = 20260331
VALIDATION_SEED = 20261215
EVAL200_SEED = 20261223
VALIDATION100_SEED = 20261224
N_EVAL_LAYOUTS = 50
# split -> (file under assets/racer3, sampler seed, layouts per task)
SPLITS = {"evaluation": ("eval_layouts.json", EVAL_SEED, N_EVAL_LAYOUTS),
          "validation": ("validation_layouts.json", VALIDATION_SEED, N_EVAL_LAYOUTS),
          "evaluation200": ("eval200_layouts.json", EVAL200_SEED, 200),
          "validation100": ("validation100_layouts.json", VALIDATION100_SEED, 100)}
REPORT_SPLITS = ("evaluation", "evaluation200")  # report once; the others tune and select
_CANDIDATES = 64


def sample_layout(rng: jax.Array, config: EnvConfig) -> jax.Array:
    """One training layout [LAYOUT_SIZE] for `config.task`."""
    lc = config.layout
    k_xy, k_yaw, k_target = jax.random.split(rng, 3)
    lo, hi = jnp.asarray(lc.region_low), jnp.asarray(lc.region_high)
    xy = jax.random.uniform(k_xy, (_CANDIDATES, 3, 2), minval=lo, maxval=hi)
    two = config.task == "cube_to_target_container"
    fixture = config.task == "cube_to_fixture"
    third = two or fixture or config.distractor  # container 1's slot: the second container, or the distractor cube
    d_cube0 = jnp.linalg.norm(xy[:, 0] - xy[:, 1], axis=-1)
    d_cube1 = jnp.linalg.norm(xy[:, 0] - xy[:, 2], axis=-1)
    d_01 = jnp.linalg.norm(xy[:, 1] - xy[:, 2], axis=-1)
    ok = d_cube0 >= lc.min_cube_container_distance
    if third:
        ok &= (d_cube1 >= lc.min_cube_container_distance) & (d_01 >= lc.min_container_distance)
    pick = xy[jnp.argmax(ok)]  # first valid candidate (the region makes a valid one near-certain)
    yaw = jax.random.uniform(k_yaw, (3,), minval=-1.0, maxval=1.0)
    third_yaw = lc.cube_yaw_range if config.distractor else lc.container_yaw_range  # the distractor is a cube
    first_yaw = lc.fixture_yaw_range if fixture else lc.container_yaw_range
    yaw = yaw * jnp.array([lc.cube_yaw_range, first_yaw, third_yaw])
    target = jax.random.bernoulli(k_target).astype(jnp.float32) if two else jnp.float32(0.0)
    c1 = jnp.concatenate([pick[2], yaw[2:3]]) if third else jnp.zeros(3)

    return jnp.concatenate([pick[0], yaw[0:1], pick[1], yaw[1:2], c1, target[None]]).astype(jnp.float32)


def layout_task_id(layout: jax.Array, config: EnvConfig) -> jax.Array:
    """Global task id (int32) of an episode: selects the reference bank (see `TASK_IDS`)."""
    if config.task == "cube_to_target_container":
        return (TASK_IDS["cube_to_target_container/container"] + layout[9]).astype(jnp.int32)
    return jnp.int32(TASK_IDS[config.task])


def validate_layouts(layouts, config: EnvConfig) -> None:
    """Raise ValueError for layouts of the wrong shape or outside the table region (host-side check)."""
    import numpy as np

    arr = np.asarray(layouts)
    if arr.ndim != 2 or arr.shape[1] != LAYOUT_SIZE:
        raise ValueError(f"layouts must have shape [N, {LAYOUT_SIZE}], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("layouts contain NaN or inf")
    lo = np.asarray(config.layout.region_low) - 0.05
    hi = np.asarray(config.layout.region_high) + 0.05
    for name, cols in (("cube", [0, 1]), ("container 0", [3, 4])):
        xy = arr[:, cols]
        bad = np.where(np.any((xy < lo) | (xy > hi), axis=1))[0]
        if bad.size:
            raise ValueError(f"{name} of layout {int(bad[0])} at {xy[bad[0]].tolist()} is outside the "
                             f"table region {lo.tolist()}..{hi.tolist()} m")
    if not np.all(np.isin(arr[:, 9], (0.0, 1.0))):
        raise ValueError(f"layout target index must be 0 or 1, got {np.unique(arr[:, 9]).tolist()}")

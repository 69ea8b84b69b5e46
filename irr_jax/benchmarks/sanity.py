"""RQ1's controls: the true successes with the object taken out of the scene, or moved elsewhere on the table.

A detector that claims to see a placed cube must score a window lower when the cube is not there. These two
categories make that testable layout by layout:

- `absent`: a `correct` window re-rendered with the cube out of the scene (under the floor, which hides it from
  every camera), the arm, the container, the light and the camera exactly as they were;
- `elsewhere`: the same window with the cube resting on the table, in view, 12-25 cm from the container centre
  (`NearMissConfig.elsewhere_distance_m`), its yaw kept.

Each is derived from the `correct` category's own rollout (its first n windows, `pair_index` naming the one), so a
paired difference r_T(correct) - r_T(derived) is defined for every window and every detector (`paired_differences`).
Labels come from the simulator's success test (`inside_container`) on the edited state, never from the intent:
the cube out of the container is a failure.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.benchmarks.windows import render_windows
from irr_jax.envs import TerminationCause
from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.termination import CUBE_HALF, inside_container

SANITY = ("absent", "elsewhere")
HIDDEN_Z = -2.0  # m: the cube's centre under the floor plane (z = -0.61 m; assets/racer3/scene.xml)


def edited_cube_positions(category: str, final_priv: np.ndarray, seed: int, distance_m: tuple[float, float],
                          region: tuple[tuple[float, float], tuple[float, float]]) -> np.ndarray:
    """[n, 3] cube centres (m) for the derived windows: under the floor (absent), or resting on the table at
    `distance_m` from the container centre, inside the layout region grown by 5 cm (elsewhere; a pure function of
    `seed`). final_priv [n, 17]: the correct windows' privileged state (cube xyz 0:3, container x, y, yaw 10:13)."""
    if category not in SANITY:
        raise ValueError(f"derived categories are {SANITY}, got {category!r}")
    n = len(final_priv)
    if category == "absent":
        return np.concatenate([final_priv[:, 0:2], np.full((n, 1), HIDDEN_Z)], 1).astype(np.float32)
    lo, hi = np.asarray(region[0]) - 0.05, np.asarray(region[1]) + 0.05
    rng = np.random.default_rng(seed)
    out = np.zeros((n, 3), np.float32)
    for i in range(n):  # a few dozen draws each at most: the region is ~0.34 x 0.62 m
        box = final_priv[i, 10:12]
        for _ in range(1000):
            angle = rng.uniform(0, 2 * np.pi)
            xy = box + rng.uniform(*distance_m) * np.array([np.cos(angle), np.sin(angle)])
            if np.all(xy >= lo) and np.all(xy <= hi):
                break
        else:
            raise RuntimeError(f"no table spot {distance_m} m from container {box} inside {lo}..{hi}")
        out[i] = (*xy, TABLE_HEIGHT + CUBE_HALF)
    return out


def derive_windows(category: str, env, result, correct: dict, n: int, seed: int, distance_m, region,
                   batch: int) -> dict:
    """The derived category's windows from the correct rollout `result` (its first n episodes): the same fields as
    the benchmark's generated categories, plus `pair_index` [n]. `correct`: the correct windows' dict (its layouts,
    p_t, task ids); batch: window frames per render call."""
    ids = env.ids
    take = lambda tree: jax.tree.map(lambda v: v[:n], tree)  # noqa: E731
    sub = dataclasses.replace(result, success=result.success[:n], cause=result.cause[:n],
                              window_qpos=result.window_qpos[:n], final_state=take(result.final_state))
    priv = np.asarray(jax.vmap(env.policy_obs)(sub.final_state)["privileged"])
    cube = edited_cube_positions(category, priv, seed, distance_m, region)
    qpos = sub.window_qpos.at[:, :, ids.cube_qpos:ids.cube_qpos + 3].set(jnp.asarray(cube)[:, None])
    qpos = qpos.at[:, :, ids.cube_qpos + 3:ids.cube_qpos + 7].set(sub.window_qpos[:, -1:, ids.cube_qpos + 3:
                                                                                 ids.cube_qpos + 7])
    # the simulator's verdict on the edited state: at rest, released, inside the target container or not (its test
    # bounds the cube's height from above only; a cube under the floor is in no container)
    inside = jax.vmap(lambda p, box: inside_container(p, jnp.zeros(3), box, jnp.asarray(True), env.config))(
        jnp.asarray(cube), jnp.asarray(priv[:, 10:13]))
    success = np.asarray(inside) & (cube[:, 2] > TABLE_HEIGHT)
    rel = cube[:, 0:2] - priv[:, 10:12]
    m = qpos.shape[1]
    edited = dataclasses.replace(sub, window_qpos=qpos)
    return {"images": render_windows(env, edited, batch=batch), "success": success,
            "cause": np.where(success, int(TerminationCause.SUCCESS), int(TerminationCause.FAILURE)).astype(np.int32),
            "layouts": correct["layouts"][:n], "proprio": correct["proprio"][:n], "task_id": correct["task_id"][:n],
            "offset_m": np.zeros((n, 2), np.float32), "release_height_m": np.zeros(n, np.float32),
            "hold_height_m": np.zeros(n, np.float32), "kick_frame": np.full(n, -1, np.int32),
            "inside_frames": np.where(success, m, 0).astype(np.int32), "pair_index": np.arange(n, dtype=np.int32),
            "cube_offset_m": np.abs(rel).max(axis=1), "cube_height_m": cube[:, 2] - TABLE_HEIGHT - CUBE_HALF}


def paired_differences(windows: dict, r_t: dict, accepted: dict | None = None) -> dict:
    """Per derived category: r_T(correct window) - r_T(the same window without the cube there), pair by pair.

    windows: the benchmark's {category: windows} (derived ones carry `pair_index` into `correct`); r_t: {category:
    r_T [n]} of one detector; accepted: {category: bool [n]}, its decisions, if it has a threshold. Reports the
    median and mean difference, the fraction of pairs where the success scores higher, the spread (standard deviation)
    of r_T over the correct windows that are verified successes, and `moves_with_object`: the median difference
    exceeds that spread (the issue's bar: removing the object must move r_T more than successes vary)."""
    if "correct" not in r_t:
        return {}
    y = np.asarray(windows["correct"]["success"], bool)
    spread = float(np.std(r_t["correct"][y])) if y.any() else float("nan")
    out = {}
    for c in SANITY:
        if c not in r_t or "pair_index" not in windows[c]:
            continue
        pair = np.asarray(windows[c]["pair_index"])
        keep = y[pair]  # pairs whose original is a verified success
        diff = np.asarray(r_t["correct"])[pair][keep] - np.asarray(r_t[c])[keep]
        row = {"pairs": int(keep.sum()), "median": float(np.median(diff)) if keep.any() else float("nan"),
               "mean": float(np.mean(diff)) if keep.any() else float("nan"),
               "success_scores_higher": float(np.mean(diff > 0)) if keep.any() else float("nan"),
               "success_r_T_std": spread}
        row["moves_with_object"] = bool(keep.any() and row["median"] > spread)
        if accepted is not None and c in accepted:
            a_c, a_d = np.asarray(accepted["correct"])[pair][keep], np.asarray(accepted[c])[keep]
            row["same_decision"] = float(np.mean(a_c == a_d)) if keep.any() else float("nan")
        out[c] = row
    return out

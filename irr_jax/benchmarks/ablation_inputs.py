"""The near-miss benchmark as the input of the reward ablation (`scripts/reward_ablation.py`): one feature variant
per pooling of phi, each with its bank of the demos' successful endpoints.

    irr-jax nearmiss --from data/nearmiss100_po --out runs/nm --policy assets/policies/visual_pi0 \\
        --bank own=runs/banks/pi0_g4_po --ablation-inputs runs/nm/outcomes.npz
    python scripts/reward_ablation.py --data runs/nm/outcomes.npz --out runs/nm/ablation

Windows of one task are compared with that task's bank, so only the windows whose task has bank endpoints enter
(the `wrong_container` windows of task 2 are left out while the demos hold task 0 alone); the bank is every
successful endpoint outside the held-out sessions (as `build_demo_bank`'s). The grid's tau and k are the
ablation's own (not the bank's): what separates successes from near misses at any threshold, not the
positive-only decision (`score_irr` reports that).
"""

from __future__ import annotations

import pathlib

import numpy as np

from irr_jax.rewards.demo_bank import embed_images


def ablation_inputs(windows: dict[str, dict], phi, demos, poolings=("mean", "grid2x2", "grid4x4", "grid2x2+4x4"),
                    holdout_sessions=(4,), batch: int = 64) -> dict[str, np.ndarray]:
    """{"POOLING/windows" [W, m, d], "POOLING/bank" [N, d], "labels" [W], "categories" [W] (-1: success),
    "category_names" [C]} from the benchmark's windows and the demos' successful endpoints (task 0)."""
    from irr_jax.data.window_export import stack_windows

    rows = [r for r in demos.episodes if r.get("success") and r.get("session", 0) not in holdout_sessions
            and int(r.get("env_task_id", 0) or 0) == 0]
    if not rows:
        raise ValueError(f"{demos.root}: no successful task-0 endpoint outside sessions {holdout_sessions}")
    ends = stack_windows(demos, [r["episode_index"] for r in rows])[:, -1]
    kept = {c: w for c, w in windows.items() if np.all(np.asarray(w["task_id"]) == 0)}
    if not kept:
        raise ValueError("no benchmark category of task 0 to compare with the task-0 bank")
    names = sorted({c for c, w in kept.items() if not np.all(w["success"])})
    images = np.concatenate([w["images"] for w in kept.values()])
    labels = np.concatenate([np.asarray(w["success"], bool) for w in kept.values()])
    cats = np.concatenate([np.full(len(w["success"]), names.index(c) if c in names else -1) for c, w in kept.items()])
    cats = np.where(labels, -1, cats)
    n, m = images.shape[:2]
    out = {"labels": labels.astype(np.int32), "categories": cats.astype(np.int32),
           "category_names": np.array(names)}
    for pooling in poolings:
        out[f"{pooling}/windows"] = embed_images(phi, images.reshape(n * m, *images.shape[2:]), pooling,
                                                 batch).reshape(n, m, -1)
        out[f"{pooling}/bank"] = embed_images(phi, ends, pooling, batch)
    return out


def write_ablation_inputs(arrays: dict[str, np.ndarray], path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return path

"""The external visual reward as a success detector on the near-miss benchmark (issue 15; RQ2's condition 4).

VIP scores a window by its last frame, as the learner's r_T does (`irr_jax.external.vip_terminal_reward`):
1 - d(e, g) / d_start, e the VIP encoder's embedding, g its goal (the mean of its training demos' last frames). The
learner clips it to [0, 1]; the detector does not (`clip=False`), since clipping ties every frame beyond d_start at
0 and a quantile of tied scores is no threshold. VIP has no eta of its own; the positive-only threshold here is
IRR's rule applied to it: the score that `acceptance` of the demos' successful endpoints reach (their last window
frame; the demos the encoder trained on, so it is in-sample, as the bank's own eta is leave-one-out on its
endpoints). No outcome label enters it.

    irr-jax nearmiss --from data/nearmiss --out runs/nm --policy P --bank gated=B \
        --vip assets/external/vip_dart --vip-demos assets/demos/pi0_windows
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.external.vip import VIPEncoder, vip_score


def _progress(vip: VIPEncoder, emb: jax.Array) -> jax.Array:
    """1 - d(emb, g) / d_start, unclipped (vip_score is this clipped to [0, 1])."""
    return 1.0 - jnp.linalg.norm(emb - jnp.asarray(vip.goal), axis=-1) / vip.d_start


def last_frame_scores(vip: VIPEncoder, images: np.ndarray, chunk: int = 64, clip: bool = False) -> np.ndarray:
    """[n] VIP score of each window's last frame; images uint8 [n, m, H, W, 3] (or [n, H, W, 3]: one frame each).
    clip=True: the learner's r_T (`vip_score`)."""
    images = np.asarray(images)
    if images.ndim == 5:
        images = images[:, -1]
    if images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"images: expected [n, m, H, W, 3] or [n, H, W, 3], got shape {images.shape}")
    fn = vip_score if clip else _progress
    score = jax.jit(lambda x: fn(vip, vip.embed(x)))
    out = [np.asarray(score(images[i:i + chunk])) for i in range(0, len(images), chunk)]
    return np.concatenate(out) if out else np.zeros(0, np.float32)


def positive_only_eta(vip: VIPEncoder, demos, acceptance: float = 0.9) -> dict:
    """eta such that `acceptance` of the successful demos' endpoints score at least eta (0 labels beyond the demos'
    own success flag, which a bank uses too). demos: `irr_jax.data.window_export.load_demos`'s object."""
    if not 0.0 < acceptance <= 1.0:
        raise ValueError(f"acceptance must be in (0, 1], got {acceptance}")
    rows = [r for r in demos.episodes if r.get("success")]
    if not rows:
        raise ValueError(f"{demos.root}: no successful demo to take VIP's positive-only eta from")
    frames = np.stack([demos.window_frames(int(r["episode_index"]))[-1] for r in rows])
    s = last_frame_scores(vip, frames)
    return {"eta": float(np.quantile(s, 1.0 - acceptance)), "acceptance": acceptance, "endpoints": int(len(s)),
            "endpoint_score_median": float(np.median(s)), "labels_used": 0, "demos": str(demos.root)}


def score_vip(windows: dict[str, dict], vip: VIPEncoder, eta: float) -> dict:
    """Per category: windows, verified successes, median score, accepted at eta, FPR (Wilson) and sensitivity; the
    AUC of the score over all windows and per task (score_irr's layout, so the two read side by side)."""
    from irr_jax.rewards.metrics import acceptance, auc, auc_by_task

    out, all_s, all_y, all_t = {"eta": float(eta), "categories": {}}, [], [], []
    for c, w in windows.items():
        s, y = last_frame_scores(vip, w["images"]), np.asarray(w["success"], bool)
        out["categories"][c] = {"windows": int(len(y)), "successes": int(y.sum()), "score_median": float(np.median(s)),
                                **acceptance(s >= eta, y)}
        all_s.append(s)
        all_y.append(y)
        all_t.append(np.asarray(w.get("task_id", np.zeros(len(y), int))))
    s, y, t = np.concatenate(all_s), np.concatenate(all_y), np.concatenate(all_t)
    out["auc"] = float(auc(jnp.asarray(s), jnp.asarray(y))) if 0 < y.sum() < len(y) else None
    out["auc_by_task"] = auc_by_task(s, y, t)
    pooled = acceptance(s >= eta, y)
    out["fpr"], out["sensitivity"] = pooled["fpr"], pooled["sensitivity"]
    return out

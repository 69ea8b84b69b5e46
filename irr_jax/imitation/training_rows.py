"""The rows an imitation run trains on, from a demonstration dataset: frames, p_t, the task, the chunk targets and
the hindsight goal-offset labels; the second view's frames; the split by session.

    rows = load_rows(ds, episodes, horizon=5, task_dim=4)          # {"frames", "state", "task", "target", ...}
    train_eps, val_eps = split(ds, TrainConfig())
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from irr_jax.data import DemoDataset
from irr_jax.policies.visual import GOAL_OFFSET_SCALE, TCP_POS, TCP_QUAT

if TYPE_CHECKING:
    from irr_jax.imitation.train_config import TrainConfig

GRIPPER = 6  # the action's gripper channel (> 0 close, <= 0 open)
FIELDS = ("frames", "state", "task", "target", "offsets")  # the training rows' columns, the loss's argument order


def chunk_targets(actions: np.ndarray, horizon: int) -> np.ndarray:
    """[T, A] -> [T, horizon, A]: the actions from each row on, the episode's last action repeated past its end."""
    t = len(actions)
    idx = np.minimum(np.arange(t)[:, None] + np.arange(horizon)[None], t - 1)
    return actions[idx]


def tcp_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the TCP frame's x axis in the table plane, from p_t's quaternion [..., 4] (wxyz)."""
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, np.float64), -1, 0)
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def goal_offset_targets(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Hindsight labels from the demo itself (what a real robot's recording has too, no privileged state):
    [T, 7] = (TCP at the last grasp onset - TCP_t, TCP at the release after it - TCP_t) in m / 0.1, and the TCP yaw
    at that grasp onset - yaw_t (wrapped to [-pi, pi]) in rad / 0.1.

    The grasp onset is the last step whose gripper command turns closed (> 0) (after a regrasp: the grasp that
    held); the release is the first open command after it (the episode's last step if none)."""
    closed = action[:, 6] > 0
    onsets = np.flatnonzero(closed & ~np.concatenate([[False], closed[:-1]]))
    tcp = state[:, TCP_POS]
    grasp = int(onsets[-1]) if len(onsets) else len(tcp) - 1
    opened = np.flatnonzero(~closed[grasp:])
    release = grasp + int(opened[0]) if len(opened) else len(tcp) - 1
    yaw = tcp_yaw(state[:, TCP_QUAT])
    dyaw = np.angle(np.exp(1j * (yaw[grasp] - yaw)))[:, None]
    return (np.concatenate([tcp[grasp] - tcp, tcp[release] - tcp, dyaw], 1) / GOAL_OFFSET_SCALE).astype(np.float32)


WRIST_FIELD = "wrist_frames"  # the second view's column (VisualPolicyConfig.wrist)


def wrist_source(ds, wrist_data=None):
    """Where the wrist camera's frames come from: the dataset itself when it records a wrist video feature, else
    `wrist_data`, a second recording of the very same episodes by the wrist camera (e.g. `irr-jax demos --camera
    wrist` with the same seed and sessions); `load_rows` checks every episode's actions and states agree."""
    from irr_jax.data.lerobot_format import camera_key

    key = camera_key("wrist")
    if wrist_data is None:
        if key not in getattr(ds, "cameras", []):
            raise ValueError(f"{ds.root}: no {key!r} video feature (cameras: {getattr(ds, 'cameras', [])}); give "
                             "the same episodes recorded by the wrist camera (--wrist-data)")
        return ds, key
    wds = wrist_data if hasattr(wrist_data, "episode") else DemoDataset(wrist_data, camera=key)
    if wds.num_episodes != ds.num_episodes:
        raise ValueError(f"{wds.root}: {wds.num_episodes} episodes, {ds.root} has {ds.num_episodes}: not the same "
                         "recording seen by two cameras")
    return wds, key


def _same_recording(a: dict, b: dict, atol: float = 1e-4) -> bool:
    """Two recordings of one episode agree: actions and p_t within atol, the TCP quaternion up to its sign (q and
    -q are one orientation; a re-run may land on either where w is near 0)."""
    if a["action"].shape != b["action"].shape or a["observation.state"].shape != b["observation.state"].shape:
        return False
    sa, sb = np.asarray(a["observation.state"]), np.asarray(b["observation.state"])
    quat = np.minimum(np.abs(sa[:, TCP_QUAT] - sb[:, TCP_QUAT]), np.abs(sa[:, TCP_QUAT] + sb[:, TCP_QUAT]))
    rest = np.delete(np.abs(sa - sb), np.arange(TCP_QUAT.start, TCP_QUAT.stop), axis=1)
    return bool(np.abs(a["action"] - b["action"]).max() <= atol and rest.max() <= atol and quat.max() <= atol)


def load_rows(ds: DemoDataset, episodes: list[int], horizon: int, task_dim: int, wrist=None) -> dict:
    """Training rows of the given episodes: frames, proprio, task one-hot, chunk targets (acting frames only);
    with `wrist` = (dataset, video key) from `wrist_source`, also the wrist camera's frames (`WRIST_FIELD`)."""
    cols = {"frames": [], "state": [], "task": [], "target": [], "offsets": [], "episode": []}
    if wrist is not None:
        cols[WRIST_FIELD] = []
    for e in episodes:
        ep = ds.episode(e)
        keep = np.ones(len(ep["action"]), bool) if "phase" not in ep else ep["phase"] == 0
        task = np.zeros(task_dim, np.float32)
        task[int(ep["meta"].get("env_task_id", 0) or 0)] = 1.0
        if wrist is not None:
            wds, key = wrist
            if wds is not ds and not _same_recording(wds.episode(e, images=False), ep):
                raise ValueError(f"episode {e}: {wds.root} and {ds.root} disagree on its actions or states "
                                 "(not the same recording seen by two cameras)")
            cols[WRIST_FIELD].append(wds.frames(e, camera=key)[keep])
        cols["frames"].append(ep["frames"][keep])
        cols["state"].append(ep["observation.state"][keep].astype(np.float32))
        cols["target"].append(chunk_targets(ep["action"].astype(np.float32), horizon)[keep])
        cols["offsets"].append(goal_offset_targets(ep["observation.state"], ep["action"])[keep])
        cols["task"].append(np.tile(task, (int(keep.sum()), 1)))
        cols["episode"].append(np.full(int(keep.sum()), e))
    return {k: np.concatenate(v) for k, v in cols.items()}


def split(ds: DemoDataset, cfg: TrainConfig) -> tuple[list[int], list[int]]:
    ok = [r for r in ds.episodes if r.get("success", True) or not cfg.successful_only]
    val = [r["episode_index"] for r in ok if r.get("session", 0) in cfg.val_sessions]
    train = [r["episode_index"] for r in ok if r.get("session", 0) not in cfg.val_sessions]
    if cfg.max_episodes is not None:
        train = train[: cfg.max_episodes]
    if not train or not val:
        raise ValueError(f"{ds.root}: {len(train)} training and {len(val)} validation episodes (val sessions "
                         f"{cfg.val_sessions}); both must be non-empty")
    return train, val

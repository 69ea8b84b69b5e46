"""Demonstrations held in memory behind the dataset reader's interface (for machines without pyarrow or PyAV).

    demos, summary = collect_in_memory(CollectConfig())      # irr_jax.data.collect
    demos.episodes[0]["session"], demos.episode(0)["frames"]  # as DemoDataset: rows, per-frame arrays, "meta"

`irr_jax.imitation.train` and the bank builders take either. The frames are the renderer's raw uint8 images (no
video compression), so a policy trained from them sees what the env renders at evaluation.
"""

from __future__ import annotations

import numpy as np

from irr_jax.data.lerobot_format import DatasetError, EpisodeRecord


class InMemoryDemos:
    """`episodes` (per-episode rows, as DemoDataset's), `episode(i)`, `window_frames(i)`, `fps`, `tasks`."""

    def __init__(self, records: list[EpisodeRecord], fps: float, name: str = "<in memory>",
                 camera: str = "observation.images.third_person"):
        if not records:
            raise DatasetError(f"{name}: no episodes")
        self.root, self.fps, self.records = name, float(fps), list(records)
        self.camera = camera  # the video key of `frames`; a record's `more_frames` hold the other cameras
        more = sorted(records[0].more_frames or {})
        if any(sorted(r.more_frames or {}) != more for r in records):
            raise DatasetError(f"{name}: the episodes record different cameras")
        self.cameras = [camera] + more
        self.tasks = {i: t for i, t in enumerate(dict.fromkeys(r.task for r in self.records))}
        index = {t: i for i, t in self.tasks.items()}
        self.episodes = []
        for e, r in enumerate(self.records):
            t = len(r.frames)
            if r.state.shape[0] != t or r.action.shape[0] != t:
                raise DatasetError(f"{name}: episode {e} has {t} frames, {r.state.shape[0]} states and "
                                   f"{r.action.shape[0]} actions")
            window = [] if r.window_frame is None else np.flatnonzero(r.window_frame).tolist()
            self.episodes.append({"episode_index": e, "length": t, "tasks": [r.task], "task_index": index[r.task],
                                  "env_task_id": int(r.env_task_id), "session": int(r.session), "seed": int(r.seed),
                                  "layout": [] if r.layout is None else np.asarray(r.layout).tolist(),
                                  "cause": r.cause, "success": bool(r.success), "window_frames": window, **r.extra})

    @property
    def num_episodes(self) -> int:
        return len(self.records)

    def __len__(self) -> int:
        return len(self.records)

    def episode(self, index: int, images: bool = True) -> dict:
        if not 0 <= index < len(self.records):
            raise IndexError(f"episode {index} out of range 0..{len(self.records) - 1}")
        r = self.records[index]
        t = len(r.frames)
        out = {"observation.state": np.asarray(r.state, np.float32), "action": np.asarray(r.action, np.float32),
               "phase": np.zeros(t, np.int64) if r.phase is None else np.asarray(r.phase, np.int64),
               "window_frame": np.zeros(t, bool) if r.window_frame is None else np.asarray(r.window_frame, bool),
               "meta": self.episodes[index]}
        if images:
            out["frames"] = np.asarray(r.frames, np.uint8)
        return out

    def frames(self, index: int, camera: str | None = None) -> np.ndarray:
        """uint8 [T, H, W, 3] of one camera (default: `camera`), as DemoDataset.frames."""
        if camera is None or camera == self.camera:
            return np.asarray(self.records[index].frames, np.uint8)
        if camera not in self.cameras:
            raise DatasetError(f"{self.root}: no camera {camera!r}; cameras: {self.cameras}")
        return np.asarray(self.records[index].more_frames[camera], np.uint8)

    def window_frames(self, index: int) -> np.ndarray:
        frames = self.episode(index)["frames"]
        return frames[np.asarray(self.episodes[index]["window_frames"], int)]

    def window_states(self, index: int) -> np.ndarray:
        state = self.episode(index, images=False)["observation.state"]
        return state[np.asarray(self.episodes[index]["window_frames"], int)]

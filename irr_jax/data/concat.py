"""Several demo sources read as one (`irr-jax bank --data A --data B`): e.g. task 0's demos and task 2's, so one
bank holds every task's endpoints.

    demos = ConcatDemos([load_demos("data/demos"), load_demos("data/demos_t2")])

Episodes are renumbered in order (source i's episode e becomes offset_i + e, offset_i the episode count of the
sources before it), each row keeps its source's `episode_index` as `source_episode_index` and the source's path as
`source`; window frames and p_t are read from the source that holds the episode. Sessions keep their numbers (a
bank's held-out sessions are taken from every source)."""

from __future__ import annotations

import numpy as np


class ConcatDemos:
    """Demo sources (anything with `root`, `episodes`, `window_frames(e)`, `window_states(e)`) as one."""

    def __init__(self, parts: list):
        if not parts:
            raise ValueError("ConcatDemos needs at least one demo source")
        self.parts = list(parts)
        self.root = " + ".join(str(p.root) for p in self.parts)
        self._where: dict[int, tuple[int, int]] = {}
        rows, offset = [], 0
        for i, part in enumerate(self.parts):
            local = [int(r["episode_index"]) for r in part.episodes]
            for r, e in zip(part.episodes, local, strict=True):
                rows.append({**r, "episode_index": offset + e, "source_episode_index": e, "source": str(part.root)})
                self._where[offset + e] = (i, e)
            offset += max(local, default=-1) + 1
        self.episodes = rows

    def _part(self, episode_index: int) -> tuple[object, int]:
        if episode_index not in self._where:
            raise KeyError(f"{self.root}: no episode {episode_index} (have 0..{len(self._where) - 1})")
        i, e = self._where[episode_index]
        return self.parts[i], e

    def window_frames(self, episode_index: int) -> np.ndarray:
        part, e = self._part(episode_index)
        return part.window_frames(e)

    def window_states(self, episode_index: int) -> np.ndarray:
        part, e = self._part(episode_index)
        return part.window_states(e)

"""Several demo sources read as one (`irr-jax bank --data A --data B`): e.g. task 0's demos and task 2's, so one
bank holds every task's endpoints.

    demos = ConcatDemos([load_demos("data/demos"), load_demos("data/demos_t2")])
    few = SelectDemos(load_demos("data/demos_t3"), first=10)     # a source's first 10 episodes alone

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
        cameras = {getattr(p, "camera", None) for p in self.parts} - {None}  # None: a source that does not say
        if len(cameras) > 1:  # one bank, one view: endpoints of two cameras are not neighbours of each other
            raise ValueError(f"{self.root}: the sources were recorded by different cameras {sorted(cameras)}; "
                             "a bank takes one camera's frames")
        self.camera = cameras.pop() if cameras else None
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


class SelectDemos:
    """A demo source's first `first` episodes (in episode order) as a source of its own: a bank from a few new
    demonstrations (RQ4's "how many does a new task take"). The episodes of `also_sessions` (a bank's held-out
    sessions, which only report) are kept besides and not counted. `interleave` takes the sessions in turn (each
    session's first episode, then each one's second, ...): a few demos spread over sittings, as tau's
    leave-one-session-out needs."""

    def __init__(self, part, first: int, also_sessions: tuple[int, ...] = (), interleave: bool = False):
        if first < 1:
            raise ValueError(f"first must be >= 1 episode, got {first}")
        rows = sorted(part.episodes, key=lambda r: int(r["episode_index"]))
        also = [r for r in rows if int(r.get("session", 0)) in also_sessions]
        counted = [r for r in rows if int(r.get("session", 0)) not in also_sessions]
        if interleave:
            rank: dict[int, int] = {}
            order = []
            for r in counted:
                s = int(r.get("session", 0))
                order.append((rank.get(s, 0), s, int(r["episode_index"]), r))
                rank[s] = rank.get(s, 0) + 1
            counted = [r for *_, r in sorted(order, key=lambda t: t[:3])]
        if first > len(counted):
            raise ValueError(f"{part.root}: asked for the first {first} episodes outside sessions "
                             f"{list(also_sessions)}, it has {len(counted)}")
        self.part, self.first = part, first
        self.root = f"{part.root}[:{first}]"
        self.camera = getattr(part, "camera", None)
        self.episodes = counted[:first] + also
        self._keep = {int(r["episode_index"]) for r in self.episodes}

    def _check(self, episode_index: int) -> int:
        if int(episode_index) not in self._keep:
            raise KeyError(f"{self.root}: episode {episode_index} is not among the selected episodes")
        return int(episode_index)

    def window_frames(self, episode_index: int) -> np.ndarray:
        return self.part.window_frames(self._check(episode_index))

    def window_states(self, episode_index: int) -> np.ndarray:
        return self.part.window_states(self._check(episode_index))

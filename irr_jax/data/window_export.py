"""The demos' observation windows alone: everything a reference bank needs (eq. 2), small enough to ship.

    irr-jax windows --data data/demos --out assets/demos/pi0_windows     # OUT.npz (frames) + OUT.json (rows)
    demos = load_demos("assets/demos/pi0_windows")                       # or a dataset directory
    bank, report = build_demo_bank(demos, phi, config)                   # irr_jax.rewards.demo_bank

A bank is built from each demo's observation window (the m frames after the release) and its row: success,
session, task. `WindowDemos` holds exactly that, as the dataset readers do (`episodes`, `window_frames(i)`,
`window_states(i)`: p_t of the window frames, for a bank's proprioceptive gate), with the frames stored as the
reader decoded them, so a bank built from the export equals one built from the dataset (test). Full episodes
(every frame's state, actions, every frame) stay in the dataset: `episode(i)` says so. Exports made before the
window states were added load as before; asking them for `window_states` is an error that says to re-export.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from irr_jax.data.lerobot_format import DatasetError

FORMAT = "irr_jax.DemoWindows/1"
ROW_KEYS = ("episode_index", "session", "success", "env_task_id", "cause", "task_index", "tasks", "seed")


def _paths(path) -> tuple[pathlib.Path, pathlib.Path]:
    p = pathlib.Path(path)
    base = p.with_suffix("") if p.suffix in (".npz", ".json") else p
    return base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")


def _stack_one_length(root, parts: list[np.ndarray]) -> np.ndarray:
    lengths = sorted({len(p) for p in parts})
    if len(lengths) > 1 or 0 in lengths:
        raise DatasetError(f"{root}: window lengths {lengths} across episodes: need one m > 0 for every episode")
    return np.stack(parts)


def stack_windows(demos, episodes: list[int]) -> np.ndarray:
    """uint8 [n, m, H, W, 3]: the episodes' observation-window frames, refused unless all have one length m > 0."""
    return _stack_one_length(demos.root, [demos.window_frames(e) for e in episodes]).astype(np.uint8)


def stack_window_states(demos, episodes: list[int]) -> np.ndarray:
    """float32 [n, m, 20]: p_t of the episodes' observation-window frames (one m for all, as `stack_windows`)."""
    return _stack_one_length(demos.root, [np.asarray(demos.window_states(e), np.float32) for e in episodes])


def export_windows(demos, out) -> dict:
    """Write every episode's observation window ([E, m, H, W, 3] uint8, one m for all) and its row to OUT.npz and
    OUT.json; returns the JSON's summary part."""
    rows = demos.episodes
    if not rows:
        raise DatasetError(f"{demos.root}: no episodes to export")
    frames = stack_windows(demos, [r["episode_index"] for r in rows])
    npz, meta = _paths(out)
    npz.parent.mkdir(parents=True, exist_ok=True)
    states = stack_window_states(demos, [r["episode_index"] for r in rows])
    np.savez_compressed(npz, frames=frames, states=states)
    summary = {"source": str(demos.root), "camera": getattr(demos, "camera", None), "episodes": len(rows),
               "window_frames": frames.shape[1],
               "image": list(frames.shape[2:]), "successes": int(sum(bool(r.get("success")) for r in rows)),
               "sessions": sorted({int(r.get("session", 0)) for r in rows}), "fps": float(demos.fps)}
    meta.write_text(json.dumps({"format": FORMAT, **summary,
                                "rows": [{k: r[k] for k in ROW_KEYS if k in r} for r in rows]}, indent=1) + "\n")
    return {**summary, "npz": str(npz), "npz_bytes": npz.stat().st_size}


class WindowDemos:
    """An export of `export_windows`: `episodes` (rows), `window_frames(i)`, `fps`, `root`, `num_episodes`."""

    def __init__(self, path):
        npz, meta = _paths(path)
        if not meta.exists() or not npz.exists():
            raise FileNotFoundError(f"{path}: need {npz.name} and {meta.name} (irr-jax windows writes both)")
        m = json.loads(meta.read_text())
        if m.get("format") != FORMAT:
            raise DatasetError(f"{meta}: format {m.get('format')!r}, expected {FORMAT!r}")
        with np.load(npz) as z:
            self.frames = z["frames"]
            self.states = z["states"] if "states" in z else None
        self.root, self.fps, self.episodes = str(path), float(m["fps"]), list(m["rows"])
        self.camera = m.get("camera")  # the video feature the frames came from (exports before it: third-person)
        if self.frames.shape[0] != len(self.episodes):
            raise DatasetError(f"{npz}: {self.frames.shape[0]} windows for {len(self.episodes)} rows")
        self._row = {int(r["episode_index"]): i for i, r in enumerate(self.episodes)}

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    def __len__(self) -> int:
        return len(self.episodes)

    def window_frames(self, index: int) -> np.ndarray:
        if index not in self._row:
            raise IndexError(f"{self.root}: no episode {index}")
        return self.frames[self._row[index]]

    def window_states(self, index: int) -> np.ndarray:
        if self.states is None:
            raise DatasetError(f"{self.root} was exported without the window states (p_t); re-export it with "
                               "irr-jax windows from its dataset")
        if index not in self._row:
            raise IndexError(f"{self.root}: no episode {index}")
        return self.states[self._row[index]]

    def episode(self, index: int, images: bool = True) -> dict:
        raise DatasetError(f"{self.root} holds observation windows only (for banks); full episodes are in "
                           "the dataset it was exported from")


def load_demos(path):
    """A demo dataset directory (LeRobot layout; `DemoDataset`) or a window export (`WindowDemos`)."""
    p = pathlib.Path(path)
    npz, meta = _paths(p)
    if not p.is_dir() and (npz.exists() or meta.exists()):
        return WindowDemos(p)
    from irr_jax.data.dataset import DemoDataset

    return DemoDataset(p)

"""Reading a LeRobot v3.0 demonstration dataset: the project's own and a user's real-robot recordings alike.

    ds = DemoDataset("data/demos")                  # validates meta/info.json, the tables and every file
    ds.num_episodes, ds.fps, ds.cameras, ds.tasks   # {task_index: instruction}
    ep = ds.episode(3)                              # {"observation.state": [T, 20], "action": [T, 7], ...,
                                                    #  "frames": uint8 [T, H, W, 3], "meta": per-episode row}
    ds.window_frames(3)                             # uint8 [m, H, W, 3]: the frames after the attempt

Videos are decoded with PyAV (any codec FFmpeg reads) and frames matched to rows by time stamp (nearest frame
within 1e-4 s of from_timestamp + timestamp, as LeRobot requires). Only the files an episode needs are read.
Every inconsistency (missing file, wrong version, undeclared column, row counts, a column whose values are not of
the declared dtype or shape, truncated video) is a `DatasetError` naming the file.
"""

from __future__ import annotations

import functools
import json
import pathlib

import numpy as np

from irr_jax.data.lerobot_format import EPISODES_PATH, DatasetError

TOLERANCE_S = 1e-4
_INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def _read_parquet(path: pathlib.Path):
    import pyarrow.parquet as pq

    if not path.exists():
        raise DatasetError(f"{path}: missing")
    try:
        return pq.read_table(path)
    except Exception as e:  # pyarrow raises ArrowInvalid / OSError for torn or foreign files
        raise DatasetError(f"{path}: not a readable parquet file ({type(e).__name__}: {e})") from e


def _column(col) -> np.ndarray:
    """A parquet column as numpy: fixed-size and plain lists of numbers become [N, n]."""
    import pyarrow as pa

    if pa.types.is_fixed_size_list(col.type):
        return np.asarray(col.values.to_numpy(zero_copy_only=False)).reshape(len(col), col.type.list_size)
    if pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
        return np.asarray(col.to_pylist())
    return np.asarray(col.to_numpy(zero_copy_only=False))


_KINDS = (("float", "fiu"), ("uint", "u"), ("int", "iu"), ("bool", "b"))  # declared dtype -> numpy kinds read


def _checked_column(name: str, col, spec: dict, where) -> np.ndarray:
    """`_column(col)`, refused (DatasetError naming the file, the feature, what it holds and what meta/info.json
    declares) when its values are not of the declared kind (strings for float32 actions) or its rows not of the
    declared shape (19 state values where 20 are declared, or rows of different lengths)."""
    try:
        arr = _column(col)
    except ValueError as e:  # numpy refuses ragged lists
        raise DatasetError(f"{where}: {name} rows have different lengths ({e}); meta/info.json declares shape "
                           f"{spec.get('shape')}") from e
    dtype = str(spec.get("dtype", ""))
    kinds = next((k for prefix, k in _KINDS if dtype.startswith(prefix)), None)
    if kinds is not None and arr.dtype.kind not in kinds:
        raise DatasetError(f"{where}: {name} holds {arr.dtype} values; meta/info.json declares {dtype}")
    shape = tuple(spec.get("shape") or ())
    if shape and arr.shape[1:] != shape and not (shape == (1,) and arr.shape[1:] == ()):
        raise DatasetError(f"{where}: {name} rows have shape {list(arr.shape[1:])}; meta/info.json declares "
                           f"{list(shape)}")
    return arr


def video_features(info: dict) -> list[str]:
    """The video feature keys (the cameras) that a LeRobot `meta/info.json` declares, in its order."""
    return [k for k, f in info.get("features", {}).items() if f.get("dtype") == "video"]


class DemoDataset:
    def __init__(self, root, camera: str | None = None):
        self.root = pathlib.Path(root)
        info_path = self.root / "meta" / "info.json"
        if not info_path.exists():
            raise DatasetError(f"{self.root}: no meta/info.json (not a LeRobot dataset)")
        try:
            self.info = json.loads(info_path.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(f"{info_path}: not valid JSON ({e})") from e
        version = str(self.info.get("codebase_version", ""))
        if not version.startswith("v3"):
            raise DatasetError(f"{info_path}: codebase_version {version!r}; this reader reads v3.x (convert v2.1 "
                               "datasets with LeRobot's convert_dataset_v21_to_v30 script)")
        for key in ("fps", "features", "total_episodes", "total_frames"):
            if key not in self.info:
                raise DatasetError(f"{info_path}: no {key!r}")
        self.fps = float(self.info["fps"])
        self.features = self.info["features"]
        self.cameras = video_features(self.info)
        if camera is not None and camera not in self.cameras:
            raise DatasetError(f"{info_path}: no video feature {camera!r}; cameras: {self.cameras}")
        self.camera = camera or (self.cameras[0] if self.cameras else None)
        tasks = _read_parquet(self.root / "meta" / "tasks.parquet").to_pandas()
        if "task_index" not in tasks.columns:
            raise DatasetError(f"{self.root / 'meta/tasks.parquet'}: no task_index column")
        self.tasks = {int(i): str(t) for t, i in zip(tasks.index, tasks["task_index"], strict=True)}
        self.episodes = sorted(_read_parquet(self.root / EPISODES_PATH).to_pylist(), key=lambda r: r["episode_index"])
        if [r["episode_index"] for r in self.episodes] != list(range(int(self.info["total_episodes"]))):
            raise DatasetError(f"{self.root / EPISODES_PATH}: episode_index must run 0..total_episodes - 1 = "
                               f"{self.info['total_episodes'] - 1}")
        n = sum(r["dataset_to_index"] - r["dataset_from_index"] for r in self.episodes)
        if n != int(self.info["total_frames"]):
            raise DatasetError(f"{info_path}: total_frames {self.info['total_frames']} but the episodes hold {n}")

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    def __len__(self) -> int:
        return len(self.episodes)

    @functools.lru_cache(maxsize=4)  # noqa: B019 - one dataset object per directory; small files
    def _data_file(self, chunk: int, file: int):
        path = self.root / self.info.get("data_path", "").format(chunk_index=chunk, file_index=file)
        table = _read_parquet(path)
        undeclared = sorted(set(table.column_names) - set(self.features))
        if undeclared:
            raise DatasetError(f"{path}: columns {undeclared} are not declared in meta/info.json features")
        missing = [c for c in _INDEX_COLUMNS if c not in table.column_names]
        if missing:
            raise DatasetError(f"{path}: missing columns {missing}")
        return table

    def _video_path(self, row: dict, camera: str) -> pathlib.Path:
        fmt = self.info.get("video_path")
        if not fmt:
            raise DatasetError(f"{self.root / 'meta/info.json'}: no video_path")
        return self.root / fmt.format(video_key=camera, chunk_index=row[f"videos/{camera}/chunk_index"],
                                      file_index=row[f"videos/{camera}/file_index"])

    @functools.lru_cache(maxsize=2)  # noqa: B019
    def _decoded(self, path: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
        """All frames of one video file: (times s [F], rgb uint8 [F, H, W, 3])."""
        import av

        if not path.exists():
            raise DatasetError(f"{path}: missing")
        try:
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                frames, times = [], []
                for frame in container.decode(stream):
                    frames.append(frame.to_ndarray(format="rgb24"))
                    times.append(float(frame.pts * stream.time_base))
        except av.error.FFmpegError as e:
            raise DatasetError(f"{path}: cannot be decoded ({e})") from e
        if not frames:
            raise DatasetError(f"{path}: no video frames")
        return np.asarray(times), np.stack(frames)

    def frames(self, index: int, camera: str | None = None) -> np.ndarray:
        """Decoded camera frames of episode `index`: uint8 [T, H, W, 3]."""
        camera = camera or self.camera
        if camera is None:
            raise DatasetError(f"{self.root}: the dataset has no video feature")
        row = self._row(index)
        path = self._video_path(row, camera)
        times, rgb = self._decoded(path)
        length = row["dataset_to_index"] - row["dataset_from_index"]
        want = row[f"videos/{camera}/from_timestamp"] + np.arange(length) / self.fps
        pos = np.clip(np.searchsorted(times, want), 1, len(times) - 1)
        pos = np.where(np.abs(times[pos - 1] - want) <= np.abs(times[pos] - want), pos - 1, pos)
        bad = np.abs(times[pos] - want) > TOLERANCE_S
        if bad.any():
            raise DatasetError(f"{path}: episode {index} needs a frame at {want[bad][0]:.4f} s; the nearest is "
                               f"{times[pos[bad][0]]:.4f} s (truncated or re-timed video?)")
        return rgb[pos]

    def _row(self, index: int) -> dict:
        if not 0 <= index < len(self.episodes):
            raise IndexError(f"episode {index} out of range 0..{len(self.episodes) - 1}")
        return self.episodes[index]

    def episode(self, index: int, images: bool = True) -> dict:
        """Per-frame arrays of episode `index` (declared features as numpy), "frames" (decoded), "meta"."""
        row = self._row(index)
        table = self._data_file(row["data/chunk_index"], row["data/file_index"])
        idx = np.asarray(table.column("index"))
        sel = np.flatnonzero((idx >= row["dataset_from_index"]) & (idx < row["dataset_to_index"]))
        if len(sel) != row["dataset_to_index"] - row["dataset_from_index"]:
            raise DatasetError(f"episode {index}: {len(sel)} data rows, the episodes table says "
                               f"{row['dataset_to_index'] - row['dataset_from_index']}")
        part = table.take(sel)
        where = self.root / self.info.get("data_path", "").format(chunk_index=row["data/chunk_index"],
                                                                   file_index=row["data/file_index"])
        out = {name: _checked_column(name, part.column(name).combine_chunks(), self.features[name], where)
               for name in part.column_names}
        if images and self.camera is not None:
            out["frames"] = self.frames(index)
        out["meta"] = row
        return out

    def window_frames(self, index: int) -> np.ndarray:
        """uint8 [m, H, W, 3]: the episode's observation-window frames (its `window_frames` indices)."""
        rows = self._window_index(index)  # checked before any decoding
        return self.frames(index)[rows]

    def window_states(self, index: int) -> np.ndarray:
        """float32 [m, 20]: p_t (`observation.state`) of the episode's observation-window frames."""
        rows = self._window_index(index)
        return np.asarray(self.episode(index, images=False)["observation.state"], np.float32)[rows]

    def _window_index(self, index: int) -> np.ndarray:
        """The episode's window frame indices (its `window_frames` column)."""
        row = self._row(index)
        if "window_frames" not in row:
            raise DatasetError(f"episode {index}: no window_frames column (recorded without the window)")
        return np.asarray(row["window_frames"], int)

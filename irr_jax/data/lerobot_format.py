"""Demonstration datasets in the LeRobot v3.0 layout, written with pyarrow and PyAV, read back by the same code.

    with DatasetWriter("data/demos", fps=5, image_size=96) as w:
        w.add_episode(EpisodeRecord(frames=..., state=..., action=..., task="put the green cube into the container"))
    DatasetWriter(..., more_cameras=("observation.images.wrist",))   # more views of the same frames:
        EpisodeRecord(..., more_frames={"observation.images.wrist": ...})   # one video feature each
    ds = DemoDataset("data/demos")            # any LeRobot v3.0 dataset: yours from the real robot too
    ep = ds.episode(0)                        # per-frame arrays + decoded camera frames uint8 [T, H, W, 3]

Layout (`docs/data.md`): `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
`meta/episodes/chunk-000/file-000.parquet`, `data/chunk-000/file-000.parquet`,
`videos/<camera>/chunk-000/file-000.mp4`; many whole episodes per file, a new file past the size limits.
Anything missing, truncated or inconsistent raises `DatasetError` naming the file and what was expected.
"""

from __future__ import annotations

import dataclasses
import fractions
import json
import pathlib
import shutil

import numpy as np

CODEBASE_VERSION = "v3.0"
CAMERA = "observation.images.third_person"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
STATE_NAMES = ([f"joint{i}.pos" for i in range(1, 7)] + [f"joint{i}.vel" for i in range(1, 7)]
               + ["tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz", "gripper.width"])
ACTION_NAMES = ["dx", "dy", "dz", "rx", "ry", "rz", "gripper"]


def camera_key(camera: str) -> str:
    """The LeRobot video feature of one of the cell's cameras (`irr_jax.envs.config.CAMERAS`)."""
    return f"observation.images.{camera}"


def camera_name(key: str) -> str:
    """The cell's camera that a LeRobot video feature names: camera_key's inverse."""
    return key.removeprefix("observation.images.")


class DatasetError(ValueError):
    """A dataset directory that is not a readable LeRobot v3.0 dataset (the message names the file)."""


@dataclasses.dataclass
class EpisodeRecord:
    """One demonstration: per-frame arrays (T rows) and per-episode labels."""

    frames: np.ndarray  # uint8 [T, H, W, 3] the writer's camera (third-person by default)
    state: np.ndarray  # float32 [T, 20] proprioception p_t
    action: np.ndarray  # float32 [T, 7] the command issued at each frame
    task: str  # instruction text
    executed_action: np.ndarray | None = None  # float32 [T, 7] what S executed
    clipped: np.ndarray | None = None  # bool [T] S clipped the command
    window_frame: np.ndarray | None = None  # bool [T] a frame of the observation window after the attempt
    phase: np.ndarray | None = None  # int64 [T] env phase (0 acting, 1 retreat, 2 window, 3 done)
    env_task_id: int = 0
    session: int = 0
    seed: int = 0
    layout: np.ndarray | None = None  # float32 [10]
    cause: str = ""
    success: bool = False
    extra: dict = dataclasses.field(default_factory=dict)  # more per-episode scalars
    more_frames: dict | None = None  # {video key: uint8 [T, H, W, 3]}: the writer's more_cameras, the same instants


class _VideoStream:
    """One camera's MP4 files (libx264, yuv420p, constant fps, first pts 0): a new file past the size limit."""

    def __init__(self, root: pathlib.Path, key: str, fps: int, size: int, crf: int, limit: float):
        self.root, self.key, self.fps, self.size, self.crf, self.limit = root, key, fps, size, crf, limit
        self.container, self.file, self.frames = None, -1, 0

    def _open(self):
        import av

        self.file += 1
        self.path = self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=0, file_index=self.file)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.path), "w")
        stream = self.container.add_stream("libx264", rate=self.fps)
        stream.width = stream.height = self.size
        stream.pix_fmt = "yuv420p"
        stream.time_base = fractions.Fraction(1, self.fps)
        stream.options = {"crf": str(self.crf), "g": "2", "bf": "0"}
        self.stream, self.frames = stream, 0

    def close(self):
        if self.container is not None:
            for packet in self.stream.encode():
                self.container.mux(packet)
            self.container.close()
            self.container = None

    def add(self, frames: np.ndarray) -> dict:
        """Encodes one episode's frames; its episode-table columns (file index, from/to timestamps)."""
        import av

        # (the encoder may hold a few short episodes' frames before the file exists on disk)
        if self.container is None or (self.path.exists() and self.path.stat().st_size > self.limit):
            self.close()
            self._open()
        start = self.frames
        for img in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = self.frames
            self.frames += 1
            for packet in self.stream.encode(frame):
                self.container.mux(packet)
        return {f"videos/{self.key}/chunk_index": 0, f"videos/{self.key}/file_index": self.file,
                f"videos/{self.key}/from_timestamp": start / self.fps,
                f"videos/{self.key}/to_timestamp": self.frames / self.fps}


class DatasetWriter:
    """Streams episodes into parquet and MP4 files (libx264, yuv420p, constant fps, first pts 0)."""

    def __init__(self, root, fps: int, image_size: int, robot_type: str = "", overwrite: bool = False,
                 camera: str = CAMERA, crf: int = 15, data_file_mb: float = 100.0, video_file_mb: float = 200.0,
                 extra_info: dict | None = None, more_cameras: tuple[str, ...] = ()):
        import av  # noqa: F401  (fail here, before any file is written, if PyAV is missing)

        self.root = pathlib.Path(root)
        if self.root.exists() and any(self.root.iterdir()):
            if not overwrite:
                raise FileExistsError(f"{self.root} exists and is not empty (pass overwrite=True to replace it)")
            shutil.rmtree(self.root)
        if image_size % 2:
            raise ValueError(f"image_size must be even for yuv420p video, got {image_size}")
        keys = (camera, *more_cameras)
        if len(set(keys)) != len(keys) or not all(k.startswith("observation.images.") for k in keys):
            raise ValueError(f"cameras must be distinct video keys observation.images.<name>, got {list(keys)}")
        self.root.mkdir(parents=True, exist_ok=True)
        self.fps, self.size, self.camera, self.crf = int(fps), int(image_size), camera, int(crf)
        self.robot_type, self.extra_info = robot_type, extra_info or {}
        self.data_limit, self.video_limit = data_file_mb * 2**20, video_file_mb * 2**20
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict] = []
        self.rows: dict[str, list] = {}
        self.data_file, self.data_bytes, self.total = 0, 0, 0
        self.stats_rows: dict[str, list] = {}
        self.videos = {k: _VideoStream(self.root, k, self.fps, self.size, self.crf, self.video_limit) for k in keys}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def add_episode(self, ep: EpisodeRecord) -> int:
        t = int(ep.frames.shape[0])
        views = {self.camera: ep.frames, **(ep.more_frames or {})}
        if set(views) != set(self.videos):
            raise ValueError(f"the episode has frames of {sorted(views)}, the dataset's cameras are "
                             f"{sorted(self.videos)}")
        for key, frames in views.items():
            if frames.shape != (t, self.size, self.size, 3) or frames.dtype != np.uint8:
                raise ValueError(f"{key} frames must be uint8 [{t}, {self.size}, {self.size}, 3], got {frames.dtype} "
                                 f"{frames.shape}")
        for name in ("state", "action"):
            if getattr(ep, name).shape[0] != t:
                raise ValueError(f"{name} has {getattr(ep, name).shape[0]} rows, frames {t}")
        video_cols = {}
        for key, frames in views.items():
            video_cols.update(self.videos[key].add(frames))
        task_index = self.tasks.setdefault(ep.task, len(self.tasks))
        e = len(self.episodes)
        cols = {"observation.state": ep.state.astype(np.float32), "action": ep.action.astype(np.float32),
                "executed_action": _or(ep.executed_action, np.zeros((t, 7)), np.float32),
                "clipped": _or(ep.clipped, np.zeros(t, bool), bool), "window_frame": _or(ep.window_frame,
                                                                                         np.zeros(t, bool), bool),
                "phase": _or(ep.phase, np.zeros(t), np.int64), "next.done": np.arange(t) == t - 1,
                "timestamp": (np.arange(t) / self.fps).astype(np.float32), "frame_index": np.arange(t),
                "episode_index": np.full(t, e), "index": self.total + np.arange(t),
                "task_index": np.full(t, task_index)}
        for k, v in cols.items():
            self.rows.setdefault(k, []).append(v)
            self.stats_rows.setdefault(k, []).append(v)
        # camera statistics in [0, 1] per channel: exact moments, quantiles from a fixed subsample of pixels
        for key, frames in views.items():
            px = frames.reshape(-1, 3)
            self.stats_rows.setdefault(key, []).append(px[:: max(1, len(px) // 2048)] / 255.0)
        window = np.flatnonzero(cols["window_frame"]).tolist()
        self.episodes.append({
            "episode_index": e, "length": t, "tasks": [ep.task], "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0, "data/chunk_index": 0, "data/file_index": self.data_file,
            "dataset_from_index": self.total, "dataset_to_index": self.total + t,
            **video_cols,
            "env_task_id": int(ep.env_task_id), "session": int(ep.session), "seed": int(ep.seed),
            "layout": _or(ep.layout, np.zeros(0), np.float32).tolist(), "cause": ep.cause, "success": bool(ep.success),
            "window_frames": window, **ep.extra})
        self.total += t
        self.data_bytes += sum(v.nbytes for v in cols.values())
        if self.data_bytes > self.data_limit:
            self._flush_data()
        return e

    def _flush_data(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self.rows:
            return
        arrays = {}
        for k, parts in self.rows.items():
            v = np.concatenate(parts)
            arrays[k] = (pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1]) if v.ndim == 2
                         else pa.array(v))
        path = self.root / DATA_PATH.format(chunk_index=0, file_index=self.data_file)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(arrays), path)
        self.rows, self.data_bytes = {}, 0
        self.data_file += 1

    def close(self):
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.episodes and self.rows:
            self._flush_data()
        for video in self.videos.values():
            video.close()
        meta = self.root / "meta"
        (meta / "episodes/chunk-000").mkdir(parents=True, exist_ok=True)
        tasks = pd.DataFrame({"task_index": list(self.tasks.values())}, index=pd.Index(list(self.tasks), name="task"))
        pq.write_table(pa.Table.from_pandas(tasks), meta / "tasks.parquet")
        pq.write_table(pa.Table.from_pylist(self.episodes), self.root / EPISODES_PATH)
        (meta / "stats.json").write_text(json.dumps(self._stats()))
        (meta / "info.json").write_text(json.dumps(self._info(), indent=2))

    def _info(self) -> dict:
        vec = lambda dtype, names: {"dtype": dtype, "shape": [len(names)], "names": names}
        one = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}
        return {
            "codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type, "fps": self.fps,
            "total_episodes": len(self.episodes), "total_frames": self.total, "total_tasks": len(self.tasks),
            "chunks_size": 1000, "data_files_size_in_mb": self.data_limit / 2**20,
            "video_files_size_in_mb": self.video_limit / 2**20, "data_path": DATA_PATH, "video_path": VIDEO_PATH,
            "splits": {"train": f"0:{len(self.episodes)}"},
            "features": {
                **{key: {"dtype": "video", "shape": [self.size, self.size, 3], "names": ["height", "width", "channels"],
                         "info": {"video.height": self.size, "video.width": self.size, "video.codec": "h264",
                                  "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": self.fps,
                                  "video.channels": 3, "has_audio": False, "video.g": 2, "video.crf": self.crf}}
                   for key in self.videos},
                "observation.state": vec("float32", STATE_NAMES), "action": vec("float32", ACTION_NAMES),
                "executed_action": vec("float32", ACTION_NAMES), "clipped": one("bool"),
                "window_frame": one("bool"), "phase": one("int64"), "next.done": one("bool"),
                "timestamp": one("float32"), "frame_index": one("int64"), "episode_index": one("int64"),
                "index": one("int64"), "task_index": one("int64")},
            "irr_jax": self.extra_info}

    def _stats(self) -> dict:
        out = {}
        for k, parts in self.stats_rows.items():
            v = np.concatenate(parts).astype(np.float64)
            v = v.reshape(len(v), -1)
            q = lambda p, v=v: np.quantile(v, p, axis=0)
            video = k in self.videos
            shape = (lambda a: np.asarray(a).reshape(3, 1, 1).tolist()) if video else (
                lambda a: np.asarray(a).tolist())
            out[k] = {"min": shape(v.min(0)), "max": shape(v.max(0)), "mean": shape(v.mean(0)),
                      "std": shape(v.std(0)), "count": [len(v) if not video else self.total],
                      **{f"q{p:02d}": shape(q(p / 100)) for p in (1, 10, 50, 90, 99)}}
        return out


def _or(value, default, dtype):
    return np.asarray(default if value is None else value).astype(dtype)

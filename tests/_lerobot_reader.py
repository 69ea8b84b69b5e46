"""Run by tests/test_lerobot_compat.py in an interpreter that has `lerobot` (its own environment: lerobot pins torch
and PyAV versions of its own). Reads a dataset with LeRobot's own class and prints what it got as JSON."""

import json
import sys

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def main(root: str, image_key: str) -> None:
    ds = LeRobotDataset("irr-jax/compat-check", root=root, video_backend="pyav")
    items = [ds[i] for i in range(len(ds))]
    print(json.dumps({
        "num_episodes": ds.num_episodes, "num_frames": ds.num_frames, "fps": ds.fps, "features": sorted(ds.features),
        "episode_index": [int(it["episode_index"]) for it in items],
        "frame_index": [int(it["frame_index"]) for it in items],
        "timestamp": [float(it["timestamp"]) for it in items],
        "task": [it["task"] for it in items],
        "state": [np.asarray(it["observation.state"]).tolist() for it in items],
        "action": [np.asarray(it["action"]).tolist() for it in items],
        # CHW float in [0, 1] -> HWC uint8 levels, to compare with the frames that were written
        "image_hwc_255": [(np.asarray(it[image_key]).transpose(1, 2, 0) * 255).round().tolist() for it in items[:3]],
    }))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

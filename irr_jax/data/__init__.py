"""Demonstrations: a teleoperation stand-in, session-based collection, and datasets in the LeRobot v3.0 layout.

    from irr_jax.data import DemoDataset, collect, CollectConfig
    collect(CollectConfig(sessions=5, per_session=49), "data/demos")   # 245 simulated demos
    ds = DemoDataset("data/demos")                                     # or a real robot's LeRobot dataset
"""

from irr_jax.data.dataset import DemoDataset
from irr_jax.data.lerobot_format import CAMERA, DatasetError, DatasetWriter, EpisodeRecord

__all__ = ["CAMERA", "CollectConfig", "DatasetError", "DatasetWriter", "DemoDataset", "EpisodeRecord", "collect"]


def __getattr__(name):  # collection imports the env (MuJoCo, the renderer); the reader needs neither
    if name in ("collect", "CollectConfig"):
        from irr_jax.data import collect as _collect

        return getattr(_collect, name)
    raise AttributeError(name)

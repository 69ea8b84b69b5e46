"""Training metrics reach TensorBoard event files: each numeric field of a progress row at step = env steps, the
derived per-epoch rates, validation figures under their own tags (read back from the file's records)."""

from __future__ import annotations

import struct

import pytest

from irr_jax.experiments.tensorboard_log import TensorBoardLog


def _read_events(log_dir) -> dict[str, list[tuple[int, float]]]:
    """tag -> [(step, value)] from the TFRecord-framed Event protos of every event file in log_dir."""
    from tensorboardX.proto import event_pb2

    out: dict[str, list[tuple[int, float]]] = {}
    for f in sorted(log_dir.glob("events.out.tfevents.*")):
        data, i = f.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])  # length, its crc (4), the record, its crc (4)
            event = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((event.step, v.simple_value))
    return out


def test_progress_rows_become_scalars_at_env_steps(tmp_path):
    log = TensorBoardLog(tmp_path / "tb")
    log({"env_steps": 0, "wall_s": 0.0, "success": 0.48, "wilson95": [0.35, 0.61], "causes": {"success": 24},
         "layouts": "validation", "best": True})
    log({"env_steps": 6400, "wall_s": 20.0, "actor_loss": -0.5, "alpha": 0.1, "episodes": 20.0, "successes": 8.0,
         "terminal_reward_sum": 12.0, "accepted": 9.0, "critic_loss": float("nan")})
    log({"env_steps": 12800, "wall_s": 36.0, "actor_loss": -0.25, "alpha": 0.05, "episodes": 0.0, "successes": 0.0,
         "terminal_reward_sum": 0.0, "success": 0.56, "wilson95": [0.42, 0.69]})
    log.close()
    ev = _read_events(tmp_path / "tb")
    assert ev["validation/success"] == [(0, pytest.approx(0.48)), (12800, pytest.approx(0.56))]
    assert ev["validation/wilson95_low"][1] == (12800, pytest.approx(0.42))
    assert ev["train/actor_loss"] == [(6400, -0.5), (12800, -0.25)]
    assert ev["train/success_rate"] == [(6400, pytest.approx(0.4))]  # no rate from an epoch without episodes
    assert ev["train/mean_r_T"] == [(6400, pytest.approx(0.6))]
    assert ev["train/env_steps_per_s"] == [(6400, pytest.approx(320.0)), (12800, pytest.approx(400.0))]
    assert "train/critic_loss" not in ev  # a NaN is left out, not written
    assert not any(t.endswith(("causes", "layouts", "best", "env_steps")) for t in ev)

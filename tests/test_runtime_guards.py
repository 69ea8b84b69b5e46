"""The robot runtime's own guards (issue 46, points 1 and 6): it refuses residual outputs that are not finite or
outside S's bounds, non-finite weights at load, and malformed inputs (future stamps, non-numeric elapsed, an
encoder that is not a spec dict, a task that is not one-hot), always with the base action and a reason.

NumPy only: the controllers are built from a hand-written manifest, no JAX, no export."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from irr_jax.runtime import FORMAT, ExportError, ResidualController

S = {"max_translation": 0.03, "max_rotation": 0.15, "workspace_low": [0.18, -0.40, 0.154],
     "workspace_high": [0.68, 0.40, 0.60]}
FD = 20 + 4 + 7  # proprio + task + a0, no z


def _manifest(time: bool = False) -> dict:
    fd = FD + int(time)
    return {"format": FORMAT, "features": {"parts": ["z", "proprio", "task"] + (["time"] if time else []) + ["a0"]},
            "feature_dim": fd, "normalizer": {"mean": [0.0] * fd, "var": [1.0] * fd}, "encoder": None,
            "actor": {"hidden": [4], "layer_norm": False}, "S": S,
            "residual": {"B": {"translation_m": 0.01, "rotation_rad": 0.05}},
            "control": {"max_stamp_age_s": 0.4, "episode_time_s": 60.0}}


def _weights(fd: int = FD, scale: float = 0.1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"mlp/dense_0/kernel": (rng.normal(size=(fd, 4)) * scale).astype(np.float32),
            "mlp/dense_0/bias": np.zeros(4, np.float32),
            "mlp/out/kernel": (rng.normal(size=(4, 12)) * scale).astype(np.float32),
            "mlp/out/bias": np.zeros(12, np.float32)}


def _inputs():
    p = np.concatenate([np.zeros(12), [0.4, 0.0, 0.3], [1, 0, 0, 0], [0.05]])
    return p, np.eye(4)[0], np.r_[0.001, -0.002, 0.0, 0.0, 0.0, 0.0, 1.0]


def _assert_refused(out, a0, word):
    a, info = out
    assert not info["used_residual"], info
    assert word in info["reason"], info["reason"]
    np.testing.assert_array_equal(a, a0)


def test_nan_weights_give_the_base_action_with_a_reason():
    """Garbled weights that decode to NaN: the command is a0, not [nan x 6, gripper]."""
    p, task, a0 = _inputs()
    assert ResidualController(_manifest(), _weights())(None, p, task, a0, stamp=0.0)[1]["used_residual"]
    w = _weights()
    w["mlp/out/kernel"][1, 2] = np.nan
    _assert_refused(ResidualController(_manifest(), w)(None, p, task, a0, stamp=0.0), a0, "not finite")


class _Session:
    """A stand-in for an onnxruntime session that returns a fixed residual step."""

    def __init__(self, step):
        self.step = np.asarray(step, np.float32)

    def run(self, _names, _feeds):
        return [self.step[None]]


def test_residual_output_outside_its_bound_is_refused():
    """A residual step beyond B (here 5 x B in x, or inf) is refused; one at B is used and kept inside S."""
    p, task, a0 = _inputs()
    b = np.array([0.01] * 3 + [0.05] * 3)
    ok = ResidualController(_manifest(), _weights(), session=_Session(b))(None, p, task, a0, stamp=0.0)
    assert ok[1]["used_residual"] and np.all(np.abs(ok[0][:3]) <= S["max_translation"])
    for step in (np.r_[0.05, 0, 0, 0, 0, 0], np.r_[np.inf, 0, 0, 0, 0, 0]):
        ctrl = ResidualController(_manifest(), _weights(), session=_Session(step))
        _assert_refused(ctrl(None, p, task, a0, stamp=0.0), a0, "outside [-1, 1]")


def _write_export(d, weights, manifest):
    from safetensors.numpy import save_file

    d.mkdir()
    save_file(weights, str(d / "actor.safetensors"))
    manifest = {**manifest, "files": {"actor.safetensors": hashlib.sha256((d / "actor.safetensors").read_bytes())
                                      .hexdigest()}}
    (d / "manifest.json").write_text(json.dumps(manifest))
    (d / "manifest.sha256").write_text(hashlib.sha256((d / "manifest.json").read_bytes()).hexdigest())
    return d


def test_load_refuses_non_finite_weights_and_statistics(tmp_path):
    """An export whose hashes match but whose weights or normalizer hold NaN/inf is refused at load."""
    ResidualController.load(_write_export(tmp_path / "good", _weights(), _manifest()))
    w = _weights()
    w["mlp/dense_0/bias"][0] = np.inf
    with pytest.raises(ExportError, match="mlp/dense_0/bias has 1 non-finite"):
        ResidualController.load(_write_export(tmp_path / "w", w, _manifest()))
    m = _manifest()
    m["normalizer"]["var"][3] = float("nan")
    with pytest.raises(ExportError, match="normalizer var"):
        ResidualController.load(_write_export(tmp_path / "n", _weights(), m))


def test_future_stamp_is_refused_and_does_not_block_real_ones():
    p, task, a0 = _inputs()
    ctrl = ResidualController(_manifest(), _weights())
    _assert_refused(ctrl(None, p, task, a0, stamp=1e12, now=100.0), a0, "after now")
    assert ctrl(None, p, task, a0, stamp=99.9, now=100.0)[1]["used_residual"]
    assert ctrl(None, p, task, a0, stamp=100.1, now=100.2)[1]["used_residual"]


def test_elapsed_must_be_a_number():
    p, task, a0 = _inputs()
    ctrl = ResidualController(_manifest(time=True), _weights(FD + 1))
    for i, bad in enumerate(("1.0", None, [1.0], float("nan"), -1.0, True)):
        _assert_refused(ctrl(None, p, task, a0, stamp=float(i), elapsed=bad), a0, "elapsed")
    assert ctrl(None, p, task, a0, stamp=10.0, elapsed=np.float32(1.5))[1]["used_residual"]


def test_encoder_must_be_a_spec_dict():
    p, task, a0 = _inputs()
    _assert_refused(ResidualController(_manifest(), _weights())(None, p, task, a0, stamp=0.0, encoder="vit"),
                    a0, "spec dict")


@pytest.mark.parametrize("task", [[5, 5, 5, 5], [0, 0, 0, 0], [1, 1, 0, 0], [0.5, 0.5, 0, 0]])
def test_task_must_be_one_hot(task):
    p, _, a0 = _inputs()
    _assert_refused(ResidualController(_manifest(), _weights())(None, p, np.asarray(task, float), a0, stamp=0.0),
                    a0, "one-hot")

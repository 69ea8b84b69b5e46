"""What export checks before anything reaches the robot's folder (issue 46, points 1 and 2): every weight finite,
the written folder accepted by the robot's own loader before it is renamed into place, nothing left behind by a
failed export, and no existing export replaced without overwrite=True.

Small hand-made policies (one hidden layer of 4, no ONNX): no env, no training."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.agents.export import export_policy
from irr_jax.runtime import ResidualController

FD = 20 + 4 + 7
CONFIG = {"sim_only_features": False, "hidden": [4], "layer_norm": False, "execute": 1, "time_feature": False,
          "residual": {"translation": 0.01, "rotation": 0.05}}


def _actor(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"params": {"mlp": {"dense_0": {"kernel": rng.normal(size=(FD, 4)).astype(np.float32),
                                           "bias": np.zeros(4, np.float32)},
                               "out": {"kernel": rng.normal(size=(4, 12)).astype(np.float32),
                                       "bias": np.zeros(12, np.float32)}}}}


def _export(actor, out, **kw):
    return export_policy(actor, np.zeros(FD), np.ones(FD), CONFIG, None, out, onnx=False, **kw)


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_non_finite_weights_are_refused_before_anything_is_written(tmp_path):
    actor = _actor()
    actor["params"]["mlp"]["out"]["kernel"][0, 0] = np.nan
    with pytest.raises(ValueError, match="mlp/out/kernel has 1 non-finite"):
        _export(actor, tmp_path / "exp")
    with pytest.raises(ValueError, match="normalizer var"):
        export_policy(_actor(), np.zeros(FD), np.full(FD, np.inf), CONFIG, None, tmp_path / "exp", onnx=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_export_the_loader_refuses_leaves_nothing_behind(tmp_path):
    """An encoder spec (z in the features) over an actor trained without z: the loader refuses the written
    folder, so it is never renamed into place and the temporary one is removed."""
    spec = {"encoder": "e", "weights_hash": "h", "pooling": "mean", "preprocessing": "p", "dim": 8}
    with pytest.raises(ValueError, match="did not verify.*actor input"):
        export_policy(_actor(), np.zeros(FD), np.ones(FD), CONFIG, None, tmp_path / "exp", encoder_spec=spec,
                      onnx=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_existing_export_is_kept_unless_overwrite(tmp_path):
    out = _export(_actor(0), tmp_path / "exp")
    first = (out / "actor.safetensors").read_bytes()
    with pytest.raises(ValueError, match="already holds files.*--overwrite"):
        _export(_actor(1), out)
    assert (out / "actor.safetensors").read_bytes() == first
    (out / "stale.txt").write_text("from before")
    _export(_actor(1), out, overwrite=True)
    assert (out / "actor.safetensors").read_bytes() != first
    assert not (out / "stale.txt").exists()  # replaced whole, not mixed
    assert _leftovers(tmp_path) == []
    ResidualController.load(out)
    empty = tmp_path / "empty"
    empty.mkdir()
    ResidualController.load(_export(_actor(2), empty))  # an empty folder (a fresh temporary one) is fine


def test_without_the_onnx_tools_export_names_the_flag_and_leaves_nothing(tmp_path, monkeypatch):
    """Issue 46 point 4: on the plain install (no jax2onnx) the refusal names --no-onnx (not the Python name alone)
    and no half-written folder is left."""
    import sys

    monkeypatch.setitem(sys.modules, "jax2onnx", None)  # `import jax2onnx` raises ImportError
    with pytest.raises(ImportError, match="--no-onnx"):
        export_policy(_actor(), np.zeros(FD), np.ones(FD), CONFIG, None, tmp_path / "exp", onnx=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == []

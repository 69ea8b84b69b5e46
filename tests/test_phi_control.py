"""RQ1's control encoder: scripts/random_phi_control.py copies a policy's architecture with fresh weights."""

from __future__ import annotations

import importlib.util
import pathlib

import jax
import numpy as np

from irr_jax.policies.visual import VisualPolicy

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "random_phi_control.py"


def test_random_phi_has_the_architecture_and_other_weights(tmp_path, capsys):
    from test_demo_bank import _phi

    trained = _phi()
    trained.save(tmp_path / "trained")
    spec = importlib.util.spec_from_file_location("random_phi_control", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--policy", str(tmp_path / "trained"), "--seed", "3", "--out", str(tmp_path / "rand")]) == 0
    rand = VisualPolicy.load(tmp_path / "rand")
    assert rand.config == trained.config
    assert jax.tree.structure(rand.params) == jax.tree.structure(trained.params)
    a, b = jax.tree.leaves(rand.params["encoder"]), jax.tree.leaves(trained.params["encoder"])
    assert any(not np.array_equal(x, y) for x, y in zip(a, b, strict=True))  # fresh weights
    spec_r, spec_t = rand.embedding_spec("grid4x4"), trained.embedding_spec("grid4x4")
    assert spec_r.encoder == spec_t.encoder and spec_r.weights_hash != spec_t.weights_hash  # a bank tells them apart
    assert rand.meta["init_seed"] == 3

"""`irr-jax random-phi` (RQ1's control encoder: a policy's architecture with fresh weights) and `irr-jax
ship-policy` (a trained policy copied under assets/ with the README that says how it was made)."""

from __future__ import annotations

import hashlib
import json

import jax
import numpy as np

from irr_jax.cli import main
from irr_jax.policies.visual import VisualPolicy

META = {"command": "irr-jax train-base --data data/demos --out runs/p",
        "train_config": {"seed": 7, "val_sessions": [4]}, "epoch": 3, "val_l1": 0.1234, "trained_on": "data/demos"}


def _run_dir(tmp_path):
    """A training run directory as `irr-jax train-base --out RUN` leaves it: RUN/policy and RUN/summary.json."""
    from test_demo_bank import _phi

    run = tmp_path / "run"
    _phi().save(run / "policy", META)
    ev = {"successes": 6, "episodes": 50, "success_rate": 0.12, "wilson95": [0.056, 0.238],
          "causes": {"success": 6, "timeout": 44, "failure": 0}}
    (run / "summary.json").write_text(json.dumps({"train_episodes": 189, "train_frames": 28062, "val_episodes": 45,
                                                  "epochs": 5, "train_wall_s": 573.0, "validation_eval": ev}))
    return run


def test_random_phi_has_the_architecture_and_other_weights(tmp_path, capsys):
    from test_demo_bank import _phi

    trained = _phi()
    trained.save(tmp_path / "trained")
    argv = ["random-phi", "--policy", str(tmp_path / "trained"), "--seed", "3", "--out", str(tmp_path / "rand")]
    assert main(argv) == 0
    rand = VisualPolicy.load(tmp_path / "rand")
    assert rand.config == trained.config
    assert jax.tree.structure(rand.params) == jax.tree.structure(trained.params)
    a, b = jax.tree.leaves(rand.params["encoder"]), jax.tree.leaves(trained.params["encoder"])
    assert any(not np.array_equal(x, y) for x, y in zip(a, b, strict=True))  # fresh weights
    spec_r, spec_t = rand.embedding_spec("grid4x4"), trained.embedding_spec("grid4x4")
    assert spec_r.encoder == spec_t.encoder and spec_r.weights_hash != spec_t.weights_hash  # a bank tells them apart
    assert rand.meta["init_seed"] == 3 and rand.meta["made_by"] == "irr-jax random-phi"
    other = tmp_path / "rand4"
    assert main([*argv[:3], "--seed", "4", "--out", str(other)]) == 0
    assert VisualPolicy.load(other).embedding_spec("grid4x4").weights_hash != spec_r.weights_hash  # the seed counts
    capsys.readouterr()
    assert main(argv) == 2  # the first control is not replaced without --overwrite
    assert "already exists" in capsys.readouterr().err


def test_ship_policy_copies_a_verified_checkpoint_with_its_readme(tmp_path, capsys):
    run = _run_dir(tmp_path)
    evaluation = tmp_path / "eval.json"
    evaluation.write_text(json.dumps({"successes": 4, "episodes": 50, "success_rate": 0.08, "wilson95": [0.032, 0.188],
                                      "causes": {"success": 4, "failure": 43, "timeout": 3}}))
    dest = tmp_path / "shipped"
    argv = ["ship-policy", "--run", str(run), "--dest", str(dest), "--evaluation", str(evaluation), "--note", "N."]
    assert main(argv) == 0
    shipped = VisualPolicy.load(dest)  # loads: the copy's hash checks
    want = hashlib.sha256((run / "policy" / "policy.safetensors").read_bytes()).hexdigest()
    readme = (dest / "README.md").read_text()
    assert f"weights sha256: {want}" in readme and shipped.meta["weights_sha256"] == want
    assert f"`{META['command']}` (training seed 7)" in readme and "ship-policy --run" in readme
    assert "epoch 3 of 5 by held-out L1 0.1234" in readme
    assert "50 validation layouts: 6/50 = 12 %" in readme
    assert "50 evaluation layouts (reported once): 4/50 = 8 %" in readme
    assert readme.rstrip().endswith("N.")
    capsys.readouterr()
    assert main(argv) == 2 and "already exists" in capsys.readouterr().err  # no silent replacement
    assert main([*argv, "--overwrite"]) == 0
    # a tampered checkpoint is refused and nothing is written
    (run / "policy" / "policy.safetensors").write_bytes(b"\0" * 64)
    capsys.readouterr()
    assert main(["ship-policy", "--run", str(run), "--dest", str(tmp_path / "bad")]) == 2
    assert "differs from policy.json" in capsys.readouterr().err
    assert not (tmp_path / "bad" / "README.md").exists()
    capsys.readouterr()
    assert main(["ship-policy", "--run", str(tmp_path / "nowhere"), "--dest", str(tmp_path / "bad2")]) == 2
    assert "must be a training run directory" in capsys.readouterr().err

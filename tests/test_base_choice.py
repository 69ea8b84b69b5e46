"""Which base a residual run stands on (`irr_jax.policies.base_choice`): loading, the record a checkpoint keeps,
and the env fields a visual base and a reward share. No compile here: the learner over a visual base runs in
test_irr_learner.py."""

from __future__ import annotations

import pytest
from _tiny_visual import tiny_visual_policy

from irr_jax.cli.train import main as train_main
from irr_jax.policies import imperfect_policy
from irr_jax.policies.base_choice import base_from_record, load_base, merge_env_overrides


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """Two tiny visual policies saved to disk (different weights)."""
    root = tmp_path_factory.mktemp("bases")
    paths = []
    for seed in (0, 1):
        paths.append(tiny_visual_policy(seed).save(root / f"p{seed}"))
    return paths


def test_the_scripted_base_is_the_default_and_takes_no_checkpoint(tmp_path):
    base = load_base()
    assert base.policy is imperfect_policy and base.env_overrides == {} and base.record == {"kind": "imperfect"}
    with pytest.raises(ValueError, match="takes no checkpoint"):
        load_base("imperfect", tmp_path)
    with pytest.raises(ValueError, match="must be one of"):
        load_base("oracle")
    # older checkpoints named the scripted base by its function's name
    assert base_from_record("imperfect_policy").policy is imperfect_policy
    assert base_from_record(None).policy is imperfect_policy
    with pytest.raises(ValueError, match="unknown base-policy record"):
        base_from_record({"kind": "vla"})


def test_a_visual_base_renders_its_view_and_is_rebuilt_only_from_the_same_weights(saved, tmp_path):
    base = load_base("visual", saved[0])
    assert base.env_overrides == {"render": True, "render_size": 56}
    assert base.record["kind"] == "visual" and len(base.record["weights_sha256"]) == 64
    assert "visual pi_0" in base.description
    again = base_from_record(base.record)
    assert again.record == base.record
    # the residual trained on p0's weights: p1 under the same path is refused
    swapped = {**base.record, "weights_sha256": load_base("visual", saved[1]).record["weights_sha256"]}
    with pytest.raises(ValueError, match="trained on"):
        base_from_record(swapped)
    with pytest.raises(FileNotFoundError):
        load_base("visual", tmp_path / "missing")


def test_env_overrides_of_a_rendering_base_and_a_reward_merge_or_are_refused():
    base = {"render": True, "render_size": 96, "wrist_image": True}
    irr = {"camera": True, "render_size": 96, "render_camera": "third_person"}
    assert merge_env_overrides(base, irr, "irr") == base  # the observation's image serves the window frames
    assert merge_env_overrides({}, irr, "irr") == irr  # the scripted base: the on-demand camera stays
    assert merge_env_overrides(base, {}, "oracle") == base
    with pytest.raises(ValueError, match="64 px images, but the visual base renders at 96"):
        merge_env_overrides(base, {**irr, "render_size": 64}, "vip")
    with pytest.raises(ValueError, match="wrist camera's frames"):
        merge_env_overrides(base, {**irr, "render_camera": "wrist"}, "irr")


def test_train_cli_refuses_a_checkpoint_for_the_scripted_base(tmp_path, capsys):
    assert train_main(["--base-checkpoint", str(tmp_path), "--out", str(tmp_path / "run")]) == 2
    assert "takes no checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_shipped_default_is_rebuilt_from_any_working_directory(tmp_path, monkeypatch):
    base = load_base("visual")  # no checkpoint: the shipped pi_0
    assert base.record["checkpoint"] == "assets/policies/visual_pi0_dagger"
    monkeypatch.chdir(tmp_path)  # where that relative path does not exist
    assert base_from_record(base.record).record == base.record


def test_eval_rebuilds_z_t_from_the_phi_the_residual_trained_on(saved):
    """`irr-jax eval` / export-parity on a z_t residual: phi from the checkpoint's meta (or --phi), the trained
    pooling; a phi of other weights is refused, privileged features need none."""
    import dataclasses

    import jax.numpy as jnp
    import numpy as np

    from irr_jax.agents.sac import SACConfig
    from irr_jax.cli.evaluate import z_t_embedding
    from irr_jax.policies.visual import VisualPolicy

    cfg = SACConfig(sim_only_features=False)
    phi = VisualPolicy.load(saved[0])
    spec = dataclasses.asdict(phi.embedding_spec("grid2x2"))
    assert z_t_embedding(SACConfig(), {}, None) is None
    embed = z_t_embedding(cfg, {"encoder": spec, "phi": str(saved[0])})
    img = jnp.asarray(np.random.default_rng(0).integers(0, 255, (56, 56, 3)), jnp.uint8)
    np.testing.assert_array_equal(np.asarray(embed(img)), np.asarray(phi.embed(img[None], "grid2x2")[0]))
    assert embed(img).shape == (spec["dim"],)
    with pytest.raises(ValueError, match="embeds with"):
        z_t_embedding(cfg, {"encoder": spec, "phi": str(saved[0])}, saved[1])
    with pytest.raises(ValueError, match="pass --phi"):
        z_t_embedding(cfg, {"encoder": spec})


def _z_t_checkpoint(ckpt_dir, phi_dir, base_record, phi_record):
    """A checkpoint as `irr-jax train --features image` saves it (a toy learner's weights: only the records and
    the config matter to the loader)."""
    import dataclasses
    import pathlib
    import sys

    import jax

    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    from _resume_helper import CFG
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.checkpoint import Checkpoints
    from irr_jax.agents.sac import ResidualSAC
    from irr_jax.policies.visual import VisualPolicy

    cfg = dataclasses.replace(CFG, sim_only_features=False)
    ts = jax.jit(ResidualSAC(_ToyReach(), _biased_base, CFG).init)(jax.random.PRNGKey(0))
    spec = dataclasses.asdict(VisualPolicy.load(phi_dir).embedding_spec("mean"))
    Checkpoints(ckpt_dir, save_replay=False).save(1, ts, cfg, meta={"base_policy": base_record, "encoder": spec,
                                                                     "phi": phi_record["path"], "phi_ref": phi_record})


def test_a_z_t_checkpoint_over_the_scripted_base_renders_for_eval(saved, tmp_path):
    """Issue 46 point 4: the quickstart's exportable recipe (--features image over the default scripted base) is
    evaluated with the env rendering phi's images (it was refused: "z_t needs camera images")."""
    from irr_jax.agents.trained import load_trained_residual, path_record

    ckpt = tmp_path / "run" / "ckpt"
    _z_t_checkpoint(ckpt, saved[0], {"kind": "imperfect"}, path_record(saved[0], ckpt))
    trained = load_trained_residual(ckpt)
    assert trained.env.config.render and trained.env.config.render_size == 56
    assert trained.sac.embed is not None


def test_base_and_phi_are_found_relative_to_the_checkpoint_from_another_folder(saved, tmp_path, monkeypatch):
    """Issue 46 point 4: a run trained with relative paths (from its own working folder), evaluated from another
    one, finds its visual base and phi through their paths relative to the checkpoint; the weights hash still
    decides."""
    import os
    import shutil

    from irr_jax.agents.trained import TrainedResidualError, load_trained_residual, path_record

    work = tmp_path / "work"
    shutil.copytree(saved[0].parent, work / "bases")
    monkeypatch.chdir(work)
    ckpt = work / "runs" / "r" / "ckpt"
    rel = os.path.join("bases", saved[0].name)  # as typed in the training's working folder
    base = load_base("visual", rel)
    base_record = {**base.record, "from_checkpoint": path_record(rel, ckpt)["from_checkpoint"]}
    _z_t_checkpoint(ckpt, rel, base_record, {**path_record(rel, ckpt), "weights_sha256": base.record[
        "weights_sha256"]})
    monkeypatch.chdir(tmp_path)  # elsewhere: "bases/p0" does not exist from here
    assert not os.path.exists(rel)
    trained = load_trained_residual(ckpt)
    assert trained.base.record["weights_sha256"] == base.record["weights_sha256"] and trained.sac.embed is not None
    shutil.rmtree(work / "bases" / saved[0].name)
    shutil.copytree(saved[1], work / "bases" / saved[0].name)  # other weights at the recorded place: refused
    with pytest.raises(TrainedResidualError, match="trained on"):
        load_trained_residual(ckpt)


def test_export_parity_refuses_a_zero_residual(saved, tmp_path, capsys):
    """Issue 46 point 4: export-parity on an untrained (zero) residual reported 0.0 difference, a check that cannot
    fail there; it is refused with one line and exit 2."""
    from irr_jax.agents.trained import path_record
    from irr_jax.cli.main import main

    ckpt = tmp_path / "ckpt"
    _z_t_checkpoint(ckpt, saved[0], {"kind": "imperfect"}, path_record(saved[0], ckpt))  # init: a zero output layer
    assert main(["export-parity", str(ckpt), "--layouts", "1", "--steps", "1"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "exactly zero" in err[0], err


def test_export_parity_on_a_residual_that_moves_the_command(saved, tmp_path, capsys):
    """Issue 46 point 4: `irr-jax export-parity` on the quickstart's exportable recipe (a z_t residual over the
    scripted base) whose output layer is not zero: the runtime matches the training code's command to the bound,
    and the residual moved that command (a parity over an exactly-zero residual could not fail)."""
    import json

    import jax

    from irr_jax.agents.checkpoint import Checkpoints
    from irr_jax.agents.trained import load_trained_residual, path_record
    from irr_jax.cli.main import main

    ckpt = tmp_path / "run" / "ckpt"
    _z_t_checkpoint(ckpt, saved[0], {"kind": "imperfect"}, path_record(saved[0], ckpt))
    trained = load_trained_residual(ckpt)  # the cube env's learner on z_t, as eval and export-parity build it
    ts = jax.jit(trained.sac.init)(jax.random.PRNGKey(0))
    mlp = ts.actor["params"]["mlp"]
    out = mlp["out"]  # deterministic weights in the zero-initialised output layer
    out = {**out, "kernel": out["kernel"] + 0.5 * jax.random.normal(jax.random.PRNGKey(1), out["kernel"].shape)}
    ts = ts.replace(actor={"params": {**ts.actor["params"], "mlp": {**mlp, "out": out}}})
    meta = {k: trained.meta[k] for k in ("base_policy", "encoder", "phi", "phi_ref")}  # the records step 1 holds
    Checkpoints(ckpt, save_replay=False).save(2, ts, trained.config, meta=meta)  # the newest: what parity checks
    capsys.readouterr()
    assert main(["export-parity", str(ckpt), "--layouts", "1", "--steps", "3"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["within_bound"] and report["refused_count"] == 0 and report["compared"] == 3
    assert report["max_abs_diff"] <= report["bound"] <= 1e-4
    assert report["max_residual_correction"] > 1e-3  # the residual moved the command

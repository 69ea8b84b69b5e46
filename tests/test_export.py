"""Export of a residual and its NumPy runtime: parity with the JAX actor, refusals, tamper detection."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.agents.export import export_residual
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.encoders import EmbeddingSpec
from irr_jax.policies import imperfect_policy
from irr_jax.runtime import ExportError, ResidualController

SPEC = EmbeddingSpec("dinosiglip_224", "abcd", "mean", "resize-naive-bicubic-antialias", 224, 1e-6, 8)


@pytest.fixture(scope="module")
def trained(env):
    cfg = SACConfig(num_envs=2, hidden=(16, 16), buffer_capacity=16, batch_size=4, sim_only_features=False)
    sac = ResidualSAC(env, imperfect_policy, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    # give the (zero-initialised) output layer weights so the parity check means something
    out = ts.actor["params"]["mlp"]["out"]
    out = {"kernel": jax.random.normal(jax.random.PRNGKey(1), out["kernel"].shape) * 0.3, "bias": out["bias"]}
    actor = {"params": {"mlp": {**ts.actor["params"]["mlp"], "out": out}}}
    return sac, ts.replace(actor=actor)


def _inputs(rng, z_dim=0):
    p = np.concatenate([rng.normal(size=12), [0.4, 0.0, 0.3], [1, 0, 0, 0], [0.05]])
    return (rng.normal(size=z_dim) if z_dim else None), p, np.eye(4)[0], np.r_[rng.normal(size=6) * 0.005, 1.0]


def test_export_refuses_sim_only(env, tmp_path):
    sac = ResidualSAC(env, imperfect_policy, SACConfig(num_envs=2, hidden=(8,), buffer_capacity=8, batch_size=4))
    with pytest.raises(ValueError, match="privileged"):
        export_residual(sac, None, tmp_path)


def test_runtime_matches_jax_actor(trained, tmp_path):
    """JAX actor, NumPy runtime and onnxruntime agree within 1e-5 on random observations."""
    sac, ts = trained
    d = export_residual(sac, ts, tmp_path / "exp")
    assert (d / "actor.onnx").exists()
    ctrls = [ResidualController.load(d), ResidualController.load(d, backend="onnxruntime")]
    policy = sac.residual_policy(ts)
    rng = np.random.default_rng(0)
    moved = 0.0
    for i in range(20):
        _, p, task, a0 = _inputs(rng)
        obs = {"proprio": jnp.asarray(p, jnp.float32), "task": jnp.asarray(task, jnp.float32)}
        ref = np.asarray(policy(obs, jnp.asarray(a0, jnp.float32), None))
        moved = max(moved, float(np.abs(ref - a0).max()))
        for ctrl in ctrls:
            a_exec, info = ctrl(None, p, task, a0, stamp=float(i))
            assert info["used_residual"]
            np.testing.assert_allclose(info["a_cmd"], ref, atol=1e-5)
            assert np.all(np.abs(a_exec[:3]) <= 0.03 + 1e-12) and a_exec[6] == a0[6]
    assert moved > 1e-3  # the residual is not zero, so agreement is not trivial


def test_onnx_backend_needs_the_onnx_file(trained, tmp_path):
    sac, ts = trained
    d = export_residual(sac, ts, tmp_path / "exp", onnx=False)
    assert not (d / "actor.onnx").exists()
    with pytest.raises(ExportError, match="without actor.onnx"):
        ResidualController.load(d, backend="onnxruntime")
    with pytest.raises(ExportError, match="backend"):
        ResidualController.load(d, backend="tensorrt")


def test_runtime_refusals_return_base_action(trained, tmp_path):
    sac, ts = trained
    ctrl = ResidualController.load(export_residual(sac, ts, tmp_path / "exp"))
    rng = np.random.default_rng(1)
    _, p, task, a0 = _inputs(rng)
    bad_p = p.copy()
    bad_p[3] = np.nan
    for kwargs, reason in ((dict(p=bad_p, stamp=1.0), "NaN"), (dict(p=p[:10], stamp=2.0), "shape")):
        a, info = ctrl(None, kwargs["p"], task, a0, stamp=kwargs["stamp"])
        assert not info["used_residual"] and reason in info["reason"]
        np.testing.assert_array_equal(a, a0)
    assert ctrl(None, p, task, a0, stamp=5.0)[1]["used_residual"]
    a, info = ctrl(None, p, task, a0, stamp=5.0)  # repeated stamp
    assert "stale" in info["reason"] and np.array_equal(a, a0)
    a, info = ctrl(None, p, task, a0, stamp=6.0, now=9.0)  # 3 s old
    assert "stale" in info["reason"]
    # A NaN compares false both ways: it must be refused, not slip past both staleness tests.
    for kwargs in (dict(stamp=float("nan")), dict(stamp=7.0, now=float("nan")), dict(stamp=float("inf")),
                   dict(stamp="soon")):
        a, info = ctrl(None, p, task, a0, **kwargs)
        assert not info["used_residual"], kwargs
        assert "time" in info["reason"], info["reason"]
        np.testing.assert_array_equal(a, a0)
    # A refused NaN stamp leaves the last good stamp in place: the next good one is used.
    assert ctrl(None, p, task, a0, stamp=7.0)[1]["used_residual"]


def test_encoder_mismatch_and_tampering(env, trained, tmp_path):
    sac, ts = trained
    # a policy exported with an encoder expects z of that encoder's dim: features here had no z, so the export is
    # inconsistent, the robot's loader refuses it and nothing is written
    with pytest.raises(ValueError, match="actor input"):
        export_residual(sac, ts, tmp_path / "exp", encoder_spec=SPEC)
    assert not (tmp_path / "exp").exists()
    d = export_residual(sac, ts, tmp_path / "exp")
    manifest = {**json.loads((d / "manifest.json").read_text()), "encoder": dataclasses.asdict(SPEC)}
    assert manifest["encoder"]["weights_hash"] == "abcd"
    # a consistent policy with z: the runtime refuses z made by another encoder
    fd = 8 + 31
    rng = np.random.default_rng(2)
    weights = {"mlp/dense_0/kernel": rng.normal(size=(fd, 4)).astype(np.float32),
               "mlp/dense_0/bias": np.zeros(4, np.float32),
               "mlp/out/kernel": rng.normal(size=(4, 12)).astype(np.float32), "mlp/out/bias": np.zeros(12, np.float32)}
    m = {**manifest, "feature_dim": fd, "normalizer": {"mean": [0.0] * fd, "var": [1.0] * fd},
         "actor": {**manifest["actor"], "hidden": [4], "layer_norm": False}}
    ctrl = ResidualController(m, weights)
    z, p, task, a0 = _inputs(rng, z_dim=8)
    good = {"encoder": SPEC.encoder, "weights_hash": "abcd", "pooling": "mean",
            "preprocessing": "resize-naive-bicubic-antialias"}
    assert ctrl(z, p, task, a0, stamp=1.0, encoder=good)[1]["used_residual"]
    a, info = ctrl(z, p, task, a0, stamp=2.0, encoder={**good, "pooling": "grid2x2"})
    assert "encoder mismatch" in info["reason"] and np.array_equal(a, a0)
    d2 = export_residual(sac, ts, tmp_path / "ok")
    text = (d2 / "manifest.json").read_text().replace('"translation_m": 0.01', '"translation_m": 0.5')
    (d2 / "manifest.json").write_text(text)
    with pytest.raises(ExportError, match="manifest.sha256"):
        ResidualController.load(d2)
    d3 = export_residual(sac, ts, tmp_path / "w")
    raw = bytearray((d3 / "actor.safetensors").read_bytes())
    raw[-1] ^= 1
    (d3 / "actor.safetensors").write_bytes(bytes(raw))
    with pytest.raises(ExportError, match="SHA-256"):
        ResidualController.load(d3)


def test_runtime_imports_no_jax():
    code = "import sys, irr_jax.runtime; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def test_export_cli_from_checkpoint(trained, tmp_path):
    """checkpoint -> `irr-jax export` -> runtime agrees with the JAX actor; sim-only is refused."""
    from irr_jax.agents.checkpoint import Checkpoints
    from irr_jax.cli.export import main as export_main

    sac, ts = trained
    mgr = Checkpoints(tmp_path / "ckpt", save_replay=False)
    mgr.save(3, ts, sac.c, meta={"env_config": sac.env.config}, metrics={"success": 0.9})
    back = mgr.restore(like=ts)  # the real env's state (MJX Data has zero-size arrays) round-trips too
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(ts), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert export_main([str(tmp_path / "ckpt"), str(tmp_path / "out"), "--best"]) == 0
    first = (tmp_path / "out" / "manifest.json").read_bytes()
    assert export_main([str(tmp_path / "ckpt"), str(tmp_path / "out"), "--best"]) == 2  # an existing export stays
    assert (tmp_path / "out" / "manifest.json").read_bytes() == first
    assert export_main([str(tmp_path / "ckpt"), str(tmp_path / "out"), "--best", "--overwrite"]) == 0
    ctrl = ResidualController.load(tmp_path / "out", backend="onnxruntime")
    assert ctrl.m["S"]["max_translation"] == sac.env.config.constraints.max_translation
    _, p, task, a0 = _inputs(np.random.default_rng(3))
    obs = {"proprio": jnp.asarray(p, jnp.float32), "task": jnp.asarray(task, jnp.float32)}
    ref = np.asarray(sac.residual_policy(ts)(obs, jnp.asarray(a0, jnp.float32), None))
    np.testing.assert_allclose(ctrl(None, p, task, a0, stamp=0.0)[1]["a_cmd"], ref, atol=1e-5)

    sim = Checkpoints(tmp_path / "sim")
    sim.save(1, ts, dataclasses.replace(sac.c, sim_only_features=True))
    assert export_main([str(tmp_path / "sim"), str(tmp_path / "o2")]) == 2
    assert export_main([str(tmp_path / "none"), str(tmp_path / "o3")]) == 2
    assert not (tmp_path / "o2").exists()


def test_time_feature_exports_and_runtime_needs_elapsed(env, tmp_path):
    """A policy with the attempt-clock feature: the runtime takes `elapsed` (s) and matches the JAX actor."""
    cfg = SACConfig(num_envs=2, hidden=(16, 16), buffer_capacity=16, batch_size=4, sim_only_features=False,
                    time_feature=True)
    sac = ResidualSAC(env, imperfect_policy, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    out = ts.actor["params"]["mlp"]["out"]
    kernel = jax.random.normal(jax.random.PRNGKey(4), out["kernel"].shape) * 0.3
    ts = ts.replace(actor={"params": {"mlp": {**ts.actor["params"]["mlp"], "out": {**out, "kernel": kernel}}}})
    assert ts.normalizer.mean.shape == (20 + 4 + 1 + 7,)
    d = export_residual(sac, ts, tmp_path / "exp")
    ctrl = ResidualController.load(d)
    assert ctrl.m["features"]["parts"] == ["z", "proprio", "task", "time", "a0"]
    rng = np.random.default_rng(5)
    _, p, task, a0 = _inputs(rng)
    horizon = env.config.episode_time
    for i, elapsed in enumerate((0.0, 0.3 * horizon, 0.9 * horizon)):
        obs = {"proprio": jnp.asarray(p, jnp.float32), "task": jnp.asarray(task, jnp.float32),
               "time": jnp.asarray([elapsed / horizon], jnp.float32)}
        ref = np.asarray(sac.residual_policy(ts)(obs, jnp.asarray(a0, jnp.float32), None))
        np.testing.assert_allclose(ctrl(None, p, task, a0, stamp=float(i), elapsed=elapsed)[1]["a_cmd"], ref,
                                   atol=1e-5)
    a, info = ctrl(None, p, task, a0, stamp=10.0)
    assert not info["used_residual"] and "elapsed" in info["reason"] and np.array_equal(a, a0)
    with pytest.raises(ValueError, match="time"):  # an env without the clock cannot feed such a policy
        from irr_jax.agents.sac import features

        features({"proprio": jnp.zeros(20), "task": jnp.zeros(4)}, jnp.zeros(7), False, time=True)


def test_tcp_outside_the_workspace_is_brought_back_at_the_per_step_bound(trained, tmp_path):
    """A TCP measured 0.3 m above the workspace box: S's box would ask for a 0.3 m jump in one step; the runtime
    moves it back at no more than max_translation per step (the simulator's target never leaves the box)."""
    sac, ts = trained
    ctrl = ResidualController.load(export_residual(sac, ts, tmp_path / "exp", onnx=False))
    s = ctrl.m["S"]
    rng = np.random.default_rng(3)
    _, p, task, a0 = _inputs(rng)
    p[12:15] = [0.4, 0.0, s["workspace_high"][2] + 0.3]
    a, info = ctrl(None, p, task, a0, stamp=0.0)
    assert info["used_residual"]
    assert a[2] == pytest.approx(-s["max_translation"])  # towards the box, one bounded step
    assert np.all(np.abs(a[:3]) <= s["max_translation"] + 1e-12)
    p[12:15] = [0.4, 0.0, s["workspace_high"][2] - 0.001]  # inside: the box's own clip, at most 1 mm up
    a, _ = ctrl(None, p, task, np.r_[0.0, 0.0, 0.02, 0, 0, 0, 1.0], stamp=1.0)
    assert a[2] <= 0.001 + 1e-9

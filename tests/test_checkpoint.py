"""Checkpoints: resume across a process restart is bit-exact; partial and corrupted checkpoints fail clearly."""

from __future__ import annotations

import pathlib
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints

HERE = pathlib.Path(__file__).parent


def _run(mode, ckpt):
    subprocess.run([sys.executable, str(HERE / "_resume_helper.py"), mode, str(ckpt)], check=True,
                   capture_output=True)


def test_resume_after_restart_is_bit_exact(tmp_path):
    sys.path.insert(0, str(HERE))
    from _resume_helper import CFG
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.sac import ResidualSAC

    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(sac.epoch)
    for _ in range(2):  # k = 2 epochs in this process, saved
        ts, _ = epoch(ts)
    Checkpoints(tmp_path / "a").save(int(ts.updates), ts, CFG)
    _run("resume", tmp_path / "a")  # another process: restore, 2 more, saved
    for _ in range(2):  # 2k uninterrupted
        ts, _ = epoch(ts)
    mgr = Checkpoints(tmp_path / "a")
    resumed = mgr.restore(like=ts)
    assert int(resumed.updates) == int(ts.updates) and int(resumed.env_steps) == int(ts.env_steps)
    for a, b in zip(jax.tree.leaves(resumed.actor), jax.tree.leaves(ts.actor), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for a, b in zip(jax.tree.leaves(resumed.critic), jax.tree.leaves(ts.critic), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    # a corrupted checkpoint is a clear error
    step_dir = tmp_path / "a" / str(int(ts.updates))
    for f in step_dir.rglob("*"):
        if f.is_file() and f.stat().st_size > 100:
            f.write_bytes(b"\0" * 16)
    with pytest.raises(CheckpointError, match="cannot be restored"):
        Checkpoints(tmp_path / "a").restore(like=ts)
    with pytest.raises(CheckpointError, match="no complete checkpoint"):
        Checkpoints(tmp_path / "empty").restore(like=ts)


def test_process_killed_during_save_keeps_the_previous_checkpoint(tmp_path):
    """SIGKILL a process while it writes checkpoints: every complete checkpoint still loads, the torn one is
    ignored."""
    for attempt in range(3):
        ckpt = tmp_path / f"k{attempt}"
        proc = subprocess.Popen([sys.executable, str(HERE / "_resume_helper.py"), "saveloop", str(ckpt)],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        lines = []
        while not any(line.startswith("SAVING 3") for line in lines):
            line = proc.stdout.readline()
            assert line, f"helper exited early: {lines}"
            lines.append(line)
        time.sleep(0.05 * (attempt + 1))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        torn = [p.name for p in ckpt.iterdir() if "tmp" in p.name]
        if torn:
            break
    assert torn, "the kill never landed inside a save"
    mgr = Checkpoints(ckpt)
    step = mgr.latest_step()
    assert step is not None and step >= 2 and str(step) not in torn[0].split(".")[0:1]
    policy, config, meta = mgr.restore_policy()
    assert config["buffer_capacity"] == 400_000 and meta["replay_saved"]
    assert np.isfinite(np.asarray(policy["normalizer"]["mean"])).all()


def test_best_so_far_and_replay_optional(tmp_path):
    sys.path.insert(0, str(HERE))
    from _resume_helper import CFG
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.sac import ResidualSAC

    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    ts0 = jax.jit(sac.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(sac.epoch)
    mgr = Checkpoints(tmp_path / "c", max_to_keep=2, save_replay=False)
    states, ts = [], ts0
    for step, success in ((1, 0.5), (2, 0.7), (3, 0.6), (4, float("nan"))):
        ts, _ = epoch(ts)
        states.append(ts)
        became_best = mgr.save(step, ts, CFG, meta={"env_config": {"ctrl_dt": 0.2}}, metrics={"success": success})
        assert became_best == (step in (1, 2))
    assert mgr.latest_step() == 4 and mgr.latest_step(best=True) == 2 and mgr.best_value() == 0.7
    best = mgr.restore(like=ts0, best=True)
    for a, b in zip(jax.tree.leaves(best.actor), jax.tree.leaves(states[1].actor), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # replay was not saved: the restored state carries the template's (empty) buffer
    assert int(best.replay.size) == 0 and int(best.updates) == int(states[1].updates)
    with pytest.raises(CheckpointError, match="no checkpoint 1 "):
        mgr.restore(like=ts0, step=1)  # rotated out (max_to_keep=2)
    policy, config, meta = mgr.restore_policy(best=True)
    assert meta["metrics"]["success"] == 0.7 and meta["env_config"]["ctrl_dt"] == 0.2
    np.testing.assert_array_equal(np.asarray(policy["normalizer"]["mean"]), np.asarray(states[1].normalizer.mean))


def test_a_checkpoint_with_non_finite_weights_is_refused_with_one_line(tmp_path, capsys):
    """Issue 46 point 1: `irr-jax eval` (and export-parity, calibrate --residual) refuse a corrupted or diverged
    checkpoint (a NaN weight) with one line and exit 2, instead of 50/50 INVALID episodes."""
    sys.path.insert(0, str(HERE))
    from _resume_helper import CFG
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.sac import ResidualSAC
    from irr_jax.agents.trained import TrainedResidualError, load_trained_residual
    from irr_jax.cli.main import main

    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    mlp = ts.actor["params"]["mlp"]
    out = {**mlp["out"], "kernel": mlp["out"]["kernel"].at[0, 0].set(float("nan"))}
    ts = ts.replace(actor={"params": {"mlp": {**mlp, "out": out}}})
    Checkpoints(tmp_path / "ckpt", save_replay=False).save(1, ts, CFG)
    with pytest.raises(TrainedResidualError, match="actor/params/mlp/out/kernel has non-finite values"):
        load_trained_residual(tmp_path / "ckpt")
    assert main(["eval", str(tmp_path / "ckpt")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "non-finite" in err[0], err


def test_garbled_policy_bytes_are_refused_at_export_with_one_line(tmp_path, capsys):
    """Issue 46 point 1: a checkpoint's policy bytes changed on disk are refused, with one line and exit 2 from
    `irr-jax export`, nothing written. 2 kB garbled in place in the largest file may trip orbax's decompression or
    decode to finite nonsense (weights of 1e38, depending on where it lands); a policy item that decodes cleanly but
    is not the one saved (here another checkpoint's) is refused by the SHA-256 saved beside it."""
    sys.path.insert(0, str(HERE))
    import dataclasses
    import shutil

    from _resume_helper import CFG
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.sac import ResidualSAC
    from irr_jax.cli.main import main

    cfg = dataclasses.replace(CFG, hidden=(256, 256), sim_only_features=False)
    ts = jax.jit(ResidualSAC(_ToyReach(), _biased_base, cfg).init)(jax.random.PRNGKey(0))
    mgr = Checkpoints(tmp_path / "ckpt", save_replay=False)
    mgr.save(40, ts, cfg)
    mlp = ts.actor["params"]["mlp"]
    mgr.save(80, ts.replace(actor={"params": {"mlp": {**mlp, "out": {**mlp["out"], "kernel": mlp["out"]["kernel"]
                                                                      + 0.1}}}}), cfg)
    mgr.restore_policy(step=40)  # intact: its hash matches
    policy = lambda step: tmp_path / "ckpt" / str(step) / "policy"  # noqa: E731
    shutil.rmtree(policy(40))
    shutil.copytree(policy(80), policy(40))  # decodes cleanly, but these are not checkpoint 40's weights
    with pytest.raises(CheckpointError, match="differ from the SHA-256"):
        Checkpoints(tmp_path / "ckpt").restore_policy(step=40)
    data = policy(80) / "ocdbt.process_0" / "d"
    big = max(data.iterdir(), key=lambda f: f.stat().st_size)
    raw = bytearray(big.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 2048] = np.random.default_rng(0).integers(0, 256, 2048, dtype=np.uint8).tobytes()
    big.write_bytes(bytes(raw))
    for step in (40, 80):
        out = tmp_path / f"out{step}"
        assert main(["export", str(tmp_path / "ckpt"), str(out), "--no-onnx", "--step", str(step)]) == 2
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and err[0].startswith(f"error: checkpoint {step} in "), err
        assert not out.exists()

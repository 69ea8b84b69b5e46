"""Checkpoints: resume across a process restart is bit-exact; partial and corrupted checkpoints fail clearly."""

from __future__ import annotations

import pathlib
import subprocess
import sys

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

    _run("fresh", tmp_path / "a")  # k = 2 epochs, saved
    _run("resume", tmp_path / "a")  # new process: restore, 2 more, saved
    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(sac.epoch)
    for _ in range(4):  # 2k uninterrupted
        ts, _ = epoch(ts)
    mgr = Checkpoints(tmp_path / "a")
    resumed = mgr.restore(like=ts)
    assert int(resumed.updates) == int(ts.updates) and int(resumed.env_steps) == int(ts.env_steps)
    for a, b in zip(jax.tree.leaves(resumed.actor), jax.tree.leaves(ts.actor), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for a, b in zip(jax.tree.leaves(resumed.critic), jax.tree.leaves(ts.critic), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    # a save killed before it finished leaves only a temporary directory: the previous checkpoint still loads
    (tmp_path / "a" / f"{int(ts.updates) + 7}.orbax-checkpoint-tmp-123").mkdir()
    assert Checkpoints(tmp_path / "a").latest_step() == int(ts.updates)

    # a corrupted checkpoint is a clear error
    step_dir = tmp_path / "a" / str(int(ts.updates))
    for f in step_dir.rglob("*"):
        if f.is_file() and f.stat().st_size > 100:
            f.write_bytes(b"\0" * 16)
    with pytest.raises(CheckpointError, match="cannot be restored"):
        Checkpoints(tmp_path / "a").restore(like=ts)
    with pytest.raises(CheckpointError, match="no complete checkpoint"):
        Checkpoints(tmp_path / "empty").restore(like=ts)

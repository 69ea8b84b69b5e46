"""Subprocess for the resume test: train k epochs on the toy task, optionally after restoring a checkpoint."""

import sys

import jax

sys.path.insert(0, sys.argv[3])
from test_agents import _biased_base, _ToyReach  # noqa: E402

from irr_jax.agents.checkpoint import Checkpoints  # noqa: E402
from irr_jax.agents.sac import ResidualSAC, SACConfig  # noqa: E402

CFG = SACConfig(num_envs=4, iterations_per_epoch=5, batch_size=8, buffer_capacity=64, hidden=(8,), execute=1,
                actor_warmup_updates=0)

if __name__ == "__main__":
    mode, ckpt = sys.argv[1], sys.argv[2]
    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    mgr = Checkpoints(ckpt)
    if mode == "resume":
        ts = mgr.restore(like=ts)
    epoch = jax.jit(sac.epoch)
    for _ in range(2):
        ts, _ = epoch(ts)
    mgr.save(int(ts.updates), ts, CFG)

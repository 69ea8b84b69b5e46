"""Subprocess for the checkpoint tests.

    python tests/_resume_helper.py resume CHECKPOINT_DIR          restore, train 2 more epochs on the toy task, save
    python tests/_resume_helper.py saveloop CHECKPOINT_DIR        save step 1, then keep saving steps 2, 3, ...
                                                                  (a large replay buffer makes each save slow)
                                                                  until the parent kills the process
"""

import pathlib
import sys

import jax

from irr_jax.agents.sac import SACConfig

CFG = SACConfig(num_envs=4, iterations_per_epoch=5, batch_size=8, buffer_capacity=64, hidden=(8,), execute=1,
                actor_warmup_updates=0)
BIG = SACConfig(num_envs=4, iterations_per_epoch=5, batch_size=8, buffer_capacity=400_000, hidden=(8,), execute=1,
                actor_warmup_updates=0)


def main(mode: str, ckpt: str) -> None:
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    from test_agents import _biased_base, _ToyReach

    from irr_jax.agents.checkpoint import Checkpoints
    from irr_jax.agents.sac import ResidualSAC

    if mode not in ("resume", "saveloop"):
        raise SystemExit(f"mode must be resume or saveloop, got {mode!r}")
    cfg = BIG if mode == "saveloop" else CFG
    sac = ResidualSAC(_ToyReach(), _biased_base, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    mgr = Checkpoints(ckpt)
    if mode == "resume":
        ts = mgr.restore(like=ts)
    epoch = jax.jit(sac.epoch)
    for _ in range(2):
        ts, _ = epoch(ts)
    if mode != "saveloop":
        mgr.save(int(ts.updates), ts, cfg)
        return
    mgr.save(1, ts, cfg)
    print("SAVED 1", flush=True)
    step = 2
    while True:
        print(f"SAVING {step}", flush=True)
        mgr.save(step, ts, cfg)
        step += 1


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

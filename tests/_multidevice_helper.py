"""Subprocess for the multi-device test (needs XLA_FLAGS=--xla_force_host_platform_device_count=2 set before
JAX starts): train the toy task on 1 and on 2 devices from one seed; print the largest parameter difference."""

import json
import pathlib
import sys

import jax
import numpy as np

from irr_jax.agents.sac import ResidualSAC, SACConfig


def main() -> None:
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    from test_agents import _biased_base, _ToyReach

    out = {"devices": len(jax.devices())}
    states = {}
    for d in (1, 2):
        cfg = SACConfig(num_envs=8, iterations_per_epoch=10, batch_size=16, buffer_capacity=256, hidden=(16,),
                        execute=1, actor_warmup_updates=0, n_step=2, devices=d)
        sac = ResidualSAC(_ToyReach(), _biased_base, cfg)
        init, epoch = sac.compiled()
        ts = init(jax.random.PRNGKey(0))
        for _ in range(2):
            ts, _ = epoch(ts)
        states[d] = ts
        out[f"replay_sharding_{d}"] = str(getattr(ts.replay.data["obs"].sharding, "spec", "single"))
        out[f"env_devices_{d}"] = len(ts.chunk.sharding.device_set)
    a, b = states[1], states[2]
    diff = lambda x, y: max(float(np.max(np.abs(np.asarray(u, np.float64) - np.asarray(v, np.float64))))
                            for u, v in zip(jax.tree.leaves(x), jax.tree.leaves(y), strict=True))
    out.update(actor=diff(a.actor, b.actor), critic=diff(a.critic, b.critic), replay=diff(a.replay.data, b.replay.data),
               updates=[int(a.updates), int(b.updates)], moved=diff(a.actor, jax.tree.map(np.zeros_like, a.actor)))
    print(json.dumps(out))


if __name__ == "__main__":
    main()

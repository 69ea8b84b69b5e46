"""Data-parallel scaling of the env and of the residual learner over the devices of one host, printed as JSON.

    irr-jax bench scaling --devices 1,2,4,8 --per-device-envs 2048 --per-device-batch 4096   # GPUs, MJX physics
    XLA_FLAGS=--xla_force_host_platform_device_count=2 irr-jax bench scaling --quick          # CPU: the plumbing only

Weak scaling: every device keeps the same envs and the same batch, so n devices step n x the envs and each
gradient update averages an n x batch (`SACConfig.devices`, `irr_jax.agents.sharding`). Scaling efficiency at n
devices is rate(n) / (n x rate(1)) for three rates:

- env: control steps/s of the env alone (every env runs the scripted expert, 5-action chunks, 2 executed);
- learner: env steps/s of the learner's whole compiled iteration (step every env, insert, `--utd` updates);
- updates: sampled transitions/s of the updates alone (updates/s x global batch).

The report also records what decides the collectives: the NCCL_* and XLA_FLAGS environment, jax's version and the
devices. Forced host devices on a CPU share the same cores, so their efficiencies say nothing about speed; the
numbers test that the sharded programs compile and run at every size.
"""

from __future__ import annotations

import jax
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from irr_jax.agents.sac import SACConfig
from irr_jax.agents.sharding import data_mesh
from irr_jax.perf.learner_speed import iteration_speed
from irr_jax.perf.timing import best_chained_seconds

TARGETS = {2: 0.9, 8: 0.8}  # issue 18: efficiency at 2 and at 8 devices
RATES = ("env_steps_per_s", "learner_env_steps_per_s", "update_samples_per_s")


def scaling_efficiency(rows: list[dict], rates: tuple[str, ...] = RATES) -> list[dict]:
    """Each row with `<rate>_efficiency` = rate(n) / (n x rate(1)) added for every rate it has, n = row["devices"];
    the reference is the 1-device row. Rows without a 1-device row, or with a rate of 0 there, are an error."""
    ref = [r for r in rows if r["devices"] == 1]
    if len(ref) != 1:
        raise ValueError(f"expected exactly one 1-device row to scale against, got {len(ref)} in {rows}")
    out = []
    for r in rows:
        r = dict(r)
        for k in rates:
            if k in r and k in ref[0]:
                if not ref[0][k] > 0:
                    raise ValueError(f"the 1-device {k} is {ref[0][k]}: nothing to scale against")
                r[f"{k.removesuffix('_per_s')}_efficiency"] = r[k] / (r["devices"] * ref[0][k])
        out.append(r)
    return out


def meets_targets(rows: list[dict], rate: str = "learner_env_steps", targets: dict = TARGETS) -> dict:
    """{n: efficiency >= target} for the device counts that have a target and a row."""
    return {str(n): bool(r[f"{rate}_efficiency"] >= t) for n, t in targets.items()
            for r in rows if r["devices"] == n and f"{rate}_efficiency" in r}


def env_rate(env, devices: int, per_device_envs: int, steps: int, reps: int = 2) -> float:
    """Control steps/s of devices x per_device_envs envs running the scripted expert, their states sharded over
    the first `devices` devices (axis 0)."""
    from irr_jax.perf.env_speed import _initial, _runner

    n = devices * per_device_envs
    state = _initial(env, n)
    if devices > 1:
        state = jax.device_put(state, NamedSharding(data_mesh(devices), P("data")))
    run = _runner(env, steps)
    keys = iter(jax.random.split(jax.random.PRNGKey(1), reps + 1))
    sec, _ = best_chained_seconds(lambda s: (run(s, next(keys)),), state, reps)
    return n * steps / sec


def learner_rates(env, base, cfg: SACConfig) -> dict:
    """The learner's iteration on cfg.devices (`learner_speed.iteration_speed`): env steps/s, updates/s, and the
    updates' sampled transitions/s (updates/s x global batch)."""
    it = iteration_speed(env, cfg, base)
    return {"learner_env_steps_per_s": it["env_steps_per_s"], "updates_per_s": it["updates_per_s"],
            "update_samples_per_s": it["updates_per_s"] * cfg.batch_size}


def task_env(name: str, backend: str):
    """(env, base policy) of a task the scaling and multi-process checks run: the toy reach, or an env by name."""
    if name == "toy-reach":
        from irr_jax.agents.toy_reach import ToyReach, biased_reach_base

        return ToyReach(), biased_reach_base
    from irr_jax.envs import make
    from irr_jax.policies import imperfect_policy

    return make(name, backend=backend), imperfect_policy


def device_counts(spec: str, available: int) -> list[int]:
    """Parse `--devices` ("1,2,4" or "all": 1, 2, 4, ... up to every device); 1 is always measured first."""
    if spec == "all":
        counts = [1 << k for k in range(available.bit_length()) if (1 << k) <= available]
        counts += [] if available in counts else [available]
    else:
        try:
            counts = sorted({int(v) for v in spec.split(",")} | {1})
        except ValueError:
            raise ValueError(f"--devices must be 'all' or comma-separated integers, got {spec!r}") from None
    bad = [n for n in counts if not 1 <= n <= available]
    if bad:
        raise ValueError(f"--devices {bad} outside 1..{available}: this host has {available} {jax.default_backend()} "
                         f"devices ({jax.devices()})")
    return counts

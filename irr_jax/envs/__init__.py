"""The simulated Racer 3 cell: MJX / MuJoCo physics, the pick-and-place env, wrappers and rollouts.

    env = irr_jax.envs.make("cube_to_container", backend="mjx", sim_dt=0.004)
"""

from __future__ import annotations

import dataclasses

from irr_jax.envs import mjx_import  # noqa: F401  (first: imports MJX with its stdout prints captured)
from irr_jax.envs.config import TASK_IDS, EnvConfig
from irr_jax.envs.pick_place import Racer3PickPlace
from irr_jax.envs.termination import Phase, TerminationCause

_REGISTRY = {
    "cube_to_container": "cube_to_container",
    "cube_to_target_container": "cube_to_target_container",
    "cube_to_fixture": "cube_to_fixture",
}


def registered() -> tuple[str, ...]:
    """Names `make` accepts."""
    return tuple(_REGISTRY)


def make(name: str, config: EnvConfig | None = None, **overrides) -> Racer3PickPlace:
    """Build the env registered as `name`; keyword overrides replace fields of `EnvConfig`."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; registered: {', '.join(_REGISTRY)}")
    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"unknown EnvConfig field(s) {unknown}; valid: {sorted(fields)}")
    base = config or EnvConfig()
    return Racer3PickPlace(dataclasses.replace(base, task=_REGISTRY[name], **overrides))


__all__ = ["EnvConfig", "Phase", "Racer3PickPlace", "TASK_IDS", "TerminationCause", "make", "registered"]

"""Session fixtures: each env is built and each jitted function compiled once per test session."""

from __future__ import annotations

import contextlib
import os

# torch's triton must load its LLVM before MuJoCo's OSMesa (Mesa llvmpipe) loads another one, or the process
# segfaults at the first triton import; preload it when torch is installed (the encoder tests use it).
with contextlib.suppress(ImportError):
    import torch  # noqa: F401
    import triton.runtime.autotuner  # noqa: F401

os.environ.setdefault("MUJOCO_GL", "osmesa")  # MuJoCo's own renderer for the parity test (Debian libosmesa6)

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.envs import make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.policies import imperfect_policy, scripted_expert


@pytest.fixture(scope="session")
def env():
    return make("cube_to_container")


@pytest.fixture(scope="session")
def env_step(env):
    return jax.jit(env.step)


@pytest.fixture(scope="session")
def env_reset(env):
    return jax.jit(env.reset_to_layout)


@pytest.fixture(scope="session")
def eval_layouts():
    return jnp.asarray(load_eval_layouts("cube_to_container"))


@pytest.fixture(scope="session")
def expert_result(env, eval_layouts):
    return rollout_episodes(env, scripted_expert, eval_layouts, jax.random.PRNGKey(0))


@pytest.fixture(scope="session")
def imperfect_result(env, eval_layouts):
    return rollout_episodes(env, imperfect_policy, eval_layouts, jax.random.PRNGKey(0))


def to_np(tree):
    return jax.tree.map(np.asarray, tree)

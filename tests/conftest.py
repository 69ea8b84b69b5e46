"""Session fixtures: each env is built and each jitted function compiled once per test session."""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import tempfile

# torch's triton must load its LLVM before MuJoCo's OSMesa (Mesa llvmpipe) loads another one, or the process
# segfaults at the first triton import; preload it when torch is installed (the parity extra's tests,
# `pytest -m parity`, use it; the default tests need no torch).
with contextlib.suppress(ImportError):
    import torch  # noqa: F401
    import triton.runtime.autotuner  # noqa: F401

os.environ.setdefault("MUJOCO_GL", "osmesa")  # MuJoCo's own renderer for the parity test (Debian libosmesa6)

# One persistent XLA compilation cache per test run, made by the first process that loads this file (pytest, or
# xdist's controller) and inherited through the environment by the workers and by the tests' own subprocesses:
# the same env step or learner compiled in two workers or two processes is compiled once. Removed at exit.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="irr_jax_test_xla_")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], True)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# The suite is dominated by XLA compiles of small shapes, not by running them: LLVM's optimisation level 0 compiles
# the CPU programs a third faster, and leaving out LLVM's expensive passes takes another ~17 % off a compile-bound
# test (tests/test_wrist_camera.py's two-view recording: 52.8 -> 43.7 s on the 2-core CPU). XLA's CPU fusion
# emitters (its MLIR code generator) cost most of what remains: with the classic emitters a one-op program compiles
# in ~20 ms instead of ~35 (the suite compiles ~6,000 of them), MJX's step in ~11 s instead of ~17, and the suite
# takes 543 s instead of 786. Same semantics. The programs users run keep XLA's defaults: there, the classic emitters
# made the main job's first three epochs 2x slower (5 min 39 s -> 11 min 57 s, 2026-12-24, 2-core CPU). A caller's
# own XLA_FLAGS win (the multi-device test's subprocess sets its own).
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true "
                      "--xla_cpu_use_fusion_emitters=false")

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


@pytest.fixture(scope="session")
def load_script():
    """name -> the module of scripts/NAME.py (the scripts are not a package), loaded once per name."""
    import importlib.util
    import pathlib

    loaded = {}

    def load(name: str):
        if name not in loaded:
            spec = importlib.util.spec_from_file_location(
                name, pathlib.Path(__file__).parents[1] / "scripts" / f"{name}.py")
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
            loaded[name] = mod
        return loaded[name]

    return load

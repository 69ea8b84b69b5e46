"""MJX and MuJoCo C under the same env code: short-horizon trajectories and the expert's outcomes agree.

Tolerance: over the first 5 control steps (250 physics steps, approach before any arm contact) of the
scripted expert, arm joint angles agree to 1e-4 rad and the TCP to 1e-4 m (measured: at most 4e-7, float32
rounding; the two differ in float32 vs float64 arithmetic and in the solver's warm start, which the C backend
restarts each control step). Once the pads grasp the cube, contacts amplify such differences, so over whole
episodes only the outcome (termination cause) must match.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from irr_jax.envs import make
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.policies import scripted_expert


@pytest.fixture(scope="module")
def mjx_env():
    return make("cube_to_container", backend="mjx")


def _trajectory(env, layout, steps=5):
    step = jax.jit(lambda s, a: env.step(s, a))
    policy = jax.jit(lambda s: scripted_expert(env.policy_obs(s), jax.random.PRNGKey(0))[0])
    s = jax.jit(env.reset_to_layout)(layout, jax.random.PRNGKey(0))
    out = []
    for _ in range(steps):
        s = step(s, policy(s))
        out.append(np.asarray(s.obs))
    return np.stack(out)


def test_short_horizon_trajectories_agree(env, mjx_env, eval_layouts):
    a, b = _trajectory(env, eval_layouts[0]), _trajectory(mjx_env, eval_layouts[0])
    assert np.abs(a[:, :6] - b[:, :6]).max() < 1e-4  # joint angles, rad
    assert np.abs(a[:, 12:15] - b[:, 12:15]).max() < 1e-4  # TCP, m


def test_expert_outcomes_agree(env, mjx_env, eval_layouts):
    layouts = eval_layouts[:3]
    a = rollout_episodes(env, scripted_expert, layouts, jax.random.PRNGKey(0))
    b = rollout_episodes(mjx_env, scripted_expert, layouts, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(a.cause), np.asarray(b.cause))
    assert np.all(np.asarray(b.success))

"""MJX and MuJoCo C under the same env code: short-horizon trajectories and the expert's outcomes agree.

Tolerance: over the first 5 control steps (250 physics steps, approach before any arm contact) of the
scripted expert, arm joint angles agree to 1e-4 rad and the TCP to 1e-4 m (measured: at most 4e-7, float32
rounding; the two differ in float32 vs float64 arithmetic and in the solver's warm start, which the C backend
restarts each control step). Once the pads grasp the cube, contacts amplify such differences, so over whole
episodes only the outcome (termination cause) must match.

Both tests share one run per backend: a step compiled once, the expert queried at every step until the episode is
done (the first layout) or for 5 steps (two more). The suite compiles at LLVM's level 0 (conftest), which makes
an unbatched MJX step ~10x slower to run; this file's time is the MJX episode's run time, so its step and policy
are compiled at full optimisation (per jit).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from irr_jax.envs import make
from irr_jax.policies import scripted_expert

_OPTIMISED = {"xla_backend_optimization_level": 3}


def _episodes(env, layouts, max_steps=(400,)):
    """Per-step observations [T, 24] of each layout's episode (at most max_steps[i] steps for layout i) and the
    termination causes [N] of the expert (one unbatched step compiled once: MJX's compile of a batched step costs
    twice as long on a CPU)."""
    step = jax.jit(env.step, compiler_options=_OPTIMISED)
    policy = jax.jit(lambda s: scripted_expert(env.policy_obs(s), jax.random.PRNGKey(0))[0],
                     compiler_options=_OPTIMISED)
    reset = jax.jit(env.reset_to_layout)
    trajectories, causes = [], []
    for layout, steps in zip(layouts, max_steps, strict=True):
        s, obs = reset(layout, jax.random.PRNGKey(0)), []
        for _ in range(steps):
            s = step(s, policy(s))
            obs.append(np.asarray(s.obs))
            if float(s.done) > 0:
                break
        trajectories.append(np.stack(obs))
        causes.append(int(s.pipeline_state.cause))
    return trajectories, np.asarray(causes)


@pytest.fixture(scope="module")
def runs(env, eval_layouts):
    # a whole episode on the first layout (an MJX episode runs ~25 s unbatched on this CPU), 5 steps on two more
    layouts, steps = eval_layouts[:3], (400, 5, 5)
    return _episodes(env, layouts, steps), _episodes(make("cube_to_container", backend="mjx"), layouts, steps)


def test_short_horizon_trajectories_agree(runs):
    (a, _), (b, _) = runs
    assert len(a) == len(b) == 3
    for ta, tb in zip(a, b, strict=True):
        assert len(ta) >= 5 and len(tb) >= 5
        assert np.abs(ta[:5, :6] - tb[:5, :6]).max() < 1e-4  # joint angles, rad
        assert np.abs(ta[:5, 12:15] - tb[:5, 12:15]).max() < 1e-4  # TCP, m


def test_expert_outcomes_agree(runs):
    (_, cause_c), (_, cause_mjx) = runs
    assert cause_c[0] == cause_mjx[0] == 1  # the whole episode: SUCCESS under both
    np.testing.assert_array_equal(cause_c[1:], cause_mjx[1:])  # 5 steps in: both still running

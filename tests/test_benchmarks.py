"""Terminal windows rendered after the rollout from the recorded window qpos are the frames an env rendering every
step shows at those steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.benchmarks import render_windows, rollout_windows
from irr_jax.envs import make
from irr_jax.envs.assets import load_layouts
from irr_jax.policies import imperfect_policy


def test_windows_rendered_afterwards_equal_every_step_rendering():
    kw = dict(render_size=16, render_shadows=False, episode_time=1.6)
    layouts = jnp.asarray(load_layouts("cube_to_container", "validation")[:3])
    rng = jax.random.PRNGKey(5)
    env_cam = make("cube_to_container", camera=True, **kw)
    res = rollout_windows(env_cam, imperfect_policy, layouts, rng)
    images = render_windows(env_cam, res, batch=4)  # 9 frames: the last batch is padded
    m = env_cam.config.window_steps
    assert images.shape == (3, m, 16, 16, 3) and images.dtype == np.uint8
    from irr_jax.envs.rollout import rollout_episodes

    env_all = make("cube_to_container", render=True, **kw)
    ref = rollout_episodes(env_all, imperfect_policy, layouts, rng, record=True)
    np.testing.assert_array_equal(np.asarray(ref.cause), np.asarray(res.cause))
    flags = np.asarray(ref.trajectory["window_frame"]) > 0  # [T, N]
    frames = np.asarray(ref.trajectory["obs"]["image"])
    for i in range(3):
        want = frames[flags[:, i], i]
        assert want.shape[0] == m
        np.testing.assert_array_equal(images[i], want)
    assert len({images[i, -1].tobytes() for i in range(3)}) == 3  # three different scenes
    with pytest.raises(ValueError, match="camera=True"):
        rollout_windows(make("cube_to_container", **kw), imperfect_policy, layouts, rng)

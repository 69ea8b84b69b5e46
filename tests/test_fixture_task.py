"""Task 3, cube_to_fixture: the nest's success test, its layouts, the expert and a misaligned placement."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.envs import TASK_IDS, TerminationCause, make
from irr_jax.envs.assets import load_layouts
from irr_jax.envs.config import TABLE_HEIGHT, EnvConfig
from irr_jax.envs.kinematics import yaw_quat
from irr_jax.envs.layouts import sample_layout
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.envs.termination import CUBE_HALF, inside_fixture
from irr_jax.policies.scripted import scripted_expert

CFG = EnvConfig(task="cube_to_fixture")
SEATED_Z = TABLE_HEIGHT + CUBE_HALF


def _inside(xy=(0.0, 0.0), z=SEATED_Z, yaw=0.3, fixture_yaw=0.3, tilt=0.0, vel=0.0):
    """inside_fixture for a cube at the fixture (0.4, 0.1) offset by xy, turned by yaw and tilted about x."""
    half = 0.5 * tilt
    q_tilt = jnp.array([math.cos(half), math.sin(half), 0.0, 0.0])
    qy = yaw_quat(jnp.float32(yaw))
    w1, v1 = qy[0], qy[1:]
    w2, v2 = q_tilt[0], q_tilt[1:]
    quat = jnp.concatenate([jnp.array([w1 * w2 - v1 @ v2]), w1 * v2 + w2 * v1 + jnp.cross(v1, v2)])
    pos = jnp.array([0.4 + xy[0], 0.1 + xy[1], z])
    return bool(inside_fixture(pos, quat, jnp.array([vel, 0.0, 0.0]), jnp.array([0.4, 0.1, fixture_yaw]),
                               jnp.bool_(True), CFG))


def test_inside_fixture_specification():
    f = CFG.fixture
    assert _inside()
    assert _inside(yaw=0.3 + math.pi / 2 + 0.05)  # a quarter turn looks the same: the cube is square
    assert _inside(yaw=0.3 - f.yaw_tolerance + 0.01)
    assert not _inside(yaw=0.3 + f.yaw_tolerance + 0.02)  # turned too far from the nest's yaw
    assert not _inside(xy=(f.max_centre_offset + 0.001, 0.0))  # off centre
    assert not _inside(z=SEATED_Z + 0.011)  # perched on the 12 mm walls
    assert not _inside(tilt=f.max_tilt + 0.05)  # leaning on a wall
    assert not _inside(vel=0.2)  # still moving
    cfg = EnvConfig(task="cube_to_fixture")
    pos = jnp.array([0.4, 0.1, SEATED_Z])
    assert not bool(inside_fixture(pos, yaw_quat(jnp.float32(0.3)), jnp.zeros(3), jnp.array([0.4, 0.1, 0.3]),
                                   jnp.bool_(False), cfg))  # still held


def test_fixture_layouts_and_scene():
    env = make("cube_to_fixture")
    assert len(env.ids.containers) == 2  # the fixture (slot 0, the target) and the blue container (slot 1)
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    lay = np.asarray(jax.vmap(lambda k: sample_layout(k, env.config))(keys))
    yaw = lay[:, 5]
    assert np.all(np.abs(yaw) <= CFG.layout.fixture_yaw_range + 1e-6) and yaw.std() > 0.2
    assert np.all(lay[:, 9] == 0.0)
    d_fix = np.linalg.norm(lay[:, 0:2] - lay[:, 3:5], axis=1)
    d_box = np.linalg.norm(lay[:, 3:5] - lay[:, 6:8], axis=1)
    assert d_fix.min() >= CFG.layout.min_cube_container_distance - 1e-6
    assert d_box.min() >= CFG.layout.min_container_distance - 1e-6
    s = env.reset_to_layout(jnp.asarray(lay[0]))
    assert int(np.argmax(np.asarray(s.obs)[-4:])) == TASK_IDS["cube_to_fixture"]
    priv = np.asarray(s.info["privileged"])
    np.testing.assert_allclose(priv[10:13], lay[0, 3:6], atol=1e-6)  # the target is the fixture


def test_expert_seats_the_cube_and_a_misaligned_one_perches():
    """The expert turns the cube to the nest's yaw and sets it in (success); the same expert believing the nest
    turned 40 degrees further sets the cube on its walls (failure, perched). One rollout, both halves."""
    ev = load_layouts("cube_to_fixture", "evaluation")
    right = ev[ev[:, 4] > 0][:3]
    left = ev[ev[:, 4] <= 0][:3]
    layouts = jnp.asarray(np.concatenate([right, left]))
    env = make("cube_to_fixture")

    def policy(obs, rng):  # the fixtures on the left (y <= 0) are believed turned 40 degrees
        priv = obs["privileged"]
        bias = jnp.where(priv[11] <= 0, math.radians(40.0), 0.0)
        return scripted_expert({**obs, "privileged": priv.at[12].add(bias)}, rng)

    res = rollout_episodes(env, policy, layouts, jax.random.PRNGKey(0), windows=True)
    cause = np.asarray(res.cause)
    assert np.all(cause[:3] == TerminationCause.SUCCESS), cause
    assert np.all(cause[3:] == TerminationCause.FAILURE), cause
    priv = np.asarray(jax.vmap(env.privileged)(res.final_state))
    assert np.all(priv[3:, 2] > SEATED_Z + 0.005)  # on the walls, not in the nest
    assert np.all(np.abs(priv[:3, 2] - SEATED_Z) < 0.002)


def test_teleop_aims_at_the_nest_centre():
    """The teleoperator's placement offset (up to 15 mm in the container) is dropped in the 2 mm nest."""
    from irr_jax.data.teleop import TeleopState, sample_style, teleop_step

    style = sample_style(jax.random.PRNGKey(0)).replace(place_offset=jnp.array([0.012, -0.012]), pause_rate=0.0)
    tcp = jnp.array([0.40, 0.0, TABLE_HEIGHT + 0.12])
    proprio = jnp.zeros(20).at[12:15].set(tcp).at[15].set(0.0).at[17].set(1.0).at[19].set(2 * CUBE_HALF)
    quat_down = jnp.array([0.0, 0.0, 1.0, 0.0])  # R_DOWN: tool z down, x along -x (a half turn about y)
    proprio = proprio.at[15:19].set(quat_down)
    cube = jnp.concatenate([tcp - jnp.array([0.0, 0.0, 0.009]), yaw_quat(jnp.float32(0.0))])
    priv = jnp.zeros(17).at[0:7].set(cube).at[10:13].set(jnp.array([0.40, 0.20, 0.0]))
    moves = {}
    for task in ("cube_to_container", "cube_to_fixture"):
        obs = {"proprio": proprio, "privileged": priv, "task": jax.nn.one_hot(TASK_IDS[task], 4)}
        _, a = teleop_step(TeleopState.initial(), obs, style, jax.random.PRNGKey(1))
        moves[task] = np.asarray(a[:2])
    assert moves["cube_to_fixture"][0] == pytest.approx(0.0, abs=1e-6)  # straight at the nest: no x offset
    assert abs(moves["cube_to_container"][0]) > 1e-4  # the container's placement offset bends the path

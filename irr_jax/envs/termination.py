"""Episode phases, termination causes and the operational success test (paper section 6.2)."""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp

from irr_jax.envs.config import TABLE_HEIGHT, EnvConfig
from irr_jax.envs.kinematics import quat_to_mat


class Phase(enum.IntEnum):
    ACTING = 0  # the policy commands the arm
    RETREAT = 1  # after a release: automatic upward retreat (retreat_steps)
    WINDOW = 2  # arm held still for window_steps frames (eq. 5's observation window)
    DONE = 3


class TerminationCause(enum.IntEnum):
    RUNNING = 0  # episode not over yet
    SUCCESS = 1  # cube released, resting inside the target container on every window frame
    FAILURE = 2  # attempt ended by a release, cube not (stably) inside any container
    WRONG_CONTAINER = 3  # cube inside the container the task id does not name
    TIMEOUT = 4  # deadline (episode_time) reached without a release
    ABORT_SINGULARITY = 5  # low manipulability: near a singular arm configuration
    ABORT_JOINT_LIMIT = 6  # a joint reached its hard limit
    ABORT_FORCE = 7  # excessive gripper-wrist contact force
    ABORT_TABLE_COLLISION = 8  # an arm link or the gripper housing reached the table
    INVALID = 9  # NaN action or state, or unstable physics


SAFETY_ABORTS = (TerminationCause.ABORT_SINGULARITY, TerminationCause.ABORT_JOINT_LIMIT,
                 TerminationCause.ABORT_FORCE, TerminationCause.ABORT_TABLE_COLLISION)
ABORTED_CAUSES = (*SAFETY_ABORTS, TerminationCause.INVALID)  # protocol-invalid or safety-aborted: eq. 5's q_T = 0
CUBE_HALF = 0.015  # m, half edge of the cube (scene.xml)


def _local_xy(pos: jax.Array, pose_xyyaw: jax.Array) -> jax.Array:
    """pos's x, y [2] in the frame of a body at (x, y, yaw) on the table (m)."""
    c, sn = jnp.cos(pose_xyyaw[2]), jnp.sin(pose_xyyaw[2])
    dx, dy = pos[0] - pose_xyyaw[0], pos[1] - pose_xyyaw[1]
    return jnp.stack([c * dx + sn * dy, -sn * dx + c * dy])


def inside_container(cube_pos: jax.Array, cube_vel: jax.Array, container_xyyaw: jax.Array,
                     released: jax.Array, config: EnvConfig) -> jax.Array:
    """Whether the cube rests inside one container, released (bool).

    cube_pos [3] m, cube_vel [3] m/s, container_xyyaw [3] (m, m, rad), released bool.
    """
    s = config.success
    inside = jnp.all(jnp.abs(_local_xy(cube_pos, container_xyyaw)) <= s.inner_half_extent - s.margin)
    resting = (cube_pos[2] <= TABLE_HEIGHT + s.max_cube_height) & (jnp.linalg.norm(cube_vel) <= s.max_cube_speed)
    return inside & resting & released


def fold_quarter_turn(angle: jax.Array) -> jax.Array:
    """An angle folded into [-pi/4, pi/4): the cube and the fixture look the same after a quarter turn."""
    return jnp.mod(angle + jnp.pi / 4, jnp.pi / 2) - jnp.pi / 4


def cube_yaw_tilt(cube_quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The cube's yaw (rad, of its most horizontal axis, unfolded) and tilt (rad, its most vertical axis from the
    world z axis), whichever face is up."""
    r = quat_to_mat(cube_quat)
    up = jnp.max(jnp.abs(r[2]))
    flat = jnp.argmin(jnp.abs(r[2]))
    yaw = jnp.arctan2(r[1, flat], r[0, flat])
    return yaw, jnp.arccos(jnp.clip(up, -1.0, 1.0))


def inside_fixture(cube_pos: jax.Array, cube_quat: jax.Array, cube_vel: jax.Array, fixture_xyyaw: jax.Array,
                   released: jax.Array, config: EnvConfig) -> jax.Array:
    """Whether the cube sits in the fixture as `FixtureConfig` specifies (bool): centred, seated on the table
    inside the nest, upright, turned to the nest's yaw within the tolerance, at rest, released.

    cube_pos [3] m, cube_quat [4] wxyz, cube_vel [3] m/s, fixture_xyyaw [3] (m, m, rad), released bool.
    """
    f = config.fixture
    centred = jnp.all(jnp.abs(_local_xy(cube_pos, fixture_xyyaw)) <= f.max_centre_offset)
    seated = cube_pos[2] <= TABLE_HEIGHT + CUBE_HALF + f.max_seat_height
    yaw, tilt = cube_yaw_tilt(cube_quat)
    turned = jnp.abs(fold_quarter_turn(yaw - fixture_xyyaw[2])) <= f.yaw_tolerance
    still = jnp.linalg.norm(cube_vel) <= f.max_cube_speed
    return centred & seated & (tilt <= f.max_tilt) & turned & still & released


def is_released(width: jax.Array, tcp_pos: jax.Array, cube_pos: jax.Array) -> jax.Array:
    """No finger can touch the cube: fingers open wider than the cube, or the TCP well away from it."""
    open_wide = width >= 2 * CUBE_HALF + 0.004
    far = jnp.linalg.norm(tcp_pos - cube_pos) > 0.045
    return open_wide | far

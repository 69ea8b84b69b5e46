"""The execution constraint layer S of the seed paper (eq. 7) and the Cartesian controller under it.

Action layout (7,): [dx, dy, dz] TCP translation increment in m, [rx, ry, rz] TCP rotation increment as a
rotation vector in rad (both in the base frame, applied over one control step), [g] gripper command in
[-1, 1] (> 0 closes, <= 0 opens; the finger target opening is 25 mm * (1 - g) / 2).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from irr_jax.envs.config import JOINT_MAX_SPEED, JOINT_RANGE, EnvConfig
from irr_jax.envs.kinematics import so3_exp, so3_log

ACTION_SIZE = 7
FINGER_OPEN = 0.025  # m per finger


@struct.dataclass
class ConstraintReport:
    """Which parts of S changed the commanded action (bool scalars)."""

    step_bound: jax.Array  # per-step translation / rotation / gripper bounds clipped
    workspace: jax.Array  # the TCP target left the workspace box
    joint_speed: jax.Array  # the joint increment was scaled to the speed limit
    joint_margin: jax.Array  # a joint target was clipped to its limit margin

    @property
    def any(self) -> jax.Array:
        return self.step_bound | self.workspace | self.joint_speed | self.joint_margin


def dls_increment(jac: jax.Array, dx: jax.Array, config: EnvConfig) -> jax.Array:
    """Damped least squares: joint increment [6] (rad) for a task increment dx [6] (m, rad).

    dq = W J^T (J W J^T + lambda^2 I)^-1 dx with rotation rows weighted by `rotation_weight` (m/rad) so
    translation and rotation errors have comparable scale.
    """
    c = config.controller
    w = jnp.array([1.0, 1.0, 1.0, c.rotation_weight, c.rotation_weight, c.rotation_weight])
    jw = jac * w[:, None]
    gram = jw @ jw.T + (c.damping**2) * jnp.eye(6)
    return jw.T @ jnp.linalg.solve(gram, dx * w)


def execution_constraints(
    action: jax.Array, target_pos: jax.Array, target_mat: jax.Array, tcp_pos: jax.Array, tcp_mat: jax.Array,
    q: jax.Array, jac: jax.Array, config: EnvConfig,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, ConstraintReport]:
    """S: constrain a 7-D action, move the Cartesian TCP target and map it to joint targets.

    The controller keeps a TCP target pose; an action moves it by the (bounded) increment, and damped least
    squares on the pose error between target and measured TCP gives the joint targets, so servo lag and
    linearisation error are corrected on the next step instead of accumulating.

    Args:
      action: [7] commanded action (see module docstring).
      target_pos, target_mat: [3], [3, 3] current TCP target pose (m, rotation matrix).
      tcp_pos, tcp_mat: [3], [3, 3] measured TCP pose.
      q: [6] measured arm joint angles, rad.
      jac: [6, 6] TCP Jacobian at q.
      config: env config (its `constraints` field sets the bounds).
    Returns:
      a_exec: [7] the executed action: the target increment actually applied after all clipping.
      q_target: [6] joint position targets, rad.
      new_pos, new_mat: the new TCP target pose.
      report: which constraints were active.
    """
    s = config.constraints
    bound = jnp.array([s.max_translation] * 3 + [s.max_rotation] * 3 + [1.0])
    a = jnp.clip(action, -bound, bound)
    step_bound = jnp.any(a != action)

    lo, hi = jnp.asarray(s.workspace_low), jnp.asarray(s.workspace_high)
    pos = jnp.clip(target_pos + a[:3], lo, hi)
    workspace = jnp.any(jnp.abs(pos - (target_pos + a[:3])) > 1e-7)
    mat = so3_exp(a[3:6]) @ target_mat

    err = jnp.concatenate([pos - tcp_pos, so3_log(mat @ tcp_mat.T)])
    dq = dls_increment(jac, err, config)
    vmax = jnp.asarray(JOINT_MAX_SPEED) * s.speed_fraction * config.ctrl_dt
    ratio = jnp.max(jnp.abs(dq) / vmax)
    joint_speed = ratio > 1.0
    dq = dq / jnp.maximum(ratio, 1.0)

    jr = jnp.asarray(JOINT_RANGE)
    q_target = jnp.clip(q + dq, jr[:, 0] + s.joint_margin, jr[:, 1] - s.joint_margin)
    joint_margin = jnp.any(jnp.abs(q_target - (q + dq)) > 1e-7)

    # Joint-space limits: pull the Cartesian target back to what the clipped joint motion reaches (J dq).
    limited = joint_speed | joint_margin
    reach = jac @ (q_target - q)
    pos = jnp.where(limited, tcp_pos + reach[:3], pos)
    mat = jnp.where(limited, so3_exp(reach[3:]) @ tcp_mat, mat)
    a_exec = jnp.concatenate([pos - target_pos, so3_log(mat @ target_mat.T), a[6:]])
    return a_exec, q_target, pos, mat, ConstraintReport(step_bound, workspace, joint_speed, joint_margin)


def finger_target(gripper_command: jax.Array) -> jax.Array:
    """Gripper command in [-1, 1] -> per-finger target opening (m): +1 closed (0 m), -1 open (25 mm)."""
    return FINGER_OPEN * (1.0 - jnp.clip(gripper_command, -1.0, 1.0)) / 2.0

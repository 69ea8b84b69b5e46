"""Rotation helpers and arm kinematics on `Frames` (pure JAX; the same on both physics backends).

Conventions: quaternions are (w, x, y, z) with w >= 0; rotation vectors are axis * angle in rad; all frames are
the robot base frame (= world frame: the base sits at the origin).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from irr_jax.envs.assets import ModelIds
from irr_jax.envs.fk import FrameModel, Frames


def skew(v: jax.Array) -> jax.Array:
    """[3] -> [3, 3] cross-product matrix."""
    x, y, z = v[0], v[1], v[2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y]), jnp.stack([z, o, -x]), jnp.stack([-y, x, o])])


def so3_exp(w: jax.Array) -> jax.Array:
    """Rotation vector [3] (rad) -> rotation matrix [3, 3] (Rodrigues, safe at 0)."""
    theta2 = jnp.sum(w * w)
    theta = jnp.sqrt(theta2 + 1e-20)
    small = theta2 < 1e-10
    a = jnp.where(small, 1.0 - theta2 / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24.0, (1.0 - jnp.cos(theta)) / (theta2 + 1e-20))
    k = skew(w)
    return jnp.eye(3) + a * k + b * (k @ k)


def so3_log(r: jax.Array) -> jax.Array:
    """Rotation matrix [3, 3] -> rotation vector [3] (rad); accurate away from pi."""
    cos = jnp.clip((jnp.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    theta = jnp.arccos(cos)
    v = jnp.stack([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin = jnp.sin(theta)
    scale = jnp.where(sin > 1e-6, theta / (2.0 * sin + 1e-20), 0.5 + theta**2 / 12.0)
    return scale * v


def mat_to_quat(r: jax.Array) -> jax.Array:
    """Rotation matrix [3, 3] -> unit quaternion (w, x, y, z) with w >= 0."""
    tr = jnp.trace(r)
    cands = jnp.stack([
        jnp.stack([1.0 + tr, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]),
        jnp.stack([r[2, 1] - r[1, 2], 1.0 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]]),
        jnp.stack([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1.0 - r[0, 0] + r[1, 1] - r[2, 2], r[1, 2] + r[2, 1]]),
        jnp.stack([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1.0 - r[0, 0] - r[1, 1] + r[2, 2]]),
    ])
    diag = jnp.stack([tr, r[0, 0], r[1, 1], r[2, 2]])
    q = cands[jnp.argmax(diag)]
    q = q / jnp.linalg.norm(q)
    return jnp.where(q[0] < 0, -q, q)


def quat_to_mat(q: jax.Array) -> jax.Array:
    """Unit quaternion (w, x, y, z) [4] -> rotation matrix [3, 3]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def yaw_quat(yaw: jax.Array) -> jax.Array:
    """Rotation about +z by `yaw` rad -> quaternion (w, x, y, z)."""
    return jnp.stack([jnp.cos(yaw / 2), jnp.zeros_like(yaw), jnp.zeros_like(yaw), jnp.sin(yaw / 2)])


def quat_yaw(q: jax.Array) -> jax.Array:
    """Yaw (rad) of a quaternion's x axis projected on the xy plane."""
    r = quat_to_mat(q)
    return jnp.arctan2(r[1, 0], r[0, 0])


def tcp_pose(frames: Frames, ids: ModelIds) -> tuple[jax.Array, jax.Array]:
    """TCP position [3] (m) and orientation matrix [3, 3] in the base frame."""
    return frames.site_xpos[ids.tcp_site], frames.site_xmat[ids.tcp_site]


def tcp_jacobian(fm: FrameModel, frames: Frames, ids: ModelIds) -> jax.Array:
    """Geometric Jacobian [6, 6] of the TCP w.r.t. the arm joints: rows (v_x, v_y, v_z, w_x, w_y, w_z)."""
    return fm.site_jacobian(frames, ids.tcp_site, ids.arm_joints)


def manipulability(jac: jax.Array) -> jax.Array:
    """Yoshikawa's index sqrt(det(J J^T)) of a [6, 6] Jacobian; 0 at a singularity."""
    return jnp.sqrt(jnp.maximum(jnp.linalg.det(jac @ jac.T), 0.0))


def gripper_width(qpos: jax.Array, ids: ModelIds) -> jax.Array:
    """Distance between the finger pads' inner faces (m): left + right finger opening."""
    return qpos[ids.finger_qpos[0]] + qpos[ids.finger_qpos[1]]


def geom_lowest_z(frames: Frames, geom_type: np.ndarray, geom_size: np.ndarray, geoms: tuple[int, ...]
                  ) -> jax.Array:
    """Lowest world z (m) of capsule / cylinder / box / sphere geoms `geoms` (static ids, G) -> [G].

    geom_type, geom_size: the MjModel's arrays (numpy, static).
    """
    geoms = np.asarray(geoms, np.int32)
    size = jnp.asarray(geom_size[geoms], jnp.float32)
    mat = frames.geom_xmat[geoms]  # [G, 3, 3]
    center_z = frames.geom_xpos[geoms, 2]
    gtype = geom_type[geoms]
    axis_z = jnp.abs(mat[:, 2, 2])  # |z component of the geom's local z axis|
    # Capsule: radius + half-length along the axis; cylinder: radius * sin + half-length * cos.
    capsule = size[:, 0] + size[:, 1] * axis_z
    cylinder = size[:, 0] * jnp.sqrt(jnp.maximum(1 - axis_z**2, 0.0)) + size[:, 1] * axis_z
    box = jnp.sum(jnp.abs(mat[:, 2, :]) * size, axis=-1)
    sphere = size[:, 0]
    kinds = (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX)
    extent = jnp.select([jnp.asarray(gtype == int(t)) for t in kinds], [capsule, cylinder, box], sphere)
    return center_z - extent

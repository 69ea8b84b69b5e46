"""Forward kinematics of an MjModel's body tree in plain JAX, fast under vmap on CPU and GPU.

MJX's `kinematics` + `com_pos` cost about 2 ms per env per call on a CPU under vmap (thousands of tiny ops
from its generic tree scan), more than the MuJoCo C physics of a whole control step. The cell is a small
fixed tree (13 bodies), so `FrameModel` unrolls it once at construction: one rotation-matrix chain per body,
hinge / slide / free joints, mocap bodies. The same function serves both physics backends, the controller,
the safety checks and the renderer.

Conventions follow MuJoCo: `xpos`/`xmat` body frames, `site_xpos`/`site_xmat`, `geom_xpos`/`geom_xmat`
world poses, joint anchors and axes in world coordinates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct


def quat_to_mat_np(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, np.float64))
    return m.reshape(3, 3)


def _quat_to_mat(q: jax.Array) -> jax.Array:
    q = q / jnp.linalg.norm(q)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def _axis_angle_mat(axis: np.ndarray, angle: jax.Array) -> jax.Array:
    """Rotation about a constant unit axis by angle (rad)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], np.float32)
    return jnp.eye(3) + jnp.sin(angle) * k + (1 - jnp.cos(angle)) * (k @ k)


@struct.dataclass
class Frames:
    """World frames for one env (add a leading batch axis under vmap)."""

    xpos: jax.Array  # [nbody, 3] m
    xmat: jax.Array  # [nbody, 3, 3]
    jnt_anchor: jax.Array  # [njnt, 3] m
    jnt_axis: jax.Array  # [njnt, 3]
    site_xpos: jax.Array  # [nsite, 3]
    site_xmat: jax.Array  # [nsite, 3, 3]
    geom_xpos: jax.Array  # [ngeom, 3]
    geom_xmat: jax.Array  # [ngeom, 3, 3]


class FrameModel:
    """Static description of the body tree, from an MjModel (hashable by identity)."""

    def __init__(self, model: mujoco.MjModel):
        self.nbody, self.njnt = model.nbody, model.njnt
        self.parent = model.body_parentid.copy()
        self.body_pos = model.body_pos.astype(np.float32)
        self.body_rot = np.stack([quat_to_mat_np(q) for q in model.body_quat]).astype(np.float32)
        self.mocapid = model.body_mocapid.copy()
        self.joints = [np.where(model.jnt_bodyid == b)[0] for b in range(model.nbody)]
        self.jnt_type = model.jnt_type.copy()
        self.jnt_qposadr = model.jnt_qposadr.copy()
        self.jnt_pos = model.jnt_pos.astype(np.float32)
        self.jnt_axis = model.jnt_axis.astype(np.float64)
        self.qpos0 = model.qpos0.astype(np.float32)
        self.site_body = model.site_bodyid.copy()
        self.site_pos = model.site_pos.astype(np.float32)
        self.site_rot = np.stack([quat_to_mat_np(q) for q in model.site_quat]).astype(np.float32) \
            if model.nsite else np.zeros((0, 3, 3), np.float32)
        self.geom_body = model.geom_bodyid.copy()
        self.geom_pos = model.geom_pos.astype(np.float32)
        self.geom_rot = np.stack([quat_to_mat_np(q) for q in model.geom_quat]).astype(np.float32)

    def __call__(self, qpos: jax.Array, mocap_pos: jax.Array, mocap_quat: jax.Array) -> Frames:
        """Frames from qpos [nq], mocap_pos [nmocap, 3], mocap_quat [nmocap, 4]."""
        xpos = [jnp.zeros(3)]
        xmat = [jnp.eye(3)]
        anchors = [None] * self.njnt
        axes = [None] * self.njnt
        for b in range(1, self.nbody):
            p = self.parent[b]
            if self.mocapid[b] >= 0:
                pos, rot = mocap_pos[self.mocapid[b]], _quat_to_mat(mocap_quat[self.mocapid[b]])
            else:
                pos = xpos[p] + xmat[p] @ self.body_pos[b]
                rot = xmat[p] @ self.body_rot[b]
            for j in self.joints[b]:
                adr, jt = self.jnt_qposadr[j], self.jnt_type[j]
                if jt == mujoco.mjtJoint.mjJNT_FREE:
                    pos, rot = qpos[adr:adr + 3], _quat_to_mat(qpos[adr + 3:adr + 7])
                    anchors[j], axes[j] = pos, jnp.array([0.0, 0.0, 1.0])
                    continue
                anchor = pos + rot @ self.jnt_pos[j]
                axis = rot @ self.jnt_axis[j].astype(np.float32)
                anchors[j], axes[j] = anchor, axis
                angle = qpos[adr] - self.qpos0[adr]
                if jt == mujoco.mjtJoint.mjJNT_HINGE:
                    rot = rot @ _axis_angle_mat(self.jnt_axis[j], angle)
                    pos = anchor - rot @ self.jnt_pos[j]
                elif jt == mujoco.mjtJoint.mjJNT_SLIDE:
                    pos = pos + axis * angle
                else:
                    raise NotImplementedError(f"joint type {jt} (ball) is not supported by FrameModel")
            xpos.append(pos)
            xmat.append(rot)
        xpos, xmat = jnp.stack(xpos), jnp.stack(xmat)
        site_xmat = xmat[self.site_body] @ self.site_rot
        geom_xmat = xmat[self.geom_body] @ self.geom_rot
        return Frames(
            xpos=xpos, xmat=xmat,
            jnt_anchor=jnp.stack(anchors) if self.njnt else jnp.zeros((0, 3)),
            jnt_axis=jnp.stack(axes) if self.njnt else jnp.zeros((0, 3)),
            site_xpos=xpos[self.site_body] + jnp.einsum("nij,nj->ni", xmat[self.site_body], self.site_pos),
            site_xmat=site_xmat,
            geom_xpos=xpos[self.geom_body] + jnp.einsum("nij,nj->ni", xmat[self.geom_body], self.geom_pos),
            geom_xmat=geom_xmat)

    def site_jacobian(self, frames: Frames, site: int, joints: tuple[int, ...]) -> jax.Array:
        """Geometric Jacobian [6, len(joints)] of a site w.r.t. hinge joints on its chain: rows (v, w)."""
        p = frames.site_xpos[site]
        a = frames.jnt_axis[np.asarray(joints)]
        o = frames.jnt_anchor[np.asarray(joints)]
        return jnp.concatenate([jnp.cross(a, p - o).T, a.T], axis=0)

"""Physics backends: the same `advance(data, ctrl_seq)` on MJX or on MuJoCo C.

- `mjx`: `mjx.step` scanned over the substeps (`impl="jax"`, or `"warp"` where MuJoCo Warp is installed); the
  path to thousands of envs on a GPU.
- `mujoco`: MuJoCo C through a host callback into `mujoco.rollout` (one thread per core). On a CPU it is two
  orders of magnitude faster than MJX's jax implementation, so tests, CI and the CPU quickstart use it.

Both return an `mjx.Data` whose qpos, qvel, act, time and sensordata are those after the last substep, and
the peak gripper-wrist force (N) over the substeps. Frames (body, site and geom poses) are not refreshed
here: the env computes them from qpos with `irr_jax.envs.fk.FrameModel`, identically for both backends.
"""

from __future__ import annotations

import os
import threading
from typing import Protocol

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np
from mujoco import mjx

_STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_CONTROL_SPEC = int(
    mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)


class Physics(Protocol):
    def advance(self, d: mjx.Data, ctrl_seq: jax.Array) -> tuple[mjx.Data, jax.Array]:
        """Run len(ctrl_seq) physics steps; ctrl_seq [n_substeps, nu]. Returns (data, peak_force_N)."""
        ...


def _force_magnitude(sensordata: jax.Array, adr: int) -> jax.Array:
    return jnp.linalg.norm(sensordata[..., adr:adr + 3], axis=-1)


class MjxPhysics:
    """MJX backend: `lax.scan` over `mjx.step`."""

    def __init__(self, mj_model: mujoco.MjModel, mjx_model: mjx.Model, force_adr: int):
        self.mjx_model = mjx_model
        self.force_adr = force_adr

    def advance(self, d: mjx.Data, ctrl_seq: jax.Array) -> tuple[mjx.Data, jax.Array]:
        m = self.mjx_model

        def substep(carry, ctrl):
            d, peak = carry
            d = mjx.step(m, d.replace(ctrl=ctrl))
            return (d, jnp.maximum(peak, _force_magnitude(d.sensordata, self.force_adr))), None

        (d, peak), _ = jax.lax.scan(substep, (d, jnp.zeros((), jnp.float32)), ctrl_seq)
        return d, peak


class MujocoPhysics:
    """MuJoCo C backend: `mujoco.rollout` on host threads, called from compiled code by `pure_callback`."""

    def __init__(self, mj_model: mujoco.MjModel, mjx_model: mjx.Model, force_adr: int, nthread: int = 0):
        self.mj_model = mj_model
        self.mjx_model = mjx_model
        self.force_adr = force_adr
        self.nthread = nthread or os.cpu_count() or 1
        m = mj_model
        expected = 1 + m.nq + m.nv + m.na
        if mujoco.mj_stateSize(m, _STATE_SPEC) != expected:
            raise ValueError(
                "the mujoco backend supports models whose full physics state is (time, qpos, qvel, act); "
                f"this one has size {mujoco.mj_stateSize(m, _STATE_SPEC)} != {expected} (history or plugins?)")
        self._lock = threading.Lock()
        self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
        self._runner = mujoco.rollout.Rollout(nthread=self.nthread)

    def _host(self, qpos, qvel, act, time, mocap_pos, mocap_quat, ctrl_seq):
        m = self.mj_model
        lead = qpos.shape[:-1]
        n = int(np.prod(lead)) if lead else 1
        nsub = ctrl_seq.shape[-2]
        state = np.concatenate([
            np.asarray(time, np.float64).reshape(n, 1),
            np.asarray(qpos, np.float64).reshape(n, m.nq),
            np.asarray(qvel, np.float64).reshape(n, m.nv),
            np.asarray(act, np.float64).reshape(n, m.na),
        ], axis=1)
        control = np.concatenate([
            np.asarray(ctrl_seq, np.float64).reshape(n, nsub, m.nu),
            np.broadcast_to(np.asarray(mocap_pos, np.float64).reshape(n, 1, 3 * m.nmocap), (n, nsub, 3 * m.nmocap)),
            np.broadcast_to(np.asarray(mocap_quat, np.float64).reshape(n, 1, 4 * m.nmocap), (n, nsub, 4 * m.nmocap)),
        ], axis=2)
        with self._lock:  # one rollout at a time shares the per-thread MjData
            states, sensor = self._runner.rollout(
                m, self._datas, np.ascontiguousarray(state),
                np.ascontiguousarray(control), control_spec=_CONTROL_SPEC)
        last = states[:, -1]
        i = 1
        out_qpos = last[:, i:i + m.nq]
        i += m.nq
        out_qvel = last[:, i:i + m.nv]
        i += m.nv
        out_act = last[:, i:i + m.na]
        force = np.linalg.norm(sensor[:, :, self.force_adr:self.force_adr + 3], axis=-1).max(axis=1)
        f32 = lambda x, *shape: np.asarray(x, np.float32).reshape(tuple(lead) + shape)
        return (f32(out_qpos, m.nq), f32(out_qvel, m.nv), f32(out_act, m.na), f32(last[:, 0]),
                f32(sensor[:, -1], m.nsensordata), f32(force))

    def advance(self, d: mjx.Data, ctrl_seq: jax.Array) -> tuple[mjx.Data, jax.Array]:
        m = self.mj_model
        shapes = (
            jax.ShapeDtypeStruct((m.nq,), jnp.float32), jax.ShapeDtypeStruct((m.nv,), jnp.float32),
            jax.ShapeDtypeStruct((m.na,), jnp.float32), jax.ShapeDtypeStruct((), jnp.float32),
            jax.ShapeDtypeStruct((m.nsensordata,), jnp.float32), jax.ShapeDtypeStruct((), jnp.float32),
        )
        qpos, qvel, act, time, sensordata, peak = jax.pure_callback(
            self._host, shapes, d.qpos, d.qvel, d.act, d.time, d.mocap_pos, d.mocap_quat, ctrl_seq,
            vmap_method="broadcast_all")
        d = d.replace(qpos=qpos, qvel=qvel, act=act, time=time, sensordata=sensordata, ctrl=ctrl_seq[-1])
        return d, peak


def make_physics(backend: str, mj_model: mujoco.MjModel, mjx_model: mjx.Model, force_adr: int,
                 nthread: int = 0) -> Physics:
    if backend == "mjx":
        return MjxPhysics(mj_model, mjx_model, force_adr)
    if backend == "mujoco":
        return MujocoPhysics(mj_model, mjx_model, force_adr, nthread)
    raise ValueError(f"backend must be 'mjx' or 'mujoco', got {backend!r}")

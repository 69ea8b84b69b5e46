"""Random still scenes of the cell, rendered without physics: the images a visual backbone pretrains on.

    sampler = SceneSampler(SceneSamplerConfig(image_size=96))
    batch = jax.jit(sampler.sample)(jax.random.split(key, 256))   # {"third_person", "wrist": uint8 [B, H, W, 3],
                                                                   #  labels: cube_pos, cube_in_container, ...}

A scene is a pure function of its key. The layout comes from the env's own sampler (`irr_jax.envs.layouts`); the
arm's pose from damped-least-squares inverse kinematics toward a TCP target (above the cube, above the container,
or anywhere over the table: the poses a pick-and-place visits), gripper pointing down with a random yaw and tilt,
plus joint noise; the fingers open anywhere between closed and open. The cube sits where the layout puts it, in
the container, in the closed fingers, elsewhere on the table, or out of view under the floor (the RQ1 controls'
"absent"). Appearance: the union of RQ4's shifts (light, camera pose, colours), so the backbone sees more than any
bank or demo session. Labels (what the probes read, never the backbone): the cube's position (m), whether it lies
inside the container (the success check's footprint and height), the gripper width (m), the TCP position, the
cube's mode.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import kinematics as kin
from irr_jax.envs.config import JOINT_RANGE, TABLE_HEIGHT, EnvConfig
from irr_jax.envs.constraints import FINGER_OPEN
from irr_jax.envs.layouts import sample_layout
from irr_jax.envs.randomize import geom_slots, sample_params
from irr_jax.envs.randomize_config import RandomizationConfig
from irr_jax.envs.termination import CUBE_HALF

CUBE_MODES = ("layout", "container", "held", "elsewhere", "absent")
_LIMITS = (jnp.asarray([r[0] for r in JOINT_RANGE], jnp.float32), jnp.asarray([r[1] for r in JOINT_RANGE], jnp.float32))
ABSENT_Z = -2.0  # m: under the floor, out of every view (the RQ1 "absent" control's placement)


@dataclasses.dataclass(frozen=True)
class SceneSamplerConfig:
    image_size: int = 96  # px, square: what pi_0 sees (the encoder resizes to its own resolution)
    cameras: tuple[str, ...] = ("third_person", "wrist")
    cube_mode_probs: tuple[float, ...] = (0.35, 0.25, 0.2, 0.12, 0.08)  # over CUBE_MODES
    target_probs: tuple[float, float, float] = (0.45, 0.3, 0.25)  # TCP target above the cube, the container, anywhere
    reach_low: tuple[float, float, float] = (0.25, -0.3, 0.0)  # m above the table top: the "anywhere" box
    reach_high: tuple[float, float, float] = (0.6, 0.3, 0.25)
    hover_max: float = 0.2  # m: how high above the cube or container a target may be
    tilt_std: float = 0.08  # rad: the gripper's tilt from vertical
    joint_noise: float = 0.03  # rad per joint after the IK
    ik_iterations: int = 16
    ik_damping: float = 0.05
    randomization: RandomizationConfig = RandomizationConfig(  # RQ4's light, camera and colour shifts at once
        light_dir_std=0.25, light_intensity_range=(0.6, 1.4), camera_pos_std=0.03, camera_rot_std=0.03,
        object_color_std=0.1, table_color_std=0.1)
    shadows: bool = True

    def __post_init__(self):
        for name, probs, n in (("cube_mode_probs", self.cube_mode_probs, len(CUBE_MODES)),
                               ("target_probs", self.target_probs, 3)):
            if len(probs) != n or min(probs) < 0 or abs(sum(probs) - 1) > 1e-6:
                raise ValueError(f"{name} must be {n} non-negative numbers summing to 1; got {probs}")
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8 px, got {self.image_size}")
        if not self.cameras or set(self.cameras) - {"third_person", "wrist"}:
            raise ValueError(f"cameras must be a non-empty subset of ('third_person', 'wrist'); got {self.cameras}")


class SceneSampler:
    """Builds the cell's model, kinematics and renderers once; `sample(keys)` draws and renders scenes."""

    def __init__(self, config: SceneSamplerConfig | None = None, env_config: EnvConfig | None = None):
        from irr_jax.envs.assets import load_model, model_ids
        from irr_jax.envs.fk import FrameModel
        from irr_jax.envs.render import make_renderer

        self.config = config or SceneSamplerConfig()
        self.env_config = (env_config or EnvConfig()).validate()
        if self.env_config.task != "cube_to_container":
            raise ValueError(f"the scene sampler draws the cube_to_container cell; got task {self.env_config.task!r}")
        self.mj_model = load_model(self.env_config)
        self.ids = model_ids(self.mj_model, self.env_config.safety.arm_check_sites)
        self.frame_model = FrameModel(self.mj_model)
        s = self.config.image_size
        self.renderers = {cam: make_renderer(self.mj_model, cam, s, s, shadows=self.config.shadows)
                          for cam in self.config.cameras}
        first = self.renderers[self.config.cameras[0]]
        self._slots = geom_slots(first, self.mj_model)
        self._base_params = first.default_params()
        self._qpos0 = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        self._mocap_pos0 = jnp.zeros((self.mj_model.nmocap, 3), jnp.float32)
        self._mocap_quat0 = jnp.tile(jnp.array([1.0, 0, 0, 0], jnp.float32), (self.mj_model.nmocap, 1))
        home = jnp.asarray(self.env_config.home_qpos, jnp.float32)
        self._home = home
        fr = self.frame_model(self._qpos0.at[jnp.asarray(self.ids.arm_qpos)].set(home), self._mocap_pos0,
                              self._mocap_quat0)
        self._home_mat = kin.tcp_pose(fr, self.ids)[1]

    def _frames(self, q_arm, width, cube_pos, cube_yaw, container):
        ids = self.ids
        qpos = self._qpos0.at[jnp.asarray(ids.arm_qpos)].set(q_arm)
        qpos = qpos.at[jnp.asarray(ids.finger_qpos)].set(width / 2)
        qpos = qpos.at[ids.cube_qpos:ids.cube_qpos + 7].set(jnp.concatenate([cube_pos, kin.yaw_quat(cube_yaw)]))
        mocap_pos = self._mocap_pos0.at[ids.containers[0]].set(jnp.array([container[0], container[1],
                                                                           TABLE_HEIGHT]))
        mocap_quat = self._mocap_quat0.at[ids.containers[0]].set(kin.yaw_quat(container[2]))
        return qpos, mocap_pos, mocap_quat

    def _ik(self, target_pos, target_mat):
        """Joint angles [6] whose TCP reaches (target_pos, target_mat), from home, by damped least squares."""
        c, ids = self.config, self.ids
        lo, hi = _LIMITS

        def step(q, _):
            fr = self.frame_model(self._qpos0.at[jnp.asarray(ids.arm_qpos)].set(q), self._mocap_pos0,
                                  self._mocap_quat0)
            pos, mat = kin.tcp_pose(fr, ids)
            err = jnp.concatenate([target_pos - pos, kin.so3_log(target_mat @ mat.T)])
            jac = kin.tcp_jacobian(self.frame_model, fr, ids)
            dq = jac.T @ jnp.linalg.solve(jac @ jac.T + c.ik_damping ** 2 * jnp.eye(6), err)
            return jnp.clip(q + dq, lo, hi), None

        q, _ = jax.lax.scan(step, self._home, None, length=c.ik_iterations)
        return q

    def _one(self, key):
        c = self.config
        ks = jax.random.split(key, 12)
        layout = sample_layout(ks[0], self.env_config)
        cube_xy, cube_yaw, container = layout[0:2], layout[2], layout[3:6]
        mode = jax.random.choice(ks[1], len(CUBE_MODES), p=jnp.asarray(c.cube_mode_probs))
        # the TCP's target: above the cube, above the container, or anywhere over the table
        which = jax.random.choice(ks[2], 3, p=jnp.asarray(c.target_probs))
        hover = jax.random.uniform(ks[3], (), minval=0.0, maxval=c.hover_max)
        jitter = jax.random.normal(ks[4], (2,)) * 0.02
        anywhere = jax.random.uniform(ks[5], (3,), minval=jnp.asarray(c.reach_low), maxval=jnp.asarray(c.reach_high))
        above_cube = jnp.concatenate([cube_xy + jitter, jnp.array([CUBE_HALF]) + hover])
        above_container = jnp.concatenate([container[:2] + jitter, jnp.array([0.03]) + hover])
        rel = jnp.stack([above_cube, above_container, anywhere])[which]
        target_pos = rel + jnp.array([0.0, 0.0, TABLE_HEIGHT])
        yaw = jax.random.uniform(ks[6], (), minval=-np.pi / 2, maxval=np.pi / 2)
        tilt = jax.random.normal(ks[7], (3,)) * c.tilt_std * jnp.array([1.0, 1.0, 0.0])
        target_mat = kin.so3_exp(tilt) @ kin.quat_to_mat(kin.yaw_quat(yaw)) @ self._home_mat
        q = self._ik(target_pos, target_mat)
        q = q + jax.random.normal(ks[8], (6,)) * c.joint_noise
        q = jnp.clip(q, *_LIMITS)
        width = jax.random.uniform(ks[9], (), minval=0.0, maxval=2 * FINGER_OPEN)
        # the cube: where the layout puts it, in the container, in the fingers, elsewhere on the table, or absent
        fr = self.frame_model(self._qpos0.at[jnp.asarray(self.ids.arm_qpos)].set(q), self._mocap_pos0,
                              self._mocap_quat0)
        tcp_pos, tcp_mat = kin.tcp_pose(fr, self.ids)
        rest_z = TABLE_HEIGHT + CUBE_HALF
        in_box = container[:2] + jax.random.uniform(ks[10], (2,), minval=-0.02, maxval=0.02)
        other = sample_layout(ks[11], self.env_config)[0:2]
        places = jnp.stack([jnp.concatenate([cube_xy, jnp.array([rest_z])]),
                            jnp.concatenate([in_box, jnp.array([rest_z])]),
                            tcp_pos,
                            jnp.concatenate([other, jnp.array([rest_z])]),
                            jnp.array([0.4, 0.0, ABSENT_Z])])
        cube_pos = places[mode]
        held = mode == CUBE_MODES.index("held")
        width = jnp.where(held, 2 * CUBE_HALF, width)
        cube_yaw = jnp.where(held, kin.quat_yaw(kin.mat_to_quat(tcp_mat)), cube_yaw)
        qpos, mocap_pos, mocap_quat = self._frames(q, width, cube_pos, cube_yaw, container)
        scene = sample_params(jax.random.fold_in(key, 99), self._base_params, c.randomization, self._slots)
        local = kin.quat_to_mat(kin.yaw_quat(container[2])).T @ (cube_pos - jnp.array([container[0], container[1],
                                                                                          TABLE_HEIGHT]))
        s = self.env_config.success
        in_container = (jnp.all(jnp.abs(local[:2]) <= s.inner_half_extent - s.margin)
                        & (cube_pos[2] <= TABLE_HEIGHT + s.max_cube_height) & (cube_pos[2] > 0))
        return (qpos, mocap_pos, mocap_quat, scene), {
            "cube_pos": cube_pos, "cube_in_container": in_container, "gripper_width": width, "tcp_pos": tcp_pos,
            "cube_mode": mode, "cube_visible": cube_pos[2] > 0}

    @functools.cached_property
    def jitted_sample(self):
        """`sample` compiled once per sampler (every batch of one size reuses it)."""
        return jax.jit(self.sample)

    def sample(self, keys: jax.Array) -> dict[str, jax.Array]:
        """keys [B, 2] -> {camera: uint8 [B, H, W, 3] for each of `cameras`, and the labels [B, ...]}."""
        (qpos, mocap_pos, mocap_quat, scene), labels = jax.vmap(self._one)(keys)
        state = _Pose(qpos, mocap_pos, mocap_quat)
        out = dict(labels)
        for cam, renderer in self.renderers.items():
            # the wrist camera is bolted to the gripper: the sitting's camera jitter moves the third-person camera
            # only, as in the env (`Racer3PickPlace._wrist_rgb`); light and colours apply to both
            params = scene.rigid_camera() if cam == "wrist" else scene
            out[cam] = jax.vmap(lambda d, p, r=renderer: r(d, p)["rgb"])(state, params)
        return out


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class _Pose:
    """What the renderer reads of a state (qpos, mocap poses): a batch of them under vmap."""

    qpos: jax.Array
    mocap_pos: jax.Array
    mocap_quat: jax.Array

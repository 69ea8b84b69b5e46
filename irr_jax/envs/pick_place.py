"""`Racer3PickPlace`: the cube-to-container cell as a functional, brax-compatible environment.

    env = Racer3PickPlace(EnvConfig(backend="mujoco"))
    state = env.reset(jax.random.PRNGKey(0))        # brax State; state.pipeline_state is a CellState
    state = env.step(state, action)                  # action float32 [7], see irr_jax.envs.constraints

Observation `state.obs` float32 [24]: proprioception p_t [20] = joint angles (6, rad), joint velocities
(6, rad/s), TCP position (3, m), TCP orientation quaternion (4, wxyz), gripper width (1, m); then the task id
one-hot [4] (see `TASK_IDS`). Privileged state (cube and container poses, for oracle rewards and metrics
only) is `env.privileged(state)` / `state.info["privileged"]`, never part of `obs`.

An attempt ends, from what the robot itself knows, at the first of: a release (gripper command going from
closed to open while the fingers held something at least `release_min_width` wide) followed by
`retreat_steps` of automatic retreat; the deadline; a safety abort. The arm is then held still for
`window_steps` control steps (the frames of eq. 5, flagged by `state.info["window_frame"]`), and success is
judged on them (`inside_container`; for cube_to_fixture `inside_fixture`: the nest's seat, centre and yaw).
`state.done` becomes 1 at the end of the window; NaN states end at once as INVALID.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct
from mujoco import mjx

from irr_jax.envs import kinematics as kin
from irr_jax.envs.assets import load_model, model_ids
from irr_jax.envs.config import JOINT_RANGE, NUM_TASK_IDS, TABLE_HEIGHT, EnvConfig
from irr_jax.envs.constraints import ACTION_SIZE, FINGER_OPEN, execution_constraints, finger_target
from irr_jax.envs.fk import FrameModel, Frames
from irr_jax.envs.layouts import LAYOUT_SIZE, layout_task_id, sample_layout
from irr_jax.envs.mjx_import import require_warp
from irr_jax.envs.physics import make_physics
from irr_jax.envs.randomize import geom_slots, sample_params
from irr_jax.envs.render import SceneParams, make_renderer
from irr_jax.envs.termination import CUBE_HALF, Phase, TerminationCause, inside_container, inside_fixture, is_released

PROPRIO_SIZE = 20
PRIVILEGED_SIZE = 17


@struct.dataclass
class CellState:
    """Physics data plus the per-episode variables of the attempt (all arrays; one env, unbatched)."""

    data: mjx.Data
    q_target: jax.Array  # [6] rad, last joint targets
    target_pos: jax.Array  # [3] m, Cartesian TCP target of the controller
    target_mat: jax.Array  # [3, 3] TCP target orientation
    gripper_cmd: jax.Array  # [] last executed gripper command
    finger_target: jax.Array  # [] m, per-finger opening target at the end of the last step
    phase: jax.Array  # [] int32 Phase
    phase_steps: jax.Array  # [] int32 control steps spent in the current phase
    step: jax.Array  # [] int32 control steps since reset
    pending: jax.Array  # [] int32 cause fixed when the attempt ended (RUNNING = judge at window end)
    cause: jax.Array  # [] int32 TerminationCause, RUNNING until done
    attempt_steps: jax.Array  # [] int32 control steps of the attempt (completion time / ctrl_dt)
    window_ok: jax.Array  # [] int32 window frames with the cube inside the target container
    window_wrong: jax.Array  # [] int32 window frames with the cube inside the other container
    layout: jax.Array  # [LAYOUT_SIZE]
    task_id: jax.Array  # [] int32
    a_exec: jax.Array  # [7] action executed after S in the last step
    clipped: jax.Array  # [] bool: S changed the last action
    manipulability: jax.Array  # [] after the last step
    scene: SceneParams | None = None  # appearance of this episode (rendering on), fixed at reset


class Racer3PickPlace(Env):
    """The Racer 3 cell; `config.backend` picks MJX or MuJoCo C physics under the same env code."""

    def __init__(self, config: EnvConfig | None = None, **overrides):
        config = dataclasses.replace(config or EnvConfig(), **overrides).validate()
        self.config = config
        self.mj_model = load_model(config)
        self.ids = model_ids(self.mj_model, config.safety.arm_check_sites)
        if config.backend == "mjx" and config.mjx_impl == "warp":
            require_warp()
        self.mjx_model = mjx.put_model(self.mj_model, impl=config.mjx_impl if config.backend == "mjx" else "jax")
        self.frame_model = FrameModel(self.mj_model)
        self.physics = make_physics(config.backend, self.mj_model, self.mjx_model, self.ids.force_sensor_adr,
                                    config.mujoco_threads)
        self._data0 = mjx.make_data(self.mjx_model)
        self._two = len(self.ids.containers) == 2
        self.renderer = None
        if config.render or config.camera:
            self.renderer = make_renderer(self.mj_model, config.render_camera, config.render_size,
                                          config.render_size, shadows=config.render_shadows)
            self._slots = geom_slots(self.renderer, self.mj_model)
        self.wrist_renderer = None
        if config.wrist_image:  # the same geoms in the same order: the scene's colours apply unchanged
            self.wrist_renderer = make_renderer(self.mj_model, "wrist", config.render_size, config.render_size,
                                                shadows=config.render_shadows)

    # --- brax Env contract -------------------------------------------------------------------------
    @property
    def observation_size(self) -> int | dict[str, tuple[int, ...]]:
        n = PROPRIO_SIZE + NUM_TASK_IDS
        if not self.config.render:
            return n
        s = self.config.render_size
        sizes = {"state": (n,), "image": (s, s, 3)}
        return {**sizes, "wrist_image": (s, s, 3)} if self.config.wrist_image else sizes

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    @property
    def backend(self) -> str:
        return self.config.backend

    def reset(self, rng: jax.Array) -> State:
        """Sample a training layout (placement protocol) and start an episode on it."""
        k_layout, k_noise = jax.random.split(rng)
        return self.reset_to_layout(sample_layout(k_layout, self.config), k_noise)

    def reset_to_layout(self, layout: jax.Array, rng: jax.Array | None = None) -> State:
        """Start an episode on a given layout [LAYOUT_SIZE] (e.g. one of the 50 evaluation layouts)."""
        if layout.shape != (LAYOUT_SIZE,):
            raise ValueError(f"layout must have shape ({LAYOUT_SIZE},), got {layout.shape}")
        c, ids = self.config, self.ids
        layout = layout.astype(jnp.float32)
        q_arm = jnp.asarray(c.home_qpos, jnp.float32)
        if c.home_noise > 0 and rng is not None:
            q_arm = q_arm + jax.random.uniform(rng, (6,), minval=-c.home_noise, maxval=c.home_noise)
        qpos = self._data0.qpos.at[jnp.asarray(ids.arm_qpos)].set(q_arm)
        qpos = qpos.at[jnp.asarray(ids.finger_qpos)].set(FINGER_OPEN)
        cube = jnp.concatenate([layout[0:2], jnp.array([TABLE_HEIGHT + CUBE_HALF]), kin.yaw_quat(layout[2])])
        qpos = qpos.at[ids.cube_qpos:ids.cube_qpos + 7].set(cube)
        if c.distractor:  # container 1's slot of the layout
            twin = jnp.concatenate([layout[6:8], jnp.array([TABLE_HEIGHT + CUBE_HALF]), kin.yaw_quat(layout[8])])
            qpos = qpos.at[ids.distractor_qpos:ids.distractor_qpos + 7].set(twin)
        mocap_pos, mocap_quat = self._data0.mocap_pos, self._data0.mocap_quat
        for slot, mocap in enumerate(ids.containers):
            xy_yaw = layout[3 + 3 * slot: 6 + 3 * slot]
            mocap_pos = mocap_pos.at[mocap].set(jnp.array([xy_yaw[0], xy_yaw[1], TABLE_HEIGHT]))
            mocap_quat = mocap_quat.at[mocap].set(kin.yaw_quat(xy_yaw[2]))
        ctrl = jnp.concatenate([q_arm, jnp.full((2,), FINGER_OPEN)])
        d = self._data0.replace(qpos=qpos, mocap_pos=mocap_pos, mocap_quat=mocap_quat, ctrl=ctrl)
        fr = self.frames(d)
        jac = kin.tcp_jacobian(self.frame_model, fr, ids)
        i32 = lambda v: jnp.asarray(v, jnp.int32)
        cs = CellState(
            data=d, q_target=q_arm, target_pos=kin.tcp_pose(fr, ids)[0], target_mat=kin.tcp_pose(fr, ids)[1],
            gripper_cmd=jnp.float32(-1.0), finger_target=jnp.float32(FINGER_OPEN), phase=i32(Phase.ACTING),
            phase_steps=i32(0),
            step=i32(0), pending=i32(TerminationCause.RUNNING), cause=i32(TerminationCause.RUNNING),
            attempt_steps=i32(0), window_ok=i32(0), window_wrong=i32(0), layout=layout,
            task_id=layout_task_id(layout, c), a_exec=jnp.zeros(ACTION_SIZE), clipped=jnp.bool_(False),
            manipulability=kin.manipulability(jac))
        if self.renderer is not None:
            key = jax.random.PRNGKey(0) if rng is None else jax.random.fold_in(rng, 7)
            cs = cs.replace(scene=sample_params(key, self.renderer.default_params(), c.randomization, self._slots))
        zero = jnp.float32(0.0)
        metrics = {"success": zero, "cause": zero, "clipped": zero, "manipulability": cs.manipulability,
                   "completion_time": zero}
        info = {"privileged": self._privileged(cs), "window_frame": zero, "truncation": zero}
        return State(pipeline_state=cs, obs=self._obs(cs, fr), reward=zero, done=zero, metrics=metrics, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        if action.shape != (ACTION_SIZE,):
            raise ValueError(f"action must have shape ({ACTION_SIZE},) per env, got {action.shape}")
        c, ids = self.config, self.ids
        cs: CellState = state.pipeline_state
        d0 = cs.data
        finite_action = jnp.all(jnp.isfinite(action))
        action = jnp.where(finite_action, action, 0.0).astype(jnp.float32)

        acting, retreat = cs.phase == Phase.ACTING, cs.phase == Phase.RETREAT
        holding = cs.phase >= Phase.WINDOW
        retreat_action = jnp.array([0.0, 0.0, c.retreat_speed, 0.0, 0.0, 0.0, -1.0])
        hold_action = jnp.zeros(ACTION_SIZE).at[6].set(cs.gripper_cmd)
        cmd = jnp.where(acting, action, jnp.where(retreat, retreat_action, hold_action))

        fr0 = self.frames(d0)
        tcp_pos, tcp_mat = kin.tcp_pose(fr0, ids)
        q = d0.qpos[jnp.asarray(ids.arm_qpos)]
        jac = kin.tcp_jacobian(self.frame_model, fr0, ids)
        a_exec, q_new, t_pos, t_mat, report = execution_constraints(
            cmd, cs.target_pos, cs.target_mat, tcp_pos, tcp_mat, q, jac, c)
        q_target = jnp.where(holding, cs.q_target, q_new)
        t_pos = jnp.where(holding, cs.target_pos, t_pos)
        t_mat = jnp.where(holding, cs.target_mat, t_mat)
        a_exec = jnp.where(holding, hold_action, a_exec)

        n = c.n_substeps
        # Joint targets ramp over the first `ramp_fraction` of the step, then hold so the servos settle.
        frac = jnp.minimum(1.0, jnp.arange(1, n + 1, dtype=jnp.float32) / (c.ramp_fraction * n))[:, None]
        arm_seq = cs.q_target[None] + frac * (q_target - cs.q_target)[None]
        # Hand-E finger speed limit: the finger target moves at most finger_speed * sim_dt per substep.
        f_goal = finger_target(a_exec[6])
        f_step = c.finger_speed * c.sim_dt * jnp.arange(1, n + 1, dtype=jnp.float32)
        f_seq = cs.finger_target + jnp.clip(f_goal - cs.finger_target, -f_step, f_step)
        fingers = jnp.broadcast_to(f_seq[:, None], (n, 2))
        d1, peak_force = self.physics.advance(d0, jnp.concatenate([arm_seq, fingers], axis=1))

        unstable = ~(jnp.all(jnp.isfinite(d1.qpos)) & jnp.all(jnp.isfinite(d1.qvel))) | (
            jnp.max(jnp.abs(d1.qvel)) > 1e3)
        invalid = unstable | ~finite_action
        d = jax.tree.map(lambda new, old: jnp.where(unstable, old, new), d1, d0)

        # Measurements after the step.
        fr = self.frames(d)
        tcp_pos, _ = kin.tcp_pose(fr, ids)
        q = d.qpos[jnp.asarray(ids.arm_qpos)]
        jac = kin.tcp_jacobian(self.frame_model, fr, ids)
        manip = kin.manipulability(jac)
        width = kin.gripper_width(d.qpos, ids)
        cube_pos = d.qpos[ids.cube_qpos:ids.cube_qpos + 3]
        cube_vel = d.qvel[ids.cube_dof:ids.cube_dof + 3]

        s = c.safety
        jr = jnp.asarray(JOINT_RANGE)
        lowest = jnp.min(kin.geom_lowest_z(fr, self.mj_model.geom_type, self.mj_model.geom_size, ids.arm_geoms))
        checks = jnp.stack([
            manip < s.min_manipulability,
            jnp.any((q <= jr[:, 0] + s.joint_limit_tolerance) | (q >= jr[:, 1] - s.joint_limit_tolerance)),
            peak_force > s.max_flange_force,
            lowest < TABLE_HEIGHT + s.min_link_height,
        ])
        abort_causes = jnp.array([TerminationCause.ABORT_SINGULARITY, TerminationCause.ABORT_JOINT_LIMIT,
                                  TerminationCause.ABORT_FORCE, TerminationCause.ABORT_TABLE_COLLISION])
        abort = jnp.any(checks) & (acting | retreat)
        abort_cause = abort_causes[jnp.argmax(checks)]

        closed = lambda g: g > c.gripper_closed_threshold
        width_before = kin.gripper_width(d0.qpos, ids)
        release = acting & closed(cs.gripper_cmd) & ~closed(a_exec[6]) & (width_before >= c.release_min_width)
        deadline = acting & (cs.step + 1 >= c.max_attempt_steps)

        released = is_released(width, tcp_pos, cube_pos)
        target = cs.layout[9].astype(jnp.int32)
        containers = [cs.layout[3:6], cs.layout[6:9]]
        if c.task == "cube_to_fixture":  # slot 0 is the fixture (the target), slot 1 the container
            cube_quat = d.qpos[ids.cube_qpos + 3:ids.cube_qpos + 7]
            in_target = inside_fixture(cube_pos, cube_quat, cube_vel, containers[0], released, c)
        else:
            in_target = inside_container(cube_pos, cube_vel, jnp.where(target == 0, containers[0], containers[1]),
                                         released, c)
        in_other = self._two & inside_container(
            cube_pos, cube_vel, jnp.where(target == 0, containers[1], containers[0]), released, c)

        in_window = cs.phase == Phase.WINDOW
        window_ok = cs.window_ok + (in_window & in_target).astype(jnp.int32)
        window_wrong = cs.window_wrong + (in_window & in_other).astype(jnp.int32)
        window_end = in_window & (cs.phase_steps + 1 >= c.window_steps)
        retreat_end = retreat & (cs.phase_steps + 1 >= c.retreat_steps)
        judged = jnp.where(window_ok >= c.window_steps, TerminationCause.SUCCESS,
                           jnp.where(window_wrong >= c.window_steps, TerminationCause.WRONG_CONTAINER,
                                     TerminationCause.FAILURE))
        after_release = Phase.RETREAT if c.retreat_steps > 0 else Phase.WINDOW

        P, TC = Phase, TerminationCause
        # Transitions by priority: invalid > safety abort > release > deadline > phase ends.
        conds = [invalid & (cs.phase != P.DONE), abort, acting & release, deadline, retreat_end, window_end]
        phases = [P.DONE, P.WINDOW, after_release, P.WINDOW, P.WINDOW, P.DONE]
        pendings = [TC.INVALID, abort_cause, TC.RUNNING, TC.TIMEOUT, cs.pending, cs.pending]
        ends_attempt = [True, True, True, True, False, False]
        phase, pending, attempt_steps = cs.phase, cs.pending, cs.attempt_steps
        changed = jnp.bool_(False)
        for cond, ph, pe, ends in zip(conds, phases, pendings, ends_attempt, strict=True):
            take = cond & ~changed
            phase = jnp.where(take, ph, phase)
            pending = jnp.where(take, pe, pending)
            if ends:
                attempt_steps = jnp.where(take, cs.step + 1, attempt_steps)
            changed = changed | take
        done_now = (phase == P.DONE) & (cs.phase != P.DONE)
        final = jnp.where(pending == TC.RUNNING, judged, pending)
        cause = jnp.where(done_now, final, cs.cause).astype(jnp.int32)
        phase_steps = jnp.where(phase != cs.phase, 0, cs.phase_steps + 1)

        new = CellState(
            data=d, q_target=q_target, target_pos=t_pos, target_mat=t_mat, gripper_cmd=a_exec[6],
            finger_target=f_seq[-1], phase=phase.astype(jnp.int32),
            phase_steps=phase_steps.astype(jnp.int32), step=cs.step + 1, pending=pending.astype(jnp.int32),
            cause=cause, attempt_steps=attempt_steps.astype(jnp.int32), window_ok=window_ok,
            window_wrong=window_wrong, layout=cs.layout, task_id=cs.task_id, a_exec=a_exec,
            clipped=report.any & ~holding, manipulability=manip, scene=cs.scene)
        success = (cause == TC.SUCCESS).astype(jnp.float32)
        done = (phase == P.DONE).astype(jnp.float32)
        metrics = {**state.metrics, "success": success, "cause": cause.astype(jnp.float32),
                   "clipped": new.clipped.astype(jnp.float32), "manipulability": manip,
                   "completion_time": attempt_steps.astype(jnp.float32) * c.ctrl_dt}
        info = {**state.info, "privileged": self._privileged(new), "window_frame": in_window.astype(jnp.float32)}
        return state.replace(pipeline_state=new, obs=self._obs(new, fr), reward=success * done_now, done=done,
                             metrics=metrics, info=info)

    # --- observations --------------------------------------------------------------------------------
    def frames(self, d: mjx.Data) -> Frames:
        """World poses of bodies, sites and geoms for the current qpos and mocap poses."""
        return self.frame_model(d.qpos, d.mocap_pos, d.mocap_quat)

    def proprio(self, cs: CellState, frames: Frames | None = None) -> jax.Array:
        """p_t [20]: q (rad), qdot (rad/s), TCP position (m), TCP quaternion (wxyz), gripper width (m).

        frames: the frames of cs.data when the caller already has them (computed otherwise)."""
        d, ids = cs.data, self.ids
        pos, mat = kin.tcp_pose(self.frames(d) if frames is None else frames, ids)
        return jnp.concatenate([
            d.qpos[jnp.asarray(ids.arm_qpos)], d.qvel[jnp.asarray(ids.arm_dof)], pos, kin.mat_to_quat(mat),
            kin.gripper_width(d.qpos, ids)[None]]).astype(jnp.float32)

    def _obs(self, cs: CellState, frames: Frames | None = None) -> jax.Array | dict[str, jax.Array]:
        vec = jnp.concatenate([self.proprio(cs, frames), jax.nn.one_hot(cs.task_id, NUM_TASK_IDS)])
        if not self.config.render:
            return vec
        obs = {"state": vec, "image": self.renderer(cs.data, cs.scene)["rgb"]}
        if self.wrist_renderer is not None:
            obs["wrist_image"] = self._wrist_rgb(cs)
        return obs

    def _wrist_rgb(self, cs: CellState) -> jax.Array:
        """The wrist camera's rgb [H, W, 3]: bolted to the gripper, so the scene's camera-pose jitter does not move
        it (light and colours apply)."""
        return self.wrist_renderer(cs.data, cs.scene.rigid_camera())["rgb"]

    def render(self, state: State) -> dict[str, jax.Array]:
        """Camera frame of `state` (e.g. the post-attempt window): rgb uint8 [H, W, 3], depth, segmentation."""
        if self.renderer is None:
            raise ValueError("rendering is off: build the env with render=True or camera=True")
        cs = state.pipeline_state
        return self.renderer(cs.data, cs.scene)

    def render_wrist(self, state: State) -> jax.Array:
        """The wrist camera's rgb [H, W, 3] of `state` (`EnvConfig.wrist_image`), as the observation holds it."""
        if self.wrist_renderer is None:
            raise ValueError("the wrist camera is off: build the env with wrist_image=True")
        return self._wrist_rgb(state.pipeline_state)

    def _privileged(self, cs: CellState) -> jax.Array:
        """[17]: cube position (3, m), quaternion (4), linear velocity (3, m/s), target container (x, y, yaw),
        other container (x, y, yaw; zeros if absent; with `EnvConfig.distractor` the distractor cube's current
        x, y, yaw instead), has_other (1: a second container)."""
        d, ids, lay = cs.data, self.ids, cs.layout
        target = lay[9] > 0.5
        tgt = jnp.where(target, lay[6:9], lay[3:6])
        other = jnp.where(target, lay[3:6], lay[6:9]) * self._two
        if self.config.distractor:
            q = d.qpos[ids.distractor_qpos:ids.distractor_qpos + 7]
            other = jnp.concatenate([q[0:2], kin.quat_yaw(q[3:7])[None]])
        return jnp.concatenate([
            d.qpos[ids.cube_qpos:ids.cube_qpos + 7], d.qvel[ids.cube_dof:ids.cube_dof + 3], tgt, other,
            jnp.array([float(self._two)])]).astype(jnp.float32)

    def privileged(self, state: State) -> jax.Array:
        """Privileged state [17] (see `_privileged`): oracle rewards and metrics only."""
        return self._privileged(state.pipeline_state)

    def policy_obs(self, state: State) -> dict[str, jax.Array]:
        """What a controller sees: proprio [20], task one-hot [4], privileged [17] (sim stand-in for
        perception), time [1] = control steps since reset * ctrl_dt / episode_time (the attempt clock as a
        fraction of the deadline; a real controller knows it too), and image [H, W, 3] uint8 when the env renders
        (the state's camera frame, rendered once per step; also wrist_image with `EnvConfig.wrist_image`): every
        consumer (base policy, residual, reward) sees the same observation in training and in evaluation."""
        cs = state.pipeline_state
        clock = cs.step.astype(jnp.float32) * (self.config.ctrl_dt / self.config.episode_time)
        obs = {"proprio": self.proprio(cs), "task": jax.nn.one_hot(cs.task_id, NUM_TASK_IDS),
               "privileged": self._privileged(cs), "time": clock[None]}
        if isinstance(state.obs, dict):
            obs.update({k: state.obs[k] for k in ("image", "wrist_image") if k in state.obs})
        return obs

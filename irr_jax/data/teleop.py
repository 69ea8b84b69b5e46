"""A teleoperation stand-in: the scripted expert driven the way a person with a VR controller drives the arm.

    style = sample_style(key)                        # one operator's manner for one demonstration
    state = TeleopState.initial()
    state, action = teleop_step(state, obs, style, key)   # one 7-D command per 0.2 s control step

Where the scripted expert moves at 25 mm per step straight to the exact cube pose (about 7 s per attempt), a person
is slower and less direct. Per demonstration (`TeleopStyle`): a speed (`speed_m_per_step`, 4-10 mm per step), an
approach error that they correct as they close in (`approach_offset_m`, shrinking to zero within 8 cm of the cube),
a grasp offset that stays inside the Hand-E's tolerance (`grasp_offset_m`), a placement offset inside the container
(`place_offset_m`; none in the fixture, whose nest has 2 mm to spare), pauses (`pause_rate` per step, 1-6 steps
each) and, on some demonstrations, a first grasp closed 40 mm short of the cube, on nothing, after which the
expert's law opens, rises and grasps again (`misgrasp`). With the defaults, attempts last about 15-40 s at 5 Hz, as
VR teleoperation does. The operator sees the scene (privileged poses: they stand in for human perception); the
learned policy never does.
All functions are pure and vmappable; the same key gives the same demonstration.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from irr_jax.envs.termination import CUBE_HALF
from irr_jax.policies.scripted import (
    ScriptConfig,
    _grasp_yaw,
    _law,
    _unpack,
    fixture_yaw_error,
    holding_cube,
    is_fixture_task,
)


@dataclasses.dataclass(frozen=True)
class TeleopConfig:
    """Ranges the per-demonstration styles are drawn from (uniform unless noted)."""

    speed_m_per_step: tuple[float, float] = (0.004, 0.010)  # TCP speed, m per 0.2 s step
    rot_speed_rad_per_step: tuple[float, float] = (0.04, 0.08)
    approach_offset_m: float = 0.03  # std of the initial aiming error (x, y), corrected on the way in
    correction_radius_m: float = 0.08  # the aiming error shrinks linearly to 0 within this distance of the cube
    grasp_offset_m: float = 0.003  # max |offset| of the grasp point (x, y), inside the 10 mm per-side clearance
    place_offset_m: float = 0.015  # max |offset| of the release point inside the container (x, y)
    pause_rate: tuple[float, float] = (0.0, 0.06)  # chance per step to start a pause
    pause_steps: tuple[int, int] = (1, 6)  # length of a pause, control steps
    misgrasp_probability: float = 0.15  # demos whose first grasp closes 40 mm short of the cube, toward the robot
    speed_jitter: float = 0.25  # per-step relative jitter of the speed

    def validate(self) -> TeleopConfig:
        lo, hi = self.speed_m_per_step
        if not 0 < lo <= hi:
            raise ValueError(f"speed_m_per_step must be 0 < low <= high (m per step), got {self.speed_m_per_step}")
        if not 0 <= self.misgrasp_probability <= 1:
            raise ValueError(f"misgrasp_probability must be in [0, 1], got {self.misgrasp_probability}")
        if self.pause_steps[0] < 1 or self.pause_steps[1] < self.pause_steps[0]:
            raise ValueError(f"pause_steps must be 1 <= low <= high, got {self.pause_steps}")
        return self


@struct.dataclass
class TeleopStyle:
    """One operator's manner for one demonstration (arrays; vmap over demonstrations)."""

    speed: jax.Array  # [] m per step
    rot_speed: jax.Array  # [] rad per step
    approach_offset: jax.Array  # [2] m
    grasp_offset: jax.Array  # [2] m
    place_offset: jax.Array  # [2] m
    pause_rate: jax.Array  # [] per step
    misgrasp: jax.Array  # [] bool


@struct.dataclass
class TeleopState:
    pause_left: jax.Array  # [] int32 steps of the current pause still to hold
    missed_once: jax.Array  # [] bool: the deliberate first miss has happened

    @staticmethod
    def initial() -> TeleopState:
        return TeleopState(jnp.int32(0), jnp.bool_(False))


def sample_style(rng: jax.Array, config: TeleopConfig = TeleopConfig()) -> TeleopStyle:
    c = config
    k = jax.random.split(rng, 7)
    u = lambda key, lo_hi, shape=(): jax.random.uniform(key, shape, minval=lo_hi[0], maxval=lo_hi[1])
    return TeleopStyle(
        speed=u(k[0], c.speed_m_per_step), rot_speed=u(k[1], c.rot_speed_rad_per_step),
        approach_offset=c.approach_offset_m * jax.random.normal(k[2], (2,)),
        grasp_offset=u(k[3], (-c.grasp_offset_m, c.grasp_offset_m), (2,)),
        place_offset=u(k[4], (-c.place_offset_m, c.place_offset_m), (2,)),
        pause_rate=u(k[5], c.pause_rate), misgrasp=jax.random.bernoulli(k[6], c.misgrasp_probability))


def teleop_step(state: TeleopState, obs: dict, style: TeleopStyle, rng: jax.Array,
                config: TeleopConfig = TeleopConfig()) -> tuple[TeleopState, jax.Array]:
    """One command [7] (TCP translation m, rotation vector rad, gripper) and the operator's next state."""
    c = config
    tcp, mat, width, cube, cube_quat, box = _unpack(obs)
    k_pause, k_len, k_jit = jax.random.split(rng, 3)
    dist = jnp.linalg.norm(cube[:2] - tcp[:2])
    fade = jnp.clip((dist - 0.01) / c.correction_radius_m, 0.0, 1.0)  # aiming error corrected on the way in
    miss = style.misgrasp & ~state.missed_once
    short = jnp.where(miss, jnp.array([-0.04, 0.0]), 0.0)  # the deliberate miss: 40 mm short, toward the robot
    aim = cube.at[:2].add(style.grasp_offset + fade * style.approach_offset + short)
    aim = jnp.where(holding_cube(width), cube, aim)  # once grasped, the aim is spent (the fixture places the cube)
    fixture = is_fixture_task(obs)  # the nest leaves no room for a placement offset: aim at its centre
    goal_box = box.at[:2].add(jnp.where(fixture, 0.0, style.place_offset))
    jitter = 1.0 + c.speed_jitter * jax.random.uniform(k_jit, (), minval=-1.0, maxval=1.0)
    script = ScriptConfig(max_step=1.0, max_rot_step=1.0)  # speeds applied below (traced per style)
    action, _ = _law(tcp, mat, width, aim, _grasp_yaw(cube_quat), goal_box, script, fixture,
                     fixture_yaw_error(cube_quat, box))
    dp, dr = action[:3], action[3:6]
    dp = dp * jnp.minimum(1.0, style.speed * jitter / (jnp.linalg.norm(dp) + 1e-9))
    dr = dr * jnp.minimum(1.0, style.rot_speed / (jnp.linalg.norm(dr) + 1e-9))
    action = jnp.concatenate([dp, dr, action[6:]])
    # the deliberate miss: the fingers closed on nothing beside the cube (narrower than the cube with room to spare,
    # the law's own "missed" test); the law then opens and rises, and the next approach aims at the cube
    missed_once = state.missed_once | (miss & (width < 2 * CUBE_HALF - 0.012))
    # pauses: hold still (keep the gripper command) for a few steps now and then
    start = (state.pause_left == 0) & jax.random.bernoulli(k_pause, style.pause_rate)
    length = jax.random.randint(k_len, (), c.pause_steps[0], c.pause_steps[1] + 1)
    pause_left = jnp.where(start, length, jnp.maximum(state.pause_left - 1, 0))
    holding = pause_left > 0
    action = jnp.where(holding, action.at[:6].set(0.0), action)
    return TeleopState(pause_left.astype(jnp.int32), missed_once), action

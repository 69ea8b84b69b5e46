"""Scripted base policies in the env's 7-D action space (the slot the imitation-trained VLA pi_0 fills).

Both are pure, vmappable `(obs, rng) -> chunk [horizon, 7]` functions over the dict of
`Racer3PickPlace.policy_obs` and stateless: the phase (approach, descend, grasp, lift, transport, descend,
release) is read from the observation, and a chunk is predicted by rolling that law forward on the
commanded TCP motion, as an OFT head predicts several future actions.

- `scripted_expert`: exact perception of the cube and containers (privileged state).
- `imperfect_policy`: the VLA stand-in. Its perception error is a smooth function of the scene (a VLA
  misjudges a given scene the same way each time) plus per-query noise; it hesitates (timing jitter), moves
  slower, and on a few scenes its orientation estimate drifts (wrist driven toward the J5 = 0 singularity).
  Tuned by default to the paper's profile (about 56 % success, failures mostly from not centring on the
  cube and the time limit, a few safety aborts): `irr-jax eval-base --policy imperfect` measures it
  (28/50 on the evaluation layouts).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from irr_jax.envs import kinematics as kin
from irr_jax.envs.config import TABLE_HEIGHT, TASK_IDS
from irr_jax.envs.termination import CUBE_HALF, cube_yaw_tilt, fold_quarter_turn

# Home orientation of the TCP: tool z axis down, x axis along world -x.
R_DOWN = jnp.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclasses.dataclass(frozen=True)
class ScriptConfig:
    """Heights are TCP (fingertip) heights above the table in m; speeds per control step."""

    hover_height: float = 0.09
    grasp_height: float = 0.006
    transport_height: float = 0.12
    release_height: float = 0.055
    max_step: float = 0.025  # m per control step
    max_rot_step: float = 0.12  # rad per control step
    xy_tolerance: float = 0.004  # m: aligned enough to descend
    z_tolerance: float = 0.004  # m
    release_tolerance: float = 0.008  # m
    horizon: int = 5  # actions per chunk (OFT: 5 predicted ...)
    # cube_to_fixture: the cube is turned to the nest's yaw while carried, brought over the nest centre (the cube's,
    # not the TCP's) and set down into it rather than dropped
    fixture_tolerance: float = 0.0015  # m: cube centre over the nest centre, to start down
    fixture_stay_tolerance: float = 0.004  # m: already on the way down, keep going within this
    fixture_yaw_tolerance: float = 0.02  # rad: turned enough to start down
    fixture_seat_gap: float = 0.003  # m: cube bottom above the table at the release


@dataclasses.dataclass(frozen=True)
class ImperfectConfig:
    """Error model of the VLA stand-in (defaults tuned to the seed's 56 % profile)."""

    script: ScriptConfig = ScriptConfig(max_step=0.006, max_rot_step=0.05)
    cube_bias: float = 0.006  # m, amplitude of the scene-dependent cube position error
    container_bias: float = 0.006  # m, amplitude of the container position error
    noise: float = 0.0015  # m, per-query perception noise on ordinary scenes
    hard_fraction: float = 0.4  # fraction of scenes the policy is unsure about (it fails to centre)
    hard_noise: float = 0.009  # m, per-query perception noise on those scenes
    pause_probability: float = 0.30  # chance a query returns a motionless chunk (hesitation)
    glitch_fraction: float = 0.04  # fraction of scenes with orientation drift (toward a wrist singularity)
    glitch_rate: float = 0.08  # rad per step of outward tool tilt while carrying on those scenes
    seed: int = 7  # fixes the scene -> error field


def _unpack(obs: dict[str, jax.Array]):
    p, v = obs["proprio"], obs["privileged"]
    return p[12:15], kin.quat_to_mat(p[15:19]), p[19], v[0:3], v[3:7], v[10:13]


def is_fixture_task(obs: dict[str, jax.Array]) -> jax.Array:
    """Whether the observation's task is cube_to_fixture (from its task one-hot, so one jitted policy serves all)."""
    return obs["task"][TASK_IDS["cube_to_fixture"]] > 0.5


def fixture_yaw_error(cube_quat: jax.Array, box: jax.Array) -> jax.Array:
    """The turn (rad, about world z) that brings the cube's yaw to the fixture's, the shorter way (|.| <= pi/4)."""
    return fold_quarter_turn(box[2] - cube_yaw_tilt(cube_quat)[0])


def _grasp_yaw(cube_quat: jax.Array) -> jax.Array:
    """Gripper yaw that puts the pads on two cube faces: cube yaw folded into [-pi/4, pi/4]."""
    return fold_quarter_turn(kin.quat_yaw(cube_quat))


def holding_cube(width: jax.Array) -> jax.Array:
    """Whether the gripper holds the cube, judged from the fingers alone (what a gripper reports): stopped at
    about the cube's width."""
    return (width < 2 * CUBE_HALF + 0.004) & (width > 2 * CUBE_HALF - 0.008)


def _law(tcp, mat, width, cube, yaw, box, cfg: ScriptConfig, fixture=False, yaw_error=0.0):
    """One action [7] from the TCP pose, the gripper width and the perceived cube / container (box: x, y, yaw).

    fixture: the target is the fixture (cube_to_fixture); yaw_error: the cube's turn still needed (rad)."""
    hover_z, grasp_z = TABLE_HEIGHT + cfg.hover_height, TABLE_HEIGHT + cfg.grasp_height
    transport_z, release_z = TABLE_HEIGHT + cfg.transport_height, TABLE_HEIGHT + cfg.release_height
    rel = cube - tcp
    in_hand = holding_cube(width)
    at_xy = jnp.linalg.norm(rel[:2]) < cfg.xy_tolerance
    low = tcp[2] < grasp_z + cfg.z_tolerance
    missed = low & (width < 2 * CUBE_HALF - 0.012)  # closed on nothing: open and rise

    # Approach / descend / grasp.
    far = jnp.linalg.norm(rel[:2]) > 0.02
    z_app = jnp.where(far, jnp.maximum(hover_z, tcp[2]), jnp.where(at_xy, grasp_z, tcp[2]))
    z_app = jnp.where(missed, hover_z, z_app)
    goal_app = jnp.array([cube[0], cube[1], 0.0]).at[2].set(z_app)
    close_app = at_xy & low & ~missed

    # Transport / descend / release. Into the fixture: the cube's centre (not the TCP) over the nest, turned to its
    # yaw, set down until its bottom is `fixture_seat_gap` above the table.
    place_xy = jnp.where(fixture, box[:2] - rel[:2], box[:2])
    dist = jnp.linalg.norm(place_xy - tcp[:2])
    clear_z = transport_z - 0.02  # above it the cube is carried clear; below it, on the way down
    going_down = tcp[2] < clear_z
    fix_tol = jnp.where(going_down, cfg.fixture_stay_tolerance, cfg.fixture_tolerance)
    turned = jnp.abs(yaw_error) < cfg.fixture_yaw_tolerance
    above = jnp.where(fixture, (dist < fix_tol) & turned, dist < cfg.release_tolerance)
    seat_z = tcp[2] + (TABLE_HEIGHT + CUBE_HALF + cfg.fixture_seat_gap) - cube[2]  # the TCP height seating the cube
    place_z = jnp.where(fixture, seat_z, release_z)
    z_tr = jnp.where(above, place_z, transport_z)
    lifted = tcp[2] > clear_z
    goal_xy = jnp.where(lifted | above, place_xy, tcp[:2])  # lift first, then move
    goal_tr = jnp.array([goal_xy[0], goal_xy[1], z_tr])
    release = above & (tcp[2] < place_z + cfg.z_tolerance)

    goal = jnp.where(in_hand, goal_tr, goal_app)
    grip = jnp.where(in_hand, jnp.where(release, -1.0, 1.0), jnp.where(close_app, 1.0, -1.0))
    dp = goal - tcp
    dp = dp * jnp.minimum(1.0, cfg.max_step / (jnp.linalg.norm(dp) + 1e-9))
    carry_turn = jnp.where(fixture, yaw_error, 0.0)  # while carried: turn the cube to the fixture's yaw
    r_goal = jnp.where(in_hand, kin.so3_exp(jnp.array([0.0, 0.0, 1.0]) * carry_turn) @ mat,
                       kin.so3_exp(jnp.array([0.0, 0.0, yaw])) @ R_DOWN)
    dr = kin.so3_log(r_goal @ mat.T)
    dr = dr * jnp.minimum(1.0, cfg.max_rot_step / (jnp.linalg.norm(dr) + 1e-9))
    return jnp.concatenate([dp, dr, grip[None]]), in_hand


def _chunk(tcp, mat, width, cube, yaw, box, cfg: ScriptConfig, tilt: jax.Array | float = 0.0, fixture=False,
           yaw_error=0.0):
    def body(carry, _):
        tcp, mat, cube, yaw_error = carry
        a, in_hand = _law(tcp, mat, width, cube, yaw, box, cfg, fixture, yaw_error)
        a = a.at[4].add(jnp.where(in_hand, tilt, 0.0))
        cube = jnp.where(in_hand, cube + a[:3], cube)
        yaw_error = jnp.where(in_hand, yaw_error - a[5], yaw_error)
        return (tcp + a[:3], kin.so3_exp(a[3:6]) @ mat, cube, yaw_error), a

    carry = (tcp, mat, cube, jnp.asarray(yaw_error, jnp.float32))
    _, actions = jax.lax.scan(body, carry, None, length=cfg.horizon)
    return actions


def scripted_expert(obs: dict[str, jax.Array], rng: jax.Array, cfg: ScriptConfig = ScriptConfig()) -> jax.Array:
    """Exact-perception expert: chunk [cfg.horizon, 7]."""
    del rng
    tcp, mat, width, cube, cube_quat, box = _unpack(obs)
    return _chunk(tcp, mat, width, cube, _grasp_yaw(cube_quat), box, cfg, fixture=is_fixture_task(obs),
                  yaw_error=fixture_yaw_error(cube_quat, box))


def _scene_field(box: jax.Array, seed: int, n: int) -> jax.Array:
    """Smooth pseudo-random field [n] in [-1, 1] of the target container pose (constant in an episode)."""
    k_freq, k_phase = jax.random.split(jax.random.PRNGKey(seed))
    freq = jax.random.uniform(k_freq, (n, 3), minval=-40.0, maxval=40.0)
    phase = jax.random.uniform(k_phase, (n,), minval=0.0, maxval=2 * jnp.pi)
    return jnp.sin(freq @ box + phase)


def imperfect_policy(obs: dict[str, jax.Array], rng: jax.Array, cfg: ImperfectConfig = ImperfectConfig()
                     ) -> jax.Array:
    """VLA stand-in with biased, noisy perception, hesitation and rare orientation drift: chunk [H, 7]."""
    tcp, mat, width, cube, cube_quat, box = _unpack(obs)
    k_noise, k_pause = jax.random.split(rng)
    field = _scene_field(box, cfg.seed, 6)
    unit = (field + 1.0) / 2.0  # in [0, 1]
    sigma = jnp.where(unit[5] < cfg.hard_fraction, cfg.hard_noise, cfg.noise)
    noise = sigma * jax.random.normal(k_noise, (4,))
    cube_est = cube.at[:2].add(cfg.cube_bias * field[0:2] + noise[0:2])
    box_est = box.at[:2].add(cfg.container_bias * field[2:4] + noise[2:4] * (cfg.noise / sigma))
    glitch = unit[4] < cfg.glitch_fraction
    # Tool axis tilts outward while carrying, once lifted clear of the table: drives J5 toward 0.
    lifted = tcp[2] > TABLE_HEIGHT + cfg.script.transport_height - 0.03
    tilt = jnp.where(glitch & lifted, -cfg.glitch_rate, 0.0)
    actions = _chunk(tcp, mat, width, cube_est, _grasp_yaw(cube_quat), box_est, cfg.script, tilt,
                     fixture=is_fixture_task(obs), yaw_error=fixture_yaw_error(cube_quat, box_est))
    pause = jax.random.bernoulli(k_pause, cfg.pause_probability)
    return jnp.where(pause, actions.at[:, :6].set(0.0), actions)

"""RQ1's near-miss categories: the expert made to miss in one controlled way each, and the env it runs in.

Each category is the exact-perception expert (`scripted_expert`) with one deviation, whose parameters are drawn per
episode from the seed and the layout within the ranges of `NearMissConfig` (`irr_jax.benchmarks.nearmiss` generates,
renders, writes and scores the windows):

- `correct`: the expert unchanged (the successes);
- `beside`: released beside the container, the cube's face 1–10 cm from its outer wall on any side;
- `rim`: released over a wall, the cube centre within ±1 cm of it (on the rim, tilted against a wall, or in);
- `held_above`: carried over the container and never released, the cube's bottom 1–10 cm above the rim (the
  attempt ends at the deadline `held_episode_time_s`);
- `dropped`: released from transport height 8–20 cm short of the container, toward the workspace centre;
- `transient`: the expert unchanged, and the cube set moving once the window has begun (`WindowKick`): on window
  frame 1 ... m - 1 (drawn) it gets 1.0–1.4 m/s up and 0.4–0.8 m/s sideways (any direction), so it rests inside
  on the first frames and leaves (or is in flight) by the last: an enter-and-leave, which dropping in never made;
- `wrong_container`: task 2 (`cube_to_target_container`), placed into the other container;
- `wrong_object`: a red twin of the cube on the table (`EnvConfig.distractor`), picked and placed into the
  container instead of the green cube (which stays where it was);
- `occluded`: released 0–7.5 cm from the container centre (in it, on the rim or just beside), and the arm never
  retreats (`retreat_steps` 0): the open gripper hangs over the container in every window frame;
- `correct_target`: task 2 unchanged, placed into the target container (the successes that `wrong_container`'s
  false positives are weighed against, for a bank with task 2's endpoints);
- `absent` and `elsewhere`: controls, not deviations: `correct`'s own windows with the cube taken out of the scene
  or moved onto the table beside the container (`irr_jax.benchmarks.sanity`), paired with them layout by layout;
- task 3 (`cube_to_fixture`, the yellow nest that takes the cube only turned to its yaw): `correct_fixture` (the
  expert unchanged); `misaligned` (the expert believes the nest turned 32–45° further, either way, and sets the cube
  down at that yaw: it perches on the walls, or slips in where the walls turn it); `fixture_offset` (set down with
  its centre 6–20 mm off the nest's, on a wall); `container_not_fixture` (placed into the blue container that shares
  the cell: a task-0 success, a task-3 failure — task identity in one image).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp

from irr_jax.benchmarks.window_kick import WindowKick
from irr_jax.envs import make
from irr_jax.envs.config import CAMERAS, TABLE_HEIGHT, LayoutConfig
from irr_jax.envs.kinematics import yaw_quat
from irr_jax.envs.randomize_config import shift_randomization
from irr_jax.envs.termination import CUBE_HALF
from irr_jax.policies.scripted import ScriptConfig, holding_cube, scripted_expert

CATEGORIES = ("correct", "beside", "rim", "held_above", "dropped", "transient", "wrong_container", "wrong_object",
              "occluded", "correct_target", "correct_fixture", "misaligned", "fixture_offset", "container_not_fixture",
              "absent", "elsewhere")  # the last two: controls derived from `correct` (irr_jax.benchmarks.sanity)
TASK2 = ("wrong_container", "correct_target")  # categories on cube_to_target_container (task ids 1 and 2)
TASK3 = ("correct_fixture", "misaligned", "fixture_offset", "container_not_fixture")  # on cube_to_fixture (id 3)
WALL_CENTRE = 0.054  # m, container wall centre from the container centre (assets/racer3/scene.xml)
WALL_OUTER = 0.058  # m, outer face of the wall
WALL_TOP = 0.04  # m, rim height above the table


@dataclasses.dataclass(frozen=True)
class NearMissConfig:
    per_category: int = 100  # windows per category
    sizes: tuple[tuple[str, int], ...] = ()  # (category, windows) overriding per_category, e.g. (("correct", 200),)
    categories: tuple[str, ...] = CATEGORIES
    seed: int = 0
    image_size: int = 96  # px, the camera's (phi's) resolution
    beside_gap_m: tuple[float, float] = (0.01, 0.10)  # cube face to the container's outer wall
    rim_offset_m: tuple[float, float] = (-0.01, 0.01)  # cube centre to the wall centre (outward +)
    held_height_m: tuple[float, float] = (0.01, 0.10)  # cube bottom above the rim
    drop_short_m: tuple[float, float] = (0.08, 0.20)  # release point short of the container centre
    transient_lift_mps: tuple[float, float] = (1.0, 1.4)  # the kick's upward speed (1.0 m/s lifts the cube 5 cm,
    #                                                         over the 4 cm walls)
    transient_push_mps: tuple[float, float] = (0.4, 0.8)  # its sideways speed, toward any side
    occluded_offset_m: tuple[float, float] = (0.0, 0.075)  # release point from the container centre (L-inf)
    misaligned_yaw_rad: tuple[float, float] = (math.radians(32.0), math.radians(45.0))  # believed nest yaw error
    fixture_offset_m: tuple[float, float] = (0.006, 0.020)  # cube centre set down this far off the nest's (L-inf)
    held_episode_time_s: float = 12.0  # deadline of the never-released attempts
    camera: str = "third_person"  # the camera the windows are seen by (`CAMERAS`; "wrist": the second view)
    shift: str = "none"  # RQ4's appearance shift of every window (`irr_jax.envs.randomize_config.SHIFTS`)
    layout_shift_m: float = 0.0  # RQ4's layout shift: > 0 draws layouts outside the training region, within this
    batch: int = 32  # window frames per render call
    elsewhere_distance_m: tuple[float, float] = (0.12, 0.25)  # `elsewhere`: cube centre to the container centre
    sitting: int = -1  # -1: the cell's default scene; N >= 0: every window in the scene of demo-collection sitting N
    #                   (`irr_jax.data.collect.session_scene`, the default collection's seed and spread): 4 is the
    #                   demos' held-out sitting, 5 and up sittings no demo was recorded in

    def size(self, category: str) -> int:
        """Windows of `category`: its entry in `sizes`, else per_category."""
        return int(dict(self.sizes).get(category, self.per_category))

    def validate(self) -> NearMissConfig:
        unknown = sorted(set(self.categories) - set(CATEGORIES))
        if unknown or not self.categories:
            raise ValueError(f"categories must be a non-empty subset of {CATEGORIES}, got {self.categories}")
        shift_randomization(self.shift)
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {self.camera!r}")
        if not 0.0 <= self.layout_shift_m <= 0.15:
            raise ValueError(f"layout_shift_m must be in [0, 0.15] m, got {self.layout_shift_m}")
        derived = [c for c in ("absent", "elsewhere") if c in self.categories]
        if derived and "correct" not in self.categories:
            raise ValueError(f"categories {derived} are correct's windows edited (paired with them): add 'correct'")
        if bigger := [c for c in derived if self.size(c) > self.size("correct")]:
            raise ValueError(f"{bigger} may not have more windows than 'correct' ({self.size('correct')}): each is one "
                             "of its windows edited")
        bad = [(c, n) for c, n in self.sizes if c not in self.categories or int(n) < 1]
        if bad or len({c for c, _ in self.sizes}) != len(self.sizes):
            raise ValueError(f"sizes must name categories of this benchmark once each with >= 1 windows, got "
                             f"{self.sizes} (categories: {self.categories})")
        if self.per_category < 1 or self.image_size < 8:
            raise ValueError(f"per_category ({self.per_category}) must be >= 1 and image_size ({self.image_size}) "
                             ">= 8 px")
        if self.sitting < -1:
            raise ValueError(f"sitting must be -1 (the default scene) or a sitting index >= 0, got {self.sitting}")
        if self.sitting >= 0 and self.shift != "none":
            raise ValueError(f"sitting {self.sitting} and shift {self.shift!r} both set the scene: choose one")
        for name in ("beside_gap_m", "rim_offset_m", "elsewhere_distance_m", "held_height_m", "drop_short_m",
                     "transient_lift_mps", "transient_push_mps", "occluded_offset_m", "misaligned_yaw_rad",
                     "fixture_offset_m"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name} must be (low, high) with low <= high, got {(lo, hi)}")
        return self


def _uniforms(priv: jax.Array, seed: int, n: int) -> jax.Array:
    """n uniforms in [0, 1) fixed by the seed and the episode's container pose (constant over an episode)."""
    bits = jax.lax.bitcast_convert_type(priv[10:12].astype(jnp.float32), jnp.uint32)
    key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), bits[0]), bits[1])
    return jax.random.uniform(key, (n,))


def _square_dir(angle: jax.Array) -> jax.Array:
    """A direction [2] scaled to the unit square's boundary: r * u is r from the centre in the L-inf sense."""
    u = jnp.stack([jnp.cos(angle), jnp.sin(angle)])
    return u / jnp.max(jnp.abs(u))


def category_params(category: str, priv: jax.Array, cfg: NearMissConfig, window_steps: int = 3) -> dict:
    """The episode's deviation: the perceived release point's offset [2] (m, from the container or nest centre),
    the fingertip release height (m above the table; 0: the expert's own), the hold height (m, held_above), the
    believed nest yaw error (rad, misaligned), and the transient's kick: the cube's velocity [3] (m/s) and the window
    frame it starts on (1 ... window_steps - 1; -1: none)."""
    u = _uniforms(priv, cfg.seed + CATEGORIES.index(category), 3)
    lerp = lambda rng, x: rng[0] + (rng[1] - rng[0]) * x
    box = priv[10:12]
    angle = 2 * jnp.pi * u[0]
    zero = jnp.zeros(())
    offset, release_z, hold, yaw = jnp.zeros(2), zero, zero, zero
    kick, kick_frame = jnp.zeros(3), jnp.asarray(-1, jnp.int32)
    if category == "beside":
        offset = _square_dir(angle) * (WALL_OUTER + CUBE_HALF + lerp(cfg.beside_gap_m, u[1]))
    elif category == "rim":
        offset = _square_dir(angle) * (WALL_CENTRE + lerp(cfg.rim_offset_m, u[1]))
    elif category == "held_above":
        hold = lerp(cfg.held_height_m, u[1])
    elif category == "dropped":
        centre = (jnp.asarray(LayoutConfig.region_low) + jnp.asarray(LayoutConfig.region_high)) / 2
        to_centre = centre - box
        offset = to_centre / (jnp.linalg.norm(to_centre) + 1e-9) * lerp(cfg.drop_short_m, u[1])
        release_z = jnp.asarray(ScriptConfig.transport_height)
    elif category == "occluded":
        offset = _square_dir(angle) * lerp(cfg.occluded_offset_m, u[1])
    elif category == "transient":
        v = _uniforms(priv, cfg.seed + CATEGORIES.index(category), 4)
        side = lerp(cfg.transient_push_mps, v[1]) * jnp.stack([jnp.cos(2 * jnp.pi * v[0]), jnp.sin(2 * jnp.pi * v[0])])
        kick = jnp.concatenate([side, lerp(cfg.transient_lift_mps, v[2])[None]])
        kick_frame = 1 + jnp.minimum(jnp.floor(v[3] * (window_steps - 1)), window_steps - 2).astype(jnp.int32)
    elif category == "misaligned":
        yaw = jnp.where(u[0] < 0.5, -1.0, 1.0) * lerp(cfg.misaligned_yaw_rad, u[1])
    elif category == "fixture_offset":
        offset = _square_dir(angle) * lerp(cfg.fixture_offset_m, u[1])
    return {"offset": offset, "release_height": release_z, "hold_height": hold, "yaw_error": yaw,
            "kick_velocity": kick, "kick_frame": kick_frame}


def _swap_targets(priv: jax.Array) -> jax.Array:
    """Privileged state with the target's pose (x, y, yaw) and the other slot's exchanged: the wrong one believed."""
    return priv.at[10:13].set(priv[13:16]).at[13:16].set(priv[10:13])


def _what_runs(cfg: NearMissConfig) -> NearMissConfig:
    """cfg without the fields that change neither a category's env nor its policy (how many windows, which
    categories, the sitting the windows are rendered in, the render batch): one env and one policy per rest, so
    their compiled rollouts and renders are shared by every generation that differs only in those."""
    return dataclasses.replace(cfg, per_category=1, sizes=(), categories=("correct",), sitting=-1, batch=1)


def category_policy(category: str, cfg: NearMissConfig):
    """(obs, rng) -> chunk: the expert deviating as the category says (see the module docstring); the same object
    for configs that differ only in what `_what_runs` drops."""
    return _category_policy(category, _what_runs(cfg))


def category_env(category: str, cfg: NearMissConfig):
    """The env a category runs in (see `_category_env`); the same object for configs that differ only in what
    `_what_runs` drops."""
    return _category_env(category, _what_runs(cfg))


@functools.lru_cache(maxsize=64)
def _category_policy(category: str, cfg: NearMissConfig):
    def policy(obs, rng):
        priv, prop = obs["privileged"], obs["proprio"]
        if category in ("correct", "correct_target", "correct_fixture", "transient", "absent", "elsewhere"):
            # transient: the env kicks; absent and elsewhere: correct's own rollout, edited before rendering
            return scripted_expert(obs, rng)
        if category == "container_not_fixture":  # the container taken for the target, placed as a container
            return scripted_expert({**obs, "privileged": _swap_targets(priv), "task": jnp.zeros_like(obs["task"])},
                                   rng)
        if category == "wrong_container":  # the other container taken for the target
            return scripted_expert({**obs, "privileged": _swap_targets(priv)}, rng)
        if category == "wrong_object":  # the distractor (its pose in the other-container slot) taken for the cube
            twin = priv.at[0:2].set(priv[13:15]).at[3:7].set(yaw_quat(priv[15]))
            return scripted_expert({**obs, "privileged": twin}, rng)
        par = category_params(category, priv, cfg)
        priv = priv.at[10:12].add(par["offset"]).at[12].add(par["yaw_error"])
        holding = holding_cube(prop[19])
        if category == "held_above":  # never releases; while holding, believes the TCP is higher than it is
            want = TABLE_HEIGHT + WALL_TOP + ScriptConfig.grasp_height + par["hold_height"]
            shift = TABLE_HEIGHT + ScriptConfig.transport_height - want
            over = jnp.linalg.norm(prop[12:14] - priv[10:12]) < 0.02  # carried at transport height, then lowered
            prop = prop.at[14].add(jnp.where(holding & over, shift, 0.0))
            return scripted_expert({**obs, "privileged": priv, "proprio": prop}, rng,
                                   ScriptConfig(release_tolerance=-1.0))
        if category == "dropped":  # release higher: believe the TCP lower by the difference
            shift = par["release_height"] - ScriptConfig.release_height
            above = jnp.linalg.norm(prop[12:14] - priv[10:12]) < ScriptConfig.release_tolerance
            prop = prop.at[14].add(-jnp.where(holding & above, shift, 0.0))  # releases at once, that high
        return scripted_expert({**obs, "privileged": priv, "proprio": prop}, rng)

    return policy


@functools.lru_cache(maxsize=64)
def _category_env(category: str, cfg: NearMissConfig):
    """The env a category runs in: its task's cell, rendering on demand, the appearance shift, its deviations'
    settings (a short deadline, the distractor, no retreat, the transient's kick inside the window)."""
    task = ("cube_to_target_container" if category in TASK2 else "cube_to_fixture" if category in TASK3
            else "cube_to_container")
    kw = {"held_above": {"episode_time": cfg.held_episode_time_s}, "wrong_object": {"distractor": True},
          "occluded": {"retreat_steps": 0}}.get(category, {})
    env = make(task, camera=True, render_size=cfg.image_size, render_camera=cfg.camera,
               randomization=shift_randomization(cfg.shift), **kw)
    if category == "transient":
        m = env.config.window_steps

        def kick(priv):
            par = category_params(category, priv, cfg, m)
            return par["kick_velocity"], par["kick_frame"]

        env = WindowKick(env, kick)
    return env

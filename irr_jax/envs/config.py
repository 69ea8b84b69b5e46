"""Frozen configuration of the Racer 3 pick-and-place cell, with units.

Every field is a plain Python value so a config is hashable and can be a static argument of `jax.jit`.
Override fields with `dataclasses.replace` or through `irr_jax.envs.make(name, **overrides)`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from irr_jax.envs.randomize_config import RandomizationConfig

Backend = Literal["mjx", "mujoco"]
TaskName = Literal["cube_to_container", "cube_to_target_container", "cube_to_fixture"]

# Global task ids: the value that selects a reference bank. cube_to_target_container has one id per target.
TASK_IDS: dict[str, int] = {
    "cube_to_container": 0,
    "cube_to_target_container/container": 1,
    "cube_to_target_container/container_b": 2,
    "cube_to_fixture": 3,  # placement into a square nest whose yaw the cube must match (`FixtureConfig`)
}
NUM_TASK_IDS = len(TASK_IDS)

# The cell's cameras (assets/racer3): the fixed third-person view the policy sees, and the wrist camera on the
# Hand-E (a second view: RQ1's near misses seen from above the gripper).
CAMERAS = ("third_person", "wrist")

# Height of the work table's top above the robot's mounting plane (scene.xml), m. Heights named
# "above the table" in configs are measured from it.
TABLE_HEIGHT = 0.15

# Comau Racer 3 data (racer3_cell.md): joint ranges (rad) and maximum joint speeds (rad/s).
JOINT_RANGE = (
    (-math.radians(170), math.radians(170)),
    (-math.radians(95), math.radians(135)),
    (-math.radians(155), math.radians(90)),
    (-math.radians(200), math.radians(200)),
    (-math.radians(125), math.radians(125)),
    (-math.radians(360), math.radians(360)),
)
JOINT_MAX_SPEED = tuple(math.radians(v) for v in (420.0, 450.0, 480.0, 600.0, 600.0, 875.0))


@dataclasses.dataclass(frozen=True)
class ConstraintConfig:
    """The execution constraint layer S (paper eq. 7): per-step bounds, workspace box, joint margins."""

    max_translation: float = 0.03  # m per control step, per axis (0.15 m/s at 5 Hz)
    max_rotation: float = 0.15  # rad per control step, per axis
    workspace_low: tuple[float, float, float] = (0.18, -0.40, 0.154)  # m, TCP box in the base frame
    workspace_high: tuple[float, float, float] = (0.68, 0.40, 0.60)  # m (table top at z = 0.15)
    joint_margin: float = math.radians(3.0)  # rad kept free inside each hard joint limit
    speed_fraction: float = 0.5  # fraction of the Comau maximum joint speed the controller may command


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Damped-least-squares Cartesian controller (TCP increment -> joint targets)."""

    damping: float = 0.02  # lambda of (J J^T + lambda^2 I)^-1, in metres-equivalent
    rotation_weight: float = 0.3  # m/rad: weight of rotation rows in the task error


@dataclasses.dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety abort (termination causes ABORT_*)."""

    min_manipulability: float = 2.0e-3  # sqrt(det(J J^T)) of the 6x6 TCP Jacobian (m^3 rad^3 scale)
    joint_limit_tolerance: float = math.radians(0.5)  # rad from a hard limit counts as reaching it
    max_flange_force: float = 120.0  # N, magnitude of the gripper-wrist interaction force
    min_link_height: float = 0.0  # m above the table: arm capsules / gripper housing below it touch the table
    arm_check_sites: tuple[str, ...] = ("elbow", "wrist")


@dataclasses.dataclass(frozen=True)
class SuccessConfig:
    """Operational success (paper section 6.2): held on every frame of the observation window.

    The hold interval is the window itself (`EnvConfig.window_steps` control steps after the retreat).
    """

    max_cube_height: float = 0.03  # m above the table: cube centre at most this high (resting)
    inner_half_extent: float = 0.05  # m: container inner half size; cube centre must be inside minus margin
    margin: float = 0.005  # m
    max_cube_speed: float = 0.05  # m/s: the cube is at rest


@dataclasses.dataclass(frozen=True)
class FixtureConfig:
    """Success in the fixture (task cube_to_fixture, `assets/racer3/scene_fixture.xml`): the cube sits down in the
    nest, upright, centred and turned to the nest's yaw (modulo the cube's quarter turn), at rest, on every window
    frame. The nest's 17 mm inner half size against the cube's 15 mm lets a seated cube turn at most about 7.5
    degrees from the nest's yaw; `yaw_tolerance` states the specification just above that, so what seats in the
    nest passes and a cube perched on its walls (misaligned) does not."""

    max_centre_offset: float = 0.003  # m: cube centre from the nest centre, per nest axis (2 mm clearance + 1 mm)
    yaw_tolerance: float = math.radians(9.0)  # rad: |cube yaw - nest yaw| folded into [-45, 45] degrees
    max_tilt: float = math.radians(8.0)  # rad: the cube's most vertical axis from the world z axis
    max_seat_height: float = 0.004  # m: cube centre above its resting height on the table (seated, not perched)
    max_cube_speed: float = 0.05  # m/s: at rest


@dataclasses.dataclass(frozen=True)
class LayoutConfig:
    """Placement protocol for training episodes (evaluation uses the fixed list in assets)."""

    region_low: tuple[float, float] = (0.30, -0.26)  # m, xy of object/container centres
    region_high: tuple[float, float] = (0.54, 0.26)  # m
    cube_yaw_range: float = math.pi / 4  # rad, cube yaw uniform in [-r, r]
    container_yaw_range: float = 0.0  # rad
    fixture_yaw_range: float = math.pi / 4  # rad, the fixture's yaw uniform in [-r, r] (cube_to_fixture)
    min_cube_container_distance: float = 0.15  # m between centres
    min_container_distance: float = 0.17  # m between the two containers' centres


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Racer3PickPlace configuration. Times in seconds, lengths in metres, angles in radians."""

    task: TaskName = "cube_to_container"
    backend: Backend = "mujoco"
    mjx_impl: Literal["jax", "warp"] = "jax"
    ctrl_dt: float = 0.2  # s, 5 Hz control
    sim_dt: float = 0.004  # s, physics step; ctrl_dt must be an integer multiple
    episode_time: float = 60.0  # s deadline of an attempt
    solver_iterations: int = 8
    solver_ls_iterations: int = 8
    impratio: float = 1.0  # frictional-to-normal impedance ratio; >1 ejected the cube at 8 solver iterations
    window_steps: int = 3  # m of eq. 5: control steps held still after the attempt ends
    retreat_steps: int = 3  # control steps of automatic upward retreat after a release
    retreat_speed: float = 0.02  # m per control step
    release_min_width: float = 0.008  # m: opening a gripper that held something at least this wide = release
    ramp_fraction: float = 0.6  # joint targets move over this fraction of a control step, then hold
    finger_speed: float = 0.15  # m/s per finger (Hand-E)
    gripper_closed_threshold: float = 0.0  # gripper command above this means "closed"
    finger_container_contacts: bool = False  # let finger pads collide with container rims (slower in MJX)
    distractor: bool = False  # a red twin of the cube on the table (RQ1's wrong-object near misses): placed at the
    #                           layout's container-1 slot (`sample_layout` fills it); cube_to_container only
    home_qpos: tuple[float, ...] = (0.0, 0.1610, -0.1467, 0.0, 1.2631, 0.0)  # rad: TCP (0.40, 0, 0.35) m, gripper down
    home_noise: float = 0.0  # rad, uniform joint noise at reset (training only)
    mujoco_threads: int = 0  # threads for the MuJoCo C backend; 0 = all cores
    render: bool = False  # put the camera image in the observation (obs becomes {"state", "image"})
    camera: bool = False  # build the camera (per-episode appearance, `env.render(state)`) without rendering every
    #                       observation: for consumers that need only some frames (e.g. a reward's window)
    render_camera: str = "third_person"  # one of CAMERAS
    wrist_image: bool = False  # with render: also the wrist camera's image, obs["wrist_image"] (same size; a second
    #                            view for a policy, bolted to the gripper: the scene's camera jitter does not move it)
    render_size: int = 224  # px, square images
    render_shadows: bool = True
    randomization: RandomizationConfig = RandomizationConfig()  # per-episode appearance randomization
    constraints: ConstraintConfig = ConstraintConfig()
    controller: ControllerConfig = ControllerConfig()
    safety: SafetyConfig = SafetyConfig()
    success: SuccessConfig = SuccessConfig()
    fixture: FixtureConfig = FixtureConfig()
    layout: LayoutConfig = LayoutConfig()

    @property
    def n_substeps(self) -> int:
        return int(round(self.ctrl_dt / self.sim_dt))

    @property
    def max_attempt_steps(self) -> int:
        """Control steps before the deadline ends the attempt."""
        return int(round(self.episode_time / self.ctrl_dt))

    @property
    def max_episode_steps(self) -> int:
        """Upper bound on control steps of one episode: attempt, retreat and observation window."""
        return self.max_attempt_steps + self.retreat_steps + self.window_steps

    def validate(self) -> EnvConfig:
        """Raise ValueError naming the bad field; returns self for chaining."""
        if self.task not in ("cube_to_container", "cube_to_target_container", "cube_to_fixture"):
            raise ValueError(f"unknown task {self.task!r}; expected one of cube_to_container, "
                             "cube_to_target_container, cube_to_fixture")
        if self.distractor and self.task != "cube_to_container":
            raise ValueError(f"distractor=True needs task 'cube_to_container' (its layout's container-1 slot holds "
                             f"the distractor), got task {self.task!r}")
        if self.backend not in ("mjx", "mujoco"):
            raise ValueError(f"backend must be 'mjx' or 'mujoco', got {self.backend!r}")
        if self.sim_dt <= 0 or self.ctrl_dt <= 0:
            raise ValueError(f"sim_dt and ctrl_dt must be > 0, got sim_dt={self.sim_dt}, ctrl_dt={self.ctrl_dt}")
        ratio = self.ctrl_dt / self.sim_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"ctrl_dt={self.ctrl_dt} s is not an integer multiple of sim_dt={self.sim_dt} s "
                f"(ratio {ratio:.6g})")
        if self.window_steps < 1:
            raise ValueError(f"window_steps must be >= 1, got {self.window_steps}")
        if self.render_camera not in CAMERAS:
            raise ValueError(f"render_camera must be one of {CAMERAS}, got {self.render_camera!r}")
        if self.wrist_image and (not self.render or self.render_camera == "wrist"):
            raise ValueError(f"wrist_image=True needs render=True and render_camera other than 'wrist' (got "
                             f"render={self.render}, render_camera={self.render_camera!r})")
        if self.render_size < 8:
            raise ValueError(f"render_size must be >= 8 px, got {self.render_size}")
        if len(self.home_qpos) != 6:
            raise ValueError(f"home_qpos needs 6 joint angles, got {len(self.home_qpos)}")
        return self

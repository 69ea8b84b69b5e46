"""Loading the Racer 3 cell from `assets/racer3/` and naming its parts.

Each scene file is the whole model (MuJoCo Menagerie's convention): `scene.xml` includes `racer3.xml`, which
includes the Hand-E's parts (`hande_defaults.xml`, `hande_body.xml` at the flange, `hande_actuators.xml`; MJCF
`<include>`, not `<attach>`: a `<model file>` inside an included file resolves against the wrong folder), so
`mujoco.MjModel.from_xml_path("assets/racer3/scene.xml")` from any working folder and MuJoCo's viewer see the same
cell as the env. `load_model` reads that file and only sets what an `EnvConfig`
changes (timestep, solver iterations, impratio, finger-container contacts) before compiling.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import mujoco
import numpy as np

from irr_jax.envs.config import EnvConfig

ASSET_DIR = pathlib.Path(__file__).resolve().parents[2] / "assets" / "racer3"
if not ASSET_DIR.exists():  # installed as a wheel: assets shipped inside the package
    ASSET_DIR = pathlib.Path(__file__).resolve().parent / "assets" / "racer3"

SCENES = {"cube_to_container": "scene.xml", "cube_to_target_container": "scene_two_containers.xml",
          "cube_to_fixture": "scene_fixture.xml"}
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINTS = ("left_finger", "right_finger")
# Collision bits (README.md): container walls have conaffinity 4 (they touch the cube's contype 5 only); the finger
# pads' contype is 1, so adding bit 1 to the walls' conaffinity lets the fingers touch them too.
CONTAINER_WALL_AFFINITY = 4
FINGER_CONTACT_BIT = 1


def scene_path(task: str) -> pathlib.Path:
    """The MJCF file of `task`'s cell."""
    if task not in SCENES:
        raise ValueError(f"unknown task {task!r}; scenes exist for {sorted(SCENES)}")
    path = ASSET_DIR / SCENES[task]
    if not path.exists():
        raise FileNotFoundError(f"scene file {path} not found (asset dir {ASSET_DIR})")
    return path


def load_model(config: EnvConfig | None = None) -> mujoco.MjModel:
    """Compile the cell for `config.task` with its timestep, solver iterations and contact options."""
    config = (config or EnvConfig()).validate()
    spec = mujoco.MjSpec.from_file(str(scene_path(config.task)))
    spec.option.timestep = config.sim_dt
    spec.option.iterations = config.solver_iterations
    spec.option.ls_iterations = config.solver_ls_iterations
    spec.option.impratio = config.impratio
    if config.distractor:
        _add_distractor(spec)
    if config.finger_container_contacts:
        for geom in spec.geoms:
            if geom.conaffinity == CONTAINER_WALL_AFFINITY:
                geom.conaffinity = CONTAINER_WALL_AFFINITY | FINGER_CONTACT_BIT
    model = spec.compile()
    _add_home(model, config)
    return model


def _add_home(model: mujoco.MjModel, config: EnvConfig) -> None:
    """Check the `home` pose fits the joint ranges (the keyframe itself lives in the config)."""
    lo, hi = model.jnt_range[:6, 0], model.jnt_range[:6, 1]
    q = np.asarray(config.home_qpos)
    if np.any(q < lo) or np.any(q > hi):
        raise ValueError(f"home_qpos {q.tolist()} outside joint ranges {model.jnt_range[:6].tolist()}")


@dataclasses.dataclass(frozen=True)
class ModelIds:
    """Indices into the model's arrays for the parts the env uses (plain ints / tuples, hashable)."""

    arm_joints: tuple[int, ...]
    arm_qpos: tuple[int, ...]
    arm_dof: tuple[int, ...]
    finger_qpos: tuple[int, ...]
    finger_dof: tuple[int, ...]
    cube_qpos: int  # first of 7 (pos xyz, quat wxyz)
    cube_dof: int  # first of 6
    cube_body: int
    cube_geom: int
    distractor_qpos: int  # first of 7 of the distractor's free joint; -1 without one (EnvConfig.distractor)
    pad_geoms: tuple[int, int]
    table_geom: int
    tcp_site: int
    flange_site: int
    pad_sites: tuple[int, int]
    arm_check_sites: tuple[int, ...]
    tcp_body: int
    containers: tuple[int, ...]  # mocap ids, in layout-slot order (cube_to_fixture: the fixture, then the container)
    container_bodies: tuple[int, ...]
    force_sensor_adr: int
    arm_geoms: tuple[int, ...]  # arm collision capsules + gripper housing: the table-clearance check
    nu: int


def model_ids(model: mujoco.MjModel, check_sites: tuple[str, ...] = ("elbow", "wrist")) -> ModelIds:
    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def sid(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if i < 0:
            raise KeyError(f"site {name!r} not in model")
        return i

    def gid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    containers, bodies = [], []
    fixture = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "fixture") >= 0
    for name in ("fixture", "container") if fixture else ("container", "container_b"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b >= 0:
            containers.append(int(model.body_mocapid[b]))
            bodies.append(b)
    cube_j = jid("cube")
    force = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "flange_force")
    return ModelIds(
        arm_joints=tuple(jid(n) for n in ARM_JOINTS),
        arm_qpos=tuple(int(model.jnt_qposadr[jid(n)]) for n in ARM_JOINTS),
        arm_dof=tuple(int(model.jnt_dofadr[jid(n)]) for n in ARM_JOINTS),
        finger_qpos=tuple(int(model.jnt_qposadr[jid(n)]) for n in FINGER_JOINTS),
        finger_dof=tuple(int(model.jnt_dofadr[jid(n)]) for n in FINGER_JOINTS),
        cube_qpos=int(model.jnt_qposadr[cube_j]),
        cube_dof=int(model.jnt_dofadr[cube_j]),
        cube_body=int(model.jnt_bodyid[cube_j]),
        cube_geom=gid("cube"),
        distractor_qpos=int(model.jnt_qposadr[jid("distractor")]) if jid("distractor") >= 0 else -1,
        pad_geoms=(gid("left_pad"), gid("right_pad")),
        table_geom=gid("table"),
        tcp_site=sid("tcp"),
        flange_site=sid("flange"),
        pad_sites=(sid("left_pad"), sid("right_pad")),
        arm_check_sites=tuple(sid(n) for n in check_sites),
        tcp_body=int(model.site_bodyid[sid("tcp")]),
        containers=tuple(containers),
        container_bodies=tuple(bodies),
        force_sensor_adr=int(model.sensor_adr[force]),
        arm_geoms=_arm_geoms(model),
        nu=int(model.nu),
    )


DISTRACTOR_RGBA = (0.80, 0.12, 0.10, 1.0)  # red: the wrong object beside the green cube


def _add_distractor(spec: mujoco.MjSpec) -> None:
    """A red twin of the cube (same size, mass, friction and contacts) on its own free joint, added last so every
    other joint keeps its qpos address; the layout places it at reset (`Racer3PickPlace.reset_to_layout`)."""
    cube = spec.geom("cube")
    spec.add_material(name="distractor_red", rgba=list(DISTRACTOR_RGBA))
    body = spec.worldbody.add_body(name="distractor", pos=[0.30, 0.15, 0.165])
    body.add_freejoint(name="distractor")
    body.add_geom(name="distractor", type=mujoco.mjtGeom.mjGEOM_BOX, size=cube.size, mass=cube.mass,
                  material="distractor_red", contype=cube.contype, conaffinity=cube.conaffinity, condim=cube.condim,
                  friction=cube.friction, priority=cube.priority)


def _arm_geoms(model: mujoco.MjModel) -> tuple[int, ...]:
    """Collision geoms (group 3) of link2..link6 and the boxes/cylinders of the gripper housing.

    link1 turns about the vertical J1 axis behind the table's edge and cannot reach the table.
    """
    names = {f"link{i}" for i in range(2, 7)}
    out = []
    for g in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))
        if body in names and model.geom_group[g] == 3:
            out.append(g)
        elif body == "hande" and model.geom_type[g] in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER):
            out.append(g)
    return tuple(out)


def load_layouts(task: str, split: str = "evaluation") -> np.ndarray:
    """A fixed layout set of `task`: float32 [N, F] (see `irr_jax.envs.layouts`). split "evaluation" / "evaluation200"
    (50 / 200: report a final policy once) or "validation" / "validation100" (50 / 100: tuning and selection)."""
    from irr_jax.envs.layouts import SPLITS

    if split not in SPLITS:
        raise ValueError(f"unknown layout split {split!r}; choose one of {sorted(SPLITS)}")
    path = ASSET_DIR / SPLITS[split][0]
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: run scripts/make_layouts.py --split {split}")
    table = json.loads(path.read_text())
    if task not in table:
        raise KeyError(f"no {split} layouts for task {task!r}; have {sorted(table)}")
    return np.asarray(table[task]["layouts"], np.float32)


def load_eval_layouts(task: str) -> np.ndarray:
    """The fixed evaluation layouts of `task`: float32 [50, F] (`load_layouts(task, "evaluation")`)."""
    return load_layouts(task, "evaluation")

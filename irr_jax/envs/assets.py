"""Loading the Racer 3 cell from `assets/racer3/` and naming its parts.

`load_model` assembles scene + robot + gripper with `mujoco.MjSpec` (the Hand-E is attached at the `flange`
site), applies the physics options of an `EnvConfig` and returns a compiled `mujoco.MjModel`.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import warnings

import mujoco
import numpy as np

from irr_jax.envs.config import EnvConfig

ASSET_DIR = pathlib.Path(__file__).resolve().parents[2] / "assets" / "racer3"
if not ASSET_DIR.exists():  # installed as a wheel: assets shipped inside the package
    ASSET_DIR = pathlib.Path(__file__).resolve().parent / "assets" / "racer3"

SCENES = {"cube_to_container": "scene.xml", "cube_to_target_container": "scene_two_containers.xml"}
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINTS = ("left_finger", "right_finger")


def load_model(config: EnvConfig | None = None) -> mujoco.MjModel:
    """Compile the cell for `config.task` with its timestep, solver iterations and contact options."""
    config = (config or EnvConfig()).validate()
    scene = ASSET_DIR / SCENES[config.task]
    if not scene.exists():
        raise FileNotFoundError(f"scene file {scene} not found (asset dir {ASSET_DIR})")
    spec = mujoco.MjSpec.from_file(str(scene))
    gripper = mujoco.MjSpec.from_file(str(ASSET_DIR / "hande.xml"))
    spec.option.timestep = config.sim_dt
    spec.option.iterations = config.solver_iterations
    spec.option.ls_iterations = config.solver_ls_iterations
    spec.option.impratio = config.impratio
    # An empty prefix keeps the documented names (left_finger, tcp, ...); MuJoCo warns that such a spec may
    # not round-trip through XML, which load_model never does, so that one warning is silenced.
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: None)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
            spec.attach(gripper, site=spec.site("flange"), prefix="")
            model = spec.compile()
    finally:
        mujoco.set_mju_user_warning(previous)
    if config.finger_container_contacts:
        for g in range(model.ngeom):
            if model.geom_conaffinity[g] == 4:
                model.geom_conaffinity[g] = 5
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
    pad_geoms: tuple[int, int]
    table_geom: int
    tcp_site: int
    flange_site: int
    pad_sites: tuple[int, int]
    arm_check_sites: tuple[int, ...]
    tcp_body: int
    containers: tuple[int, ...]  # mocap ids, in task-target order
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
    for name in ("container", "container_b"):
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


def load_eval_layouts(task: str) -> np.ndarray:
    """The fixed evaluation layouts of `task`: float32 [50, F] (see `irr_jax.envs.layouts`)."""
    path = ASSET_DIR / "eval_layouts.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: run scripts/make_eval_layouts.py")
    table = json.loads(path.read_text())
    if task not in table:
        raise KeyError(f"no evaluation layouts for task {task!r}; have {sorted(table)}")
    return np.asarray(table[task]["layouts"], np.float32)

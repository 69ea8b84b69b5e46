"""The assets: names, kinematics of the Comau data, gripper, camera, geom classes."""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np
import pytest

from irr_jax.envs.assets import ASSET_DIR, load_model, model_ids
from irr_jax.envs.config import JOINT_RANGE, EnvConfig


@pytest.fixture(scope="module")
def model():
    return load_model(EnvConfig())


def _site(model, data, name):
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)].copy()


def test_files_exist():
    for f in ("racer3.xml", "hande.xml", "scene.xml", "scene_two_containers.xml", "README.md",
              "eval_layouts.json"):
        assert (ASSET_DIR / f).exists(), f


def _named(m, obj, name):
    return mujoco.mj_name2id(m, obj, name) >= 0


@pytest.mark.parametrize("scene", ["scene.xml", "scene_two_containers.xml"])
def test_scene_files_are_the_whole_model(scene):
    """Each scene file alone (as MuJoCo's viewer opens it) is the whole cell: arm, Hand-E, camera; and it is the
    model the env compiles (load_model only sets the config's options)."""
    m = mujoco.MjModel.from_xml_path(str(ASSET_DIR / scene))
    assert _named(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    assert _named(m, mujoco.mjtObj.mjOBJ_JOINT, "left_finger") and _named(m, mujoco.mjtObj.mjOBJ_JOINT, "right_finger")
    assert _named(m, mujoco.mjtObj.mjOBJ_CAMERA, "third_person")
    assert _named(m, mujoco.mjtObj.mjOBJ_SENSOR, "flange_force")
    assert m.nu == 8 and m.njnt == 9  # 6 arm joints + 2 fingers + the cube's free joint
    task = "cube_to_container" if scene == "scene.xml" else "cube_to_target_container"
    env_model = load_model(EnvConfig(task=task, sim_dt=m.opt.timestep, solver_iterations=int(m.opt.iterations),
                                     solver_ls_iterations=int(m.opt.ls_iterations), impratio=float(m.opt.impratio)))
    assert bytes(env_model.names) == bytes(m.names)
    for field in ("body_pos", "body_quat", "body_mass", "geom_size", "geom_pos", "geom_conaffinity", "jnt_range",
                  "actuator_gainprm", "cam_pos"):
        np.testing.assert_array_equal(getattr(env_model, field), getattr(m, field), err_msg=field)


def test_arm_file_carries_the_gripper_and_gripper_file_compiles_alone():
    arm = mujoco.MjModel.from_xml_path(str(ASSET_DIR / "racer3.xml"))
    assert arm.njnt == 8 and arm.nu == 8 and _named(arm, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    hand = mujoco.MjModel.from_xml_path(str(ASSET_DIR / "hande.xml"))
    assert hand.njnt == 2 and hand.nu == 2


SCENE_FILES = ("scene.xml", "scene_two_containers.xml", "scene_fixture.xml")


@pytest.mark.parametrize("where", ["repo_root", "elsewhere"])
def test_scene_files_load_by_relative_path_from_any_folder(where, tmp_path, monkeypatch):
    """Issue 46 point 8: a relative path (as a user types it) works from the repository root and from another
    folder; the gripper's actuators stay after the arm's, so ctrl is [joint1..joint6, left_finger, right_finger]."""
    monkeypatch.chdir(ASSET_DIR.parents[1] if where == "repo_root" else tmp_path)
    for scene in SCENE_FILES:
        m = mujoco.MjModel.from_xml_path(os.path.relpath(ASSET_DIR / scene))
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
        assert names == [f"joint{i}" for i in range(1, 7)] + ["left_finger", "right_finger"], (scene, names)
        assert _named(m, mujoco.mjtObj.mjOBJ_SITE, "tcp"), scene


def test_finger_container_contacts_option():
    off, on = load_model(EnvConfig()), load_model(EnvConfig(finger_container_contacts=True))
    wall = mujoco.mj_name2id(off, mujoco.mjtObj.mjOBJ_GEOM, "container_n")
    pad = mujoco.mj_name2id(off, mujoco.mjtObj.mjOBJ_GEOM, "left_pad")
    touches = lambda m: bool(m.geom_contype[pad] & m.geom_conaffinity[wall]) or bool(
        m.geom_contype[wall] & m.geom_conaffinity[pad])
    assert not touches(off) and touches(on)
    cube = mujoco.mj_name2id(off, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    assert off.geom_contype[cube] & off.geom_conaffinity[wall]  # the cube touches the walls either way


def test_flange_and_joint_origins_at_calibration_pose(model):
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    np.testing.assert_allclose(_site(model, d, "flange"), [0.43594, 0.0, 0.685], atol=1e-6)
    expected = {"joint1": (0, 0, 0), "joint2": (0.05, 0, 0.365), "joint3": (0.05, 0, 0.635),
                "joint4": (0.05, 0, 0.685), "joint5": (0.35594, 0, 0.685), "joint6": (0.35594, 0, 0.685)}
    axes = {"joint1": (0, 0, -1), "joint2": (0, 1, 0), "joint3": (0, -1, 0), "joint4": (-1, 0, 0),
            "joint5": (0, 1, 0), "joint6": (-1, 0, 0)}
    for name, pos in expected.items():
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        np.testing.assert_allclose(d.xanchor[j], pos, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(d.xaxis[j], axes[name], atol=1e-6, err_msg=name)


def test_tcp_is_156_5_mm_along_tool_axis(model):
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    np.testing.assert_allclose(_site(model, d, "tcp") - _site(model, d, "flange"), [0.1565, 0, 0], atol=1e-6)


def test_joint_ranges_and_fingers(model):
    for i in range(6):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i + 1}")
        np.testing.assert_allclose(model.jnt_range[j], JOINT_RANGE[i], atol=1e-5)
    for name in ("left_finger", "right_finger"):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
        np.testing.assert_allclose(model.jnt_range[j], [0.0, 0.025])
    assert math.isclose(math.degrees(JOINT_RANGE[1][0]), -95) and math.isclose(math.degrees(JOINT_RANGE[2][1]), 90)


def test_fingers_open_to_50_mm(model):
    d = mujoco.MjData(model)
    ids = model_ids(model)
    d.qpos[list(ids.finger_qpos)] = 0.025
    mujoco.mj_kinematics(model, d)
    gap = np.linalg.norm(d.geom_xpos[ids.pad_geoms[0]] - d.geom_xpos[ids.pad_geoms[1]]) - 2 * 0.004
    assert gap == pytest.approx(0.050, abs=1e-6)


def test_camera(model):
    c = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "third_person")
    assert c >= 0 and model.cam_fovy[c] == pytest.approx(43.0)


def test_visual_and_collision_classes(model):
    ids = model_ids(model)
    for g in range(model.ngeom):
        if model.geom_group[g] == 2:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
    # contact-capable geoms: cube, pads, table, container rims (all but the pads/cube/table are group 3)
    for g in ids.pad_geoms:
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_group[g] == 3
    assert model.nmat >= 1  # mjx.ray needs a material


def test_two_container_scene_and_task_check():
    m = load_model(EnvConfig(task="cube_to_target_container"))
    assert len(model_ids(m).containers) == 2
    with pytest.raises(ValueError, match="unknown task"):
        load_model(EnvConfig(task="stack_cubes"))  # type: ignore[arg-type]

"""The assets: names, kinematics of the Comau data, gripper, camera, geom classes."""

from __future__ import annotations

import math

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


def test_robot_only_file_compiles_alone():
    m = mujoco.MjModel.from_xml_path(str(ASSET_DIR / "racer3.xml"))
    assert m.njnt == 6 and m.nu == 6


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

"""The JAX renderer: known-answer scenes, shading, segmentation ids, randomization, batching, MuJoCo parity."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from irr_jax.envs.randomize import RandomizationConfig, geom_slots, sample_params
from irr_jax.envs.render import make_renderer

SCENE = """
<mujoco>
  <asset><material name="m" rgba="1 1 1 1"/></asset>
  <worldbody>
    <light name="sun" directional="true" dir="{ldir}" diffuse="0.6 0.6 0.6" ambient="0.2 0.2 0.2"
           castshadow="false"/>
    <camera name="cam" pos="0 0 0" xyaxes="1 0 0 0 1 0" fovy="{fovy}"/>
    {body}
  </worldbody>
  <visual><headlight active="0"/></visual>
</mujoco>
"""


def _render(body, ldir="0 0 -1", fovy=40, size=64, **opt):
    m = mujoco.MjModel.from_xml_string(SCENE.format(body=body, ldir=ldir, fovy=fovy))
    r = make_renderer(m, "cam", size, size, **opt)
    d = mjx.make_data(mjx.put_model(m, impl="jax"))
    return jax.tree.map(np.asarray, jax.jit(r)(d)), m


def test_sphere_silhouette_radius():
    dist, rad, fovy, size = 2.0, 0.3, 40.0, 96
    out, _ = _render(f'<geom type="sphere" size="{rad}" pos="0 0 -{dist}" material="m"/>', fovy=fovy, size=size)
    expected = math.tan(math.asin(rad / dist)) / math.tan(math.radians(fovy) / 2) * size / 2
    measured = math.sqrt((out["segmentation"] >= 0).sum() / math.pi)
    assert measured == pytest.approx(expected, abs=0.5)
    centre = out["depth"][size // 2, size // 2]
    assert centre == pytest.approx(dist - rad, abs=2e-3)  # axial depth of the near pole (pixel centre offset)


def test_box_visible_faces():
    # face-on: one face, one shade; seen from a corner direction: three faces with three shades
    out, _ = _render('<geom type="box" size="0.2 0.2 0.2" pos="0 0 -2" material="m"/>', ldir="0.3 -0.5 -0.8")
    colours = np.unique(out["rgb"][out["segmentation"] >= 0].reshape(-1, 3), axis=0)
    assert len(colours) == 1
    out, _ = _render('<geom type="box" size="0.2 0.2 0.2" pos="0 0 -2" euler="35.26 0 45" material="m"/>',
                     ldir="0.3 -0.5 -0.8")
    colours, counts = np.unique(out["rgb"][out["segmentation"] >= 0].reshape(-1, 3), axis=0, return_counts=True)
    assert (counts > 20).sum() == 3


def test_shading_monotone_in_light_angle():
    values = []
    for angle in np.linspace(0, 80, 6):  # light tilts away from the plane's normal (facing the camera)
        a = math.radians(angle)
        out, _ = _render('<geom type="box" size="1 1 0.01" pos="0 0 -2" material="m"/>',
                         ldir=f"{math.sin(a)} 0 {-math.cos(a)}")
        values.append(int(out["rgb"][32, 32, 0]))
    assert all(x >= y for x, y in zip(values, values[1:], strict=False)) and values[0] > values[-1]


def test_primitives_depth_and_ids():
    body = ('<geom name="cap" type="capsule" size="0.1 0.2" pos="-0.5 0 -2" material="m"/>'
            '<geom name="cyl" type="cylinder" size="0.15 0.1" pos="0.5 0 -2" material="m"/>'
            '<geom name="ell" type="ellipsoid" size="0.1 0.2 0.1" pos="0 0.5 -2" material="m"/>')
    out, m = _render(body, size=128)
    ids = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("cap", "cyl", "ell")}
    assert set(np.unique(out["segmentation"])) == ids | {-1}
    cyl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "cyl")
    # the cylinder's flat cap faces the camera at depth 2 - 0.1; off-axis, part of its side shows behind it
    d = out["depth"][out["segmentation"] == cyl]
    assert np.median(d) == pytest.approx(1.9, abs=1e-4) and d.min() >= 1.9 - 1e-4 and d.max() <= 2.1 + 1e-4


@pytest.fixture(scope="module")
def cell(env):
    r = make_renderer(env.mj_model, "third_person", 64, 64)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 2))
    return r, state.pipeline_state.data


def test_cell_segmentation_ids_and_batch(env, cell):
    r, data = cell
    traces = []

    def f(d):
        traces.append(1)
        return r(d)

    fj = jax.jit(jax.vmap(f))
    batch = jax.tree.map(np.asarray, fj(data))
    fj(jax.tree.map(jnp.copy, data))  # same shapes: no retrace
    assert len(traces) == 1
    single = jax.tree.map(np.asarray, jax.jit(r)(jax.tree.map(lambda x: x[1], data)))
    # batched and single renders agree up to float32 rounding of the fused arithmetic
    same = batch["segmentation"][1] == single["segmentation"]
    assert same.mean() >= 0.999
    np.testing.assert_allclose(batch["depth"][1][same], single["depth"][same], atol=1e-4)
    assert np.abs(batch["rgb"][1][same].astype(int) - single["rgb"][same]).max() <= 1
    seg = batch["segmentation"]
    visible = set(r.geoms.tolist())
    assert set(np.unique(seg)) - {-1} <= visible
    cube = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    assert (seg == cube).any() and not (seg == env.ids.pad_geoms[0]).any()  # collision-only pads invisible


def test_randomization_changes_only_what_it_should(env, cell):
    r, data = cell
    render = jax.jit(r)  # one compile: SceneParams is a pytree of the same structure whatever it holds
    d = jax.tree.map(lambda x: x[0], data)
    slots = geom_slots(r, env.mj_model)
    base = r.default_params()
    plain = jax.tree.map(np.asarray, render(d, base))
    colours = sample_params(jax.random.PRNGKey(1), base, RandomizationConfig(object_color_std=0.2), slots)
    out = jax.tree.map(np.asarray, render(d, colours))
    np.testing.assert_array_equal(out["segmentation"], plain["segmentation"])
    np.testing.assert_array_equal(out["depth"], plain["depth"])
    cube = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    table = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    on_cube, on_table = plain["segmentation"] == cube, plain["segmentation"] == table
    assert (out["rgb"][on_cube] != plain["rgb"][on_cube]).any()
    np.testing.assert_array_equal(out["rgb"][on_table], plain["rgb"][on_table])
    lights = sample_params(jax.random.PRNGKey(1), base, RandomizationConfig(light_intensity_range=(0.5, 0.6)), slots)
    dim = jax.tree.map(np.asarray, render(d, lights))
    np.testing.assert_array_equal(dim["segmentation"], plain["segmentation"])
    assert dim["rgb"][on_table].mean() < plain["rgb"][on_table].mean()
    view = sample_params(jax.random.PRNGKey(1), base, RandomizationConfig(camera_pos_std=0.05), slots)
    assert not np.array_equal(np.asarray(render(d, view)["depth"]), plain["depth"])
    same = sample_params(jax.random.PRNGKey(1), base, RandomizationConfig(camera_pos_std=0.05), slots)
    np.testing.assert_array_equal(np.asarray(same.cam_offset), np.asarray(view.cam_offset))  # same key, same scene
    assert sample_params(jax.random.PRNGKey(1), base, RandomizationConfig(), slots) is base


def test_parity_with_mujoco_renderer(env, env_step, env_reset, eval_layouts):
    """Per-pixel geom-id agreement >= 99.9 % over the frames; depth within 0.5 mm at the 95th percentile where both
    see a geom.

    The residual disagreement is at silhouette edges (one pixel, sampled at different sub-pixel positions)
    and MuJoCo's 24-bit depth buffer quantization (~1e-5 m at 1.3 m with znear 9 mm).
    """
    from irr_jax.policies import scripted_expert

    r = make_renderer(env.mj_model, "third_person", 224, 224)
    render = jax.jit(r)
    policy = jax.jit(lambda s: scripted_expert(env.policy_obs(s), jax.random.PRNGKey(0))[0])
    s = env_reset(eval_layouts[1], jax.random.PRNGKey(0))
    states = []
    for t in range(12):
        s = env_step(s, policy(s))
        if t % 4 == 3:
            states.append(s)
    m = env.mj_model
    md = mujoco.MjData(m)
    agree, errors = [], []
    with mujoco.Renderer(m, 224, 224) as mr:
        for s in states:
            d = s.pipeline_state.data
            md.qpos[:], md.mocap_pos[:], md.mocap_quat[:] = np.asarray(d.qpos), np.asarray(d.mocap_pos), \
                np.asarray(d.mocap_quat)
            mujoco.mj_forward(m, md)
            mr.enable_segmentation_rendering()
            mr.update_scene(md, "third_person")
            seg = mr.render()
            mr.disable_segmentation_rendering()
            mr.enable_depth_rendering()
            mr.update_scene(md, "third_person")
            depth = mr.render()
            mr.disable_depth_rendering()
            ref = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
            ours = jax.tree.map(np.asarray, render(d))
            agree.append((ours["segmentation"] == ref).mean())
            both = (ref >= 0) & (ours["segmentation"] >= 0)
            errors.append(np.abs(ours["depth"][both] - depth[both]))
    assert np.mean(agree) >= 0.999 and min(agree) >= 0.998, agree
    assert np.quantile(np.concatenate(errors), 0.95) <= 5e-4


def _mujoco_rgb_and_seg(m, d, size):
    """MuJoCo's own renderer (OSMesa here) on the state in mjx.Data d: rgb uint8 [size, size, 3], geom ids."""
    md = mujoco.MjData(m)
    md.qpos[:], md.mocap_pos[:], md.mocap_quat[:] = np.asarray(d.qpos), np.asarray(d.mocap_pos), \
        np.asarray(d.mocap_quat)
    mujoco.mj_forward(m, md)
    with mujoco.Renderer(m, size, size) as mr:
        mr.update_scene(md, "third_person")
        rgb = mr.render().copy()
        mr.enable_segmentation_rendering()
        mr.update_scene(md, "third_person")
        seg = mr.render()
    return rgb, np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)


def test_env_observation_carries_image(eval_layouts):
    """The image in the observation is the camera image of that state, checked against MuJoCo's own renderer
    (an independent implementation): closer to MuJoCo's image of the same state than of another layout's, and
    the pixels where MuJoCo sees the cube are the cube's green."""
    from irr_jax.envs import make

    size = 48
    env = make("cube_to_container", render=True, render_size=size)
    assert env.observation_size == {"state": (24,), "image": (size, size, 3)}
    reset = jax.jit(env.reset_to_layout)
    states = [reset(eval_layouts[i], jax.random.PRNGKey(0)) for i in (0, 7)]
    refs = [_mujoco_rgb_and_seg(env.mj_model, s.pipeline_state.data, size) for s in states]
    cube = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    moved = refs[0][1] != refs[1][1]  # pixels where the two layouts differ (cube, container)
    assert moved.sum() >= 20
    for i, s in enumerate(states):
        img = np.asarray(s.obs["image"])
        assert img.shape == (size, size, 3) and img.dtype == np.uint8
        assert np.abs(img.astype(float) - refs[i][0].astype(float)).mean() < 20.0  # grey levels, whole image
        err = [np.abs(img[moved].astype(float) - ref[moved].astype(float)).mean() for ref, _ in refs]
        assert err[i] < 0.5 * err[1 - i], err  # it is this state's image, not another's
        seen = refs[i][1] == cube
        assert seen.sum() >= 2
        px = img[seen].astype(int)
        assert np.all((px[:, 1] > px[:, 0]) & (px[:, 1] > px[:, 2]))  # the cube is green where MuJoCo sees it
    with pytest.raises(ValueError, match="rendering is off"):
        make("cube_to_container").render(states[0])


def test_annotated_frames_draw_the_score_bar_and_the_window():
    from irr_jax.envs.video import BAR_PX, annotate_frames

    frames = np.full((3, 8, 10, 3), 90, np.uint8)
    out = annotate_frames(frames, np.array([0.0, 0.25, 0.8]), np.array([False, False, True]), scale=4,
                          caption="success, r_T=0.80")
    assert out.shape == (3, 8 * 4 + BAR_PX, 40, 3) and out.dtype == np.uint8
    bar_row = out[:, 8 * 4 + BAR_PX // 2]  # the middle row of each bar
    filled = (bar_row != 0).any(-1).sum(-1)
    np.testing.assert_array_equal(filled, [0, 10, 32])  # round(score * width)
    assert tuple(bar_row[2, 0]) == (60, 200, 60) and tuple(bar_row[1, 0]) == (230, 140, 40)  # >= 0.5 green
    assert tuple(out[2, 0, 20]) == (255, 220, 0) and tuple(out[1, 0, 20]) == (90, 90, 90)  # the window's border
    with pytest.raises(ValueError, match="scores and window"):
        annotate_frames(frames, np.zeros(2), np.zeros(3, bool))

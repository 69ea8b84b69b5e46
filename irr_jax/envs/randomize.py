"""Domain randomization for the seed's RQ4 (lighting, viewpoint, object appearance, spatial arrangement).

`sample_params(rng, base, config, renderer)` is a pure function of its key: it perturbs the renderer's
`SceneParams` (light direction and intensity, camera position and orientation, the colours of the object,
the containers and the table) and nothing else. Spatial arrangement is randomized by the placement protocol
(`irr_jax.envs.layouts`). The default `RandomizationConfig()` changes nothing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from irr_jax.envs.randomize_config import RandomizationConfig
from irr_jax.envs.render import Renderer, SceneParams


def _geoms_of_bodies(m: mujoco.MjModel, prefixes: tuple[str, ...]) -> np.ndarray:
    out = []
    for g in range(m.ngeom):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
        if body.startswith(prefixes):
            out.append(g)
    return np.asarray(out, np.int32)


def geom_slots(renderer: Renderer, m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Renderer slots (indices into SceneParams.geom_rgb) of the object, containers and table."""
    def slots(geoms):
        return np.asarray([i for i, g in enumerate(renderer.geoms) if g in set(geoms.tolist())], np.int32)

    table = np.asarray([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("table", "table_body")])
    return {"object": slots(_geoms_of_bodies(m, ("cube",))),
            "containers": slots(_geoms_of_bodies(m, ("container", "fixture"))),
            "table": slots(table[table >= 0])}


def sample_params(rng: jax.Array, base: SceneParams, config: RandomizationConfig,
                  slots: dict[str, np.ndarray]) -> SceneParams:
    """Perturbed scene parameters (same key, same scene). `slots` from `geom_slots`."""
    if config.is_identity:
        return base
    k = jax.random.split(rng, 8)
    nl = base.light_dir.shape[0]
    tilt = config.light_dir_std * jax.random.normal(k[0], (nl, 3))
    light_dir = base.light_dir + tilt * jnp.linalg.norm(base.light_dir, axis=-1, keepdims=True)
    lo, hi = config.light_intensity_range
    gain = jax.random.uniform(k[1], (), minval=lo, maxval=hi)
    rgb = base.geom_rgb
    obj = jnp.concatenate([slots["object"], slots["containers"]])
    if obj.size:
        rgb = rgb.at[obj].add(config.object_color_std * jax.random.normal(k[2], (obj.size, 3)))
    if slots["table"].size:  # one shift for the whole table (top and body)
        rgb = rgb.at[slots["table"]].add(config.table_color_std * jax.random.normal(k[3], (1, 3)))
    return SceneParams(
        geom_rgb=jnp.clip(rgb, 0.0, 1.0), light_dir=light_dir, light_diffuse=base.light_diffuse * gain,
        ambient=base.ambient * gain,
        cam_offset=base.cam_offset + config.camera_pos_std * jax.random.normal(k[4], (3,)),
        cam_rotvec=base.cam_rotvec + config.camera_rot_std * jax.random.normal(k[5], (3,)))

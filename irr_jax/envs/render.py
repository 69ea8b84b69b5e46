"""A pure-JAX ray-casting renderer for the primitive-geom cell: RGB, depth and segmentation per env.

    renderer = make_renderer(mj_model, "third_person", 224, 224, shadows=True)
    out = renderer(mjx_data)                 # {"rgb": uint8 [H, W, 3], "depth": f32 [H, W], "segmentation": i32}
    outs = jax.vmap(renderer)(batched_data)  # a batch of envs

One primary ray per pixel is intersected analytically with every visible geom (groups 0-2, alpha > 0; plane,
box, sphere, capsule, cylinder, ellipsoid); the nearest hit gives the geom id (-1 for background) and the depth
(distance along the camera's viewing axis, in metres, like MuJoCo's depth buffer; the far plane for
background). Shading: material or geom colour x (ambient + Lambert diffuse of each light + the headlight),
a hard shadow ray toward the lights that cast shadows (`shadows=True`), and a checker texture on planes whose
material has one (`texture=True`). Geom poses come from `FrameModel` (qpos + mocap), so the image is
consistent on both physics backends.

Domain randomization (seed RQ4) enters as a `SceneParams` pytree: `default_params()` reproduces the model;
`irr_jax.envs.randomize.sample_params(rng, base, config)` perturbs it. The renderer takes it as an argument.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from irr_jax.envs import raycast
from irr_jax.envs.fk import FrameModel, quat_to_mat_np
from irr_jax.envs.raycast import BIG, PLANE, SUPPORTED


@struct.dataclass
class SceneParams:
    """What domain randomization may change (all arrays; defaults = the model)."""

    geom_rgb: jax.Array  # [G, 3] colour of each rendered geom
    light_dir: jax.Array  # [L, 3] direction each light shines (world)
    light_diffuse: jax.Array  # [L, 3]
    ambient: jax.Array  # [3] total ambient (lights + headlight)
    cam_offset: jax.Array  # [3] m, camera position offset (world)
    cam_rotvec: jax.Array  # [3] rad, camera orientation perturbation (camera frame)

    def rigid_camera(self) -> SceneParams:
        """These params with the camera-pose jitter removed (light and colours kept): a camera bolted to a body,
        such as the wrist camera on the gripper, does not move with the sitting's camera jitter. Batched params
        stay batched."""
        return self.replace(cam_offset=jnp.zeros_like(self.cam_offset), cam_rotvec=jnp.zeros_like(self.cam_rotvec))


def _geom_colors(m: mujoco.MjModel) -> np.ndarray:
    rgba = m.geom_rgba.copy()
    has = m.geom_matid >= 0
    rgba[has] = m.mat_rgba[m.geom_matid[has]]
    return rgba


def _checker(m: mujoco.MjModel, g: int):
    """(rgb1, rgb2, cells per metre) of a builtin checker texture on geom g's material, or None."""
    mat = m.geom_matid[g]
    if mat < 0:
        return None
    tex = m.mat_texid[mat, int(mujoco.mjtTextureRole.mjTEXROLE_RGB)]
    if tex < 0:
        return None
    adr, w, h = m.tex_adr[tex], m.tex_width[tex], m.tex_height[tex]
    data = m.tex_data[adr: adr + w * h * m.tex_nchannel[tex]].reshape(h, w, -1)[..., :3] / 255.0
    c1, c2 = data[0, 0], data[0, w // 2] if w > 1 else data[0, 0]
    return c1, c2, float(m.mat_texrepeat[mat, 0])


class Renderer:
    """Compiled description of what to draw; call it on an `mjx.Data` (or vmap it over a batch)."""

    def __init__(self, m: mujoco.MjModel, camera: str | int, height: int, width: int, shadows: bool = True,
                 texture: bool = True, groups: tuple[int, ...] = (0, 1, 2), unroll: bool = False):
        cam = camera if isinstance(camera, int) else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if not 0 <= cam < m.ncam:
            raise ValueError(f"camera {camera!r} not in the model (cameras: "
                             f"{[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]})")
        if height < 1 or width < 1:
            raise ValueError(f"image size must be positive, got {height} x {width}")
        rgba = _geom_colors(m)
        vis = [g for g in range(m.ngeom) if m.geom_group[g] in groups and rgba[g, 3] > 0]
        bad = [g for g in vis if int(m.geom_type[g]) not in SUPPORTED]
        if bad:
            raise ValueError(f"geoms {bad} have types {[int(m.geom_type[g]) for g in bad]} this renderer cannot "
                             "draw (mesh, hfield, sdf)")
        self.height, self.width, self.shadows, self.texture = height, width, shadows, texture
        self.geoms = np.asarray(vis, np.int32)
        self.types = m.geom_type[self.geoms].copy()
        self.sizes = m.geom_size[self.geoms].astype(np.float32)
        self.rgb = rgba[self.geoms, :3].astype(np.float32)
        self.checker = [_checker(m, g) if texture else None for g in self.geoms]
        # slots grouped by geom type (each group is one loop over geoms with one intersection routine)
        self.groups = [(int(t), np.flatnonzero(self.types == t).astype(np.int32)) for t in np.unique(self.types)]
        self.unroll = bool(unroll)  # geoms unrolled in Python (one fused kernel on a GPU) instead of fori_loops
        self.frames = FrameModel(m)
        self.cam_body, self.cam_pos = int(m.cam_bodyid[cam]), m.cam_pos[cam].astype(np.float32)
        self.cam_rot = quat_to_mat_np(m.cam_quat[cam]).astype(np.float32)
        self.tan = float(np.tan(np.deg2rad(m.cam_fovy[cam]) / 2))
        self.far = float(m.vis.map.zfar * m.stat.extent)
        self.headlight = m.vis.headlight.active > 0
        lights = np.where(m.light_active)[0] if hasattr(m, "light_active") else np.arange(m.nlight)
        self.light_dir = m.light_dir[lights].astype(np.float32)
        self.light_diffuse = m.light_diffuse[lights].astype(np.float32)
        self.light_shadow = m.light_castshadow[lights].astype(bool)
        self.ambient = (m.light_ambient[lights].sum(0) + (m.vis.headlight.ambient if self.headlight else 0))
        self.head_diffuse = np.asarray(m.vis.headlight.diffuse if self.headlight else np.zeros(3), np.float32)
        # pixel grid (camera frame, un-normalised: z = -1 so the hit parameter is the axial depth)
        aspect = width / height
        xs = ((np.arange(width) + 0.5) / width * 2 - 1) * self.tan * aspect
        ys = (1 - (np.arange(height) + 0.5) / height * 2) * self.tan
        gx, gy = np.meshgrid(xs, ys)
        self.rays_cam = (gx.reshape(-1).astype(np.float32), gy.reshape(-1).astype(np.float32))

    def default_params(self) -> SceneParams:
        return SceneParams(geom_rgb=jnp.asarray(self.rgb), light_dir=jnp.asarray(self.light_dir),
                           light_diffuse=jnp.asarray(self.light_diffuse),
                           ambient=jnp.asarray(self.ambient, jnp.float32), cam_offset=jnp.zeros(3),
                           cam_rotvec=jnp.zeros(3))

    def camera_pose(self, frames, params: SceneParams) -> tuple[jax.Array, jax.Array]:
        from irr_jax.envs.kinematics import so3_exp

        rb, pb = frames.xmat[self.cam_body], frames.xpos[self.cam_body]
        rot = rb @ self.cam_rot @ so3_exp(params.cam_rotvec)
        return pb + rb @ self.cam_pos + params.cam_offset, rot

    def __call__(self, d, params: SceneParams | None = None) -> dict[str, jax.Array]:
        params = self.default_params() if params is None else params
        fr = self.frames(d.qpos, d.mocap_pos, d.mocap_quat)
        origin, rot = self.camera_pose(fr, params)
        rc = self.rays_cam  # camera frame (x, y, -1): the hit parameter t is the axial depth
        dirs = tuple(rot[i, 0] * rc[0] + rot[i, 1] * rc[1] - rot[i, 2] for i in range(3))
        pos, mat = fr.geom_xpos[self.geoms], fr.geom_xmat[self.geoms]
        t_best, best = self._nearest(origin, dirs, pos, mat)
        hit = t_best < BIG
        point = tuple(origin[i] + t_best * dirs[i] for i in range(3))
        normal, base = self._surface(point, best, pos, mat, params.geom_rgb)
        facing = sum(normal[i] * dirs[i] for i in range(3)) > 0
        normal = tuple(jnp.where(facing, -n, n) for n in normal)  # face the camera
        base = self._textured(base, best, point, pos, mat)
        inv_len = jax.lax.rsqrt(sum(v * v for v in dirs))
        head = jnp.maximum(0.0, -sum(normal[i] * dirs[i] for i in range(3)) * inv_len)
        light = [params.ambient[c] + self.head_diffuse[c] * head for c in range(3)]
        for li in range(self.light_dir.shape[0]):
            to_light = -params.light_dir[li] / jnp.linalg.norm(params.light_dir[li])
            lambert = jnp.maximum(0.0, sum(normal[i] * to_light[i] for i in range(3)))
            if self.shadows and self.light_shadow[li]:
                o2 = tuple(point[i] + normal[i] * 1e-3 for i in range(3))
                lambert = jnp.where(self._occluded(o2, to_light, pos, mat), 0.0, lambert)
            light = [light[c] + params.light_diffuse[li, c] * lambert for c in range(3)]
        rgb = [jnp.where(hit, base[c] * light[c], 0.0) for c in range(3)]
        rgb = jnp.clip(jnp.floor(jnp.stack(rgb, -1) * 255.0 + 0.5), 0, 255).astype(jnp.uint8)
        h, w = self.height, self.width
        seg = jnp.where(hit, jnp.asarray(self.geoms)[best], -1)
        return {"rgb": rgb.reshape(h, w, 3), "depth": jnp.where(hit, t_best, self.far).reshape(h, w),
                "segmentation": seg.reshape(h, w).astype(jnp.int32)}

    # Each pass loops over the geoms of one type with lax.fori_loop: a loop body is its own fused kernel, so XLA
    # cannot fuse a long unrolled chain into every consumer and recompute it there (which it does on a CPU,
    # where an unrolled running minimum over 23 geoms cost 10x the arithmetic it needs).
    def _type_loop(self, body, carry):
        if self.unroll:
            for typ, slots in self.groups:
                for gi in slots:
                    carry = body(int(typ), int(gi), jnp.asarray(self.sizes[gi]), carry)
            return carry
        for typ, slots in self.groups:
            sizes, ids = jnp.asarray(self.sizes[slots]), jnp.asarray(slots)
            step = lambda k, c, typ=typ, sizes=sizes, ids=ids: body(int(typ), ids[k], sizes[k], c)
            carry = jax.lax.fori_loop(0, len(slots), step, carry)
        return carry

    @staticmethod
    def _to_local(v, p, r, point: bool):
        """A world point (minus the geom position p) or direction into the frame of rotation r: r^T (v - p)."""
        w = tuple(v[i] - p[i] for i in range(3)) if point else v
        return tuple(r[0, j] * w[0] + r[1, j] * w[1] + r[2, j] * w[2] for j in range(3))

    def _nearest(self, origin, dirs, pos, mat):
        """Primary rays from one origin: nearest t [P] and geom slot [P]."""
        def body(typ, gi, size, carry):
            t_best, best = carry
            r, p = mat[gi], pos[gi]
            t = raycast.intersect(typ, self._to_local(origin, p, r, True), self._to_local(dirs, p, r, False), size)
            closer = t < t_best
            return jnp.where(closer, t, t_best), jnp.where(closer, gi, best)

        return self._type_loop(body, (jnp.full(dirs[0].shape, BIG), jnp.zeros(dirs[0].shape, jnp.int32)))

    def _occluded(self, origins, to_light, pos, mat):
        """Shadow rays from each point toward one directional light: does any geom block it?"""
        def body(typ, gi, size, blocked):
            r, p = mat[gi], pos[gi]
            t = raycast.intersect(typ, self._to_local(origins, p, r, True), self._to_local(to_light, p, r, False),
                                  size)
            return blocked | (t < BIG)

        return self._type_loop(body, jnp.zeros(origins[0].shape, bool))

    def _surface(self, point, best, pos, mat, geom_rgb):
        """World unit normal and base colour of each pixel's hit: the winning geom's, selected geom by geom
        (elementwise; a gather by slot is an order of magnitude slower on a CPU)."""
        def body(typ, gi, size, carry):
            n, base = carry
            r, p = mat[gi], pos[gi]
            local = raycast.local_normal(typ, self._to_local(point, p, r, True), size)
            world = tuple(r[i, 0] * local[0] + r[i, 1] * local[1] + r[i, 2] * local[2] for i in range(3))
            mine = best == gi
            return (tuple(jnp.where(mine, world[i], n[i]) for i in range(3)),
                    tuple(jnp.where(mine, geom_rgb[gi, c], base[c]) for c in range(3)))

        zero = jnp.zeros_like(point[0])
        n, base = self._type_loop(body, ((zero, zero, zero + 1.0), (zero, zero, zero)))
        inv = jax.lax.rsqrt(sum(v * v for v in n) + 1e-18)
        return tuple(v * inv for v in n), base

    def _textured(self, base, best, point, pos, mat):
        for gi, chk in enumerate(self.checker):
            if chk is None or int(self.types[gi]) != PLANE:
                continue
            c1, c2, rep = chk
            local = self._to_local(point, pos[gi], mat[gi], True)
            cells = jnp.floor(local[0] * rep * 4) + jnp.floor(local[1] * rep * 4)
            even = jnp.mod(cells, 2) == 0
            mine = best == gi
            base = tuple(jnp.where(mine, base[c] * jnp.where(even, c1[c], c2[c]).astype(jnp.float32), base[c])
                         for c in range(3))
        return base


def make_renderer(mj_model: mujoco.MjModel, camera: str | int = "third_person", height: int = 224,
                  width: int = 224, **options) -> Renderer:
    """The renderer of `camera` at height x width (options: shadows, texture, groups)."""
    return Renderer(mj_model, camera, height, width, **options)

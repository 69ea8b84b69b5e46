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

from irr_jax.envs.fk import FrameModel, quat_to_mat_np

_BIG = 1e10
PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = (
    int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX))


@struct.dataclass
class SceneParams:
    """What domain randomization may change (all arrays; defaults = the model)."""

    geom_rgb: jax.Array  # [G, 3] colour of each rendered geom
    light_dir: jax.Array  # [L, 3] direction each light shines (world)
    light_diffuse: jax.Array  # [L, 3]
    ambient: jax.Array  # [3] total ambient (lights + headlight)
    cam_offset: jax.Array  # [3] m, camera position offset (world)
    cam_rotvec: jax.Array  # [3] rad, camera orientation perturbation (camera frame)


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
                 texture: bool = True, groups: tuple[int, ...] = (0, 1, 2)):
        cam = camera if isinstance(camera, int) else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if not 0 <= cam < m.ncam:
            raise ValueError(f"camera {camera!r} not in the model (cameras: "
                             f"{[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]})")
        if height < 1 or width < 1:
            raise ValueError(f"image size must be positive, got {height} x {width}")
        supported = (PLANE, BOX, SPHERE, CAPSULE, CYLINDER, ELLIPSOID)
        rgba = _geom_colors(m)
        vis = [g for g in range(m.ngeom) if m.geom_group[g] in groups and rgba[g, 3] > 0]
        bad = [g for g in vis if int(m.geom_type[g]) not in supported]
        if bad:
            raise ValueError(f"geoms {bad} have types {[int(m.geom_type[g]) for g in bad]} this renderer cannot "
                             "draw (mesh, hfield, sdf)")
        self.height, self.width, self.shadows, self.texture = height, width, shadows, texture
        self.geoms = np.asarray(vis, np.int32)
        self.types = m.geom_type[self.geoms].copy()
        self.sizes = m.geom_size[self.geoms].astype(np.float32)
        self.rgb = rgba[self.geoms, :3].astype(np.float32)
        self.checker = [_checker(m, g) if texture else None for g in self.geoms]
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
        self.rays_cam = np.stack([gx, gy, -np.ones_like(gx)], -1).reshape(-1, 3).astype(np.float32)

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
        dirs = jnp.asarray(self.rays_cam) @ rot.T  # [P, 3] world, axial length 1
        pos, mat = fr.geom_xpos[self.geoms], fr.geom_xmat[self.geoms]
        t_best, best, n_local = _intersect_all(origin[None], dirs, pos, mat, self.types, self.sizes)
        hit = t_best < _BIG
        seg = jnp.where(hit, jnp.asarray(self.geoms)[best], -1)
        depth = jnp.where(hit, t_best, self.far)
        normal = jnp.einsum("pij,pj->pi", mat[best], n_local)
        normal = normal / (jnp.linalg.norm(normal, axis=-1, keepdims=True) + 1e-9)
        normal = jnp.where(jnp.sum(normal * dirs, -1, keepdims=True) > 0, -normal, normal)  # face the camera
        point = origin[None] + t_best[:, None] * dirs
        base = params.geom_rgb[best]
        base = self._textured(base, best, point, pos, mat)
        light = params.ambient[None] + self.head_diffuse[None] * jnp.maximum(
            0.0, -jnp.sum(normal * (dirs / jnp.linalg.norm(dirs, axis=-1, keepdims=True)), -1, keepdims=True))
        for i in range(self.light_dir.shape[0]):
            to_light = -params.light_dir[i] / jnp.linalg.norm(params.light_dir[i])
            lambert = jnp.maximum(0.0, normal @ to_light)
            if self.shadows and self.light_shadow[i]:
                o2 = point + normal * 1e-3
                ts, _, _ = _intersect_all(o2, jnp.broadcast_to(to_light, o2.shape), pos, mat, self.types,
                                          self.sizes)
                lambert = jnp.where(ts < _BIG, 0.0, lambert)
            light = light + params.light_diffuse[i][None] * lambert[:, None]
        color = jnp.where(hit[:, None], base * light, jnp.zeros(3))
        rgb = jnp.clip(jnp.round(color * 255.0), 0, 255).astype(jnp.uint8)
        h, w = self.height, self.width
        return {"rgb": rgb.reshape(h, w, 3), "depth": depth.reshape(h, w).astype(jnp.float32),
                "segmentation": seg.reshape(h, w).astype(jnp.int32)}

    def _textured(self, base, best, point, pos, mat):
        for gi, chk in enumerate(self.checker):
            if chk is None or int(self.types[gi]) != PLANE:
                continue
            c1, c2, rep = chk
            local = jnp.einsum("ij,pj->pi", mat[gi].T, point - pos[gi])
            cells = jnp.floor(local[:, 0] * rep * 4) + jnp.floor(local[:, 1] * rep * 4)
            tex = jnp.where((jnp.mod(cells, 2) == 0)[:, None], jnp.asarray(c1), jnp.asarray(c2))
            base = jnp.where((best == gi)[:, None], base * tex.astype(jnp.float32), base)
        return base


def make_renderer(mj_model: mujoco.MjModel, camera: str | int = "third_person", height: int = 224,
                  width: int = 224, **options) -> Renderer:
    """The renderer of `camera` at height x width (options: shadows, texture, groups)."""
    return Renderer(mj_model, camera, height, width, **options)


def _intersect_all(o, d, pos, mat, types, sizes):
    """Nearest hit of rays o + t d over all geoms: t [P] (BIG where missed), geom slot [P], local normal [P, 3].

    A running minimum over geoms: memory stays O(P), not O(P x G).
    """
    t_best = jnp.full(d.shape[:1], _BIG)
    slot = jnp.zeros(d.shape[:1], jnp.int32)
    n_best = jnp.zeros_like(d)
    for gi, (typ, size) in enumerate(zip(types, sizes, strict=True)):
        ol = (o - pos[gi]) @ mat[gi]  # R^T (o - p) for row vectors
        dl = d @ mat[gi]
        t, n = _intersect(jnp.broadcast_to(ol, dl.shape), dl, int(typ), size)
        closer = t < t_best
        t_best = jnp.where(closer, t, t_best)
        slot = jnp.where(closer, gi, slot)
        n_best = jnp.where(closer[:, None], n, n_best)
    return t_best, slot, n_best


def _first_positive(t0, t1, ok):
    eps = 1e-6
    t = jnp.where(t0 > eps, t0, jnp.where(t1 > eps, t1, _BIG))
    return jnp.where(ok, t, _BIG)


def _sphere(o, d, r, center=None):
    oc = o if center is None else o - center
    a = jnp.sum(d * d, -1)
    b = jnp.sum(oc * d, -1)
    c = jnp.sum(oc * oc, -1) - r * r
    disc = b * b - a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    return _first_positive((-b - sq) / a, (-b + sq) / a, disc >= 0)


def _intersect(o, d, typ, size):
    """Rays [P, 3] in the geom frame against one primitive: t [P], normal [P, 3] (local)."""
    safe = lambda x: jnp.where(jnp.abs(x) < 1e-12, 1e-12, x)
    if typ == PLANE:
        t = -o[:, 2] / safe(d[:, 2])
        p = o + t[:, None] * d
        inside = jnp.ones_like(t, bool)
        if size[0] > 0:
            inside &= jnp.abs(p[:, 0]) <= size[0]
        if size[1] > 0:
            inside &= jnp.abs(p[:, 1]) <= size[1]
        t = jnp.where((t > 1e-6) & inside, t, _BIG)
        return t, jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0]), o.shape)
    if typ == SPHERE or typ == ELLIPSOID:
        r = size if typ == ELLIPSOID else np.full(3, size[0], np.float32)
        t = _sphere(o / r, d / r, 1.0)
        p = o + t[:, None] * d
        return t, p / (r * r)
    if typ == BOX:
        inv = 1.0 / safe(d)
        t1, t2 = (-size[None] - o) * inv, (size[None] - o) * inv
        tmin, tmax = jnp.minimum(t1, t2), jnp.maximum(t1, t2)
        t_near, t_far = jnp.max(tmin, -1), jnp.min(tmax, -1)
        t = _first_positive(t_near, t_far, t_near <= t_far)
        p = o + t[:, None] * d
        axis = jnp.argmax(jnp.abs(p) / size[None], -1)
        n = jax.nn.one_hot(axis, 3) * jnp.sign(jnp.take_along_axis(p, axis[:, None], 1))
        return t, n
    if typ in (CYLINDER, CAPSULE):
        r, h = size[0], size[1]
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
        c = o[:, 0] ** 2 + o[:, 1] ** 2 - r * r
        disc = b * b - a * c
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        ts = [(-b - sq) / safe(a), (-b + sq) / safe(a)]
        cands = [jnp.where((disc >= 0) & (jnp.abs(o[:, 2] + t * d[:, 2]) <= h) & (t > 1e-6), t, _BIG) for t in ts]
        if typ == CYLINDER:
            for zc in (h, -h):
                t = (zc - o[:, 2]) / safe(d[:, 2])
                p = o + t[:, None] * d
                cands.append(jnp.where((t > 1e-6) & (p[:, 0] ** 2 + p[:, 1] ** 2 <= r * r), t, _BIG))
        else:
            for zc in (h, -h):
                cands.append(_sphere(o, d, r, jnp.array([0.0, 0.0, zc])))
        t = jnp.min(jnp.stack(cands, -1), -1)
        p = o + t[:, None] * d
        side = jnp.stack([p[:, 0], p[:, 1], jnp.zeros_like(t)], -1)
        if typ == CYLINDER:
            cap = jnp.abs(p[:, 2]) >= h - 1e-5
            n = jnp.where(cap[:, None], jnp.stack([0 * t, 0 * t, jnp.sign(p[:, 2])], -1), side)
        else:
            zc = jnp.clip(p[:, 2], -h, h)
            n = p - jnp.stack([0 * t, 0 * t, zc], -1)
        return t, n
    raise ValueError(f"unsupported geom type {typ}")

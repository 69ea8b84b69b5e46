"""Ray-primitive intersections in structure-of-arrays form, for the JAX renderer.

A vector is a tuple (x, y, z) of arrays (or scalars) of one shape, so every operation is elementwise over the
pixels: XLA vectorizes it over the pixel axis and fuses long chains of geoms into few loops, with no [P, 3]
arrays whose minor dimension of 3 defeats SIMD. Rays are o + t d in the geom's local frame; every function
returns t (`BIG` where the ray misses or the hit is not in front, t > EPS) and works for a shared origin (scalar
components, primary rays from the camera) or a shared direction (shadow rays toward a directional light).

MuJoCo's conventions: planes are z = 0 with half-sizes (x, y) (0 = infinite), boxes half-sizes, spheres radius,
ellipsoids radii, capsules and cylinders (radius, half-length) along local z.
"""

from __future__ import annotations

import jax.numpy as jnp
import mujoco

BIG = 1e10
EPS = 1e-6
PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = (
    int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX))
SUPPORTED = (PLANE, BOX, SPHERE, CAPSULE, CYLINDER, ELLIPSOID)


def _safe(x):
    return jnp.where(jnp.abs(x) < 1e-12, 1e-12, x)


def _first_positive(t0, t1, ok):
    """The nearer root in front of the origin: t0 if > EPS, else t1 if > EPS, else BIG (BIG where not ok)."""
    return jnp.where(ok, jnp.where(t0 > EPS, t0, jnp.where(t1 > EPS, t1, BIG)), BIG)


def _quadratic(a, b, c):
    """Roots of a t^2 + 2 b t + c = 0 (the half-b form): (t0 <= t1 when a > 0, real)."""
    disc = b * b - a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    inv = 1.0 / _safe(a)
    return (-b - sq) * inv, (-b + sq) * inv, disc >= 0


def plane(o, d, size):
    """size (x, y) half-extents, 0 = infinite (size may be traced)."""
    t = -o[2] / _safe(d[2])
    ok = t > EPS
    for i in range(2):
        ok &= (size[i] <= 0) | (jnp.abs(o[i] + t * d[i]) <= size[i])
    return jnp.where(ok, t, BIG)


def ellipsoid(o, d, radii, center_z: float = 0.0):
    """Unit sphere after scaling by 1 / radii (spheres: three equal radii); centred at (0, 0, center_z)."""
    ox, oy, oz = o[0] / radii[0], o[1] / radii[1], (o[2] - center_z) / radii[2]
    dx, dy, dz = d[0] / radii[0], d[1] / radii[1], d[2] / radii[2]
    t0, t1, ok = _quadratic(dx * dx + dy * dy + dz * dz, ox * dx + oy * dy + oz * dz, ox * ox + oy * oy + oz * oz - 1.0)
    return _first_positive(t0, t1, ok)


def box(o, d, half):
    near, far = None, None
    for i in range(3):
        inv = 1.0 / _safe(d[i])
        t1, t2 = (-half[i] - o[i]) * inv, (half[i] - o[i]) * inv
        lo, hi = jnp.minimum(t1, t2), jnp.maximum(t1, t2)
        near = lo if near is None else jnp.maximum(near, lo)
        far = hi if far is None else jnp.minimum(far, hi)
    return _first_positive(near, far, near <= far)


def _side(o, d, r, h):
    """The infinite cylinder x^2 + y^2 = r^2 cut to |z| <= h: the nearest valid root."""
    t0, t1, ok = _quadratic(d[0] * d[0] + d[1] * d[1], o[0] * d[0] + o[1] * d[1], o[0] * o[0] + o[1] * o[1] - r * r)
    keep = lambda t: jnp.where(ok & (jnp.abs(o[2] + t * d[2]) <= h) & (t > EPS), t, BIG)
    return jnp.minimum(keep(t0), keep(t1))


def capsule(o, d, r, h):
    """The side plus the two end spheres, which share |d|^2 and its reciprocal (one division, not two)."""
    t = _side(o, d, r, h)
    a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    inv = 1.0 / _safe(a)
    b_xy, c_xy = o[0] * d[0] + o[1] * d[1], o[0] * o[0] + o[1] * o[1] - r * r
    for zc in (h, -h):
        oz = o[2] - zc
        b, c = b_xy + oz * d[2], c_xy + oz * oz
        disc = b * b - a * c
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        t = jnp.minimum(t, _first_positive((-b - sq) * inv, (-b + sq) * inv, disc >= 0))
    return t


def cylinder(o, d, r, h):
    t = _side(o, d, r, h)
    inv = 1.0 / _safe(d[2])
    for zc in (h, -h):
        tc = (zc - o[2]) * inv
        x, y = o[0] + tc * d[0], o[1] + tc * d[1]
        t = jnp.minimum(t, jnp.where((tc > EPS) & (x * x + y * y <= r * r), tc, BIG))
    return t


def intersect(typ: int, o, d, size):
    """t of rays o + t d (local frame) against one primitive of MuJoCo type `typ` (static) and geom size `size`
    (a length-3 array, possibly traced: one loop over the geoms of a type serves them all)."""
    if typ == PLANE:
        return plane(o, d, size)
    if typ == SPHERE:
        return ellipsoid(o, d, (size[0],) * 3)
    if typ == ELLIPSOID:
        return ellipsoid(o, d, tuple(size))
    if typ == BOX:
        return box(o, d, size)
    if typ == CAPSULE:
        return capsule(o, d, size[0], size[1])
    if typ == CYLINDER:
        return cylinder(o, d, size[0], size[1])
    raise ValueError(f"unsupported geom type {typ}")


def local_normal(typ: int, p, size):
    """Outward normal (not normalized) at local hit points p = (x, y, z) of one geom of MuJoCo type `typ`."""
    x, y, z = p
    zero = jnp.zeros_like(x)
    if typ == PLANE:
        return zero, zero, zero + 1.0
    if typ == BOX:  # the face of the largest |p| / half-size (ties to the first axis, as argmax)
        qx, qy, qz = jnp.abs(x) / size[0], jnp.abs(y) / size[1], jnp.abs(z) / size[2]
        on_x = (qx >= qy) & (qx >= qz)
        on_y = ~on_x & (qy >= qz)
        on_z = ~on_x & ~on_y
        return (jnp.where(on_x, jnp.sign(x), zero), jnp.where(on_y, jnp.sign(y), zero),
                jnp.where(on_z, jnp.sign(z), zero))
    if typ in (SPHERE, ELLIPSOID):  # the quadric's gradient
        r = (size[0],) * 3 if typ == SPHERE else size
        return x / (r[0] * r[0]), y / (r[1] * r[1]), z / (r[2] * r[2])
    h = size[1]
    if typ == CAPSULE:  # away from the nearest point of the axis segment
        return x, y, z - jnp.clip(z, -h, h)
    if typ == CYLINDER:  # a cap or the side
        cap = jnp.abs(z) >= h - 1e-5
        return jnp.where(cap, zero, x), jnp.where(cap, zero, y), jnp.where(cap, jnp.sign(z), zero)
    raise ValueError(f"unsupported geom type {typ}")

"""Finger placements on the device: turn a base scene and a vector of axis values into a scene.

Axis kinds (static, known at trace time):
- ``finger_angle`` (2D): finger f on the rim of its disc at an angle in degrees, counter-clockwise from +x
  about the disc's centre; its normal points to the centre.
- ``finger_azimuth`` / ``finger_elevation`` (3D): finger f on its sphere at these angles (degrees); an
  angle without an axis keeps the base finger's direction.
- ``finger_object``: finger f touches this object (its direction from the new centre is kept).
- ``mu``: every contact's mu.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._scene import SceneBatch

FINGER_KINDS = ("finger_angle", "finger_azimuth", "finger_elevation", "finger_object")
KINDS = FINGER_KINDS + ("mu",)


def place(base: SceneBatch, radii, axes: tuple, v) -> SceneBatch:
    """One scene from the unbatched ``base`` and axis values ``v`` (n_axes,); ``axes`` is a tuple of
    (kind, finger) pairs (finger = -1 for ``mu``). ``radii`` (M,) are the objects' radii."""
    objs = base.finger_objects
    mu_f, mu_c = base.finger_mu, base.contact_mu
    touched = {}
    for a, (kind, f) in enumerate(axes):
        if kind == "finger_object":
            objs = objs.at[f].set(v[a].astype(objs.dtype))
            touched.setdefault(f, {})
        elif kind == "mu":
            mu_f = jnp.full_like(mu_f, v[a])
            mu_c = jnp.full_like(mu_c, v[a])
        else:
            touched.setdefault(f, {})[kind] = jnp.deg2rad(v[a])
    points, normals = base.finger_points, base.finger_normals
    for f, angles in touched.items():
        u0 = -base.finger_normals[f]
        if base.dim == 2:
            a = angles.get("finger_angle", jnp.arctan2(u0[1], u0[0]))
            u = jnp.stack([jnp.cos(a), jnp.sin(a)])
        else:
            az = angles.get("finger_azimuth", jnp.arctan2(u0[1], u0[0]))
            el = angles.get("finger_elevation", jnp.arcsin(jnp.clip(u0[2], -1.0, 1.0)))
            u = jnp.stack([jnp.cos(el) * jnp.cos(az), jnp.cos(el) * jnp.sin(az), jnp.sin(el)])
        o = objs[f]
        points = points.at[f].set(base.positions[o] + radii[o] * u)
        normals = normals.at[f].set(-u)
    return SceneBatch(base.positions, base.masses, base.inertias, base.object_mask, objs, points, normals, mu_f,
                      base.finger_mask, base.contact_objects, base.contact_points, base.contact_normals, mu_c,
                      base.contact_mask, dim=base.dim, friction_edges=base.friction_edges)

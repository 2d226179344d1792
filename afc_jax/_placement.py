"""Finger and object placements on the device: turn a base scene and a vector of axis values into a scene.

Axis kinds (static, known at trace time); each axis is a tuple ``(kind, index, direction)``:
- ``finger_angle`` (2D): finger ``index`` on the rim of its disc at an angle in degrees, counter-clockwise
  from +x about the disc's centre; its normal points to the centre.
- ``finger_azimuth`` / ``finger_elevation`` (3D): finger ``index`` on its sphere at these angles (degrees);
  an angle without an axis keeps the base finger's direction.
- ``finger_object``: finger ``index`` touches this object (its direction from the new centre is kept).
- ``object_position``: object ``index`` is moved by value (a length) along the unit vector ``direction``. Its
  fingers move with it (same direction from the centre) and each object contact it takes part in follows
  the two centres: normal along the line of centres (into the contact's first object), point on the first
  object's surface. The model then treats the contact as held whether or not the surfaces still touch.
- ``mu``: every contact's mu.
Axes are applied in this order: object positions, finger objects, finger angles, mu.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._afc import analyse_batch_impl
from ._scene import SceneBatch

FINGER_KINDS = ("finger_angle", "finger_azimuth", "finger_elevation", "finger_object")
KINDS = FINGER_KINDS + ("object_position", "mu")


def _unit_rows(x):
    n = jnp.linalg.norm(x, axis=-1, keepdims=True)
    return x / jnp.where(n > 0, n, 1.0)


def place(base: SceneBatch, radii, axes: tuple, v) -> SceneBatch:
    """One scene from the unbatched ``base`` and axis values ``v`` (n_axes,); ``axes`` is a tuple of
    (kind, index, direction) triples (index = -1 for ``mu``). ``radii`` (M,) are the objects' radii."""
    positions, objs = base.positions, base.finger_objects
    points, normals = base.finger_points, base.finger_normals
    c_points, c_normals = base.contact_points, base.contact_normals
    mu_f, mu_c = base.finger_mu, base.contact_mu
    moved = set()
    for a, (kind, i, d) in enumerate(axes):
        if kind == "object_position":
            positions = positions.at[i].add(v[a] * jnp.asarray(d, positions.dtype))
            moved.add(i)
    if moved:
        shift = positions - base.positions  # (M, d)
        points = points + shift[objs]
        ci, cj = base.contact_objects[:, 0], base.contact_objects[:, 1]
        n_new = _unit_rows(positions[ci] - positions[cj])
        ids = jnp.asarray(sorted(moved))
        follows = jnp.isin(ci, ids) | jnp.isin(cj, ids)
        c_normals = jnp.where(follows[:, None], n_new, c_normals)
        c_points = jnp.where(follows[:, None], positions[ci] - radii[ci][:, None] * n_new, c_points)
    touched = {}
    for a, (kind, f, _) in enumerate(axes):
        if kind == "finger_object":
            objs = objs.at[f].set(v[a].astype(objs.dtype))
            touched.setdefault(f, {})
        elif kind == "mu":
            mu_f = jnp.full_like(mu_f, v[a])
            mu_c = jnp.full_like(mu_c, v[a])
        elif kind != "object_position":
            touched.setdefault(f, {})[kind] = jnp.deg2rad(v[a])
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
        points = points.at[f].set(positions[o] + radii[o] * u)
        normals = normals.at[f].set(-u)
    return SceneBatch(
        positions,
        base.masses,
        base.inertias,
        base.object_mask,
        objs,
        points,
        normals,
        mu_f,
        base.finger_mask,
        base.contact_objects,
        c_points,
        c_normals,
        mu_c,
        base.contact_mask,
        dim=base.dim,
        friction_edges=base.friction_edges,
    )


def place_all(base, radii, values, axes):
    """Every placement of ``values`` (P, n_axes) as a batch of scenes, built on the device."""
    return jax.vmap(place, in_axes=(None, None, None, 0))(base, radii, axes, values)


def solve_placements(base, radii, values, axes, careful=False):
    res = analyse_batch_impl(place_all(base, radii, values, axes), careful=careful)
    undecided = ~(res.first_decided & res.second_decided)
    return dict(
        first_kind=res.first_per_object,
        first_kind_all=res.first_kind,
        second_kind=res.second_kind,
        quality_first=res.quality_first,
        quality_second=res.quality_second,
        undecided=undecided,
    )

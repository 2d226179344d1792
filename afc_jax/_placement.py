"""Finger and object placements on the device: turn a base scene and a vector of axis values into a scene.

Axis kinds (static, known at trace time); each axis is a tuple ``(kind, index, direction)``:
- ``finger_angle`` (2D): finger ``index`` where the ray from its object's mass centre at this angle (degrees,
  counter-clockwise from +x) leaves the object's surface, normal the surface's inward normal there.
- ``finger_azimuth`` / ``finger_elevation`` (3D): the same with the ray at these angles (degrees); an angle
  without an axis keeps the base finger's direction from the mass centre.
- ``finger_perimeter`` (2D): finger ``index`` at this fraction of its object's perimeter, counter-clockwise
  from the first vertex (discs: from +x).
- ``finger_site``: finger ``index`` at surface sample number ``value`` of its object (:class:`Geometry`).
- ``finger_object``: finger ``index`` touches this object (its direction from the mass centre is kept).
- ``object_position``: object ``index`` is moved by value (a length) along the unit vector ``direction``. Its
  fingers move with it. Object contacts: with automatic contacts (``"object_contacts": "auto"``) they come
  from the geometry at each value (a table made on the host, :func:`afc_jax._spec.load_spec`); between discs
  and spheres given by hand they follow the two centres (normal along the line of centres, into the
  contact's first object, point on the first object's surface) whether or not the surfaces still touch.
- ``mu``: every contact's mu.
Axes are applied in this order: object positions, finger objects, finger placements, mu.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jaxtyping import ArrayLike, Bool, Float, Int

from ._pytree import pytree, static
from . import _surface
from ._afc import analyse_batch_impl
from ._distance import distance, margin
from ._lp import OPTIMAL
from ._scene import SceneBatch, pack
from ._surface import Surfaces

PLACE_KINDS = ("finger_angle", "finger_azimuth", "finger_elevation", "finger_perimeter", "finger_site")
FINGER_KINDS = PLACE_KINDS + ("finger_object",)
KINDS = FINGER_KINDS + ("object_position", "mu")


@pytree
class Geometry:
    """What placements need besides the base scene: the objects' surfaces and, for a sweep that moves a
    shaped object with automatic contacts, the object contacts at each value of that axis (V values)."""

    surfaces: Surfaces
    table_values: Float[ArrayLike, " V"]
    table_objects: Int[ArrayLike, "V C 2"]
    table_points: Float[ArrayLike, "V C d"]
    table_normals: Float[ArrayLike, "V C d"]
    table_mu: Float[ArrayLike, "V C"]
    table_mask: Bool[ArrayLike, "V C"]
    table_axis: int = static(default=-1)  # which axis the table follows; -1: none
    margins: bool = static(default=False)  # also compute the signed margins (spec "margin")
    verdicts_only: bool = static(default=False)  # no Q: q + 1 directions per program (spec "verdicts_only")
    round_only: bool = static(default=False)  # every object a disc/sphere about its mass centre


def _unit_rows(x):
    n = jnp.linalg.norm(x, axis=-1, keepdims=True)
    return x / jnp.where(n > 0, n, 1.0)


def _replace(batch: SceneBatch, **changes) -> SceneBatch:
    return dataclasses.replace(batch, **changes)


def place(base: SceneBatch, geo: Geometry, axes: tuple, v) -> SceneBatch:
    """One scene from the unbatched ``base`` and axis values ``v`` (n_axes,); ``axes`` is a tuple of
    (kind, index, direction) triples (index = -1 for ``mu``)."""
    surf = geo.surfaces
    positions, objs = base.positions, base.finger_objects
    points, normals = base.finger_points, base.finger_normals
    c_objs, c_points, c_normals = base.contact_objects, base.contact_points, base.contact_normals
    c_mask = base.contact_mask
    mu_f, mu_c = base.finger_mu, base.contact_mu
    moved = set()
    for a, (kind, i, d) in enumerate(axes):
        if kind == "object_position":
            positions = positions.at[i].add(v[a] * jnp.asarray(d, positions.dtype))
            moved.add(i)
    shift = positions - base.positions  # (M, d)
    if moved:
        points = points + shift[objs]
    if geo.table_axis >= 0:
        k = jnp.argmin(jnp.abs(geo.table_values - v[geo.table_axis]))
        c_objs, c_points, c_normals = geo.table_objects[k], geo.table_points[k], geo.table_normals[k]
        c_mask, mu_c = geo.table_mask[k], geo.table_mu[k]
    elif moved:
        ci, cj = base.contact_objects[:, 0], base.contact_objects[:, 1]
        n_new = _unit_rows(positions[ci] - positions[cj])
        ids = jnp.asarray(sorted(moved))
        follows = jnp.isin(ci, ids) | jnp.isin(cj, ids)
        c_normals = jnp.where(follows[:, None], n_new, c_normals)
        c_points = jnp.where(follows[:, None], positions[ci] - surf.radius[ci][:, None] * n_new, c_points)
    touched = {}
    for a, (kind, f, _) in enumerate(axes):
        if kind == "finger_object":
            objs = objs.at[f].set(v[a].astype(objs.dtype))
            touched.setdefault(f, {})
        elif kind == "mu":
            mu_f = jnp.full_like(mu_f, v[a])
            mu_c = jnp.full_like(mu_c, v[a])
        elif kind in ("finger_perimeter", "finger_site"):
            touched.setdefault(f, {})[kind] = v[a]
        elif kind != "object_position":
            touched.setdefault(f, {})[kind] = jnp.deg2rad(v[a])
    for f, how in touched.items():
        o = objs[f]
        if "finger_perimeter" in how:
            p, n = _surface.perimeter_point(surf, o, how["finger_perimeter"])
        elif "finger_site" in how:
            p, n = _surface.site(surf, o, how["finger_site"])
        elif geo.round_only:  # the ray from the centre of a disc or sphere: the rim point (fast path)
            u = _direction(base, f, how)
            p, n = base.positions[o] + surf.radius[o] * u, -u
        else:
            u = _direction(base, f, how)
            p, n = _surface.ray_exit(surf, o, base.positions[o], u)
        points = points.at[f].set(p + shift[o])
        normals = normals.at[f].set(n)
    return _replace(
        base,
        positions=positions,
        finger_objects=objs,
        finger_points=points,
        finger_normals=normals,
        finger_mu=mu_f,
        contact_objects=c_objs,
        contact_points=c_points,
        contact_normals=c_normals,
        contact_mu=mu_c,
        contact_mask=c_mask,
    )


def _direction(base: SceneBatch, f: int, angles: dict):
    """Unit direction of finger ``f``'s ray from the angles given; the others from the base finger's point."""
    u0 = _unit_rows(base.finger_points[f] - base.positions[base.finger_objects[f]])
    if base.dim == 2:
        a = angles.get("finger_angle", jnp.arctan2(u0[1], u0[0]))
        return jnp.stack([jnp.cos(a), jnp.sin(a)])
    az = angles.get("finger_azimuth", jnp.arctan2(u0[1], u0[0]))
    el = angles.get("finger_elevation", jnp.arcsin(jnp.clip(u0[2], -1.0, 1.0)))
    return jnp.stack([jnp.cos(el) * jnp.cos(az), jnp.cos(el) * jnp.sin(az), jnp.sin(el)])


def base_batch(scene, geo: Geometry) -> SceneBatch:
    """The unbatched :class:`SceneBatch` of ``scene`` that :func:`place` starts from (object contacts padded
    to the width of ``geo``'s contact table)."""
    C = max(scene.r, int(geo.table_mask.shape[1]))
    return jax.tree_util.tree_map(lambda x: x[0], pack([scene], C=C))


def place_all(base, geo, values, axes):
    """Every placement of ``values`` (P, n_axes) as a batch of scenes, built on the device."""
    return jax.vmap(place, in_axes=(None, None, None, 0))(base, geo, axes, values)


def solve_placements(base, geo, values, axes, careful=False):
    """Verdicts and Q of every placement of ``values``, and the signed margins (``afc_jax._distance``)
    when ``geo.margins``; the verdicts alone, from q + 1 directions per program, when ``geo.verdicts_only``."""
    batch = place_all(base, geo, values, axes)
    # the margins' distances are solved for the directions not found feasible: all of them are solved then
    span = {"spanning": True} if geo.verdicts_only else {}
    res = analyse_batch_impl(batch, careful=careful, all_directions=geo.margins, **span)
    undecided = ~(res.first_decided & res.second_decided)
    out = dict(first_kind=res.first_per_object, first_kind_all=res.first_kind, second_kind=res.second_kind)
    if not geo.verdicts_only:
        out.update(quality_first=res.quality_first, quality_second=res.quality_second)
    out["undecided"] = undecided
    if geo.margins:
        dist = distance(batch, differentiable=False, need=(res.status_first != OPTIMAL, res.status_second != OPTIMAL))
        out["margin_first"] = margin(res.first_kind, res.quality_first_unitless, dist.first)
        out["margin_second"] = margin(res.second_kind, res.quality_second_unitless, dist.second)
    return out

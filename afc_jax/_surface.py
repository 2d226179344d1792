"""Object surfaces as arrays, for placing fingers inside jitted code: where the ray from a point along a
direction leaves an object, the point at a fraction of a 2D perimeter, a table of surface samples, and how
deep a point lies inside an object.

Each object is one of three kinds (``kind``): ``ROUND`` (disc or sphere: ``centre``, ``radius``), ``FACETS``
(polygon edges in 2D, triangles in 3D, outward-oriented: ``facets``; convex-hull half-planes ``planes``) or
``CYLINDER`` (``centre``, ``axis``, ``radius``, ``half_height``). The functions take the array module ``xp``
(numpy on the host, jax.numpy when traced) so that host validation and the device agree exactly.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Bool, Float, Int

from ._pytree import pytree

ROUND, FACETS, CYLINDER = 0, 1, 2
_EPS = 1e-12


@pytree
class Surfaces:
    """The surfaces of a scene's M objects, padded (T facets, K planes, V perimeter vertices, S sites).

    ``sites`` / ``site_normals`` are surface samples with inward normals (``finger_site`` axes); the
    perimeter tables give 2D arc-length placement (``finger_perimeter``), discs by angle from +x.
    """

    kind: Int[ArrayLike, " M"]
    centre: Float[ArrayLike, "M d"]
    radius: Float[ArrayLike, " M"]
    axis: Float[ArrayLike, "M d"]
    half_height: Float[ArrayLike, " M"]
    facets: Float[ArrayLike, "M T d d"]
    facet_mask: Bool[ArrayLike, "M T"]
    planes: Float[ArrayLike, "M K dp1"]
    plane_mask: Bool[ArrayLike, "M K"]
    perimeter: Float[ArrayLike, "M V d"]
    perimeter_cum: Float[ArrayLike, "M V"]
    size: Float[ArrayLike, " M"]
    sites: Float[ArrayLike, "M S d"]
    site_normals: Float[ArrayLike, "M S d"]


def _dot(a, b, xp):
    return xp.sum(a * b, axis=-1)


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _sqrt(x, xp):
    """sqrt with a finite derivative everywhere (unselected branches of ``where`` must not give nan)."""
    return xp.sqrt(xp.maximum(x, xp.finfo(xp.result_type(x)).tiny))


def _far_root(b, c, xp):
    """Largest root of t^2 + 2 b t + c = 0 (nan-free where there is none)."""
    return -b + _sqrt(b * b - c, xp)


def ray_round(centre, radius, o, u, xp=jnp):
    """Exit of the ray o + t u (u unit) from the disc/sphere; (t, inward normal)."""
    w = o - centre
    t = _far_root(_dot(u, w, xp), _dot(w, w, xp) - radius * radius, xp)
    p = o + t * u
    n = (centre - p) / xp.maximum(radius, _EPS)
    return t, n


def ray_facets(facets, mask, o, u, xp=jnp):
    """Every facet the ray o + t u (t > 0) crosses: (T,) hit distances (inf where none) and the facets'
    inward unit normals (T, d). 2D facets are segments (2, 2), 3D facets triangles (3, 3)."""
    d = facets.shape[-1]
    if d == 2:
        a, b = facets[..., 0, :], facets[..., 1, :]
        e = b - a
        den = _cross2(u, e)
        ok = xp.abs(den) > _EPS * _sqrt(_dot(e, e, xp), xp)
        den = xp.where(ok, den, 1.0)
        t = _cross2(a - o, e) / den
        s = _cross2(a - o, u) / den
        hit = ok & (s >= -1e-12) & (s <= 1 + 1e-12)
        inward = xp.stack([-e[..., 1], e[..., 0]], axis=-1)
    else:
        a, b, c = facets[..., 0, :], facets[..., 1, :], facets[..., 2, :]
        e1, e2 = b - a, c - a
        pv = xp.cross(u, e2)
        det = _dot(e1, pv, xp)
        scale = _sqrt(_dot(e1, e1, xp) * _dot(e2, e2, xp), xp)
        ok = xp.abs(det) > 1e-12 * scale
        inv = 1.0 / xp.where(ok, det, 1.0)
        tv = o - a
        bu = _dot(tv, pv, xp) * inv
        qv = xp.cross(tv, e1)
        bv = _dot(u, qv, xp) * inv
        t = _dot(e2, qv, xp) * inv
        hit = ok & (bu >= -1e-12) & (bv >= -1e-12) & (bu + bv <= 1 + 1e-12)
        inward = -xp.cross(e1, e2)
    hit = hit & mask & (t > 0)
    inward = inward / xp.maximum(_sqrt(_dot(inward, inward, xp), xp), _EPS)[..., None]
    return xp.where(hit, t, xp.inf), inward


TIE = 1e-9
"""Ray hits within this relative distance of each other are one hit (so rounding does not choose)."""


def ray_cylinder(centre, axis, radius, half_height, o, u, xp=jnp):
    """Exit of the ray o + t u from the solid cylinder; (t, inward normal)."""
    w = o - centre
    wa, ua = _dot(w, axis, xp), _dot(u, axis, xp)
    wp, up = w - wa[..., None] * axis, u - ua[..., None] * axis
    upp = _dot(up, up, xp)
    safe = xp.maximum(upp, _EPS)
    t_side = xp.where(upp > _EPS, _far_root(_dot(up, wp, xp) / safe, (_dot(wp, wp, xp) - radius**2) / safe, xp), xp.inf)
    t_cap = xp.where(ua > _EPS, (half_height - wa) / xp.where(ua > _EPS, ua, 1.0), xp.inf)
    t_cap = xp.where(ua < -_EPS, (-half_height - wa) / xp.where(ua < -_EPS, ua, 1.0), t_cap)
    on_cap = t_cap <= t_side * (1 + TIE)  # at the rim the cap, whatever the rounding
    t = xp.minimum(t_side, t_cap)
    radial = wp + t[..., None] * up
    n_side = -radial / xp.maximum(radius, _EPS)[..., None]
    n_cap = -xp.sign(ua)[..., None] * axis
    return t, xp.where(on_cap[..., None], n_cap, n_side)


def first_hit(t, xp=jnp):
    """Index of the facet a ray leaves by, from its hit distances ``t`` (inf where none): the first one
    within ``TIE`` of the nearest (at an edge or corner, the first facet, whatever the units' rounding)."""
    return xp.argmax(t <= xp.min(t) * (1 + TIE))


def ray_exit(surf: Surfaces, obj, o, u, xp=jnp):
    """Where the ray from ``o`` along unit ``u`` leaves object ``obj``: (point, inward unit normal)."""
    t_r, n_r = ray_round(surf.centre[obj], surf.radius[obj], o, u, xp)
    t_f, n_f = ray_facets(surf.facets[obj], surf.facet_mask[obj], o, u, xp)
    k = first_hit(t_f, xp)
    t_f, n_f = t_f[k], n_f[k]
    t_c, n_c = ray_cylinder(surf.centre[obj], surf.axis[obj], surf.radius[obj], surf.half_height[obj], o, u, xp)
    kind = surf.kind[obj]
    t = xp.where(kind == ROUND, t_r, xp.where(kind == FACETS, t_f, t_c))
    n = xp.where(kind == ROUND, n_r, xp.where(kind == FACETS, n_f, n_c))
    t = xp.where(xp.isfinite(t), t, 0.0)
    return o + t * u, n


def perimeter_point(surf: Surfaces, obj, s, xp=jnp):
    """2D: the point at fraction ``s`` (taken modulo 1) of object ``obj``'s perimeter, counter-clockwise
    from its first vertex (discs: from +x), and the inward unit normal there."""
    s = s - xp.floor(s)
    a = 2 * np.pi * s
    u = xp.stack([xp.cos(a), xp.sin(a)])
    p_round = surf.centre[obj] + surf.radius[obj] * u
    cum, verts = surf.perimeter_cum[obj], surf.perimeter[obj]
    frac = cum / xp.maximum(cum[-1], _EPS)
    # s within 1e-9 of a corner's fraction is that corner (which then belongs to the edge it starts), so the
    # side a finger at a corner takes does not depend on rounding (of the units, or of vertices far from the
    # origin: 1 mm boxes 10 m away have fractions off by about 1e-12)
    near = xp.abs(frac - s)
    j = xp.argmin(near)
    s_poly = xp.where(near[j] <= max(1e-9, 64 * float(xp.finfo(xp.result_type(frac)).eps)), frac[j], s)
    k = xp.clip(xp.searchsorted(frac, s_poly, side="right") - 1, 0, cum.shape[0] - 2)
    seg = xp.maximum(cum[k + 1] - cum[k], _EPS)
    e = verts[k + 1] - verts[k]
    p_poly = verts[k] + ((s_poly - frac[k]) / xp.maximum(frac[k + 1] - frac[k], _EPS)) * e
    n_poly = xp.stack([-e[1], e[0]]) / seg
    is_round = surf.kind[obj] == ROUND
    return xp.where(is_round, p_round, p_poly), xp.where(is_round, -u, n_poly)


def site(surf: Surfaces, obj, k, xp=jnp):
    """Surface sample ``k`` of object ``obj``: (point, inward unit normal)."""
    k = xp.clip(xp.round(xp.asarray(k)), 0, surf.sites.shape[1] - 1).astype(np.int32)
    return surf.sites[obj, k], surf.site_normals[obj, k]


def depth(surf: Surfaces, obj, p, xp=jnp):
    """How far the point ``p`` lies inside object ``obj`` (> 0 inside, < 0 outside; for facets the convex
    hull's half-planes are used, exact for convex shapes)."""
    w = p - surf.centre[obj]
    d_round = surf.radius[obj] - _sqrt(_dot(w, w, xp), xp)
    planes = surf.planes[obj]
    slack = planes[:, -1] - _dot(planes[:, :-1], p, xp)
    d_fac = xp.min(xp.where(surf.plane_mask[obj], slack, xp.inf))
    wa = _dot(w, surf.axis[obj], xp)
    wp = w - wa * surf.axis[obj]
    d_cyl = xp.minimum(surf.radius[obj] - _sqrt(_dot(wp, wp, xp), xp), surf.half_height[obj] - xp.abs(wa))
    kind = surf.kind[obj]
    return xp.where(kind == ROUND, d_round, xp.where(kind == FACETS, d_fac, d_cyl))

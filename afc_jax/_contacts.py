"""Point Jacobians and friction-cone edges, 2D and 3D (eqs 1, 2, 5).

All functions act on one contact; vmap them for many.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int


def model_sizes(dim: int, friction_edges: int = 2) -> tuple[int, int, int]:
    """(q, c, h) of a 2D or 3D scene: object dofs, contact force components, cone edges per contact (the one
    place these are derived)."""
    if dim == 2:
        return 3, 2, 2
    if dim == 3:
        return 6, 3, int(friction_edges)
    raise ValueError(f"dim must be 2 or 3, got {dim!r}")


def program_shape(dim: int, h: int, m: int, n: int, r: int) -> tuple[int, int, int]:
    """(q, R, N) of a scene's programs (eqs 13, 15) with m objects, n fingers, r object contacts and h cone
    edges: 2q programs per object and for the group, R = max(q + c r, q m) rows (the larger kind's), N =
    (n + r) h columns (0 without contacts)."""
    q, c, h = model_sizes(dim, h)
    return q, max(q + c * r, q * m), (n + r) * h


# Tableau bytes one call of the LP engine should hold at most (``call_scenes``): two threads' calls then stay
# within a 32 MB L3 cache. Measured on the 2-core AMD VM (L2 1 MB a core, L3 32 MB), whole warm sweeps of
# 20,000-110,592 placements at calls of 32-8,473 placements: the fastest calls held 4-12 MB of tableaux, and
# calls of 50 MB (the line3 grid's chunks of 8,473) solved 1.38x slower, calls of 55 MB (six discs' chunks of
# 1,038) 1.25x slower.
CALL_TABLEAU_BYTES = 8 << 20


def tableau_bytes(dim: int, h: int, m: int, n: int, r: int) -> int:
    """Bytes of one scene's dual simplex tableaux ``[G | t | B^-1]`` with the reduced costs (float64): m
    first-kind ones of q + c r rows and one second-kind one of q m rows (``afc_jax._lp._dual_lanes``)."""
    q, c, h = model_sizes(dim, h)
    N = (n + r) * h
    R1, R2 = q + c * r, q * m
    return 8 * (m * (R1 + 1) * (N + 2 * q + R1) + (R2 + 1) * (N + 2 * q + R2))


def call_scenes(dim: int, h: int, m: int, n: int, r: int, floor: int = 16) -> int:
    """Scenes (or placements) per call of the LP engine whose tableaux fit ``CALL_TABLEAU_BYTES``, at least
    ``floor``."""
    return max(floor, CALL_TABLEAU_BYTES // max(1, tableau_bytes(dim, h, m, n, r)))


def kinds_apart(R1: int, R2: int) -> bool:
    """Whether first- and second-kind programs of R1 and R2 rows (q + c C and q M) are worth solving by two
    LP calls, each at its own row count: where padding the smaller to the larger would add a third or more."""
    return min(R1, R2) <= 0.75 * max(R1, R2)


def perp(r: Float[Array, 2]) -> Float[Array, 2]:
    """Rotate a 2D vector by +90 degrees: (-r_y, r_x)."""
    return jnp.stack([-r[1], r[0]])


def skew(r: Float[Array, 3]) -> Float[Array, "3 3"]:
    """The matrix (r x) with (r x) v = r x v."""
    z = jnp.zeros((), r.dtype)
    return jnp.array([[z, -r[2], r[1]], [r[2], z, -r[0]], [-r[1], r[0], z]])


def point_jacobian(r: Float[ArrayLike, " d"]) -> Float[Array, "c q"]:
    """D(r): velocity of the material point at lever r = p - p_i from the object's (v, w).

    2D: [I_2, perp(r)] (2 x 3); 3D: [I_3, -(r x)] (3 x 6). D(r)^T f is the wrench (f, r x f).
    """
    d = r.shape[0]
    if d == 2:
        return jnp.concatenate([jnp.eye(2, dtype=r.dtype), perp(r)[:, None]], axis=1)
    return jnp.concatenate([jnp.eye(3, dtype=r.dtype), -skew(r)], axis=1)


def tangent_basis(n: Float[Array, 3]) -> tuple[Float[Array, 3], Float[Array, 3]]:
    """t1 = unit(n x a), a = e_x unless |n_x| >= 0.9 (then e_y); t2 = n x t1 (the convention of ``docs/model.md``)."""
    a = jnp.where(jnp.abs(n[0]) >= 0.9, jnp.array([0.0, 1.0, 0.0], n.dtype), jnp.array([1.0, 0.0, 0.0], n.dtype))
    t1 = jnp.cross(n, a)
    t1 = t1 / jnp.linalg.norm(t1)
    return t1, jnp.cross(n, t1)


def cone_edges(
    n: Float[ArrayLike, " d"], mu: Float[ArrayLike, ""], h: int, count: Int[ArrayLike, ""] | None = None
) -> Float[Array, "d h"]:
    """Edge vectors of the linearised friction cone, as columns (eq 5), on the cone's boundary.

    2D: n + mu t, n - mu t with t = perp(n) (h and ``count`` are ignored). 3D: n + mu (cos(2 pi k/h) t1 +
    sin(2 pi k/h) t2), k = 0..h-1. With ``count`` (a traced integer, at most h): the pyramid of ``count``
    edges in the first ``count`` columns and zero columns after them (a batch of scenes whose pyramids have
    different edge counts shares one shape; a zero column adds nothing to a cone). ``n`` must be a unit vector.
    """
    if n.shape[0] == 2:
        t = perp(n)
        return jnp.stack([n + mu * t, n - mu * t], axis=1)
    t1, t2 = tangent_basis(n)
    if count is None:
        ang = 2.0 * jnp.pi * jnp.arange(h, dtype=n.dtype) / h
        tang = jnp.cos(ang)[None, :] * t1[:, None] + jnp.sin(ang)[None, :] * t2[:, None]
        return n[:, None] + mu * tang
    cos, sin = (jnp.asarray(x, n.dtype)[count] for x in _angle_tables(h))
    tang = cos[None, :] * t1[:, None] + sin[None, :] * t2[:, None]
    return (n[:, None] + mu * tang) * (jnp.arange(h) < count).astype(n.dtype)[None, :]


@functools.cache
def _angle_tables(h: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of 2 pi k / c, (h + 1, h): row c for a pyramid of c edges (zero for k >= c)."""
    c = np.arange(h + 1)[:, None]
    k = np.arange(h)[None, :]
    ang = 2.0 * np.pi * k / np.maximum(c, 1)
    inside = k < c
    return np.where(inside, np.cos(ang), 0.0), np.where(inside, np.sin(ang), 0.0)

"""Grasp matrices of one (padded) scene: D_CB, D_O, D_B, V, M_B, A, D_G (eqs 1-8, 14).

Every builder takes an *unbatched* :class:`SceneBatch` (no leading axis) and is meant to be used
under ``jax.vmap``; :func:`grasp_matrices` is the jitted, batched entry point. Padded objects and
contacts give zero rows/columns, so they change no rank and no verdict.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._pytree import pytree
from ._contacts import cone_edges, model_sizes, point_jacobian
from ._linalg import inv_sym3
from ._scene import SceneBatch


def sizes(scene: SceneBatch) -> tuple[int, int, int]:
    """(q, c, h): object dofs, contact force components, edges per contact."""
    return model_sizes(scene.dim, scene.friction_edges)


def _onehot(idx, M, dtype):
    return (idx[..., None] == jnp.arange(M)).astype(dtype)


def build_DCB(scene: SceneBatch) -> Float[Array, "Fc Mq"]:
    """Finger contact Jacobian D_CB: row block j = D(p_j - p_i) in object i's columns (eq 3)."""
    q, c, _ = sizes(scene)
    M, F = scene.masses.shape[0], scene.finger_mu.shape[0]
    lever = scene.finger_points - scene.positions[scene.finger_objects]
    D = jax.vmap(point_jacobian)(lever)  # (F, c, q)
    sel = _onehot(scene.finger_objects, M, D.dtype) * scene.finger_mask[:, None]
    return jnp.einsum("fm,fcq->fcmq", sel, D).reshape(F * c, M * q)


def build_DO(scene: SceneBatch) -> Float[Array, "Cc Mq"]:
    """Object-contact Jacobian D_O: +D(p_t - p_i) in i's columns, -D(p_t - p_l) in l's (eq 7)."""
    q, c, _ = sizes(scene)
    M, C = scene.masses.shape[0], scene.contact_mu.shape[0]
    i, l = scene.contact_objects[:, 0], scene.contact_objects[:, 1]
    Di = jax.vmap(point_jacobian)(scene.contact_points - scene.positions[i])
    Dl = jax.vmap(point_jacobian)(scene.contact_points - scene.positions[l])
    mask = scene.contact_mask[:, None].astype(Di.dtype)
    out = jnp.einsum("tm,tcq->tcmq", _onehot(i, M, Di.dtype) * mask, Di) - jnp.einsum(
        "tm,tcq->tcmq", _onehot(l, M, Dl.dtype) * mask, Dl
    )
    return out.reshape(C * c, M * q)


def build_DB(scene: SceneBatch) -> Float[Array, "Kc Mq"]:
    """D_B = [D_CB; D_O] (eq 3)."""
    return jnp.concatenate([build_DCB(scene), build_DO(scene)], axis=0)


def contact_edges(scene: SceneBatch) -> Float[Array, "K c h"]:
    """Friction-cone edges of every contact (fingers first, then object contacts), zero when padded (a
    contact, or the edges after the scene's own ``edges`` of a 3D batch padded to ``friction_edges``)."""
    _, _, h = sizes(scene)
    normals = jnp.concatenate([scene.finger_normals, scene.contact_normals], axis=0)
    mu = jnp.concatenate([scene.finger_mu, scene.contact_mu], axis=0)
    mask = jnp.concatenate([scene.finger_mask, scene.contact_mask], axis=0)
    E = jax.vmap(cone_edges, in_axes=(0, 0, None, None))(normals, mu, h, scene.edges)
    return E * mask[:, None, None].astype(E.dtype)


def build_V(scene: SceneBatch) -> Float[Array, "Kc Kh"]:
    """Block-diagonal matrix of cone edges, f_C = V lam (eq 5)."""
    E = contact_edges(scene)
    K, c, h = E.shape
    return jnp.einsum("kl,kch->kclh", jnp.eye(K, dtype=E.dtype), E).reshape(K * c, K * h)


def _mass_blocks(scene: SceneBatch) -> Float[Array, "M q q"]:
    q, _, _ = sizes(scene)
    d = scene.dim
    M = scene.masses.shape[0]
    blk = jnp.zeros((M, q, q), scene.masses.dtype)
    blk = blk.at[:, :d, :d].set(scene.masses[:, None, None] * jnp.eye(d, dtype=scene.masses.dtype))
    return blk.at[:, d:, d:].set(scene.inertias)


def _block_diag(blocks):
    M, q, _ = blocks.shape
    return jnp.einsum("ij,iab->iajb", jnp.eye(M, dtype=blocks.dtype), blocks).reshape(M * q, M * q)


def build_MB(scene: SceneBatch) -> Float[Array, "Mq Mq"]:
    """M_B = blockdiag(m_i I, H_i) (eq 6)."""
    return _block_diag(_mass_blocks(scene))


def _mass_blocks_inv(scene: SceneBatch) -> Float[Array, "M q q"]:
    """Inverse of each object's block, in closed form (1/m_i I and H_i^{-1}): no LAPACK call."""
    q, _, _ = sizes(scene)
    d = scene.dim
    M = scene.masses.shape[0]
    dt = scene.masses.dtype
    blk = jnp.zeros((M, q, q), dt)
    blk = blk.at[:, :d, :d].set((1.0 / scene.masses)[:, None, None] * jnp.eye(d, dtype=dt))
    Hinv = 1.0 / scene.inertias if d == 2 else inv_sym3(scene.inertias)
    return blk.at[:, d:, d:].set(Hinv)


def build_MB_inv(scene: SceneBatch) -> Float[Array, "Mq Mq"]:
    """M_B^{-1}, block by block."""
    return _block_diag(_mass_blocks_inv(scene))


def build_A(scene: SceneBatch) -> Float[Array, "Cc Kc"]:
    """A = D_O M_B^{-1} D_B^T: contact maintenance at rest is A f_C = 0 (eq 8, b = 0)."""
    return build_DO(scene) @ build_MB_inv(scene) @ build_DB(scene).T


def mass_centre(scene: SceneBatch) -> Float[Array, " d"]:
    """p_G: mass-weighted mean of the (unpadded) object positions."""
    w = scene.masses * scene.object_mask
    return jnp.sum(w[:, None] * scene.positions, axis=0) / jnp.sum(w)


def build_DG(scene: SceneBatch) -> Float[Array, "Mq q"]:
    """D_G: object i's block [[D(p_i - p_G)], [0, I]] maps the group's (a_G, alpha_G) to object i (eq 14)."""
    q, _, _ = sizes(scene)
    d = scene.dim
    k = q - d
    lever = scene.positions - mass_centre(scene)
    D = jax.vmap(point_jacobian)(lever)  # (M, d, q)
    low = jnp.broadcast_to(
        jnp.concatenate([jnp.zeros((k, d), D.dtype), jnp.eye(k, dtype=D.dtype)], axis=1), (D.shape[0], k, q)
    )
    blk = jnp.concatenate([D, low], axis=1) * scene.object_mask[:, None, None]
    return blk.reshape(-1, q)


@pytree
class Scales:
    """Characteristic scales of a scene: its group mass centre ``p_G``, mean object mass ``mass`` and the
    group's radius of gyration about p_G ``length`` (L^2 = (sum_i m_i |p_i - p_G|^2 + sum_i J_i) / sum_i m_i,
    J_i the object's polar moment: I_i in 2D, trace(H_i)/2 in 3D). All three are invariant under
    relabelling, and move and scale with the scene under rigid motions and changes of units."""

    centre: Float[Array, "*b d"]
    mass: Float[Array, "*b"]
    length: Float[Array, "*b"]


def scales(scene: SceneBatch) -> Scales:
    """The :class:`Scales` of one (unbatched) scene."""
    mask = scene.object_mask.astype(scene.masses.dtype)
    w = scene.masses * mask
    total = jnp.sum(w)
    pG = jnp.sum(w[:, None] * scene.positions, axis=0) / total
    J = scene.inertias[:, 0, 0] if scene.dim == 2 else 0.5 * jnp.trace(scene.inertias, axis1=1, axis2=2)
    L2 = (jnp.sum(w * jnp.sum((scene.positions - pG) ** 2, axis=1)) + jnp.sum(J * mask)) / total
    return Scales(pG, total / jnp.sum(mask), jnp.sqrt(L2))


def _pow2(x):
    return jnp.exp2(jnp.round(jnp.log2(x)))


def normalise(scene: SceneBatch, exact: Scales | None = None, *, pow2: bool = True) -> tuple[SceneBatch, Scales]:
    """The scene in units of its own size: lengths divided by a power of two near L, masses by a power of
    two near the mean mass (inertias by both), so that every program is well scaled whatever units the
    scene was written in. Powers of two make the change exact in binary floating point: no rounding
    is introduced, and the verdicts are exactly those of the scene (each program's right-hand side is
    multiplied by a positive factor, see ``docs/model.md``). Returns the scene and the power-of-two
    :class:`Scales` used (``centre`` is p_G, not subtracted: the builders only use differences).
    ``pow2=False`` divides by L and the mean mass themselves (what unit-free measures such as the distance
    to AFC use: the normalised scene is then the same in every unit system)."""
    sc = scales(scene) if exact is None else exact  # ``exact``: the scene's scales, if already computed
    mass, length = (_pow2(sc.mass), _pow2(sc.length)) if pow2 else (sc.mass, sc.length)
    inside = scene.object_mask
    one = jnp.ones((), scene.masses.dtype)
    masses = jnp.where(inside, scene.masses / mass, one)
    k = 1 if scene.dim == 2 else 3
    inertias = jnp.where(
        inside[:, None, None], scene.inertias / (mass * length**2), jnp.eye(k, dtype=scene.inertias.dtype)
    )
    out = dataclasses.replace(
        scene,
        positions=scene.positions / length,
        masses=masses,
        inertias=inertias,
        finger_points=scene.finger_points / length,
        contact_points=scene.contact_points / length,
    )
    return out, Scales(sc.centre, mass, length)


@pytree
class GraspMatrices:
    """The matrices of eqs (3)-(8), (14) for a batch (leading axis B), padded."""

    D_CB: Float[Array, "*b Fc Mq"]
    D_O: Float[Array, "*b Cc Mq"]
    D_B: Float[Array, "*b Kc Mq"]
    V: Float[Array, "*b Kc Kh"]
    M_B: Float[Array, "*b Mq Mq"]
    A: Float[Array, "*b Cc Kc"]
    D_G: Float[Array, "*b Mq q"]


def _all_matrices(scene: SceneBatch) -> GraspMatrices:
    return GraspMatrices(
        build_DCB(scene),
        build_DO(scene),
        build_DB(scene),
        build_V(scene),
        build_MB(scene),
        build_A(scene),
        build_DG(scene),
    )


@jax.jit
def grasp_matrices(batch: SceneBatch) -> GraspMatrices:
    """All grasp matrices of a batch in one jitted, vmapped call."""
    return jax.vmap(_all_matrices)(batch)

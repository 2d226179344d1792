"""The two kinds of AFC: the linear programs of eqs (13) and (15), verdicts and the quality Q.

For every scene and every direction e in {+e_k, -e_k}:
- first kind, object i (eq 13):  M_Bi e = (D_B^T V lam)_i,  A V lam = 0,  lam >= 0;
- second kind (eq 15):           M_B D_G e = D_B^T V lam,  lam >= 0.  (A V lam = 0 is implied because
  D_O D_G = 0, so those rows are dropped; keeping them changes no feasible set.)
Each minimises 1^T lam; z(e) is its optimal value (+inf when infeasible) and Q = 1 / max_e z(e).

A verdict alone needs fewer programs: the accelerations a program can give form a convex cone (G lam = t(e)
with lam >= 0 and t linear in e), so it is the whole space as soon as it holds q + 1 directions that
positively span it. ``spanning=True`` solves e_1..e_q and -(e_1 + .. + e_q) / sqrt(q) instead of the 2q
(no Q then).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._pytree import pytree
from ._grasp import (
    _mass_blocks,
    _mass_blocks_inv,
    build_DB,
    build_DG,
    build_DO,
    build_MB,
    contact_edges,
    normalise,
    scales,
    sizes,
)
from ._contacts import kinds_apart
from ._linalg import rank
from ._lp import INFEASIBLE, OPTIMAL, simplex_directions
from ._scene import SceneBatch


def directions(q: int, dtype=jnp.float64) -> Float[Array, "q2 q"]:
    """The 2q unit accelerations +e_1..+e_q, -e_1..-e_q (in this order)."""
    eye = jnp.eye(q, dtype=dtype)
    return jnp.concatenate([eye, -eye], axis=0)


def spanning_directions(q: int, dtype=jnp.float64) -> Float[Array, "q1 q"]:
    """q + 1 unit accelerations that positively span the space: +e_1..+e_q, -(e_1 + .. + e_q) / sqrt(q)."""
    eye = jnp.eye(q, dtype=dtype)
    return jnp.concatenate([eye, -jnp.ones((1, q), dtype) / jnp.sqrt(jnp.asarray(q, dtype))], axis=0)


def lp_programs(
    scene: SceneBatch, spanning: bool = False
) -> tuple[Float[Array, "M1 R N"], Float[Array, "M1 K R"]]:
    """Matrices and right-hand sides of one scene's programs.

    Returns G (M + 1, R, N) and t (M + 1, K, R): entries 0..M-1 are the first-kind programs of each
    object (eq 13), entry M the second-kind program (eq 15), for the K = 2q directions of
    :func:`directions` (``spanning``: the K = q + 1 of :func:`spanning_directions`). Rows are zero-padded
    to R = max(q + c C, q M); N = (F + C) h edges. Padded objects get t = 0.
    """
    q, c, h = sizes(scene)
    M = scene.masses.shape[0]
    # W = D_B^T V (Mq, N), the wrench of each edge force on each object, and A V = D_O M_B^{-1} W (Cc, N),
    # contact by contact and object by object: V and M_B^{-1} are block-diagonal, and the dense products
    # (mostly zeros) took 20-30 ms of a 3D batch's 100 (four objects, 16 fingers: 19 contacts)
    cones = contact_edges(scene)  # (K, c, h): the blocks of V
    K = cones.shape[0]
    W = jnp.einsum("kcm,kch->mkh", build_DB(scene).reshape(K, c, M * q), cones).reshape(M * q, K * h)
    N = W.shape[1]
    MinvW = jnp.einsum("mab,mbn->man", _mass_blocks_inv(scene), W.reshape(M, q, N)).reshape(M * q, N)
    AV = build_DO(scene) @ MinvW  # (Cc, N)
    Cc = AV.shape[0]
    R = max(q + Cc, q * M)
    E = (spanning_directions if spanning else directions)(q, W.dtype)
    mask = scene.object_mask.astype(W.dtype)

    G1 = jnp.concatenate([W.reshape(M, q, N), jnp.broadcast_to(AV, (M, Cc, N))], axis=1)
    t1 = jnp.einsum("mab,eb->mea", _mass_blocks(scene), E) * mask[:, None, None]
    t1 = jnp.concatenate([t1, jnp.zeros((M, E.shape[0], Cc), W.dtype)], axis=2)
    G2 = W
    t2 = (build_MB(scene) @ build_DG(scene) @ E.T).T  # (2q, Mq)

    pad = lambda x, axis: jnp.pad(x, [(0, R - x.shape[axis]) if a == axis else (0, 0) for a in range(x.ndim)])  # noqa: E731
    G = jnp.concatenate([pad(G1, 1), pad(G2, 0)[None]], axis=0)
    t = jnp.concatenate([pad(t1, 2), pad(t2, 1)[None]], axis=0)
    return G, t


@pytree
class AFCResult:
    """Verdicts and measures for a batch of scenes (leading axis B; M padded objects).

    ``*_holds``: every program of that kind is feasible. ``*_decided``: the verdict is certain (all
    programs converged, or one was proven infeasible); an undecided verdict must not be used.
    ``z_first`` (B, M, 2q) and ``z_second`` (B, 2q) are the optimal values (+inf when infeasible),
    ``status_*`` the LP result codes, ``quality_*`` the measure Q = 1 / max_e z(e) (0 when the kind fails),
    in the scene's units. ``quality_*_unitless`` is the same measure in the scene's own units (mean object
    mass 1, radius of gyration 1, see :func:`afc_jax.scales`): invariant under any change of units.
    """

    first_per_object: Bool[ArrayLike, "B M"]
    first_per_object_decided: Bool[ArrayLike, "B M"]
    first_kind: Bool[ArrayLike, " B"]
    first_decided: Bool[ArrayLike, " B"]
    second_kind: Bool[ArrayLike, " B"]
    second_decided: Bool[ArrayLike, " B"]
    quality_first_per_object: Float[ArrayLike, "B M"]
    quality_first: Float[ArrayLike, " B"]
    quality_second: Float[ArrayLike, " B"]
    quality_first_unitless: Float[ArrayLike, " B"]
    quality_second_unitless: Float[ArrayLike, " B"]
    z_first: Float[ArrayLike, "B M q2"]
    z_second: Float[ArrayLike, "B q2"]
    status_first: Int[ArrayLike, "B M q2"]
    status_second: Int[ArrayLike, "B q2"]
    rank_DB: Int[ArrayLike, " B"]
    rank_DO: Int[ArrayLike, " B"]
    iterations: Int[ArrayLike, " B"]


def unit_factors(q: int, d: int, mass, length, K: int | None = None):
    """Per direction (2q, or the first K), the factor that turns a program value of the normalised scene into
    the scene's units: the mean mass for the d translational directions, mass x length for the rotational ones."""
    k = jnp.arange(2 * q if K is None else K) % q
    return jnp.where(k[None, :] < d, mass[:, None], (mass * length)[:, None])  # (B, 2q)


def afc_from_lp(status, value, object_mask) -> dict:
    """Verdicts and Q from the LP results of ``lp_programs`` (status, value: (B, M + 1, 2q))."""
    opt = status == OPTIMAL
    holds = jnp.all(opt, axis=-1)
    fails = jnp.any(status == INFEASIBLE, axis=-1)
    zmax = jnp.max(jnp.where(opt, value, jnp.inf), axis=-1)
    Q = jnp.where(holds, 1.0 / jnp.maximum(zmax, 1e-300), 0.0)
    M = object_mask.shape[1]
    hold1, fail1, Q1 = holds[:, :M], fails[:, :M], Q[:, :M]
    first = jnp.all(hold1 | ~object_mask, axis=1)
    first_fail = jnp.any(fail1 & object_mask, axis=1)
    return dict(
        first_per_object=hold1 | ~object_mask,
        first_per_object_decided=hold1 | fail1 | ~object_mask,
        first_kind=first,
        first_decided=first | first_fail,
        second_kind=holds[:, M],
        second_decided=holds[:, M] | fails[:, M],
        quality_first_per_object=jnp.where(object_mask, Q1, jnp.inf),
        quality_first=jnp.min(jnp.where(object_mask, Q1, jnp.inf), axis=1),
        quality_second=Q[:, M],
        z_first=jnp.where(opt[:, :M], value[:, :M], jnp.inf),
        z_second=jnp.where(opt[:, M], value[:, M], jnp.inf),
        status_first=status[:, :M],
        status_second=status[:, M],
    )


def kind_rows(batch: SceneBatch) -> tuple[int, int]:
    """Rows of the first-kind programs (q + c C: an object and the padded object contacts) and of the
    second-kind ones (q M) of a padded batch; ``lp_programs`` pads both to the larger."""
    q, c, _ = sizes(batch)
    return q + c * batch.contact_mu.shape[-1], q * batch.masses.shape[-1]


def analyse_batch_impl(
    batch: SceneBatch,
    *,
    lp_chunk: int | None = None,
    rank_rtol: float = 1e-9,
    careful: bool = False,
    split_kinds: bool = True,
    all_directions: bool = True,
    spare: bool = True,
    spanning: bool = False,
) -> AFCResult:
    """Traceable body of :func:`analyse_batch`. The programs are solved for the normalised scene
    (:func:`afc_jax.normalise`), so verdicts do not depend on units or position. ``split_kinds=False``
    solves the first- and second-kind programs in one call of the LP engine (padded to the larger row
    count): the program compiles in about 60% of the time, for small batches where compiling dominates.
    ``all_directions=False``: a program (an object's, or the group's) stops at its first infeasible direction,
    whose later directions are ``SKIPPED`` (``z`` +inf): the verdicts and Q are the same, for less work.
    ``spare=False``: no in-call re-solve of the programs that end without a verdict (``simplex_directions``);
    they stay unfinished, for a host driver that solves them again (``afc_jax._driver``).
    ``spanning=True``: verdicts only, from the q + 1 directions of :func:`spanning_directions` (the same
    verdicts and decisions for fewer programs); ``z_*`` and ``status_*`` are then those directions' (K =
    q + 1) and every quality field is NaN (not computed)."""
    exact = jax.vmap(scales)(batch)
    batch, sc = jax.vmap(normalise)(batch, exact)
    G, t = jax.vmap(functools.partial(lp_programs, spanning=spanning))(batch)  # (B, M+1, R, N), (B, M+1, K, R)
    B, M1, R, N = G.shape
    nd = t.shape[2]
    M = M1 - 1
    # first- and second-kind programs have different row counts (q + cC and qM). Where one kind would be
    # padded by more than a third, they are solved apart, each unpadded; otherwise in one solve. The 2q
    # programs of one object (or of the group) share G and are solved in one tableau, one after another
    # by the dual simplex method (``afc_jax._lp.simplex_directions``).
    R1, R2 = kind_rows(batch)
    stop = not all_directions
    solve = functools.partial(
        simplex_directions, chunk=lp_chunk, careful=careful, stop_at_infeasible=stop, spare=spare
    )
    if split_kinds and kinds_apart(R1, R2):
        st1, v1, it1 = solve(G[:, :M, :R1].reshape(-1, R1, N), t[:, :M, :, :R1].reshape(-1, nd, R1))
        st2, v2, it2 = solve(G[:, M, :R2], t[:, M, :, :R2])
    else:
        st, v, it = solve(G.reshape(-1, R, N), t.reshape(-1, nd, R))
        st, v, it = st.reshape(B, M1, nd), v.reshape(B, M1, nd), it.reshape(B, M1, nd)
        st1, v1, it1, st2, v2, it2 = st[:, :M], v[:, :M], it[:, :M], st[:, M], v[:, M], it[:, M]
    status = jnp.concatenate([st1.reshape(B, M, nd), st2.reshape(B, 1, nd)], axis=1)
    value = jnp.concatenate([v1.reshape(B, M, nd), v2.reshape(B, 1, nd)], axis=1)
    it = jnp.concatenate([it1.reshape(B, -1), it2.reshape(B, -1)], axis=1)
    q = sizes(batch)[0]
    value = value * unit_factors(q, batch.dim, sc.mass, sc.length, nd)[:, None, :]  # exact: powers of two
    out = afc_from_lp(status, value, batch.object_mask)
    unitless = afc_from_lp(
        status, value / unit_factors(q, batch.dim, exact.mass, exact.length, nd)[:, None, :], batch.object_mask
    )
    out["quality_first_per_object"] = jnp.where(batch.object_mask, out["quality_first_per_object"], 0.0)
    out["quality_first_unitless"] = unitless["quality_first"]
    out["quality_second_unitless"] = unitless["quality_second"]
    if spanning:  # the values of q + 1 directions are no Q
        for name in [k for k in out if k.startswith("quality_")]:
            out[name] = jnp.full_like(out[name], jnp.nan)
    rank_DB = rank(jax.vmap(build_DB)(batch), rank_rtol)
    rank_DO = rank(jax.vmap(build_DO)(batch), rank_rtol)
    iters = jnp.sum(it.reshape(B, -1), axis=1).astype(jnp.int32)
    return AFCResult(**out, rank_DB=rank_DB, rank_DO=rank_DO, iterations=iters)


@functools.partial(jax.jit, static_argnames="careful")
def analyse_batch(batch: SceneBatch, careful: bool = False) -> AFCResult:
    """First- and second-kind AFC for a padded batch of scenes: one jitted call (eqs 13, 15).

    ``careful=True`` runs the LP engine's fallback settings (see ``afc_jax._lp.simplex``); the host driver uses it
    only for scenes with a program that did not converge the first time.
    """
    return analyse_batch_impl(batch, careful=careful)

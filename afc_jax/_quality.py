"""Differentiable AFC quality: the quality Q of ``docs/model.md`` for both kinds (eqs 13, 15), exact and smoothed.

Exact: z(e) = min 1^T lam s.t. G lam = t, lam >= 0 is solved by the batched simplex engine; at the optimal
basis B the dual y solves B^T y = c_B, and the sensitivity of the optimal value is

    dz = y^T (dt - dG lam*)                                        (LP sensitivity, exact where the
                                                                    optimal basis is unique)

G and t come from the jitted builders (``lp_programs``), so ``jax.grad`` / ``jax.jvp`` / ``jax.vmap`` reach
contact points, normals, mu, object positions, masses and inertias. Q = 1 / max_e z(e) (0 where a program is
infeasible: there the gradient is 0, since Q is constant at 0 around an infeasible scene).

Smoothed (parameter ``tau`` > 0): every program is relaxed to always be feasible,

    z_tau(e) = min 1^T lam + (1/tau) ||s||_1   s.t.  G lam + s = t,  lam >= 0,

with the slack s only on the acceleration rows (object i's q rows for the first kind, all rows for the
second); the contact-maintenance rows A V lam = 0 of eq (13) stay exact, so lam = 0 is always feasible,

and the maximum over directions (and objects, for Q_first) is replaced by a soft maximum in log space,
Q_tau = exp(-s logsumexp(log z_tau / s)) with softness s (default tau), so that the programs near the
worst one also steer the gradient. Where the kind fails, z_tau grows like (unmet acceleration) / tau, so
Q_tau is small but non-zero and its gradient points towards feasibility (it is 0 only where no
force at all helps a direction: then that program sits at lam = 0). As tau -> 0, z_tau = z exactly once
1/tau exceeds the duals' max-norm, the soft maximum is within a factor (#programs)^s of the maximum, and
Q_tau -> Q (Q = 0 included). Only first derivatives are provided (second derivatives of the
LP value are zero almost everywhere and are returned as such).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._pytree import pytree
from ._afc import lp_programs, unit_factors
from ._grasp import normalise
from ._linalg import solve
from ._lp import OPTIMAL, simplex
from ._scene import SceneBatch

sg = jax.lax.stop_gradient


def _duals(G, basis, cost=None):
    """Dual solution y (P, R) of each program at its final basis: B^T y = c_B, where column r of B is the
    basic column of row r (G's column, or e_r with cost 0 for an artificial left basic in a redundant row).
    ``cost`` (P, N): the objective's costs (default 1)."""
    P, R, N = G.shape
    structural = basis >= 0
    idx = jnp.clip(basis, 0, N - 1)
    cols = jnp.take_along_axis(G, idx[:, None, :], axis=2)  # (P, R, R): column r
    eye = jnp.broadcast_to(jnp.eye(R, dtype=G.dtype), (P, R, R))
    Bm = jnp.where(structural[:, None, :], cols, eye)
    cB = structural.astype(G.dtype) if cost is None else jnp.where(structural, jnp.take_along_axis(cost, idx, 1), 0.0)
    return solve(jnp.swapaxes(Bm, 1, 2), cB)


def lp_values(G: Float[Array, "P R N"], t: Float[Array, "P R"], cost=None):
    """Optimal values of ``min 1^T lam, G lam = t, lam >= 0`` with exact first derivatives in G and t.

    Returns (z, ok): z is the optimal value where ``ok`` (status OPTIMAL) and 0 elsewhere, with derivative
    y^T (dt - dG lam*) where ok and 0 elsewhere. The solve itself is not differentiated (its inputs are
    stopped); the derivative enters through a term that is zero in value."""
    Gs, ts = sg(G), sg(t)
    status, _, lam, _, basis = simplex(Gs, ts, cost=cost)
    ok = status == OPTIMAL
    y = _duals(Gs, basis, cost)
    y = jnp.where(ok[:, None] & jnp.all(jnp.isfinite(y), axis=1, keepdims=True), y, 0.0)
    lam = jnp.where(ok[:, None], lam, 0.0)
    dz = jnp.sum(y * (t - ts), axis=1) - jnp.einsum("pr,prn,pn->p", y, G - Gs, lam)
    value = jnp.sum(lam if cost is None else lam * cost, axis=1)
    return value + dz, ok


def _unit_normals(batch: SceneBatch) -> SceneBatch:
    def unit(n):
        norm = jnp.linalg.norm(jnp.where(jnp.any(n != 0, axis=-1, keepdims=True), n, 1.0), axis=-1, keepdims=True)
        return n / norm

    return dataclasses.replace(
        batch, finger_normals=unit(batch.finger_normals), contact_normals=unit(batch.contact_normals)
    )


@pytree
class Quality:
    """Quality of a batch (leading axis B; M padded objects): Q_first per object (0 for padded objects),
    Q_first = min over objects, Q_second. Exact values are 0 where the kind fails."""

    first_per_object: Float[ArrayLike, "B M"]
    first: Float[ArrayLike, " B"]
    second: Float[ArrayLike, " B"]


def _program_values(batch: SceneBatch, tau):
    """Program values z (B, M+1, 2q) in the scene's units, solved for the normalised scene."""
    nb, sc = jax.vmap(normalise)(_unit_normals(batch))
    G, t = jax.vmap(lp_programs)(nb)  # (B, M+1, R, N), (B, M+1, 2q, R)
    B, M1, R, N = G.shape
    nd = t.shape[2]
    factor = unit_factors(nd // 2, batch.dim, sc.mass, sc.length)  # (B, 2q)
    Gb = jnp.broadcast_to(G[:, :, None], (B, M1, nd, R, N)).reshape(-1, R, N)
    if tau is not None:
        # slack only on the acceleration rows (q rows of object i; all Mq rows of the second kind): the
        # contact-maintenance rows A V lam = 0 stay exact, so lam = 0 is feasible and partial progress counts
        q = nd // 2
        M = M1 - 1
        rows = jnp.arange(R)
        target = jnp.where(jnp.arange(M1)[:, None] < M, rows[None, :] < q, rows[None, :] < q * M)  # (M+1, R)
        tau_b = jnp.broadcast_to(jnp.asarray(tau, G.dtype), (B,))  # one tau for all, or one per scene
        tau_p = tau_b[:, None] * factor  # tau in the normalised programs' units, per direction
        slack = target[:, :, None] * jnp.eye(R, dtype=G.dtype)  # (M+1, R, R)
        slack = tau_p[:, None, :, None, None] * slack[None, :, None]
        slack = jnp.broadcast_to(slack, (B, M1, nd, R, R)).reshape(-1, R, R)
        Gb = jnp.concatenate([Gb, slack, -slack], axis=2)
    z, ok = lp_values(Gb, t.reshape(-1, R))
    return z.reshape(B, M1, nd) * factor[:, None, :], ok.reshape(B, M1, nd)


def quality(
    batch: SceneBatch,
    tau: float | Float[ArrayLike, "*b"] | None = None,
    softness: float | Float[ArrayLike, "*b"] | None = None,
) -> Quality:
    """Q_first (per object and overall) and Q_second of every scene of ``batch``, differentiable.

    ``tau`` and ``softness`` are scalars or one value per scene (shape (B,)).
    ``tau=None``: the exact quality (derivatives exact where the optimal bases are unique; 0 where the kind
    fails). ``tau > 0``: the smoothed quality of the module docstring, with the maximum over programs
    replaced by a soft maximum of log z_tau of temperature ``softness`` (default ``tau``; dimensionless, so
    Q_tau is within a factor P**softness of 1 / max z_tau for P programs). Non-zero gradients where the kind
    fails; Q_tau -> Q as tau, softness -> 0. ``tau`` has the units of Q (1/tau is the price of a unit of
    unmet acceleration): values well below the Q of interest (1e-3 for Q ~ 0.01-0.1) are near exact.
    Traceable: use inside ``jax.jit``, ``jax.grad`` (for the whole SceneBatch, whose index and mask fields
    are not differentiable: :func:`quality_and_grad`, or ``equinox.filter_grad``) and ``jax.vmap``. Normals
    need not be unit vectors.
    """
    z, ok = _program_values(batch, tau)
    mask = batch.object_mask
    M = mask.shape[1]
    if tau is None:
        zmax = jnp.max(z, axis=2)  # (B, M+1)
        holds = jnp.all(ok, axis=2) & (zmax > 0)
        Q = jnp.where(holds, 1.0 / jnp.where(holds, zmax, 1.0), 0.0)
        Q1 = jnp.where(mask, Q[:, :M], 0.0)
        first = jnp.min(jnp.where(mask, Q[:, :M], jnp.inf), axis=1)
        return Quality(Q1, first, Q[:, M])
    B = z.shape[0]
    s = jnp.broadcast_to(jnp.asarray(tau if softness is None else softness, z.dtype), (B,))
    tiny = jnp.finfo(z.dtype).tiny
    logz = jnp.log(
        jnp.maximum(jnp.where(ok, z, 1.0 / tiny), tiny)
    )  # an unfinished relaxed program (none seen) is hopeless
    logz1 = jnp.where(mask[:, :, None], logz[:, :M], -jnp.inf)

    def log_softmax(x, axes):
        r = jax.nn.logsumexp(x / s.reshape((B,) + (1,) * (x.ndim - 1)), axis=axes)
        return s.reshape((B,) + (1,) * (r.ndim - 1)) * r

    per = jnp.where(mask, jnp.exp(-log_softmax(jnp.where(mask[:, :, None], logz[:, :M], 0.0), 2)), 0.0)
    first = jnp.exp(-log_softmax(logz1, (1, 2)))
    return Quality(per, first, jnp.exp(-log_softmax(logz[:, M], 1)))


def quality_and_grad(batch: SceneBatch, kind: str = "second", tau: float | None = None, softness: float | None = None):
    """(Q of ``kind`` ("first" or "second"), d Q / d scene): the gradient is a SceneBatch whose float fields
    (points, normals, mu, positions, masses, inertias) hold dQ/d(field) per scene; other fields are None."""
    if kind not in ("first", "second"):
        raise ValueError(f"quality_and_grad: kind must be 'first' or 'second', got {kind!r}")

    def total(b):
        Q = getattr(quality(b, tau, softness), kind)
        return jnp.sum(Q), Q

    leaves, tree = jax.tree.flatten(batch)
    real = [jnp.issubdtype(jnp.result_type(x), jnp.inexact) for x in leaves]

    def of_floats(floats):  # the float fields differentiated, the others (indices, masks) held
        it = iter(floats)
        return total(jax.tree.unflatten(tree, [next(it) if f else x for x, f in zip(leaves, real)]))

    (_, Q), g = jax.value_and_grad(of_floats, has_aux=True)([x for x, f in zip(leaves, real) if f])
    it = iter(g)
    return Q, jax.tree.unflatten(tree, [next(it) if f else None for f in real])

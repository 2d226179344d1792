"""Distance to AFC: the feasibility relaxation of eqs (13) and (15), and the signed margin.

For each program (kind, object, direction e) of ``lp_programs`` on the scene normalised by its own size
(lengths / L, masses / mean mass: unit-free, so S is the identity there), the relative distance from the
required right-hand side t(e) to the cone the contacts can produce,

    d(e) = min_{lam >= 0} || G lam - t(e) || / || t(e) ||        (0 <= d <= 1: lam = 0 gives 1).

A kind's distance is D = max over its directions (and objects, for the first kind): 0 exactly where the
kind holds, in (0, 1] where it fails, continuous in the scene. Two norms:

- ``norm="l1"`` (the default): an LP, ``min 1^T (s+ + s-)  s.t.  G lam + s+ - s- = t``, solved exactly by
  the batched simplex engine (``afc_jax._lp``) with its derivative from the optimal duals (``lp_values``).
- ``norm="l2"``: the least-squares (QP) distance, solved exactly by the Lawson-Hanson active-set method
  (:func:`nnls`; each step a least-squares solve on the passive columns by element-wise Gaussian
  elimination, no LAPACK), its derivative by the envelope theorem (lam* fixed, ``jax.grad`` of
  ||G lam* - t|| / ||t||). Exact, but 10-100x slower than the LP on these sizes (``docs/model.md``).

The signed margin is the unit-free Q where the kind holds and -D where it fails: 0 on the AFC boundary.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._pytree import pytree
from ._afc import kind_rows, lp_programs
from ._contacts import kinds_apart
from ._grasp import normalise
from ._linalg import solve
from ._lp import OPTIMAL, simplex_directions
from ._quality import lp_values
from ._scene import SceneBatch

sg = jax.lax.stop_gradient
CONVERGED, NOT_CONVERGED = 0, 1


def nnls(G: Float[Array, "P R N"], t: Float[Array, "P R"]) -> tuple[Float[Array, "P N"], Int[Array, " P"]]:
    """min ||G x - t|| over x >= 0 for a batch of small problems (Lawson & Hanson 1974, ch. 23), with at
    most 3N outer and N inner steps. The passive set has at most K = min(R, N) columns (they stay linearly
    independent), so each least-squares step is a K x K solve on gathered columns. Returns x and a status
    (CONVERGED or NOT_CONVERGED)."""
    P, R, N = G.shape
    K = min(R, N)
    colnorm = jnp.sqrt(jnp.sum(G * G, axis=1))  # (P, N)
    tnorm = jnp.sqrt(jnp.sum(t * t, axis=1))
    tol = 1e-11 * colnorm * tnorm[:, None] + 1e-300  # (P, N): w_j below this counts as 0
    tiny = 1e-14

    def ls(passive):
        """Least squares on the passive columns: (P, N), zero elsewhere."""
        idx = jnp.argsort(~passive, axis=1, stable=True)[:, :K]  # passive columns first
        valid = jnp.take_along_axis(passive, idx, axis=1)  # (P, K)
        Gp = jnp.take_along_axis(G, idx[:, None, :], axis=2) * valid[:, None, :]  # (P, R, K)
        A = jnp.einsum("prk,prl->pkl", Gp, Gp) + jnp.eye(K, dtype=G.dtype) * (~valid)[:, :, None]
        z = solve(A, jnp.einsum("prk,pr->pk", Gp, t))
        z = jnp.where(valid & jnp.isfinite(z), z, 0.0)
        out = jnp.zeros((P, N), G.dtype)
        return jax.vmap(lambda o, i, v: o.at[i].add(v))(out, idx, z)

    def gradient(x):
        return jnp.einsum("prn,pr->pn", G, t - jnp.einsum("prn,pn->pr", G, x))

    def outer_cond(s):
        x, passive, done, k = s
        return (k < 3 * N) & ~jnp.all(done)

    def outer(s):
        x, passive, done, k = s
        w = gradient(x)
        cand = ~passive & (w > tol) & (colnorm > 0)
        full = jnp.sum(passive, axis=1) >= K
        done = done | ~jnp.any(cand, axis=1) | full
        j = jnp.argmax(jnp.where(cand, w, -jnp.inf), axis=1)
        passive = passive | ((jnp.arange(N)[None, :] == j[:, None]) & ~done[:, None])
        z = ls(passive)

        def negative(passive, z):
            return passive & (z <= tiny * jnp.max(jnp.abs(z), axis=1, keepdims=True))

        def inner_cond(u):
            x, passive, z, i = u
            return (i < N) & jnp.any(jnp.any(negative(passive, z), axis=1) & ~done)

        def inner(u):
            x, passive, z, i = u
            neg = negative(passive, z)
            active = jnp.any(neg, axis=1) & ~done
            ratio = jnp.where(neg, x / jnp.where(neg, x - z, 1.0), jnp.inf)
            alpha = jnp.clip(jnp.min(ratio, axis=1), 0.0, 1.0)
            x = jnp.where(active[:, None], x + alpha[:, None] * (z - x), x)
            drop = neg & (x <= tiny * jnp.max(jnp.abs(x), axis=1, keepdims=True))
            drop = drop | (neg & (jnp.arange(N)[None, :] == jnp.argmin(ratio, axis=1)[:, None]))
            passive = jnp.where(active[:, None], passive & ~drop, passive)
            x = jnp.where(passive, x, 0.0)
            return x, passive, ls(passive), i + 1

        x, passive, z, _ = jax.lax.while_loop(inner_cond, inner, (x, passive, z, 0))
        x = jnp.where(done[:, None], x, jnp.maximum(z, 0.0))
        return x, passive, done, k + 1

    init = (jnp.zeros((P, N), G.dtype), jnp.zeros((P, N), bool), tnorm == 0, 0)
    x, passive, done, _ = jax.lax.while_loop(outer_cond, outer, init)
    w = gradient(x)
    stuck = jnp.any((w > tol) & (colnorm > 0) & ~passive, axis=1) & (jnp.sum(passive, axis=1) < K)
    return x, jnp.where(stuck, NOT_CONVERGED, CONVERGED).astype(jnp.int32)


def relative_residual(G, t, x):
    """||G x - t|| / ||t|| (0 where t = 0), differentiable in G and t."""
    r = jnp.einsum("prn,pn->pr", G, x) - t
    tn = jnp.sum(t * t, axis=1)
    safe = jnp.where(tn > 0, tn, 1.0)
    return jnp.where(tn > 0, jnp.sqrt(jnp.sum(r * r, axis=1) / safe + 1e-300), 0.0)


@pytree
class Distance:
    """Distances to AFC of a batch (B scenes, M padded objects): ``first_per_object`` (B, M), ``first``
    and ``second`` (B,), each in [0, 1], 0 exactly where the kind holds; ``converged`` (B,)."""

    first_per_object: Float[ArrayLike, "B M"]
    first: Float[ArrayLike, " B"]
    second: Float[ArrayLike, " B"]
    converged: Bool[ArrayLike, " B"]


def distance(
    batch: SceneBatch,
    norm: str = "l1",
    *,
    differentiable: bool = True,
    careful: bool = False,
    need=None,
    split_kinds: bool = True,
) -> Distance:
    """The distances to AFC (module docstring) of a padded batch: traceable; differentiable unless
    ``differentiable=False`` (which skips the dual solves of the LP sensitivities: for sweeps and reports).
    ``careful``: the LP engine's fallback settings, for programs that did not converge (``converged``).
    ``need``: optionally ``(first (B, M, 2q), second (B, 2q))`` booleans, the directions whose program is
    not known to be feasible (status not OPTIMAL in the analysis); the others have D_k = 0 exactly (a
    feasible lam leaves no residual) and are not solved. ``split_kinds=False`` solves both kinds' programs
    in one call, padded to the larger row count (the same values; faster to compile, slower to run), as
    they are anyway where the row counts differ by less than a quarter."""
    if norm not in ("l1", "l2"):
        raise ValueError(f"distance: norm must be 'l1' or 'l2', got {norm!r}")
    unit, _ = jax.vmap(lambda s: normalise(s, pow2=False))(batch)
    G, t = jax.vmap(lp_programs)(unit)  # (B, M+1, R, N), (B, M+1, 2q, R)
    B, M1, R, N = G.shape
    nd = t.shape[2]
    M = M1 - 1
    R1, R2 = kind_rows(unit)

    def l1_program(Gm, rows):
        """``G lam + s+ - s- = t``, cost on the slacks: (P, rows, N + 2 rows) and its (P, N + 2 rows) cost."""
        P = Gm.shape[0]
        eye = jnp.broadcast_to(jnp.eye(rows, dtype=G.dtype), (P, rows, rows))
        cost = jnp.concatenate([jnp.zeros((P, N), G.dtype), jnp.ones((P, 2 * rows), G.dtype)], axis=1)
        return jnp.concatenate([Gm, eye, -eye], axis=2), cost

    def solve_kind(Gk, tk, rows):  # Gk (B, K, R, N), tk (B, K, 2q, R)
        K = Gk.shape[1]
        tb = tk[..., :rows].reshape(-1, rows)
        if norm == "l2":
            Gb = jnp.broadcast_to(Gk[:, :, None, :rows], (B, K, nd, rows, N)).reshape(-1, rows, N)
            x, status = nnls(sg(Gb), sg(tb))
            d = relative_residual(Gb, tb, sg(x))
            return d.reshape(B, K, nd), status.reshape(B, K, nd)
        if differentiable:
            Gb = jnp.broadcast_to(Gk[:, :, None, :rows], (B, K, nd, rows, N)).reshape(-1, rows, N)
            Ga, cost = l1_program(Gb, rows)
            z, ok = lp_values(Ga, tb, cost)
        else:  # the 2q right-hand sides of one matrix in one tableau (dual simplex, costs >= 0)
            Ga, cost = l1_program(Gk[:, :, :rows].reshape(B * K, rows, N), rows)
            st, z, _ = simplex_directions(Ga, tb.reshape(B * K, nd, rows), cost=cost, careful=careful)
            z, ok = z.reshape(-1), st.reshape(-1) == OPTIMAL
        t1 = jnp.sum(jnp.abs(tb), axis=1)
        d = jnp.where(t1 > 0, z / jnp.where(t1 > 0, t1, 1.0), 0.0)
        status = jnp.where(ok | (t1 == 0), CONVERGED, NOT_CONVERGED)
        return d.reshape(B, K, nd), status.reshape(B, K, nd)

    if need is not None:  # a zero right-hand side: D_k = 0, solved at once
        t = t * jnp.concatenate([need[0], need[1][:, None]], axis=1)[..., None].astype(t.dtype)
    if split_kinds and kinds_apart(R1, R2):  # as the analysis: apart where padding costs
        d1, s1 = solve_kind(G[:, :M], t[:, :M], R1)
        d2, s2 = solve_kind(G[:, M:], t[:, M:], R2)
    else:  # padded rows are 0 = 0: their slacks stay at 0 and cost nothing
        d, s = solve_kind(G, t, R)
        d1, s1, d2, s2 = d[:, :M], s[:, :M], d[:, M:], s[:, M:]
    mask = batch.object_mask
    per_object = jnp.where(mask, jnp.max(d1, axis=2), 0.0)
    ok1 = jnp.all(jnp.where(mask[:, :, None], s1 == CONVERGED, True), axis=(1, 2))
    ok = ok1 & jnp.all(s2 == CONVERGED, axis=(1, 2))
    return Distance(per_object, jnp.max(per_object, axis=1), jnp.max(d2[:, 0], axis=1), ok)


def margin(holds, quality_unitless, dist):
    """The signed margin: the unit-free Q where the kind holds, minus the distance where it fails."""
    return jnp.where(holds, quality_unitless, -dist)


@pytree
class Margin:
    """Signed margins of a batch (B,): the unit-free Q where the kind holds, minus the distance to AFC
    where it fails; and the distances themselves."""

    first: Float[ArrayLike, " B"]
    second: Float[ArrayLike, " B"]
    distance_first: Float[ArrayLike, " B"]
    distance_second: Float[ArrayLike, " B"]


def signed_margin(batch: SceneBatch) -> Margin:
    """The signed margins of every scene of ``batch``, differentiable (a loss term: maximise it). Q is the
    exact quality of the scene in its own units (``afc_jax.quality`` of the scene divided by its radius of
    gyration and mean mass), D the distance of :func:`distance`; both are continuous and 0 on the
    boundary, so the margin is continuous; its gradient is Q's (exact LP sensitivity) inside and D's
    (envelope theorem) outside."""
    from ._quality import quality

    unit, _ = jax.vmap(lambda s: normalise(s, pow2=False))(batch)
    Q = quality(unit)
    D = distance(batch)
    return Margin(margin(Q.first > 0, Q.first, D.first), margin(Q.second > 0, Q.second, D.second), D.first, D.second)

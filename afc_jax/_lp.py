"""Batched LP engine for the programs of eqs (13) and (15).

Every program has the form

    minimise 1^T lam   subject to   G lam = t,   lam >= 0,

with a small dense G (R x N).  The analysis solves the 2q programs that share one G together with
:func:`simplex_directions` (a dual simplex method over all right-hand sides in one tableau, each answer
checked); the engine below it, and its fallback, is a two-phase primal simplex method on a dense tableau,
written for a whole batch at once with the batch as the last (contiguous) axis, so every step is a
handful of fused element-wise operations over the batch rather than a small LAPACK call per program
(see ``docs/engine.md``).  Why simplex and not an interior point method: for programs
of ~10 x 10 a pivot costs one rank-1 update of the tableau (~R N flops, no factorisation), the
number of pivots is of the order of R, and the method returns an exact vertex, an exact
infeasibility verdict (phase-I optimum > 0) and needs no starting point.

Robustness for the rank-deficient equality systems these problems produce:
- rows are equilibrated (each row of [G | t] scaled to max-abs 1) and flipped so that t >= 0;
- phase I starts from an all-artificial basis; an artificial that is still basic at zero level after
  phase I (a redundant row) is pivoted out as soon as an entering column has a non-zero entry in its
  row, so it can never become positive in phase II;
- Dantzig's rule is used first and Bland's rule (which cannot cycle) after ``bland_after`` pivots;
- a program that does not finish within ``max_iter`` pivots is reported as ``MAX_ITER``, never as a
  verdict, and every optimal point is checked against the original constraints (``NUMERICAL`` if the
  residual is too large).
"""

from __future__ import annotations

import enum
import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int


class Status(enum.IntEnum):
    """Result code of one program (an ``int``: arrays of codes compare with the members)."""

    OPTIMAL = 0  #: solved; ``value`` and ``lam`` are an optimal vertex
    INFEASIBLE = 1  #: phase I ended with a positive infeasibility: no lam >= 0 solves G lam = t
    MAX_ITER = 2  #: stopped at the pivot cap: no verdict
    NUMERICAL = 3  #: the optimum failed its residual check against the original constraints: no verdict

    @property
    def message(self) -> str:
        return {
            0: "optimal",
            1: "infeasible",
            2: "max_iter (stopped at the pivot cap)",
            3: "numerical (the optimum failed its residual check)",
        }[int(self)]


OPTIMAL, INFEASIBLE, MAX_ITER, NUMERICAL = Status.OPTIMAL, Status.INFEASIBLE, Status.MAX_ITER, Status.NUMERICAL


def unfinished(status):
    """Where a program has no verdict (``MAX_ITER`` or ``NUMERICAL``); numpy or jax arrays of codes."""
    return status >= MAX_ITER


class SimplexResult(NamedTuple):
    """What :func:`simplex` returns for a flat batch of P programs (R rows)."""

    status: Int[Array, " P"]
    value: Float[Array, " P"]
    lam: Float[Array, "P N"]
    iterations: Int[Array, " P"]
    basis: Int[Array, "P R"]  # the column basic in each row; -1 where an artificial is (a redundant row)


class LPResult(eqx.Module):
    """Result of a batch of programs (leading axes are batch axes).

    status: result code per program (OPTIMAL, INFEASIBLE, MAX_ITER, NUMERICAL).
    value:  optimal value 1^T lam (``+inf`` unless status is OPTIMAL).
    lam:    an optimal vertex (zeros unless OPTIMAL).
    iterations: pivots taken.
    """

    status: Int[Array, "*batch"]
    value: Float[Array, "*batch"]
    lam: Float[Array, "*batch n"]
    iterations: Int[Array, "*batch"]

    @property
    def feasible(self) -> Bool[Array, "*batch"]:
        return self.status == OPTIMAL

    @property
    def converged(self) -> Bool[Array, "*batch"]:
        return (self.status == OPTIMAL) | (self.status == INFEASIBLE)


def _first(mask):
    """Index of the first True along axis 0 (0 where there is none, like ``jnp.argmax``): a plain
    min-reduce, which XLA's CPU backend vectorises (a variadic arg-reduce it does not: 3-5x slower)."""
    n = mask.shape[0]
    idx = jnp.min(jnp.where(mask, jnp.arange(n, dtype=jnp.int32)[:, None], n), axis=0)
    return jnp.where(idx < n, idx, 0)


def _argmax0(x):
    """``jnp.argmax(x, axis=0)`` (the first maximum) for arrays without NaN, as two plain reduces."""
    return _first(x >= jnp.max(x, axis=0)[None])


def _argmin0(x):
    """``jnp.argmin(x, axis=0)`` (the first minimum) for arrays without NaN, as two plain reduces."""
    return _first(x <= jnp.min(x, axis=0)[None])


def _solve_chunk(G, t, cost=None, *, max_iter, bland_after, tol_cost, tol_piv, tol_feas, tol_res):
    """Two-phase simplex for a chunk. G: (B, R, N), t: (B, R); ``cost`` (B, N) >= 0, default all ones."""
    B, R, N = G.shape
    dtype = G.dtype
    scale = jnp.maximum(jnp.max(jnp.abs(G), axis=2), jnp.abs(t))
    scale = jnp.where(scale > 0, scale, 1.0)
    sign = jnp.where(t < 0, -1.0, 1.0).astype(dtype)
    Gs = G * (sign / scale)[:, :, None]
    ts = t * sign / scale

    # Tableau, batch last: rows 0..R-1 constraints, row R phase-II costs, row R+1 phase-I costs.
    body = jnp.concatenate([jnp.transpose(Gs, (1, 2, 0)), ts.T[:, None, :]], axis=1)  # (R, N+1, B)
    c = jnp.ones((1, N, B), dtype) if cost is None else jnp.asarray(cost, dtype).T[None]
    cost2 = jnp.concatenate([c, jnp.zeros((1, 1, B), dtype)], axis=1)
    cost1 = -jnp.sum(body, axis=0, keepdims=True)
    T0 = jnp.concatenate([body, cost2, cost1], axis=0)  # (R+2, N+1, B)

    basis0 = jnp.full((R, B), -1, jnp.int32)  # -1: artificial basic in this row
    phase0 = jnp.ones((B,), jnp.int32)
    status0 = jnp.full((B,), MAX_ITER, jnp.int32)
    done0 = jnp.zeros((B,), bool)
    it0 = jnp.zeros((B,), jnp.int32)
    row_idx = jnp.arange(R, dtype=jnp.int32)[:, None]
    row_idx2 = jnp.arange(R + 2, dtype=jnp.int32)[:, None]

    def cond(state):
        k, _, _, _, _, done, _, _ = state
        return (k < max_iter) & ~jnp.all(done)

    def step(state):
        k, T, basis, phase, status, done, it, blocked = state
        d = jnp.where(phase[None, :] == 1, T[R + 1, :N, :], T[R, :N, :])  # (N, B)
        neg = (d < -tol_cost) & ~blocked
        any_neg = jnp.any(neg, axis=0)
        bland = it >= bland_after
        j = jnp.where(bland, _first(neg), _argmin0(d)).astype(jnp.int32)

        w = -T[R + 1, N, :]
        p1_end = (phase == 1) & (~any_neg | (w <= tol_feas))
        infeasible = p1_end & (w > tol_feas)
        optimal = (phase == 2) & ~any_neg
        active = ~done
        finish_inf = active & infeasible
        finish_opt = active & optimal
        to_p2 = active & p1_end & ~infeasible
        pivoting = active & ~(p1_end | optimal)

        colv = jnp.take_along_axis(T, j[None, None, :], axis=1)[:, 0, :]  # (R+2, B)
        a = colv[:R]
        rhs = jnp.maximum(T[:R, N, :], 0.0)
        is_art = basis < 0
        pos = a > tol_piv
        ratio = jnp.where(pos, rhs / jnp.where(pos, a, 1.0), jnp.inf)
        forced = (phase[None, :] == 2) & is_art & (jnp.abs(a) > tol_piv)
        ratio = jnp.where(forced, -1.0, ratio)
        rmin = jnp.min(ratio, axis=0)
        ties = ratio <= rmin[None, :] + 1e-12 * (1.0 + jnp.abs(rmin[None, :]))
        l_dantzig = _argmax0(jnp.where(ties, jnp.abs(a), -1.0))
        l_bland = _argmin0(jnp.where(ties, basis, N + 1))
        l = jnp.where(bland, l_bland, l_dantzig).astype(jnp.int32)
        # A column with no admissible pivot cannot improve (both objectives are bounded below), so its
        # negative reduced cost is rounding noise: it is blocked until the next real pivot.
        no_row = pivoting & ~jnp.isfinite(rmin)
        pivoting = pivoting & ~no_row

        oh_l = (row_idx2 == l[None, :]).astype(dtype)  # (R+2, B)
        prow = jnp.take_along_axis(T, l[None, None, :], axis=0)[0]  # (N+1, B)
        piv = jnp.sum(a * oh_l[:R], axis=0)
        piv = jnp.where(pivoting, piv, 1.0)
        f = jnp.where(pivoting[None, :], colv - oh_l, 0.0)
        T = T - f[:, None, :] * (prow / piv[None, :])[None, :, :]
        basis = jnp.where(pivoting[None, :] & (row_idx == l[None, :]), j[None, :], basis)

        blocked = jnp.where((pivoting | to_p2)[None, :], False, blocked)
        blocked = blocked | (no_row[None, :] & (jnp.arange(N)[:, None] == j[None, :]))
        status = jnp.where(finish_inf, INFEASIBLE, status)
        status = jnp.where(finish_opt, OPTIMAL, status)
        done = done | finish_inf | finish_opt
        phase = jnp.where(to_p2, 2, phase)
        it = it + pivoting.astype(jnp.int32)
        return k + 1, T, basis, phase, status, done, it, blocked

    state = (jnp.int32(0), T0, basis0, phase0, status0, done0, it0, jnp.zeros((N, B), bool))
    _, T, basis, _, status, _, it, _ = jax.lax.while_loop(cond, step, state)

    rhs = T[:R, N, :]  # (R, B)
    oh_b = (basis.T[:, :, None] == jnp.arange(N)[None, None, :]).astype(dtype)  # (B, R, N)
    lam = jnp.sum(oh_b * rhs.T[:, :, None], axis=1)  # element-wise, not a dot: tiny dots are slow on CPU
    lam = jnp.maximum(lam, 0.0)
    res = jnp.max(jnp.abs(jnp.sum(Gs * lam[:, None, :], axis=2) - ts), axis=1)
    bad = (status == OPTIMAL) & ((res > tol_res) | ~jnp.all(jnp.isfinite(lam), axis=1))
    status = jnp.where(bad, NUMERICAL, status)
    ok = status == OPTIMAL
    value = jnp.where(ok, jnp.sum(lam * c[0].T, axis=1), jnp.inf)
    lam = jnp.where(ok[:, None], lam, 0.0)
    return status, value, lam, it, basis.T


class DirectionsResult(NamedTuple):
    """What :func:`simplex_directions` returns for P programs, each with K right-hand sides."""

    status: Int[Array, "P K"]
    value: Float[Array, "P K"]
    iterations: Int[Array, "P K"]


def _solve_chunk_dual(G, t, cost=None, *, max_iter, bland_after, tol_piv, tol_feas, tol_res, tol_cost):
    """Dual simplex for a chunk, all K right-hand sides of a program in one tableau. G: (B, R, N), t: (B, K, R).

    The objective ``c^T lam`` (``cost`` (B, N) >= 0, default all ones) is the same for every right-hand
    side, so a basis that is dual feasible (reduced costs >= 0) for one is dual feasible for all. The start
    is the all-artificial basis with the artificials bounded to [0, 0]: its reduced costs are the costs
    (>= 0), so no phase I is needed. Then,
    right-hand side after right-hand side, the dual simplex method drives out every basic variable that
    violates its bounds (a structural below 0, an artificial not at 0), each right-hand side starting from
    the basis the previous one ended with. A right-hand side is optimal when no basic variable violates its
    bounds, and infeasible when a violating row has no admissible entering column (that row of B^-1 is a
    Farkas certificate, checked afterwards against the original data). An artificial that leaves is never
    needed again (it is fixed at 0), so the artificial columns are not kept.
    """
    B, R, N = G.shape
    K = t.shape[1]
    dtype = G.dtype
    # A zero right-hand side (a padded object, a direction the caller does not need) is optimal at 0 with
    # no pivot: those go first (the others keep their order) and a lane starts after them.
    nonzero = jnp.any(t != 0, axis=2)  # (B, K)
    perm = jnp.argsort(nonzero.astype(jnp.int32), axis=1, stable=True)
    t = jnp.take_along_axis(t, perm[:, :, None], axis=1)
    k0 = K - jnp.sum(nonzero, axis=1).astype(jnp.int32)  # (B,): the first non-zero one
    scale = jnp.maximum(jnp.max(jnp.abs(G), axis=2), jnp.max(jnp.abs(t), axis=1))  # (B, R)
    scale = jnp.where(scale > 0, scale, 1.0)
    Gs = G / scale[:, :, None]
    ts = t / scale[:, None, :]
    eye = jnp.broadcast_to(jnp.eye(R, dtype=dtype)[:, :, None], (R, R, B))
    body = jnp.concatenate([jnp.transpose(Gs, (1, 2, 0)), jnp.transpose(ts, (2, 1, 0)), eye], axis=1)
    c = jnp.ones((1, N, B), dtype) if cost is None else jnp.asarray(cost, dtype).T[None]
    costs = jnp.concatenate([c, jnp.zeros((1, K + R, B), dtype)], axis=1)
    # (R+1, N+K+R, B): columns are the structurals, the K right-hand sides and B^-1 (for certificates);
    # row R holds the reduced costs and minus the values
    T0 = jnp.concatenate([body, costs], axis=0)
    iota_r = jnp.arange(R, dtype=jnp.int32)[:, None]
    iota_k = jnp.arange(K, dtype=jnp.int32)[:, None]
    row_idx1 = jnp.arange(R + 1, dtype=jnp.int32)[:, None]
    lanes = jnp.arange(B)

    def cond(s):
        return (s[0] < K * (max_iter + 1)) & jnp.any(s[3] < K)

    def step(s):
        n, T, basis, k, status, value, its, xs, bs, itk = s
        kc = jnp.minimum(k, K - 1)
        xk = jnp.take_along_axis(T[:R, N : N + K, :], kc[None, None, :], axis=1)[:, 0, :]  # (R, B): basic values
        is_art = basis < 0
        viol = jnp.where(is_art, jnp.abs(xk), -xk)
        infeas = viol > tol_feas
        any_inf = jnp.any(infeas, axis=0)
        bland = itk >= bland_after
        # leaving row: the largest violation (Dantzig); with Bland's rule, the smallest variable index
        # (artificial of row r: N + r)
        var = jnp.where(is_art, N + iota_r, basis)
        r_dantzig = _argmax0(jnp.where(infeas, viol, -1.0))
        r_bland = _argmin0(jnp.where(infeas, var, N + R + 1))
        r = jnp.where(bland, r_bland, r_dantzig).astype(jnp.int32)
        prow = jnp.take_along_axis(T, r[None, None, :], axis=0)[0]  # (N+K+R, B)
        a = prow[:N]
        b = jnp.take_along_axis(xk, r[None, :], axis=0)[0]
        sg = jnp.where(b > 0, 1.0, -1.0).astype(dtype)  # > 0 only for an artificial above 0
        cand = sg[None, :] * a > tol_piv
        d = jnp.maximum(T[R, :N, :], 0.0)
        ratio = jnp.where(cand, d / jnp.where(cand, sg[None, :] * a, 1.0), jnp.inf)
        rmin = jnp.min(ratio, axis=0)
        ties = ratio <= rmin[None, :] + 1e-12 * (1.0 + jnp.abs(rmin[None, :]))
        j_dantzig = _argmax0(jnp.where(ties, jnp.abs(a), -1.0))
        j_bland = _first(ties)
        j = jnp.where(bland, j_bland, j_dantzig).astype(jnp.int32)

        active = k < K
        no_col = ~jnp.isfinite(rmin)
        finish_opt = active & ~any_inf
        finish_inf = active & any_inf & no_col
        finish_cap = active & any_inf & ~no_col & (itk >= max_iter)
        pivoting = active & any_inf & ~no_col & (itk < max_iter)

        colv = jnp.take_along_axis(T, j[None, None, :], axis=1)[:, 0, :]  # (R+1, B)
        piv = jnp.where(pivoting, jnp.take_along_axis(a, j[None, :], axis=0)[0], 1.0)
        f = jnp.where(pivoting[None, :], colv - (row_idx1 == r[None, :]).astype(dtype), 0.0)
        T = T - f[:, None, :] * (prow / piv[None, :])[None, :, :]
        basis = jnp.where(pivoting[None, :] & (iota_r == r[None, :]), j[None, :], basis)

        fin = finish_opt | finish_inf | finish_cap
        here = (iota_k == kc[None, :]) & fin[None, :]  # (K, B)
        code = jnp.where(finish_opt, OPTIMAL, jnp.where(finish_inf, INFEASIBLE, MAX_ITER))
        status = jnp.where(here, code[None, :], status)
        value = jnp.where(here, -T[R, N + kc, lanes][None, :], value)
        its = jnp.where(here, itk[None, :], its)
        # optimal: the basic values; infeasible: the certificate u = sign * (row r of B^-1)
        # (scattered: only the finishing lanes write; a select over all K would cost as much as a pivot)
        kk = jnp.where(fin, kc, K)  # out of range: dropped
        snap = jnp.where(finish_inf[None, :], sg[None, :] * prow[N + K :], xk)  # (R, B)
        xs = xs.at[kk, lanes].set(snap.T, mode="drop")
        bs = bs.at[kk, lanes].set(basis.T, mode="drop")
        itk = jnp.where(fin, 0, itk + pivoting.astype(jnp.int32))
        return n + 1, T, basis, k + fin.astype(jnp.int32), status, value, its, xs, bs, itk

    s0 = (
        jnp.int32(0),
        T0,
        jnp.full((R, B), -1, jnp.int32),
        k0,
        jnp.where(iota_k < k0[None, :], OPTIMAL, MAX_ITER).astype(jnp.int32),
        jnp.zeros((K, B), dtype),
        jnp.zeros((K, B), jnp.int32),
        jnp.zeros((K, B, R), dtype),
        jnp.full((K, B, R), -1, jnp.int32),
        jnp.zeros((B,), jnp.int32),
    )
    _, _, _, _, status, value, its, xs, bs, _ = jax.lax.while_loop(cond, step, s0)
    xs, bs = jnp.swapaxes(xs, 1, 2), jnp.swapaxes(bs, 1, 2)  # (K, R, B)

    # The basis matrix of each right-hand side's final basis: column i is the basic column of row i
    # (Gs's column, or e_i for an artificial).
    Gt = Gs.transpose(1, 2, 0)  # (R, N, B)
    structural = bs >= 0  # (K, R, B)
    Bm = jnp.where(
        structural[:, None],
        jnp.take_along_axis(jnp.broadcast_to(Gt[None], (K, R, N, B)), jnp.clip(bs, 0, N - 1)[:, None], axis=2),
        jnp.eye(R, dtype=dtype)[None, :, :, None],
    )  # (K, R, R, B)
    # Optimal: the vertex (the basic structurals' values) must solve the original, equilibrated equations.
    x = jnp.where(structural, jnp.maximum(xs, 0.0), 0.0)  # (K, R, B)
    res = jnp.max(jnp.abs(jnp.sum(Bm * x[:, None], axis=2) - ts.transpose(1, 2, 0)), axis=1)  # (K, B)
    bad_opt = (status == OPTIMAL) & ~(res <= tol_res)
    # Infeasible: u = sign * (row r of B^-1) must satisfy u^T G <= 0 < u^T t on the original data.
    u = xs
    uG = jnp.sum(u[:, :, None, :] * Gt[None], axis=1)  # (K, N, B)
    ut = jnp.sum(u * ts.transpose(1, 2, 0), axis=1)  # (K, B)
    size = jnp.sum(jnp.abs(u), axis=1)
    certified = (jnp.max(uG, axis=1) <= tol_res * size) & (ut >= tol_feas * size) & jnp.isfinite(size)
    bad_inf = (status == INFEASIBLE) & ~certified
    status = jnp.where(bad_opt | bad_inf, NUMERICAL, status)
    value = jnp.where(status == OPTIMAL, value, jnp.inf)
    back = jnp.argsort(perm, axis=1)  # to the caller's order of right-hand sides
    return tuple(jnp.take_along_axis(x.T, back, axis=1) for x in (status, value, its))


def simplex_directions(
    G,
    t,
    *,
    chunk: int | None = None,
    max_iter: int | None = None,
    bland_after: int | None = None,
    tol: dict | None = None,
    careful: bool = False,
    cost=None,
) -> DirectionsResult:
    """Traceable batched solve of ``min 1^T lam, G lam = t_k, lam >= 0`` for K right-hand sides per matrix.
    G: (P, R, N), t: (P, K, R); ``cost`` (P, N), non-negative, replaces the 1s (``c^T lam``).
    Returns a :class:`DirectionsResult` ((P, K) status, value, pivots).

    The K programs of one G share one tableau and are solved by the dual simplex method one after another,
    each from the basis the previous one ended with (``_solve_chunk_dual``); every optimal vertex is checked
    against the equations and every infeasibility against its Farkas certificate, in float64 on the
    original data (``NUMERICAL`` where a check fails). ``careful`` solves each (G, t_k) on its own with the
    primal engine's careful settings (:func:`simplex`), the fallback for programs without a verdict.
    """
    P, R, N = G.shape
    K = t.shape[1]
    if careful:
        out = simplex(
            jnp.broadcast_to(G[:, None], (P, K, R, N)).reshape(-1, R, N),
            t.reshape(-1, R),
            careful=True,
            tol=tol,
            cost=None if cost is None else jnp.broadcast_to(cost[:, None], (P, K, N)).reshape(-1, N),
        )
        return DirectionsResult(out.status.reshape(P, K), out.value.reshape(P, K), out.iterations.reshape(P, K))
    tol = {**default_tolerances(G.dtype), **(tol or {})}
    max_iter = int(max_iter if max_iter is not None else 10 * (R + N) + 50)
    bland_after = int(bland_after if bland_after is not None else 2 * (R + N))
    chunk = int(max(1, min(chunk or (auto_chunk_dual(R, N, K) if _on_cpu() else P), P)))
    nchunk = -(-P // chunk)
    pad = nchunk * chunk - P
    Gp = jnp.pad(G, ((0, pad), (0, 0), (0, 0)))
    tp = jnp.pad(t, ((0, pad), (0, 0), (0, 0)))
    cp = jnp.pad(jnp.ones((P, N), G.dtype) if cost is None else jnp.asarray(cost, G.dtype), ((0, pad), (0, 0)))
    kw = dict(max_iter=max_iter, bland_after=bland_after, **{k: float(v) for k, v in tol.items()})
    if nchunk == 1:
        out = _solve_chunk_dual(Gp, tp, cp, **kw)
    else:
        out = jax.lax.map(
            lambda xs: _solve_chunk_dual(*xs, **kw),
            (Gp.reshape(nchunk, chunk, R, N), tp.reshape(nchunk, chunk, K, R), cp.reshape(nchunk, chunk, N)),
        )
        out = tuple(o.reshape((nchunk * chunk,) + o.shape[2:]) for o in out)
    status, value, its = (o[:P] for o in out)
    # The few programs without a verdict (a failed check, the cap) are solved again by the primal engine
    # in the same call: up to ``spare`` of them, so that a re-run (and its compilation) is rarely needed.
    spare = max(8, -(-P * K // 64))
    flat = unfinished(status.reshape(-1))
    (idx,) = jnp.nonzero(flat, size=spare, fill_value=P * K)
    take = jnp.minimum(idx, P * K - 1)
    again = simplex(G[take // K], t.reshape(-1, R)[take], tol=tol, cost=None if cost is None else cost[take // K])
    use = (idx < P * K) & ~unfinished(again.status)
    where = jnp.where(use, idx, P * K)  # out of range: dropped
    status = status.reshape(-1).at[where].set(again.status, mode="drop").reshape(P, K)
    value = value.reshape(-1).at[where].set(again.value, mode="drop").reshape(P, K)
    its = its.reshape(-1).at[where].set(again.iterations, mode="drop").reshape(P, K)
    return DirectionsResult(status, value, its)


def _on_cpu() -> bool:
    """Whether the default backend is the CPU. The chunk sizes are tuned for it: one core runs a call's
    loops one after another, so small chunks waste least on their slowest program. An accelerator runs
    the lanes of one loop in parallel, so there every program of a call goes into one loop (untested here:
    no GPU was available)."""
    return jax.default_backend() == "cpu"


def auto_chunk_dual(R: int, N: int, K: int) -> int:
    """Tableaux per dual simplex loop: the largest power of two from 2 to 16 with at most about 20,000
    tableau entries per loop (measured on a 2-core CPU: 16 for three discs or three spheres, 8 and 4 for
    the larger 3D programs of the mixed file, which run 3-4x slower at 16)."""
    c = 16
    while c > 2 and c * (R + 1) * (N + K + R) > 20000:
        c //= 2
    return c


def auto_chunk(R: int, N: int) -> int:
    """Programs per simplex loop: small, since a loop runs until its slowest program is done (measured
    best at about 2,000 tableau entries per loop on a 2-core CPU, for 2D and 3D programs alike)."""
    c = 4
    while 2 * c * (R + 2) * (N + 1) <= 2048 and c < 128:
        c *= 2
    return c


def simplex(
    G,
    t,
    *,
    chunk: int | None = None,
    max_iter: int | None = None,
    bland_after: int | None = None,
    tol: dict | None = None,
    careful: bool = False,
    cost=None,
) -> SimplexResult:
    """Traceable batched solve of ``min 1^T lam, G lam = t, lam >= 0``. G: (P, R, N), t: (P, R);
    ``cost`` (P, N), non-negative, replaces the 1s of the objective (``c^T lam``).

    Runs chunks of ``chunk`` programs one after another (``lax.map``), each with its own simplex loop,
    so a slow program holds back only its chunk. ``careful`` is the fallback for programs that ended
    ``MAX_ITER`` or ``NUMERICAL``: Bland's rule from the first pivot, a 4x longer cap and a 100x stricter
    pivot tolerance. Returns a :class:`SimplexResult` (status, value, lam, iterations, final basis).
    :func:`solve_lp` is the jitted entry point for users, with any batch axes and checked inputs.
    """
    P, R, N = G.shape
    tol = {**default_tolerances(G.dtype), **(tol or {})}
    max_iter = int(max_iter if max_iter is not None else 10 * (R + N) + 50)
    bland_after = int(bland_after if bland_after is not None else 2 * (R + N))
    chunk = int(max(1, min(chunk or (auto_chunk(R, N) if _on_cpu() else P), P)))
    nchunk = -(-P // chunk)
    pad = nchunk * chunk - P
    Gp = jnp.pad(G, ((0, pad), (0, 0), (0, 0)))
    tp = jnp.pad(t, ((0, pad), (0, 0)))
    cp = jnp.pad(jnp.ones((P, N), G.dtype) if cost is None else jnp.asarray(cost, G.dtype), ((0, pad), (0, 0)))
    kw = dict(max_iter=max_iter, bland_after=bland_after, **{k: float(v) for k, v in tol.items()})
    if careful:  # Bland's rule from the start, a 4x longer cap and a 100x stricter pivot tolerance
        kw.update(max_iter=4 * max_iter, bland_after=0, tol_piv=100.0 * kw["tol_piv"])

    def solve(Gc, tc, cc):
        return _solve_chunk(Gc, tc, None if cost is None else cc, **kw)

    if nchunk == 1:
        out = solve(Gp, tp, cp)
    else:
        out = jax.lax.map(
            lambda xs: solve(*xs),
            (Gp.reshape(nchunk, chunk, R, N), tp.reshape(nchunk, chunk, R), cp.reshape(nchunk, chunk, N)),
        )
        out = tuple(o.reshape((nchunk * chunk,) + o.shape[2:]) for o in out)
    return SimplexResult(*(o[:P] for o in out))


@functools.partial(jax.jit, static_argnames=("chunk", "max_iter", "bland_after", "tol_items"))
def _solve_jit(G, t, *, chunk, max_iter, bland_after, tol_items):
    return simplex(G, t, chunk=chunk, max_iter=max_iter, bland_after=bland_after, tol=dict(tol_items))[:4]


def default_tolerances(dtype) -> dict:
    """Tolerances for the simplex engine, by precision (rows are equilibrated to max-abs 1)."""
    if jnp.dtype(dtype) == jnp.float64:
        return dict(tol_cost=1e-9, tol_piv=1e-9, tol_feas=1e-9, tol_res=1e-7)
    return dict(tol_cost=1e-5, tol_piv=1e-5, tol_feas=1e-5, tol_res=1e-3)


def solve_lp(
    G: ArrayLike,
    t: ArrayLike,
    *,
    chunk: int | None = None,
    max_iter: int | None = None,
    bland_after: int | None = None,
    **tolerances,
) -> LPResult:
    """Solve ``min 1^T lam  s.t.  G lam = t, lam >= 0`` for every program of a batch.

    G: (..., R, N), t: (..., R), any number of leading batch axes (checked here, with a message). Zero rows
    and zero columns (padding) are allowed and change nothing.  Returns an :class:`LPResult` with the same batch axes.
    ``max_iter`` caps the pivots (default ``10 (R + N) + 50``); programs that hit it get ``MAX_ITER``.
    """
    G = jnp.asarray(G)
    t = jnp.asarray(t, dtype=G.dtype)
    if G.ndim < 2 or t.shape != G.shape[:-1]:
        raise ValueError(
            f"solve_lp: G has shape {G.shape} and t has shape {t.shape}; expected (..., R, N) and (..., R)"
        )
    if not jnp.issubdtype(G.dtype, jnp.floating):
        G = G.astype(jnp.result_type(float))
        t = t.astype(G.dtype)
    batch = G.shape[:-2]
    R, N = G.shape[-2:]
    P = int(np.prod(batch)) if batch else 1
    tol = default_tolerances(G.dtype)
    unknown = set(tolerances) - set(tol)
    if unknown:
        raise TypeError(f"solve_lp: unknown tolerance(s) {sorted(unknown)}; expected some of {sorted(tol)}")
    tol.update({k: float(v) for k, v in tolerances.items()})
    status, value, lam, it = _solve_jit(
        G.reshape(P, R, N),
        t.reshape(P, R),
        chunk=chunk,
        max_iter=max_iter,
        bland_after=bland_after,
        tol_items=tuple(sorted(tol.items())),
    )
    return LPResult(
        status=status.reshape(batch),
        value=value.reshape(batch),
        lam=lam.reshape(batch + (N,)),
        iterations=it.reshape(batch),
    )

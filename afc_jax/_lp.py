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
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._pytree import pytree
from ._linalg import solve as _linalg_solve


class Status(enum.IntEnum):
    """Result code of one program (an ``int``: arrays of codes compare with the members)."""

    OPTIMAL = 0  #: solved; ``value`` and ``lam`` are an optimal vertex
    INFEASIBLE = 1  #: phase I ended with a positive infeasibility: no lam >= 0 solves G lam = t
    MAX_ITER = 2  #: stopped at the pivot cap: no verdict
    NUMERICAL = 3  #: the optimum failed its residual check against the original constraints: no verdict
    SKIPPED = -1  #: not solved: another right-hand side of the same matrix is infeasible (``stop_at_infeasible``)

    @property
    def message(self) -> str:
        return {
            0: "optimal",
            1: "infeasible",
            2: "max_iter (stopped at the pivot cap)",
            3: "numerical (the optimum failed its residual check)",
            -1: "skipped (another direction of the same program is infeasible)",
        }[int(self)]


OPTIMAL, INFEASIBLE, MAX_ITER, NUMERICAL = Status.OPTIMAL, Status.INFEASIBLE, Status.MAX_ITER, Status.NUMERICAL
SKIPPED = Status.SKIPPED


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


@pytree
class LPResult:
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
    """Index of the first True along axis 0 of an array of any rank (0 where there is none, like
    ``jnp.argmax``): a plain min-reduce, which XLA's CPU backend vectorises (a variadic arg-reduce it does
    not: 3-5x slower)."""
    n = mask.shape[0]
    iota = jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (mask.ndim - 1))
    idx = jnp.min(jnp.where(mask, iota, n), axis=0)
    return jnp.where(idx < n, idx, 0)


def _argmax0(x):
    """``jnp.argmax(x, axis=0)`` (the first maximum) for arrays without NaN, as two plain reduces."""
    return _first(x >= jnp.max(x, axis=0)[None])


def _argmax_packed(key):
    """The first index of the largest non-negative ``key`` along axis 0 (0 where there is none; negative
    keys are not candidates) in one max-reduce: the index (b = bits of n - 1) is packed into the low b bits
    of the key's bit pattern (non-negative floats order as their bits), so keys that differ only there
    (relatively, by less than 2^(b - 52) in float64, 2^(b - 23) in float32) count as equal and the first of
    them wins. ``_argmax0`` takes two reduces; with it the dual simplex's pick of the entering column took
    10-15% more time on 3D programs."""
    n = key.shape[0]
    b = max(1, (n - 1).bit_length())
    itype = jnp.int64 if key.dtype == jnp.float64 else jnp.int32
    mask = (1 << b) - 1
    bits = jax.lax.bitcast_convert_type(jnp.maximum(key, 0.0).astype(key.dtype), itype)
    iota = jnp.arange(n, dtype=itype).reshape((n,) + (1,) * (key.ndim - 1))
    packed = jnp.where(key >= 0, (bits & ~mask) | (mask - iota), -1)
    top = jnp.max(packed, axis=0)
    return jnp.where(top >= 0, mask - (top & mask), 0).astype(jnp.int32)


def _argmin0(x):
    """``jnp.argmin(x, axis=0)`` (the first minimum) for arrays without NaN, as two plain reduces."""
    return _first(x <= jnp.min(x, axis=0)[None])


def _solve_chunk(G, t, cost=None, *, max_iter, bland_after, tol_cost, tol_piv, tol_feas, tol_res, refine=False):
    """Two-phase simplex for a chunk. G: (B, R, N), t: (B, R); ``cost`` (B, N) >= 0, default all ones.
    ``refine``: see :func:`_primal_check`."""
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
    iota_n = jnp.arange(N, dtype=dtype)[:, None]

    def cond(state):
        k, _, _, _, _, done, _, _ = state
        return (k < max_iter) & ~jnp.all(done)

    def step(state):
        k, T, basis, phase, status, done, it, blocked = state
        d = jnp.where(phase[None, :] == 1, T[R + 1, :N, :], T[R, :N, :])  # (N, B)
        neg = (d < -tol_cost) & ~blocked
        any_neg = jnp.any(neg, axis=0)
        bland = it >= bland_after
        # one arg-min for both rules: the reduced cost, or under Bland's rule the index of a negative one
        j = _argmin0(jnp.where(bland[None, :], jnp.where(neg, iota_n, N), d))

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
        # the largest pivot among the ties, or under Bland's rule the smallest basic index (one arg-max)
        l = _argmax0(jnp.where(ties, jnp.where(bland[None, :], -basis.astype(dtype), jnp.abs(a)), -jnp.inf))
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

    status, value, lam = _primal_check(Gs, ts, basis.T, T[:R, N, :].T, status, c[0].T, tol_res, refine)
    status = _primal_certificate(Gs, ts, basis.T, status, tol_res, tol_feas)
    return status, value, lam, it, basis.T


def _basis_matrix(Gs, basis):
    """(B, R, R): column i is the column of row i's basic variable (e_i for an artificial, basis -1)."""
    R, N = Gs.shape[1:]
    cols = jnp.take_along_axis(Gs, jnp.clip(basis, 0, N - 1)[:, None, :], axis=2)
    return jnp.where((basis >= 0)[:, None, :], cols, jnp.eye(R, dtype=Gs.dtype))


def _primal_certificate(Gs, ts, basis, status, tol_res, tol_feas):
    """An INFEASIBLE verdict of phase I must come with its Farkas certificate, as in the dual engine: the
    phase-I duals y (B^T y = c_B, 1 for a basic artificial, 0 for a structural) must satisfy
    y^T G <= 1e-7 |y|_1 and y^T t >= 1e-9 |y|_1 on the equilibrated data; else the program is NUMERICAL.
    A basis without artificials has y = 0: no certificate. (Rounding once ended phase I of a feasible program
    of a scene with a mass ratio of 3e4 on such a basis with a positive phase-I objective, and it was reported
    infeasible.)"""
    bad = status == INFEASIBLE

    def certify(status):
        y = _linalg_solve(jnp.swapaxes(_basis_matrix(Gs, basis), 1, 2), (basis < 0).astype(Gs.dtype))
        uG = jnp.max(jnp.sum(y[:, :, None] * Gs, axis=1), axis=1)
        size = jnp.sum(jnp.abs(y), axis=1)
        ok = (uG <= tol_res * size) & (jnp.sum(y * ts, axis=1) >= tol_feas * size) & (size > 0) & jnp.isfinite(size)
        return jnp.where(bad & ~ok, NUMERICAL, status)

    return jax.lax.cond(jnp.any(bad), certify, lambda s: s, status)


def _primal_check(Gs, ts, basis, xb, status, cost, tol_res, refine=False):
    """The check of a chunk's optimal vertices on the equilibrated data. Gs: (B, R, N), ts, basis (-1: an
    artificial), xb (the tableau's basic values): (B, R); cost: (B, N). A vertex that misses the residual
    check is NUMERICAL, unless ``refine`` (the careful re-solve) and its values solved afresh from its
    basis pass it: the tableau is never refactorised, so after hundreds of pivots its values can drift
    although the basis is right. Returns (status, value, lam)."""
    B, R, N = Gs.shape
    oh_b = (basis[:, :, None] == jnp.arange(N)[None, None, :]).astype(Gs.dtype)  # (B, R, N)

    def vertex(xb):  # lambda (B, N) and its residual (B,); element-wise, not dots: tiny dots are slow on CPU
        lam = jnp.maximum(jnp.sum(oh_b * xb[:, :, None], axis=1), 0.0)
        res = jnp.max(jnp.abs(jnp.sum(Gs * lam[:, None, :], axis=2) - ts), axis=1)
        return lam, jnp.where(jnp.all(jnp.isfinite(lam), axis=1), res, jnp.inf)

    lam, res = vertex(xb)
    if refine:
        redo = (status == OPTIMAL) & ~(res <= tol_res)

        def afresh(xb):
            structural = basis >= 0
            y = _linalg_solve(_basis_matrix(Gs, basis), jnp.asarray(ts))
            y = jnp.where(structural, jnp.maximum(y, 0.0), 0.0)
            return jnp.where((redo & jnp.all(jnp.isfinite(y), axis=1))[:, None], y, xb)

        lam2, res2 = vertex(jax.lax.cond(jnp.any(redo), afresh, lambda xb: xb, jnp.asarray(xb)))
        lam, res = jnp.where(redo[:, None], lam2, lam), jnp.where(redo, res2, res)
    status = jnp.where((status == OPTIMAL) & ~(res <= tol_res), NUMERICAL, status)
    ok = status == OPTIMAL
    value = jnp.where(ok, jnp.sum(lam * cost, axis=1), jnp.inf)
    return status, value, jnp.where(ok[:, None], lam, 0.0)


class DirectionsResult(NamedTuple):
    """What :func:`simplex_directions` returns for P programs, each with K right-hand sides."""

    status: Int[Array, "P K"]
    value: Float[Array, "P K"]
    iterations: Int[Array, "P K"]


def _dual_order(t):
    """Per program, the right-hand sides reordered so that the zero ones (a padded object, a direction the
    caller does not need: optimal at 0 with no pivot) come first: (perm (P, K), t reordered, k0 (P,): the
    first non-zero one)."""
    K = t.shape[1]
    nonzero = jnp.any(t != 0, axis=2)  # (P, K)
    perm = jnp.argsort(nonzero.astype(jnp.int32), axis=1, stable=True)
    t = jnp.take_along_axis(t, perm[:, :, None], axis=1)
    k0 = K - jnp.sum(nonzero, axis=1).astype(jnp.int32)
    return perm, t, k0


def _row_scale(G, t):
    """Equilibration of each row of [G | t_1 .. t_K] to max-abs 1: (P, R)."""
    scale = jnp.maximum(jnp.max(jnp.abs(G), axis=2), jnp.max(jnp.abs(t), axis=1))
    return jnp.where(scale > 0, scale, 1.0)


def _dual_outcome(active, any_inf, rmin, itk, max_iter):
    """What a dual simplex step does with each active lane: its right-hand side is optimal (no basic
    variable violates its bounds), infeasible (a violating row without an admissible entering column:
    ``rmin`` infinite), stopped at the pivot cap, or it pivots. Element-wise, any shape."""
    no_col = ~jnp.isfinite(rmin)
    return (
        active & ~any_inf,
        active & any_inf & no_col,
        active & any_inf & ~no_col & (itk >= max_iter),
        active & any_inf & ~no_col & (itk < max_iter),
    )


def _dual_lanes(
    G,
    t,
    cost,
    k0,
    scale,
    lanes,
    stop_at_infeasible=False,
    *,
    max_iter,
    bland_after,
    tol_piv,
    tol_feas,
    tol_res,
    tol_cost,
):
    """The dual simplex loop over all P programs of a call, ``lanes`` tableaux at a time. G: (P, R, N),
    t: (P, K, R) (zero right-hand sides first, ``k0`` (P,) the first non-zero one), cost (P, N) >= 0,
    ``scale`` (P, R) the rows' equilibration (``_row_scale``).

    Each lane holds one program's tableau ``[G | t_1 .. t_K | B^-1]`` (equilibrated rows, the reduced costs
    below) and drives its K right-hand sides to optimality or infeasibility one after another, each from
    the basis the previous one ended with. The start is the all-artificial basis with the artificials
    bounded to [0, 0]: its reduced costs are the costs (>= 0), so it is dual feasible for every right-hand
    side and no phase I is needed. A right-hand side is optimal when no basic variable violates its bounds
    (a structural below 0, an artificial not at 0), infeasible when a violating row has no admissible
    entering column (that row of B^-1 is a Farkas certificate). An artificial that leaves is never needed
    again (it is fixed at 0), so the artificial columns are not kept.

    A lane whose program is done takes the next program of the queue in the same loop, so no lane waits for the
    slowest program of a fixed chunk (measured: with chunks of 16, 2.4x more lane-steps than pivots on the 3D
    mixed file; small tableaux, where loops are compiled kernel by kernel, are solved in fixed chunks instead,
    ``fixed_chunks``). The step is written for one lane (``pivot``) and vmapped with the lanes as the first
    axis: each lane's tableau is contiguous, so the rank-1 update runs along its rows and a refill copies whole
    tableaux (measured 12-30% less time per pivot on the 3D mixed file's programs than with the lanes last,
    where XLA transposed the gathered pivot row inside the update loop). With ``stop_at_infeasible``, a program
    whose right-hand side ends infeasible is done: its later ones are ``SKIPPED``. Returns, per program and
    right-hand side (P, K): status, value, pivots, and the snapshot the checks need (basic values, or the
    certificate u, and the basis: (P, K, R)).
    """
    P, R, N = G.shape
    K = t.shape[1]
    L = lanes
    W = N + K + R
    dtype = G.dtype
    work = k0 < K
    order = jnp.argsort(~work, stable=True).astype(jnp.int32)  # programs with work first, in order
    nwork = jnp.sum(work).astype(jnp.int32)
    # every program's starting tableau (P, R + 1, W), built at once: a refill then only gathers its
    # lanes' ones (measured 11% less time on the 3D mixed file's first-kind programs, 20% on the
    # second-kind ones, than building them in each refill from G, t and the costs)
    # (written block by block into one buffer: concatenating the blocks, then the cost row, copied the
    # tableaux twice more, a tenth of the first-kind programs' time in 3D)
    T_all = jnp.zeros((P, R + 1, W), dtype)
    T_all = T_all.at[:, :R, :N].set(G / scale[:, :, None])
    T_all = T_all.at[:, :R, N : N + K].set(jnp.swapaxes(t / scale[:, None, :], 1, 2))
    T_all = T_all.at[:, :R, N + K :].set(jnp.broadcast_to(jnp.eye(R, dtype=dtype), (P, R, R)))
    T_all = T_all.at[:, R, :N].set(cost)
    iota_r = jnp.arange(R, dtype=jnp.int32)
    row_idx1 = jnp.arange(R + 1, dtype=jnp.int32)
    iota_k = jnp.arange(K, dtype=jnp.int32)

    def refill(s):
        """Lanes whose program is done (k = K) hand its answers to the outputs and take the next program
        of the queue (none left: idle, prog = P)."""
        T, basis, k, prog, nxt, itk, lane_out, out = s
        empty = k >= K
        # the done lanes' answers, (K,) and (K, R) per lane, into the outputs (P, K) and (P, K, R)
        # (a loop of dynamic updates, not a scatter: XLA's CPU backend compiles a while loop with a
        # scatter kernel by kernel, and without one into a single kernel where the process asks it to,
        # ``loops_in_one_kernel``)
        pp = jnp.where(empty & (prog < P), prog, P)  # lanes without a finished program write nothing

        def put(i, out):
            row = jnp.minimum(pp[i], P - 1)
            return tuple(
                jax.lax.dynamic_update_slice_in_dim(
                    o, jnp.where(pp[i] < P, x[i], jax.lax.dynamic_index_in_dim(o, row, 0, False))[None], row, 0
                )
                for o, x in zip(out, lane_out)
            )

        out = jax.lax.fori_loop(0, L, put, out)
        qpos = nxt + jnp.cumsum(empty.astype(jnp.int32)) - 1
        valid = empty & (qpos < nwork)
        new = jnp.where(valid, order[jnp.clip(qpos, 0, P - 1)], P)
        take = jnp.minimum(new, P - 1)
        T = jnp.where(valid[:, None, None], T_all[take], T)  # (L, R + 1, W)
        basis = jnp.where(valid[:, None], -1, basis)
        kn = k0[take]
        k = jnp.where(valid, kn, k)
        prog = jnp.where(empty, new, prog)
        itk = jnp.where(empty, 0, itk)
        nxt = nxt + jnp.sum(empty).astype(jnp.int32)
        # a new program's zero right-hand sides (before k0) are optimal at 0 with no pivot
        st0 = jnp.where(iota_k[None, :] < kn[:, None], OPTIMAL, MAX_ITER).astype(jnp.int32)  # (L, K)
        status, value, its, xs, bs = lane_out
        lane_out = (
            jnp.where(valid[:, None], st0, status),
            jnp.where(valid[:, None], 0.0, value),
            jnp.where(valid[:, None], 0, its),
            xs,
            jnp.where(valid[:, None, None], -1, bs),
        )
        return T, basis, k, prog, nxt, itk, lane_out, out

    def pivot(T, basis, k, itk, status, value, its, xs, bs):
        """One step of one lane: T (R + 1, W), basis (R,), k and itk scalars, status, value, its (K,),
        xs, bs (K, R). Returns them updated."""
        kc = jnp.minimum(k, K - 1)
        xk = jax.lax.dynamic_index_in_dim(T[:R, N : N + K], kc, 1, False)  # (R,): basic values
        is_art = basis < 0
        viol = jnp.where(is_art, jnp.abs(xk), -xk)
        infeas = viol > tol_feas
        any_inf = jnp.any(infeas)
        bland = itk >= bland_after
        # leaving row: dual steepest edge, the largest violation^2 / ||row r of B^-1||^2 (the weights
        # recomputed from the tableau's B^-1 each step: measured 13-21% fewer pivots than the largest
        # violation on 3D programs, 9% less time); with Bland's rule, the smallest variable index
        # (artificial of row r: N + r)
        var = jnp.where(is_art, N + iota_r, basis)
        Binv = T[:R, N + K :]  # (R, R)
        weight = jnp.sum(Binv * Binv, axis=1)  # > 0: B^-1 is regular
        # one arg-max for both rules: the steepest-edge score, or under Bland's rule minus the index
        r = _argmax0(jnp.where(infeas, jnp.where(bland, -var.astype(dtype), viol * viol / weight), -jnp.inf))
        prow = jax.lax.dynamic_index_in_dim(T, r, 0, False)  # (W,)
        a = prow[:N]
        b = xk[r]
        sg = jnp.where(b > 0, 1.0, -1.0).astype(dtype)  # > 0 only for an artificial above 0
        cand = sg * a > tol_piv
        d = jnp.maximum(T[R, :N], 0.0)
        ratio = jnp.where(cand, d / jnp.where(cand, sg * a, 1.0), jnp.inf)
        rmin = jnp.min(ratio)
        ties = ratio <= rmin + 1e-12 * (1.0 + jnp.abs(rmin))
        # the largest pivot among the ties, or under Bland's rule the first tie (one packed arg-max for both:
        # pivots that differ from the largest in the low bits only count as ties, the first of them enters)
        j = _argmax_packed(jnp.where(ties, jnp.where(bland, 1.0, jnp.abs(a)), -1.0))

        finish_opt, finish_inf, finish_cap, pivoting = _dual_outcome(k < K, any_inf, rmin, itk, max_iter)

        colv = jax.lax.dynamic_index_in_dim(T, j, 1, False)  # (R + 1,)
        piv = jnp.where(pivoting, a[j], 1.0)
        f = jnp.where(pivoting, colv - (row_idx1 == r).astype(dtype), 0.0)
        T = T - f[:, None] * (prow / piv)[None, :]
        basis = jnp.where(pivoting & (iota_r == r), j, basis)

        # the finishing lane records its right-hand side's answer; optimal: the basic values,
        # infeasible: the certificate u = sign * (row r of B^-1) (selected, not scattered: see refill)
        fin = finish_opt | finish_inf | finish_cap
        here = (iota_k == kc) & fin  # (K,)
        code = jnp.where(finish_opt, OPTIMAL, jnp.where(finish_inf, INFEASIBLE, MAX_ITER))
        status = jnp.where(here, code, status)
        value = jnp.where(here, -T[R, N + kc], value)
        its = jnp.where(here, itk, its)
        snap = jnp.where(finish_inf, sg * prow[N + K :], xk)  # (R,)
        xs = jnp.where(here[:, None], snap[None, :], xs)
        bs = jnp.where(here[:, None], basis[None, :], bs)
        itk = jnp.where(fin, 0, itk + pivoting.astype(jnp.int32))
        k = k + fin.astype(jnp.int32)
        if stop_at_infeasible:  # the program's later right-hand sides are not solved
            status = jnp.where((iota_k > kc) & finish_inf, SKIPPED, status)
            k = jnp.where(finish_inf, K, k)
        return T, basis, k, itk, status, value, its, xs, bs

    pivots = jax.vmap(pivot)  # the lanes first

    def cond(s):
        return (s[0] < cap) & jnp.any(s[3] < K)

    def step(s):
        n, T, basis, k, prog, nxt, itk, (status, value, its, xs, bs), out = s
        T, basis, k, itk, status, value, its, xs, bs = pivots(T, basis, k, itk, status, value, its, xs, bs)
        s = (T, basis, k, prog, nxt, itk, (status, value, its, xs, bs), out)
        # refilled when a quarter of the lanes are done (a refill costs a few pivots: measured 1.2-1.4x
        # faster than refilling each lane at once), or any once the queue is empty
        done = jnp.sum((k >= K) & (prog < P))
        go = (done >= max(1, L // 4)) | ((done > 0) & (nxt >= nwork))
        return (n + 1,) + jax.lax.cond(go, refill, lambda s: s, s)

    # every right-hand side ends within max_iter + 1 steps of its lane; the cap is only a backstop
    cap = int(min(2**31 - 1, P * K * (max_iter + 1) + L))
    out0 = (
        jnp.where(iota_k[None, :] < k0[:, None], OPTIMAL, MAX_ITER).astype(jnp.int32),
        jnp.zeros((P, K), dtype),
        jnp.zeros((P, K), jnp.int32),
        jnp.zeros((P, K, R), dtype),
        jnp.full((P, K, R), -1, jnp.int32),
    )
    lane0 = (
        jnp.full((L, K), MAX_ITER, jnp.int32),
        jnp.zeros((L, K), dtype),
        jnp.zeros((L, K), jnp.int32),
        jnp.zeros((L, K, R), dtype),
        jnp.full((L, K, R), -1, jnp.int32),
    )
    s0 = (
        jnp.zeros((L, R + 1, W), dtype),
        jnp.full((L, R), -1, jnp.int32),
        jnp.full((L,), K, jnp.int32),
        jnp.full((L,), P, jnp.int32),
        jnp.int32(0),
        jnp.zeros((L,), jnp.int32),
        lane0,
        out0,
    )
    s = jax.lax.while_loop(cond, step, (jnp.int32(0),) + refill(s0))
    return refill(s[1:])[-1]  # the answers of lanes still holding theirs


def _dual_chunk(
    G, t, cost, k0, scale, stop_at_infeasible=False, *, max_iter, bland_after, tol_piv, tol_feas, tol_res, tol_cost
):
    """The dual simplex loop of :func:`_dual_lanes` for one fixed chunk: its P programs, program p in lane p,
    and no refill (cheaper per step where tableaux are small: the 2D scenes' programs); a program with
    nothing to solve (``k0 = K``) is done from the start. The lanes are the last
    (contiguous) axis of the loop's arrays, so each step's element-wise work is vectorised across them:
    with the lanes first (as in ``_dual_lanes``) three discs' programs took 4-25% longer. The answers of
    the finishing lanes are scattered into place (a select over all K right-hand sides cost as much as
    the pivot; the loop stays kernel by kernel: as one kernel, six discs' sweep ran 2x slower)."""
    P, R, N = G.shape
    K = t.shape[1]
    dtype = G.dtype
    iota_r = jnp.arange(R, dtype=jnp.int32)[:, None]
    row_idx1 = jnp.arange(R + 1, dtype=jnp.int32)[:, None]
    lane = jnp.arange(P)
    iota_k = jnp.arange(K, dtype=jnp.int32)[:, None]
    Gs = jnp.transpose(G / scale[:, :, None], (1, 2, 0))  # (R, N, P)
    ts = jnp.transpose(t / scale[:, None, :], (2, 1, 0))  # (R, K, P)
    eye = jnp.broadcast_to(jnp.eye(R, dtype=dtype)[:, :, None], (R, R, P))
    costs = jnp.concatenate([cost.T[None], jnp.zeros((1, K + R, P), dtype)], axis=1)
    T0 = jnp.concatenate([jnp.concatenate([Gs, ts, eye], axis=1), costs], axis=0)  # (R + 1, W, P)

    def cond(s):
        return (s[0] < cap) & jnp.any(s[3] < K)

    def step(s):
        n, T, basis, k, itk, (status, value, its, xs, bs) = s
        kc = jnp.minimum(k, K - 1)
        xk = jnp.take_along_axis(T[:R, N : N + K, :], kc[None, None, :], axis=1)[:, 0, :]  # (R, L): basic values
        is_art = basis < 0
        viol = jnp.where(is_art, jnp.abs(xk), -xk)
        infeas = viol > tol_feas
        any_inf = jnp.any(infeas, axis=0)
        bland = itk >= bland_after
        # leaving row: dual steepest edge, the largest violation^2 / ||row r of B^-1||^2 (the weights
        # recomputed from the tableau's B^-1 each step: measured 13-21% fewer pivots than the largest
        # violation on 3D programs, 9% less time); with Bland's rule, the smallest variable index
        # (artificial of row r: N + r)
        var = jnp.where(is_art, N + iota_r, basis)
        Binv = T[:R, N + K :, :]  # (R, R, L)
        weight = jnp.sum(Binv * Binv, axis=1)  # > 0: B^-1 is regular
        # one arg-max for both rules: the steepest-edge score, or under Bland's rule minus the index
        r = _argmax0(jnp.where(infeas, jnp.where(bland[None, :], -var.astype(dtype), viol * viol / weight), -jnp.inf))
        prow = jnp.take_along_axis(T, r[None, None, :], axis=0)[0]  # (W, L)
        a = prow[:N]
        b = jnp.take_along_axis(xk, r[None, :], axis=0)[0]
        sg = jnp.where(b > 0, 1.0, -1.0).astype(dtype)  # > 0 only for an artificial above 0
        cand = sg[None, :] * a > tol_piv
        d = jnp.maximum(T[R, :N, :], 0.0)
        ratio = jnp.where(cand, d / jnp.where(cand, sg[None, :] * a, 1.0), jnp.inf)
        rmin = jnp.min(ratio, axis=0)
        ties = ratio <= rmin[None, :] + 1e-12 * (1.0 + jnp.abs(rmin[None, :]))
        # the largest pivot among the ties, or under Bland's rule the first tie (one packed arg-max for both,
        # as in ``_dual_lanes``)
        j = _argmax_packed(jnp.where(ties, jnp.where(bland[None, :], 1.0, jnp.abs(a)), -1.0))

        finish_opt, finish_inf, finish_cap, pivoting = _dual_outcome(k < K, any_inf, rmin, itk, max_iter)

        colv = jnp.take_along_axis(T, j[None, None, :], axis=1)[:, 0, :]  # (R+1, L)
        piv = jnp.where(pivoting, jnp.take_along_axis(a, j[None, :], axis=0)[0], 1.0)
        f = jnp.where(pivoting[None, :], colv - (row_idx1 == r[None, :]).astype(dtype), 0.0)
        T = T - f[:, None, :] * (prow / piv[None, :])[None, :, :]
        basis = jnp.where(pivoting[None, :] & (iota_r == r[None, :]), j[None, :], basis)

        # the finishing lanes record their right-hand side's answer; optimal: the basic values,
        # infeasible: the certificate u = sign * (row r of B^-1) (scattered into place)
        fin = finish_opt | finish_inf | finish_cap
        here = (iota_k == kc[None, :]) & fin[None, :]  # (K, L)
        code = jnp.where(finish_opt, OPTIMAL, jnp.where(finish_inf, INFEASIBLE, MAX_ITER))
        status = jnp.where(here, code[None, :], status)
        value = jnp.where(here, -T[R, N + kc, lane][None, :], value)
        its = jnp.where(here, itk[None, :], its)
        snap = jnp.where(finish_inf[None, :], sg[None, :] * prow[N + K :], xk)  # (R, L)
        kk = jnp.where(fin, kc, K)  # out of range: dropped
        xs = xs.at[kk, lane].set(snap.T, mode="drop")
        bs = bs.at[kk, lane].set(basis.T, mode="drop")
        itk = jnp.where(fin, 0, itk + pivoting.astype(jnp.int32))
        k = k + fin.astype(jnp.int32)
        if stop_at_infeasible:  # the program's later right-hand sides are not solved
            status = jnp.where((iota_k > kc[None, :]) & finish_inf[None, :], SKIPPED, status)
            k = jnp.where(finish_inf, K, k)
        return n + 1, T, basis, k, itk, (status, value, its, xs, bs)

    # every right-hand side ends within max_iter + 1 steps of its lane; the cap is only a backstop
    cap = int(min(2**31 - 1, K * (max_iter + 1) + 1))
    # a program's zero right-hand sides (before k0) are optimal at 0 with no pivot
    answers0 = (
        jnp.where(iota_k < k0[None, :], OPTIMAL, MAX_ITER).astype(jnp.int32),
        jnp.zeros((K, P), dtype),
        jnp.zeros((K, P), jnp.int32),
        jnp.zeros((K, P, R), dtype),
        jnp.full((K, P, R), -1, jnp.int32),
    )
    s0 = (jnp.int32(0), T0, jnp.full((R, P), -1, jnp.int32), k0, jnp.zeros((P,), jnp.int32), answers0)
    status, value, its, xs, bs = jax.lax.while_loop(cond, step, s0)[-1]
    return status.T, value.T, its.T, jnp.swapaxes(xs, 0, 1), jnp.swapaxes(bs, 0, 1)


def _dual_check(G, t, scale, status, value, xs, bs, *, tol_res, tol_feas, **_):
    """The checks of the dual simplex answers of a chunk, on the original equilibrated data. G: (c, R, N),
    t: (c, K, R), scale: (c, R); status, value: (c, K); xs, bs: (c, K, R). An optimal vertex (the basic structurals'
    values) must solve the equations; an infeasible verdict must come with its Farkas certificate
    (u^T G <= 0 < u^T t). A failed check is NUMERICAL. The basic columns are gathered as rows of G^T
    (contiguous) and both products are dots: gathering them as columns of a (K, R, N) broadcast and
    summing element-wise products made the checks twice as slow (a fifth of a 3D batch's time)."""
    c, K, R = bs.shape
    N = G.shape[2]
    Gs = G / scale[:, :, None]  # (c, R, N)
    ts = t / scale[:, None, :]  # (c, K, R)
    structural = bs >= 0  # (c, K, R): row i's basic variable is a structural
    basic = jnp.take_along_axis(jnp.swapaxes(Gs, 1, 2), jnp.clip(bs, 0, N - 1).reshape(c, K * R, 1), axis=1)
    basic = basic.reshape(c, K, R, R)  # [.., i, :]: the column of row i's basic variable
    x = jnp.where(structural, jnp.maximum(xs, 0.0), 0.0)  # (c, K, R); an artificial's is 0
    res = jnp.max(jnp.abs(jnp.einsum("ckir,cki->ckr", basic, x) - ts), axis=2)  # (c, K)
    bad_opt = (status == OPTIMAL) & ~(res <= tol_res)
    u = xs
    uG = jnp.einsum("ckr,crn->ckn", u, Gs)  # (c, K, N)
    ut = jnp.sum(u * ts, axis=2)
    size = jnp.sum(jnp.abs(u), axis=2)
    certified = (jnp.max(uG, axis=2) <= tol_res * size) & (ut >= tol_feas * size) & jnp.isfinite(size)
    bad_inf = (status == INFEASIBLE) & ~certified
    status = jnp.where(bad_opt | bad_inf, NUMERICAL, status)
    return status, jnp.where(status == OPTIMAL, value, jnp.inf)


def _in_chunks(f, arrays, size):
    """``f`` applied to consecutive chunks of ``size`` items of ``arrays`` (each (P, ...)), one
    chunk after another in a loop; returns its outputs (P, ...). The chunks are read and written in place
    (the last one starts at P - size, overlapping the one before, whose items it computes again alike):
    padding the arrays to whole chunks copied them (a tenth of the checks' time on 3D programs)."""
    P = arrays[0].shape[0]
    size = max(1, min(size, P))
    n = -(-P // size)
    shapes = jax.eval_shape(f, *(jax.ShapeDtypeStruct((size,) + x.shape[1:], x.dtype) for x in arrays))
    out0 = tuple(jnp.zeros((P,) + o.shape[1:], o.dtype) for o in shapes)
    if P == 0:
        return out0

    def body(i, out):
        start = jnp.minimum(i * size, P - size)
        ys = f(*(jax.lax.dynamic_slice_in_dim(x, start, size, 0) for x in arrays))
        return tuple(jax.lax.dynamic_update_slice_in_dim(o, y, start, 0) for o, y in zip(out, ys))

    return jax.lax.fori_loop(0, n, body, out0)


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
    stop_at_infeasible: bool = False,
    spare: bool = True,
) -> DirectionsResult:
    """Traceable batched solve of ``min 1^T lam, G lam = t_k, lam >= 0`` for K right-hand sides per matrix.
    G: (P, R, N), t: (P, K, R); ``cost`` (P, N), non-negative, replaces the 1s (``c^T lam``).
    Returns a :class:`DirectionsResult` ((P, K) status, value, pivots).

    The K programs of one G share one tableau and are solved by the dual simplex method one after another,
    each from the basis the previous one ended with (``_dual_lanes``); every optimal vertex is checked
    against the equations and every infeasibility against its Farkas certificate, in float64 on the
    original data (``NUMERICAL`` where a check fails). ``careful`` solves each (G, t_k) on its own with the
    primal engine's careful settings (:func:`simplex`), the fallback for programs without a verdict, and
    keeps the ordinary answer where it is a verdict (a scene solved again carefully keeps the verdicts it
    had: the careful settings once reported infeasible a program that the dual method had solved).
    ``stop_at_infeasible``: once one right-hand side of a G is proven infeasible, its later ones are not
    solved (``SKIPPED``, value ``+inf``): enough for a verdict and for Q, which are then known (ignored with
    ``careful``, which solves every one). ``spare``: the few programs without a verdict are solved again in
    the same call by the primal engine (a third of the compiled program); without it they stay unfinished,
    for a caller that re-runs them itself (``afc-jax check``: ``afc_jax._driver``).
    """
    P, R, N = G.shape
    K = t.shape[1]
    if careful:  # the ordinary answers where they are verdicts, the careful primal ones for the rest
        first = simplex_directions(  # no spare re-solve: the careful one below solves every program
            G, t, chunk=chunk, max_iter=max_iter, bland_after=bland_after, tol=tol, cost=cost, spare=False
        )
        out = simplex(
            jnp.broadcast_to(G[:, None], (P, K, R, N)).reshape(-1, R, N),
            t.reshape(-1, R),
            careful=True,
            tol=tol,
            cost=None if cost is None else jnp.broadcast_to(cost[:, None], (P, K, N)).reshape(-1, N),
        )
        use = unfinished(first.status)
        careful_out = (out.status.reshape(P, K), out.value.reshape(P, K), out.iterations.reshape(P, K))
        return DirectionsResult(*(jnp.where(use, b, a) for a, b in zip(first, careful_out)))
    tol = {**default_tolerances(G.dtype), **(tol or {})}
    max_iter = int(max_iter if max_iter is not None else 10 * (R + N) + 50)
    bland_after = int(bland_after if bland_after is not None else 2 * (R + N))
    cp = jnp.ones((P, N), G.dtype) if cost is None else jnp.asarray(cost, G.dtype)
    kw = dict(max_iter=max_iter, bland_after=bland_after, **{k: float(v) for k, v in tol.items()})
    G, t = jnp.asarray(G), jnp.asarray(t)
    perm, tq, k0 = _dual_order(t)
    scale = _row_scale(G, tq)
    fixed = chunk is None and fixed_chunks(R, N, K)
    lanes = int(max(1, min(chunk or (auto_chunk_dual(R, N, K, fixed) if _on_cpu() else P), P)))
    nchunk = -(-P // lanes)

    def chunked(x, fill=0):  # (nchunk, lanes, ...), padded with programs that have nothing to solve
        x = jnp.pad(x, [(0, nchunk * lanes - P)] + [(0, 0)] * (x.ndim - 1), constant_values=fill)
        return x.reshape((nchunk, lanes) + x.shape[1:])

    if fixed:
        parts = (chunked(G), chunked(tq), chunked(cp), chunked(k0, K), chunked(scale, 1.0))
        out = jax.lax.map(lambda x: _dual_chunk(*x, stop_at_infeasible, **kw), parts)
        status, value, its, xs, bs = (o.reshape((nchunk * lanes,) + o.shape[2:])[:P] for o in out)
    else:
        status, value, its, xs, bs = _dual_lanes(G, tq, cp, k0, scale, lanes, stop_at_infeasible, **kw)
    # the checks, in chunks of ``lanes`` programs (larger chunks measured no faster)
    status, value = _in_chunks(lambda *xs: _dual_check(*xs, **kw), (G, tq, scale, status, value, xs, bs), lanes)
    back = jnp.argsort(perm, axis=1)  # to the caller's order of right-hand sides
    status, value, its = (jnp.take_along_axis(x, back, axis=1) for x in (status, value, its))
    if not spare:
        return DirectionsResult(status, value, its)
    # The few programs without a verdict (a failed check, the cap) are solved again by the primal engine
    # in the same call: up to ``spare`` of them, so that a re-run (and its compilation) is rarely needed.
    # Only where there is one (``lax.cond``): solving ``spare`` programs always cost 6-9% of a 3D batch.
    spare = max(8, -(-P * K // 64))
    flat = unfinished(status.reshape(-1))

    def again(out):
        status, value, its = out
        (idx,) = jnp.nonzero(flat, size=spare, fill_value=P * K)
        take = jnp.minimum(idx, P * K - 1)
        res = simplex(G[take // K], t.reshape(-1, R)[take], tol=tol, cost=None if cost is None else cost[take // K])
        use = (idx < P * K) & ~unfinished(res.status)
        where = jnp.where(use, idx, P * K)  # out of range: dropped
        status = status.reshape(-1).at[where].set(res.status, mode="drop").reshape(P, K)
        value = value.reshape(-1).at[where].set(res.value, mode="drop").reshape(P, K)
        its = its.reshape(-1).at[where].set(res.iterations, mode="drop").reshape(P, K)
        return status, value, its

    status, value, its = jax.lax.cond(jnp.any(flat), again, lambda out: out, (status, value, its))
    return DirectionsResult(status, value, its)


def _on_cpu() -> bool:
    """Whether the default backend is the CPU. The lane and chunk counts are tuned for it: one core runs
    a loop's lanes one after another. An accelerator runs the lanes of one loop in parallel, so there
    every program of a call gets its own lane (untested here: no GPU was available)."""
    return jax.default_backend() == "cpu"


LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
"""XLA's CPU backend option (in ``XLA_FLAGS``' ``--xla_backend_extra_options``) below which a while loop's
bytes make it one compiled kernel instead of one kernel per operation of its body."""
ONE_KERNEL_FLAG = f"--xla_backend_extra_options={LOOP_OPTION}=1000000000"
"""What ``afc-jax`` adds to ``XLA_FLAGS`` for its own process (:func:`afc_jax.cli._one_kernel_loops`)."""


def loops_in_one_kernel() -> bool:
    """Whether this process asked XLA's CPU backend to compile while loops of up to at least 64 MB into
    single kernels (``XLA_FLAGS=--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=N``;
    ``afc-jax`` sets N = 10^9 for its own process, a library user may set it before JAX starts). A simplex
    loop then pays no dispatch per operation: measured 2x faster on the first-kind programs of the 3D
    mixed file's largest shape (0.39 against 0.76 s, 4 against 8 lanes), and best with 4 refilled lanes."""
    for word in os.environ.get("XLA_FLAGS", "").split():
        if word.startswith("--xla_backend_extra_options="):
            for entry in word.split("=", 1)[1].split(","):
                key, _, value = entry.partition("=")
                if key == LOOP_OPTION:
                    try:
                        return int(value) >= 1 << 26
                    except ValueError:
                        return False
    return False


FIXED_CHUNK_ENTRIES = 1100
"""Tableaux of fewer entries ((R + 1) (N + K + R)) are solved in fixed chunks, larger ones in refilled lanes,
where loops are compiled kernel by kernel (a library user's process by default). Where each loop is one
kernel (:func:`loops_in_one_kernel`, the ``afc-jax`` process), every size is solved in 4 refilled lanes:
measured on a 2-core AMD VM, in process, warm, two runs each, against fixed chunks: 20,000 random
placements of six discs with eight fingers 2.77-2.94 s against 3.86-4.19 s, 20,000 random 2D scenes
(m = 1..4, up to 14 fingers) 2.12-2.37 s against 3.33-3.47 s, the line3 grid (110,592) 2.80-2.91 s against
2.91-3.16 s, 20,000 line3 scenes 1.40-1.48 against 1.44-1.59 s, 3,000 random 3D scenes 1.18-1.19 against
1.19-1.41 s; 2, 8 or 16 lanes were no faster than 4 on the 2D scenes (2.20-2.75 s). Kernel by kernel, six
discs took 3.80-4.03 s either way."""


def fixed_chunks(R: int, N: int, K: int) -> bool:
    """Whether :func:`simplex_directions` solves programs of this size in fixed chunks (``_dual_chunk``), one
    loop each, rather than in one loop whose lanes are refilled (``_dual_lanes``): for small tableaux (2D
    scenes) on the CPU where loops are compiled kernel by kernel (a refill there costs several of their
    pivots). Where each loop is one kernel (:func:`loops_in_one_kernel`: the ``afc-jax`` process) refilled
    lanes are the faster for every size (``FIXED_CHUNK_ENTRIES``)."""
    return _on_cpu() and not loops_in_one_kernel() and (R + 1) * (N + K + R) < FIXED_CHUNK_ENTRIES


def auto_chunk_dual(R: int, N: int, K: int, fixed: bool = False) -> int:
    """Lanes of the dual simplex loop (tableaux pivoted at once). Refilled lanes: 12, 8, 4 or 2, the
    largest with at most about 24,000 tableau entries in all; fixed chunks (small tableaux): 16 down to 2,
    at most about 20,000. Measured on a 2-core CPU over the programs of three and six discs, three
    spheres and the 3D mixed file: beyond those sizes a step costs 2-4x more per lane (XLA then splits the
    tableau update across threads: it does for kernels that read and write more than about 512 KB), and 16
    refilled lanes ran 1.7x slower than 12 on the six discs' first-kind programs. Where each loop is one
    kernel (:func:`loops_in_one_kernel`), refilled lanes are 4: measured on the 3D mixed file's analysis,
    in process, 0.84-0.91 s against 1.02-1.25 s for 2 or 6 lanes and 1.02-1.27 s without the option."""
    if fixed:
        c = 16
        while c > 2 and c * (R + 1) * (N + K + R) > 20000:
            c //= 2
        return c
    if loops_in_one_kernel():
        return 4
    for c in (12, 8, 4):
        if c * (R + 1) * (N + K + R) <= 24000:
            return c
    return 2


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
    _refine: bool = False,
) -> SimplexResult:
    """Traceable batched solve of ``min 1^T lam, G lam = t, lam >= 0``. G: (P, R, N), t: (P, R);
    ``cost`` (P, N), non-negative, replaces the 1s of the objective (``c^T lam``).

    Runs chunks of ``chunk`` programs one after another (``lax.map``), each with its own simplex loop,
    so a slow program holds back only its chunk. ``careful`` is the fallback for programs that ended
    ``MAX_ITER`` or ``NUMERICAL``: each program is solved with the ordinary settings and with Bland's rule
    from the first pivot, a 4x longer cap and a 100x stricter pivot tolerance, both with vertices that miss
    the residual check solved afresh from their basis (:func:`_primal_check`), and keeps the careful answer
    where the ordinary one has no verdict (the careful settings alone ended three programs of a 3D scene
    with a mesh on a nearly singular basis after 273-616 pivots, where the ordinary ones finished in about
    25). Returns a :class:`SimplexResult` (status, value, lam, iterations, final basis).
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
    plain = None
    if careful:  # Bland's rule from the start, a 4x longer cap and a 100x stricter pivot tolerance
        plain = simplex(G, t, chunk=chunk, max_iter=max_iter, bland_after=bland_after, tol=tol, cost=cost, _refine=True)
        kw.update(max_iter=4 * max_iter, bland_after=0, tol_piv=100.0 * kw["tol_piv"])
    kw["refine"] = careful or _refine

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
    out = SimplexResult(*(o[:P] for o in out))
    if plain is not None:  # the careful answer only where the ordinary one has no verdict
        use = unfinished(plain.status)
        out = SimplexResult(*(jnp.where(use.reshape((P,) + (1,) * (a.ndim - 1)), a, b) for a, b in zip(out, plain)))
    return out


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

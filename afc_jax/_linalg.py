"""Small dense linear algebra written as element-wise array operations (no LAPACK calls).

Why: jaxlib's CPU LAPACK kernels split a batch over XLA's intra-op thread pool and block waiting for the
pieces; when a program runs as many independent batched LAPACK calls as the pool has threads, every thread
waits and the process deadlocks (``sweeps/hang_repro.py`` reproduces it). The jitted analysis therefore
uses these routines, which are also faster than a LAPACK call per tiny matrix.

All functions take a leading batch axis (``P``); loops run over the matrix size, never over the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int


def inv_sym3(H: Float[Array, "*b 3 3"]) -> Float[Array, "*b 3 3"]:
    """Inverse of symmetric 3x3 matrices by the adjugate (closed form)."""
    a, b, c = H[..., 0, 0], H[..., 0, 1], H[..., 0, 2]
    d, e, f = H[..., 1, 1], H[..., 1, 2], H[..., 2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    det = a * A + b * B + c * C
    adj = jnp.stack([jnp.stack([A, B, C], -1), jnp.stack([B, D, E], -1), jnp.stack([C, E, F], -1)], -2)
    return adj / det[..., None, None]


def solve(A: Float[Array, "P n n"], b: Float[Array, "P n"]) -> Float[Array, "P n"]:
    """x with A x = b, by Gaussian elimination with partial pivoting. A singular system gives non-finite
    entries (callers test ``isfinite``)."""
    P, n, _ = A.shape
    rows = jnp.arange(n)

    def eliminate(k, state):
        A, b = state
        col = jax.lax.dynamic_index_in_dim(A, k, axis=2, keepdims=False)  # (P, n)
        p = jnp.argmax(jnp.where(rows[None, :] >= k, jnp.abs(col), -1.0), axis=1)  # (P,)
        ek = (rows == k).astype(A.dtype)[None, :]
        ep = (rows[None, :] == p[:, None]).astype(A.dtype)
        rk = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)  # (P, n)
        rp = jnp.take_along_axis(A, p[:, None, None], axis=1)[:, 0]
        A = A + (ek - ep)[:, :, None] * (rp - rk)[:, None, :]
        bk = jax.lax.dynamic_index_in_dim(b, k, axis=1, keepdims=False)
        bp = jnp.take_along_axis(b, p[:, None], axis=1)[:, 0]
        b = b + (ek - ep) * (bp - bk)[:, None]
        piv = jax.lax.dynamic_index_in_dim(
            jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False), k, axis=1, keepdims=False
        )
        col = jax.lax.dynamic_index_in_dim(A, k, axis=2, keepdims=False)
        factor = jnp.where(rows[None, :] > k, col / piv[:, None], 0.0)  # (P, n)
        rk = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)
        A = A - factor[:, :, None] * rk[:, None, :]
        b = b - factor * jax.lax.dynamic_index_in_dim(b, k, axis=1, keepdims=False)[:, None]
        return A, b

    A, b = jax.lax.fori_loop(0, n, eliminate, (A, b))
    diag = jnp.diagonal(A, axis1=1, axis2=2)

    def back(i, x):
        k = n - 1 - i
        rk = jax.lax.dynamic_index_in_dim(A, k, axis=1, keepdims=False)
        s = jnp.sum(jnp.where(rows[None, :] > k, rk * x, 0.0), axis=1)
        xk = (jax.lax.dynamic_index_in_dim(b, k, axis=1, keepdims=False) - s) / diag[:, k]
        return jnp.where(rows[None, :] == k, xk[:, None], x)

    return jax.lax.fori_loop(0, n, back, jnp.zeros_like(b))


def rank(D: Float[Array, "P r c"], rtol: float) -> Int[Array, " P"]:
    """Numerical rank by Gaussian elimination with complete pivoting: the number of pivots larger than
    ``rtol`` times the largest entry of D (the rows and columns of D should be of comparable scale).
    Each step takes the column of the largest entry (a plain max over rows, then an argmax over c
    columns) and its largest entry: one argmax over all r x c entries (a variadic reduction, slow on
    CPU) made this 5x slower (3D scenes of four objects: 17 ms against 3.3 ms for 93 scenes)."""
    P, r, c = D.shape
    if r == 0 or c == 0:
        return jnp.zeros(P, jnp.int32)
    D = jax.lax.stop_gradient(D)  # an integer of D: nothing to differentiate
    tol = rtol * jnp.max(jnp.abs(D), axis=(1, 2))  # (P,)
    rows, cols = jnp.arange(r), jnp.arange(c)

    def step(_, state):
        A, k = state
        colmax = jnp.max(jnp.abs(A), axis=1)  # (P, c)
        j = jnp.argmax(colmax, axis=1)
        col = jnp.take_along_axis(A, j[:, None, None], axis=2)[:, :, 0]  # (P, r)
        i = jnp.argmax(jnp.abs(col), axis=1)
        ok = jnp.take_along_axis(colmax, j[:, None], axis=1)[:, 0] > tol
        row = jnp.take_along_axis(A, i[:, None, None], axis=1)[:, 0, :]  # (P, c)
        piv = jnp.where(ok, jnp.take_along_axis(col, i[:, None], axis=1)[:, 0], 1.0)
        A = A - jnp.where(ok[:, None, None], col[:, :, None] * (row / piv[:, None])[:, None, :], 0.0)
        done = (rows[None, :, None] == i[:, None, None]) | (cols[None, None, :] == j[:, None, None])
        A = jnp.where(ok[:, None, None] & done, 0.0, A)  # the pivot's row and column, exactly 0
        return A, k + ok.astype(jnp.int32)

    _, k = jax.lax.fori_loop(0, min(r, c), step, (D, jnp.zeros(P, jnp.int32)))
    return k

"""Adaptive boundary refinement of a grid sweep (``afc-jax sweep SPEC --out DIR --adaptive``).

The spec's grid is the fine resolution. A coarse sub-grid (every h-th value on every axis, h a power of
two) is solved first; a cell of the sub-grid whose corners all agree (same ``first_kind_all``,
``second_kind`` and per-object first-kind verdicts) is taken to be uniform and its inside is filled from
its lower corner; a cell whose corners disagree is split in 2^k cells of half the step, whose new corners
are solved, down to step 1 (every placement of a mixed cell solved). What it can miss: a region (or a
hole) that lies strictly inside a coarse cell without touching any of its corners, i.e. narrower than h
grid steps on some axis; h is chosen so that the coarse grid keeps at least ``min_coarse`` (32) values per
axis, which bounds the size of what can be missed to h steps.

Host-side driver; the placements are solved by the same jitted chunk solver as grid sweeps (careful
re-run included), in one process (no chunk store, resume or Dask for adaptive sweeps). Filled
placements get their verdicts and Q from the cell's lower corner (``evaluated`` in sweep.npz says which
were solved).
"""

from __future__ import annotations

import itertools

import numpy as np

from ._chunks import _compute_chunk, results
from ._spec import Placements


class _Subset(Placements):
    """The placements of ``pl`` at the given flat indices, as the :class:`Placements` ``_compute_chunk`` takes."""

    def __init__(self, pl: Placements, flat):
        super().__init__(pl.axes, pl.samples, pl.seed)
        self.pl, self.flat = pl, np.asarray(flat, np.int64)

    def __len__(self):
        return len(self.flat)

    def take(self, idx):
        return self.pl.take(self.flat[np.asarray(idx, np.int64)])


def coarse_step(shape, min_coarse: int = 32) -> int:
    """The largest power of two h with at least ``min_coarse`` coarse values on every axis (at least 1)."""
    h = 1
    while all(n / (2 * h) >= min_coarse for n in shape):
        h *= 2
    return h


def refine(solve, shape, periodic, keys, h: int):
    """Adaptive evaluation of a grid of ``shape``; ``solve(flat_indices) -> dict of arrays``; returns the
    full arrays and the mask of placements actually solved."""
    shape = tuple(shape)
    k = len(shape)
    out: dict[str, np.ndarray] = {}
    done = np.zeros(shape, bool)

    def evaluate(points):  # (P, k) grid indices
        if not len(points):
            return
        flat = np.unique(np.ravel_multi_index(points.T, shape))
        flat = flat[~done.ravel()[flat]]
        if not len(flat):
            return
        res = solve(flat)
        for key in keys:
            if key not in out:
                out[key] = np.zeros(shape + res[key].shape[1:], res[key].dtype)
            out[key].reshape((-1,) + res[key].shape[1:])[flat] = res[key]
        done.ravel()[flat] = True

    def corners(lower, step):  # lower (C, k) -> corner indices (C, 2^k, k), wrapped or clipped
        offs = np.array(list(itertools.product((0, 1), repeat=k))) * step
        c = lower[:, None, :] + offs[None]
        n = np.array(shape)
        return np.where(np.array(periodic)[None, None], c % n, np.minimum(c, n - 1))

    axes_lower = [np.arange(0, n, h) for n in shape]
    cells = np.stack(np.meshgrid(*axes_lower, indexing="ij"), -1).reshape(-1, k)
    step = h
    while len(cells):
        cor = corners(cells, step)
        evaluate(cor.reshape(-1, k))
        if step == 1:
            break
        at = tuple(cor.reshape(-1, k).T)
        tag = out["first_kind_all"][at].astype(np.int64) * 2 + out["second_kind"][at]
        if "first_kind" in out:  # per-object verdicts too: a cell is uniform only if they agree as well
            per = out["first_kind"][at].reshape(len(tag), -1).astype(np.int64)
            tag = tag * (1 << per.shape[1]) + (per << np.arange(per.shape[1])).sum(1)
        tag = tag.reshape(len(cells), -1)
        uniform = np.all(tag == tag[:, :1], axis=1)
        _fill(out, done, cells[uniform], step, shape, periodic, keys)
        half = step // 2
        subs = np.array(list(itertools.product((0, half), repeat=k)))
        cells = (cells[~uniform][:, None, :] + subs[None]).reshape(-1, k)
        cells = cells[np.all(cells < np.array(shape), axis=1)]
        step = half
    return out, done


def _fill(out, done, lower, step, shape, periodic, keys):
    """Fill the inside of uniform cells (lower corners ``lower``, side ``step``) from their lower corner."""
    if not len(lower):
        return
    k = len(shape)
    offs = np.stack(np.meshgrid(*[np.arange(step)] * k, indexing="ij"), -1).reshape(-1, k)
    pts = lower[:, None, :] + offs[None]  # (C, step^k, k)
    n = np.array(shape)
    inside = np.all(pts < n, axis=2)
    src = np.broadcast_to(lower[:, None, :], pts.shape)
    pts, src = pts[inside], src[inside]
    flat = np.ravel_multi_index(pts.T, shape)
    todo = ~done.ravel()[flat]
    flat, srcf = flat[todo], np.ravel_multi_index(src[todo].T, shape)
    for key in keys:
        arr = out[key].reshape((-1,) + out[key].shape[k:])
        arr[flat] = arr[srcf]


def run_adaptive(base, geo, static_axes, pl, size: int, *, h: int | None = None):
    """Adaptive results over the full grid of ``pl`` (a grid :class:`~afc_jax._spec.Placements`) and the
    mask of solved placements. ``size``: placements per solve call."""
    shape = pl.shape
    periodic = [
        a[1] in ("finger_angle", "finger_azimuth", "finger_perimeter")
        and len(a[3]) > 1
        and abs(a[3][-1] + (a[3][1] - a[3][0]) - a[3][0] - (1.0 if a[1] == "finger_perimeter" else 360.0)) < 1e-9
        for a in pl.axes
    ]
    keys = results(geo)

    def solve(flat):
        parts = []
        sub = _Subset(pl, flat)
        for start in range(0, len(flat), size):
            parts.append(_compute_chunk(base, geo, static_axes, sub, start, size))
        return {key: np.concatenate([p[key] for p in parts]) for key in keys}

    return refine(solve, shape, periodic, keys, h or coarse_step(shape))

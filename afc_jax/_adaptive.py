"""Adaptive boundary refinement of a grid sweep (``afc-jax sweep SPEC --out DIR --adaptive``).

The spec's grid is the fine resolution. Level 0 solves a coarse lattice: every h-th value on every axis
(h a power of two; a non-periodic axis also keeps its last value). Each further level halves the spacing:
a new lattice point lies between 2^j old ones (j = the number of its coordinates that are not on the old
lattice: the two ends of an edge, the four corners of a face, ...). When those parents all agree (same
``first_kind_all``, ``second_kind`` and per-object first-kind verdicts) the point is filled from its lower
parent; when they disagree it is solved. At spacing 1 every placement is known. ``polish`` rounds then solve
every filled placement that has a grid neighbour (one step on one axis) of another verdict, until none is
left or the rounds are spent: the boundary is then bracketed by solved placements on both sides.

What it can miss: a region (or hole) that passes between the lattice points of every level, i.e. one
narrower than two steps where the boundary around it is filled, or narrower than h steps where it lies
strictly inside a coarse cell. h is chosen so that the coarse lattice keeps at least ``min_coarse`` (32)
values per axis. Filled placements get their verdicts and Q from their lower parent (``evaluated`` in
sweep.npz says which were solved).

Execution: each level's placements are solved in chunks by the same jitted chunk solver as grid sweeps
(careful re-run included, sharded over local devices), and every chunk is written to
``DIR/chunks/level_LL/`` with the flat indices it holds; a run of the same spec in the same DIR resumes from
the chunks on disk (the levels are deterministic, so they are rebuilt from them), and with a Dask scheduler
the missing chunks of each level run as tasks on its workers.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from ._spec import Placements


class Subset(Placements):
    """The placements of ``pl`` at the given flat indices, as a :class:`Placements`."""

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


def periodic_axes(axes) -> list[bool]:
    """Which axes are a full turn (rim angles, azimuths, perimeter fractions): their ends are neighbours."""
    out = []
    for a in axes:
        v, turn = a.values, 1.0 if a.kind == "finger_perimeter" else 360.0
        out.append(
            bool(
                a.kind in ("finger_angle", "finger_azimuth", "finger_perimeter")
                and len(v) > 1
                and abs(v[-1] + (v[1] - v[0]) - v[0] - turn) < 1e-9
            )
        )
    return out


def _tags(out: dict, flat) -> np.ndarray:
    """One integer per placement that is equal exactly where both kinds and all per-object verdicts are."""
    tag = out["first_kind_all"].reshape(-1)[flat].astype(np.int64) * 2 + out["second_kind"].reshape(-1)[flat]
    if "first_kind" in out:
        per = out["first_kind"].reshape(out["first_kind_all"].size, -1)[flat].astype(np.int64)
        tag = tag * (1 << per.shape[1]) + (per << np.arange(per.shape[1])).sum(1)
    return tag


def _lattice(n: int, s: int, periodic: bool) -> np.ndarray:
    idx = np.arange(0, n, s)
    if not periodic and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _axis_parents(n: int, s: int, periodic: bool):
    """On one axis going from spacing s to s/2: the new lattice, which of its values are on the old one, and
    each value's old neighbours below and above (itself when it is on the old lattice; wrapping around on a
    periodic axis)."""
    old, new = _lattice(n, s, periodic), _lattice(n, s // 2, periodic)
    on_old = np.isin(new, old)
    below = old[np.searchsorted(old, new, side="right") - 1]
    up = np.searchsorted(old, new, side="left")
    above = np.where(up < len(old), old[np.minimum(up, len(old) - 1)], old[0])
    return new, on_old, np.where(on_old, new, below), np.where(on_old, new, above)


def refine(solve: Callable, shape, periodic, keys, h: int, polish: int = 0):
    """Adaptive evaluation of a grid of ``shape``: ``solve(flat_indices) -> dict of arrays`` is called once
    per level (and polish round); returns the full arrays and the mask of placements actually solved."""
    shape = tuple(shape)
    k = len(shape)
    out: dict[str, np.ndarray] = {}
    done = np.zeros(shape, bool)

    def store(flat, res):
        for key in keys:
            if key not in out:
                out[key] = np.zeros(shape + res[key].shape[1:], res[key].dtype)
            out[key].reshape((-1,) + res[key].shape[1:])[flat] = res[key]
        done.ravel()[flat] = True

    coarse = np.meshgrid(*[_lattice(n, h, p) for n, p in zip(shape, periodic)], indexing="ij")
    flat = np.ravel_multi_index(coarse, shape).ravel()
    store(flat, solve(flat))
    s = h
    while s > 1:
        axes = [_axis_parents(n, s, p) for n, p in zip(shape, periodic)]
        grid = np.meshgrid(*[np.arange(len(a[0])) for a in axes], indexing="ij")
        new = ~np.all([axes[a][1][grid[a]] for a in range(k)], axis=0)
        pts = [g[new] for g in grid]
        at = np.ravel_multi_index([axes[a][0][pts[a]] for a in range(k)], shape)
        lower = np.ravel_multi_index([axes[a][2][pts[a]] for a in range(k)], shape)
        tag0 = _tags(out, lower)
        disagree = np.zeros(len(at), bool)
        for corner in itertools.product((2, 3), repeat=k):
            if any(c == 3 for c in corner):
                parent = np.ravel_multi_index([axes[a][corner[a]][pts[a]] for a in range(k)], shape)
                disagree |= _tags(out, parent) != tag0
        if disagree.any():
            store(at[disagree], solve(at[disagree]))
        for key in keys:
            arr = out[key].reshape((-1,) + out[key].shape[k:])
            arr[at[~disagree]] = arr[lower[~disagree]]
        s //= 2
    for _ in range(polish):
        todo = np.flatnonzero((_boundary(out, shape, periodic) & ~done).ravel())
        if not len(todo):
            break
        store(todo, solve(todo))
    return out, done


def _boundary(out: dict, shape, periodic) -> np.ndarray:
    """Placements with a grid neighbour (one step on one axis) of another verdict."""
    tag = _tags(out, np.arange(int(np.prod(shape)))).reshape(shape)
    edge = np.zeros(shape, bool)
    for a in range(len(shape)):
        for d in (1, -1):
            diff = np.roll(tag, d, axis=a) != tag
            if not periodic[a]:
                cut = [slice(None)] * len(shape)
                cut[a] = 0 if d == 1 else -1
                diff[tuple(cut)] = False
            edge |= diff
    return edge

"""Solving a sweep's chunks: placements made on the device and analysed in one jitted call per chunk (or
sharded over the local devices), the careful re-run of unfinished placements, and samples as full scenes."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from . import distributed
from ._adaptive import Subset
from ._compiled import ShapeCache
from ._contacts import call_scenes
from ._config import float64
from ._driver import solve_with_careful_rerun
from ._placement import place_all as _place_all
from ._placement import solve_placements
from ._placement import base_batch
from ._scene import unpack
from ._spec import Placements, load_spec, sampling_of, static_axes
from ._store import atomic_write_text

RESULTS = ("first_kind", "first_kind_all", "second_kind", "quality_first", "quality_second", "undecided")
MARGINS = ("margin_first", "margin_second")


def results(geo) -> tuple[str, ...]:
    """The arrays a sweep stores: RESULTS (without the qualities when the spec asks for verdicts only), and
    the signed margins when it asks for them."""
    if geo.verdicts_only:
        return tuple(k for k in RESULTS if not k.startswith("quality_"))
    return RESULTS + (MARGINS if geo.margins else ())


_solve_placements = ShapeCache(solve_placements, "sweep chunk", exportable=True)


def _solve(base, geo, vals, axes, careful=False):
    """One chunk on one device, or sharded over the local devices when there are several
    (``afc_jax.distributed.solve_sharded``; ``AFC_JAX_MULTI_DEVICE=0`` turns that off)."""
    if distributed.use_multi_device():
        return distributed.solve_sharded(base, geo, vals, axes, careful)
    return _solve_placements(base, geo, vals, axes=axes, careful=careful)


_place_batch = ShapeCache(_place_all, "place", exportable=True)  # kept: a sweep's samples cost no tracing


def _placed_scenes(scene, base, geo, static_axes, vals) -> list[dict]:
    """Full scenes (dicts in the scene format) of the given placements, built with the same device code."""
    placed = jax.device_get(_place_batch(base, geo, vals, axes=static_axes))
    return [unpack(placed, scene, b).to_json() for b in range(len(vals))]


def write_samples(
    out: Path, scene, base, geo, static_axes, pl: Placements, shape, arrays, count: int, seed: int = 0
) -> int:
    """``out/samples.jsonl``: a seeded random sample of the sweep's placements as full scenes, each with
    its grid index and verdicts, for re-checking a sweep with another tool. Returns the number written."""
    pick = np.sort(np.random.default_rng(seed).choice(len(pl), min(count, len(pl)), replace=False))
    scenes = _placed_scenes(scene, base, geo, static_axes, pl.take(pick))
    lines = []
    for flat, s in zip(pick, scenes):
        idx = np.unravel_index(flat, shape)
        rec = {
            "grid_index": [int(i) for i in idx],
            "scene": s,
            "first_kind": bool(arrays["first_kind_all"][idx]),
            "per_object": [bool(v) for v in arrays["first_kind"][idx]],
            "second_kind": bool(arrays["second_kind"][idx]),
            "quality_first": float(arrays["quality_first"][idx]) if "quality_first" in arrays else None,
            "quality_second": float(arrays["quality_second"][idx]) if "quality_second" in arrays else None,
        }
        lines.append(json.dumps(rec) + "\n")
    atomic_write_text(out / "samples.jsonl", "".join(lines))
    return len(pick)


def call_size(base, size: int) -> int:
    """Placements per call of the jitted solve for chunks of ``size``: a chunk is solved in calls whose
    tableaux fit the cache (``afc_jax._contacts.call_scenes``), all of one size (the chunk shared out
    evenly). Depends only on the scene's padded shape and ``size``: one compilation per sweep."""
    dims = (base.dim, base.friction_edges, base.masses.shape[0], base.finger_mu.shape[0], base.contact_mu.shape[0])
    calls = -(-size // min(size, call_scenes(*dims)))
    return -(-size // calls)


def _compute_chunk(base, geo, static_axes, pl: Placements, start: int, size: int) -> dict:
    """Results of placements ``start .. start + size - 1``, in calls of ``call_size`` placements, each padded
    to that size with its first one (one shape, one compilation). Placements with an unfinished program are
    solved again with the careful settings (``afc_jax._driver``)."""
    n = min(size, len(pl) - start)
    vals = pl.take(np.arange(start, start + n))
    call = call_size(base, size)

    def solve(idx, level):  # the in-call spare re-solve, then the careful settings (``_driver.LEVELS``)
        parts = []
        for s in range(0, len(idx), call):
            sub = idx[s : s + call]
            v = np.repeat(vals[sub[:1]], call, axis=0)
            v[: len(sub)] = vals[sub]
            res = jax.device_get(_solve(base, geo, v, static_axes, careful=level["careful"]))
            parts.append({key: np.asarray(a)[: len(sub)] for key, a in res.items()})
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    return solve_with_careful_rerun(solve, n, lambda res: res["undecided"].astype(np.int64))


@float64
def recompute_chunk(spec: dict, k: int, size: int, flat=None) -> dict:
    """Chunk ``k`` of a sweep with chunks of ``size`` placements, computed afresh (to check files on disk, or
    as a Dask task); with ``flat``, the placements at those flat grid indices (a chunk of an adaptive level)."""
    scene, geo, axes, samples, seed = load_spec(spec)
    base = base_batch(scene, geo)
    pl, start = Placements(axes, samples, seed, sampling_of(spec)), k * size
    if flat is not None:
        pl, start = Subset(pl, flat), 0
    return _compute_chunk(base, geo, static_axes(axes), pl, start, size)


# A sweep beyond these is refused unless the caller says yes (``confirm=True``; the CLI's ``--yes``).

"""Placement sweeps: ``afc-jax sweep SPEC.json --out DIR``.

A spec holds a base scene (the scene format; objects need ``radius``) and the axes to vary::

    {"scene": {...},
     "axes": [{"name": "a0", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 72}},
              {"name": "y2", "kind": "object_position", "object": 2, "direction": [0, 1], "values": [0.0, 0.1]},
              {"name": "mu", "kind": "mu", "values": [0.5, 1.0]}],
     "samples": null, "seed": 0}

``values`` is a list or ``{"start", "stop", "num"}`` (``numpy.linspace``; ``"endpoint"`` defaults to false
for the periodic rim angles and azimuths, true otherwise). The grid is the Cartesian product of the axes;
``"samples": N`` draws N seeded random placements instead (each axis uniform over its range, or over its
list for ``finger_object``).
Axis kinds and what they move: see ``afc_jax._placement`` (``finger_angle``, ``finger_azimuth``,
``finger_elevation``, ``finger_object`` take ``"finger"``; ``object_position`` takes ``"object"`` and
``"direction"`` and moves the object's fingers and object contacts with it; ``mu`` sets every contact's mu).
Placements are made on the device (``_placement.place``) and solved in chunks sized from a memory budget;
each chunk is written to ``DIR/chunks/`` as it finishes, so a sweep that is interrupted resumes from the
chunks already written when it is run again with the same spec and DIR.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._chunks import RESULTS, _compute_chunk, recompute_chunk, results, write_samples
from ._config import float64
from ._placement import base_batch
from ._scene import Scene
from ._spec import (
    LIMIT_DISK_BYTES,
    LIMIT_PLACEMENTS,
    Placements,
    SpecError,
    _spec_hash,
    check_size,
    chunk_size,
    count_placements,
    estimate,
    load_spec,
    placements,
)
from ._store import StoreConflict, SweepStore, atomic_savez, atomic_write_text

__all__ = [
    "RESULTS",
    "SpecError",
    "LIMIT_PLACEMENTS",
    "LIMIT_DISK_BYTES",
    "Placements",
    "check_size",
    "chunk_size",
    "count_placements",
    "estimate",
    "load_spec",
    "placements",
    "recompute_chunk",
    "run_sweep",
]


@float64
def run_sweep(
    spec: dict,
    out: str | Path,
    *,
    memory_mb: int | float = 1024,
    samples_out: int = 1000,
    progress=None,
    scheduler=None,
    confirm: bool = False,
    adaptive: bool = False,
) -> dict:
    """Run (or resume) a sweep into ``out``; returns the summary written to ``out/sweep.json``.
    ``samples_out`` placements (0 for none) are written to ``out/samples.jsonl`` as full scenes.
    ``scheduler``: a Dask scheduler address (or ``distributed.Client``): the missing chunks run as tasks on
    its workers, which must see ``out`` at the same path (see ``afc_jax.distributed``).
    One process writes a folder at a time (a second one gets :class:`afc_jax._store.StoreBusy`); sweeps
    beyond :data:`LIMIT_PLACEMENTS` need ``confirm=True``. ``adaptive``: refine a coarse sub-grid only where
    its cells disagree (``afc_jax._adaptive``; grids only, in this process, no chunk files)."""
    if isinstance(spec, dict) and isinstance(spec.get("scene"), Scene):
        spec = {**spec, "scene": spec["scene"].to_json()}
    if not (isinstance(memory_mb, (int, float)) and memory_mb > 0):
        raise SpecError(f"memory_mb: must be a positive number, got {memory_mb!r}")
    if type(samples_out) is not int or samples_out < 0:
        raise SpecError(f"samples_out: must be an integer >= 0, got {samples_out!r}")
    scene, geo, axes, samples, seed = load_spec(spec)
    pl = Placements(axes, samples, seed)
    P = len(pl)
    check_size(scene, P, confirm)
    out = Path(out)
    if adaptive:
        if samples is not None:
            raise SpecError("adaptive: refines a grid; a spec with \"samples\" has none")
        return _run_adaptive(spec, out, scene, geo, axes, pl, min(chunk_size(scene, memory_mb), P), samples_out)
    with SweepStore(out, _spec_hash(spec)) as store:
        try:
            size = store.resume_chunking(min(chunk_size(scene, memory_mb), P))
        except StoreConflict as e:
            raise SpecError(str(e)) from None
        store.write_stamp(spec, size)
        return _run(store, spec, scene, geo, axes, pl, size, samples_out, progress, scheduler)


def _wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """95% Wilson score interval of a binomial fraction k / n."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [float(max(0.0, centre - half)), float(min(1.0, centre + half))]


def _estimates(arrays: dict, axes, bins: int = 12) -> dict:
    """For a random-sample sweep: the fraction of placements with each kind (95% Wilson interval) and, per
    axis, the fraction in each of ``bins`` equal bins of its range (its marginal)."""
    vals = arrays["sample_values"]
    n = len(vals)
    out = {}
    for kind, field in (("first", "first_kind_all"), ("second", "second_kind")):
        hit = np.asarray(arrays[field], bool).ravel()
        marg = {}
        for a, ax in enumerate(axes):
            v = vals[:, a]
            edges = np.unique(np.linspace(v.min(), v.max(), bins + 1)) if v.max() > v.min() else np.array([v.min()] * 2)
            which = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, max(len(edges) - 2, 0))
            counts = np.bincount(which, minlength=max(len(edges) - 1, 1))
            holds = np.bincount(which, weights=hit, minlength=max(len(edges) - 1, 1))
            marg[ax[0]] = {
                "bin_edges": edges.tolist(),
                "fraction": np.where(counts > 0, holds / np.maximum(counts, 1), 0.0).round(6).tolist(),
                "count": counts.tolist(),
            }
        out[kind] = {"count": int(hit.sum()), "fraction": float(hit.mean()), "ci95": _wilson(int(hit.sum()), n),
                     "marginals": marg}  # fmt: skip
    return out


def _tolerances(arrays: dict, axes) -> dict:
    """Placement tolerance of each kind (``afc_jax._tolerance``): stored as ``tolerance_first`` /
    ``tolerance_second`` (degrees) when the grid has angle axes; returns the most tolerant placements."""
    from ._tolerance import ANGLE_KINDS, tolerance

    if not any(a[1] in ANGLE_KINDS and len(a[3]) > 1 for a in axes):
        return {}
    out = {}
    for kind, field in (("first", "first_kind_all"), ("second", "second_kind")):
        try:
            tol = tolerance(arrays[field], [(a[1], a[3]) for a in axes])
        except ValueError:  # unevenly spaced angles
            return {}
        arrays[f"tolerance_{kind}"] = tol
        if not arrays[field].any():
            out[kind] = None
            continue
        best = np.flatnonzero(tol.ravel() == tol.max())
        pick = best[np.argmax(arrays[f"quality_{kind}"].ravel()[best])]  # the best Q among the most tolerant
        idx = np.unravel_index(pick, tol.shape)
        out[kind] = {
            "tolerance_deg": float(tol.max()),
            "placement": {a[0]: float(a[3][i]) for a, i in zip(axes, idx)},
            "quality": float(arrays[f"quality_{kind}"][idx]),
            "placements_at_this_tolerance": int(len(best)),
        }
    return out


def _run_adaptive(spec, out: Path, scene, geo, axes, pl, size, samples_out) -> dict:
    from ._adaptive import coarse_step, run_adaptive

    out.mkdir(parents=True, exist_ok=True)
    base = base_batch(scene, geo)
    static_axes = tuple((kind, index, d) for _, kind, index, _, d in axes)
    t0 = time.perf_counter()
    arrays, solved = run_adaptive(base, geo, static_axes, pl, size)
    elapsed = time.perf_counter() - t0
    arrays = dict(arrays)
    arrays["evaluated"] = solved
    arrays.update({f"axis_{a[0]}": a[3] for a in axes})
    tolerant = _tolerances(arrays, axes)
    arrays["axes_json"] = np.array(json.dumps([{"name": a[0], "kind": a[1], "index": a[2]} for a in axes]))
    atomic_savez(out / "sweep.npz", compressed=True, **arrays)
    atomic_write_text(out / "spec.json", json.dumps(spec, indent=1) + "\n")
    if samples_out:
        write_samples(out, scene, base, geo, static_axes, pl, pl.shape, arrays, samples_out)
    n = int(solved.sum())
    extra = {"adaptive": {"coarse_step": coarse_step(pl.shape), "evaluated": n,
                          "evaluated_fraction": round(float(solved.mean()), 6)}, "evaluated": n}  # fmt: skip
    return _write_summary(out, spec, pl, arrays, n, elapsed, tolerant, extra)


def _run(store, spec, scene, geo, axes, pl, size, samples_out, progress, scheduler) -> dict:
    out = store.out
    shape, P = pl.shape, len(pl)
    base = base_batch(scene, geo)
    keys = results(geo)
    static_axes = tuple((kind, index, d) for _, kind, index, _, d in axes)
    ranges = [(k, start, min(start + size, P)) for k, start in enumerate(range(0, P, size))]
    t0 = time.perf_counter()
    computed = 0
    parts: dict[int, dict] = {}
    for k, start, stop in ranges:
        got = store.read_chunk(k, start, stop, keys)
        if got is not None:
            parts[k] = got
    if scheduler is not None:  # every missing chunk as a task on a Dask cluster; workers write the files
        from ._dask import run_chunks_on_dask

        missing = [k for k, _, _ in ranges if k not in parts]
        if progress:
            progress(P - sum(stop - start for k, start, stop in ranges if k in missing))
        computed = run_chunks_on_dask(scheduler, spec, out.resolve(), size, missing, progress)
        for k, start, stop in ranges:
            if k in missing:
                got = store.read_chunk(k, start, stop, keys)
                if got is None:
                    raise RuntimeError(f"{store.chunk_path(k)}: the Dask task for chunk {k} left no valid file")
                parts[k] = got
    for k, start, stop in ranges:
        if k in parts:
            if progress and scheduler is None:
                progress(stop - start)
            continue
        res = _compute_chunk(base, geo, static_axes, pl, start, size)
        store.write_chunk(k, start, stop, res)  # a chunk file exists only when complete
        parts[k] = res
        computed += stop - start
        if progress:
            progress(stop - start)
    elapsed = time.perf_counter() - t0
    arrays = {key: np.concatenate([parts[k][key] for k, _, _ in ranges]) for key in keys}
    arrays = {key: v.reshape(shape + v.shape[1:]) for key, v in arrays.items()}
    arrays.update({f"axis_{a[0]}": a[3] for a in axes})
    tolerant = _tolerances(arrays, axes) if pl.samples is None else {}
    estimates = None
    if pl.samples is not None:
        arrays["sample_values"] = pl.take(np.arange(P))
        estimates = _estimates(arrays, axes)
    arrays["axes_json"] = np.array(json.dumps([{"name": a[0], "kind": a[1], "index": a[2]} for a in axes]))
    atomic_savez(out / "sweep.npz", compressed=True, **arrays)
    if samples_out:
        write_samples(out, scene, base, geo, static_axes, pl, shape, arrays, samples_out)
    extra = {
        "chunk": size,
        "estimates": estimates,
        "scheduler": None if scheduler is None else str(getattr(scheduler, "scheduler", scheduler)),
    }
    return _write_summary(out, spec, pl, arrays, computed, elapsed, tolerant, extra)


def _write_summary(out: Path, spec, pl, arrays, computed: int, elapsed: float, tolerant, extra: dict) -> dict:
    """``out/sweep.json``: the spec, sizes, timings, counts, tolerance and run facts, plus ``extra``."""
    P = len(pl)
    summary = {
        "spec": spec,
        "placements": P,
        "shape": list(pl.shape),
        "computed_now": computed,
        "resumed_from_disk": P - computed if "adaptive" not in extra else 0,
        "seconds_this_run": round(elapsed, 3),
        "placements_per_s_this_run": round(computed / elapsed, 1) if computed and elapsed > 0 else None,
        "counts": {
            "first_kind": int(arrays["first_kind_all"].sum()),
            "second_kind": int(arrays["second_kind"].sum()),
            "undecided": int(arrays["undecided"].sum()),
        },
        "tolerance": tolerant or None,
        "precision": str(jnp.zeros(()).dtype),
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        **extra,
    }
    atomic_write_text(out / "sweep.json", json.dumps(summary, indent=1) + "\n")
    return summary

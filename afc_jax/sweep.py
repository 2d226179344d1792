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
list for ``finger_object``; ``"sampling": "sobol"`` for scrambled Sobol points in 8 replicates).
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

from ._adaptive import Subset, coarse_step, periodic_axes, refine
from ._chunks import RESULTS, _compute_chunk, recompute_chunk, results, write_samples
from . import distributed
from ._config import float64, host_threads, map_in_threads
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
    sampling_of,
    static_axes,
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
    polish: int = 0,
    threads: int | None = None,
) -> dict:
    """Run (or resume) a sweep into ``out``; returns the summary written to ``out/sweep.json``.
    ``samples_out`` placements (0 for none) are written to ``out/samples.jsonl`` as full scenes.
    ``scheduler``: a Dask scheduler address (or ``distributed.Client``): the missing chunks run as tasks on
    its workers, which must see ``out`` at the same path (see ``afc_jax.distributed``).
    One process writes a folder at a time (a second one gets :class:`afc_jax._store.StoreBusy`); sweeps
    beyond :data:`LIMIT_PLACEMENTS` need ``confirm=True``. ``adaptive``: solve a coarse lattice of the grid and
    refine only where its points disagree (``afc_jax._adaptive``; grids only; resumable and on Dask like a
    grid sweep), then ``polish`` rounds that solve the filled placements next to the boundary. ``threads``:
    chunks solved side by side (default: the CPU cores, up to 8; 1 on an accelerator or with several local
    devices, where the chunks are sharded instead). ``memory_mb`` sets the chunk size, the same whatever the
    threads (so results do not depend on them): each chunk in flight takes about that much."""
    if isinstance(spec, dict) and isinstance(spec.get("scene"), Scene):
        spec = {**spec, "scene": spec["scene"].to_json()}
    if not (isinstance(memory_mb, (int, float)) and memory_mb > 0):
        raise SpecError(f"memory_mb: must be a positive number, got {memory_mb!r}")
    if type(samples_out) is not int or samples_out < 0:
        raise SpecError(f"samples_out: must be an integer >= 0, got {samples_out!r}")
    if type(polish) is not int or polish < 0:
        raise SpecError(f"polish: must be an integer >= 0 (rounds), got {polish!r}")
    if threads is not None and (type(threads) is not int or threads < 1):
        raise SpecError(f"threads: must be a positive integer, got {threads!r}")
    threads = 1 if distributed.use_multi_device() else (host_threads() if threads is None else threads)
    scene, geo, axes, samples, seed = load_spec(spec)
    pl = Placements(axes, samples, seed, sampling_of(spec))
    P = len(pl)
    check_size(scene, P, confirm)
    out = Path(out)
    if adaptive:
        if samples is not None:
            raise SpecError("adaptive: refines a grid; a spec with \"samples\" has none")
        size = min(chunk_size(scene, memory_mb), P)
        return _run_adaptive(spec, out, scene, geo, axes, pl, size, samples_out, progress, scheduler, polish, threads)
    with SweepStore(out, _spec_hash(spec)) as store:
        try:
            size = store.resume_chunking(min(chunk_size(scene, memory_mb), P))
        except StoreConflict as e:
            raise SpecError(str(e)) from None
        store.write_stamp(spec, size)
        return _run(store, spec, scene, geo, axes, pl, size, samples_out, progress, scheduler, threads)


def _wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """95% Wilson score interval of a binomial fraction k / n."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [float(max(0.0, centre - half)), float(min(1.0, centre + half))]


def _interval(hit: np.ndarray, sampling: str) -> tuple[list[float], str]:
    """95% interval of the fraction of ``hit``: Wilson's for random samples; for Sobol samples the Student t
    interval over the fractions of the independent replicates (Wilson's where they all agree)."""
    n, k = len(hit), int(hit.sum())
    if sampling == "sobol":
        from ._spec import SOBOL_REPLICATES as R

        frac = np.array([hit[r::R].mean() for r in range(R) if len(hit[r::R])])
        if len(frac) > 1 and frac.std() > 0:
            half = 2.3646 * frac.std(ddof=1) / np.sqrt(len(frac))  # t(0.975, 7 degrees of freedom)
            mid = frac.mean()
            return [float(max(0.0, mid - half)), float(min(1.0, mid + half))], f"t over {len(frac)} Sobol replicates"
    return _wilson(k, n), "Wilson"


def _estimates(arrays: dict, axes, sampling: str = "random", bins: int = 12) -> dict:
    """For a random-sample sweep: the fraction of placements with each kind (with a 95% interval) and, per
    axis, the fraction in each of ``bins`` equal bins of its range (its marginal)."""
    vals = arrays["sample_values"]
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
            marg[ax.name] = {
                "bin_edges": edges.tolist(),
                "fraction": np.where(counts > 0, holds / np.maximum(counts, 1), 0.0).round(6).tolist(),
                "count": counts.tolist(),
            }
        ci, how = _interval(hit, sampling)
        out[kind] = {"count": int(hit.sum()), "fraction": float(hit.mean()), "ci95": ci, "ci_method": how,
                     "marginals": marg}  # fmt: skip
    out["sampling"] = sampling
    return out


def _tolerances(arrays: dict, axes) -> dict:
    """Placement tolerance of each kind (``afc_jax._tolerance``): stored as ``tolerance_first`` /
    ``tolerance_second`` (degrees) when the grid has angle axes; returns the most tolerant placements."""
    from ._tolerance import ANGLE_KINDS, tolerance

    if not any(a.kind in ANGLE_KINDS and len(a.values) > 1 for a in axes):
        return {}
    out = {}
    for kind, field in (("first", "first_kind_all"), ("second", "second_kind")):
        try:
            tol = tolerance(arrays[field], [(a.kind, a.values) for a in axes])
        except ValueError:  # unevenly spaced angles
            return {}
        arrays[f"tolerance_{kind}"] = tol
        if not arrays[field].any():
            out[kind] = None
            continue
        best = np.flatnonzero(tol.ravel() == tol.max())
        Q = arrays.get(f"quality_{kind}")  # None for a sweep of verdicts only: the first of the most tolerant
        pick = best[0] if Q is None else best[np.argmax(Q.ravel()[best])]  # the best Q among the most tolerant
        idx = np.unravel_index(pick, tol.shape)
        out[kind] = {
            "tolerance_deg": float(tol.max()),
            "placement": {a.name: float(a.values[i]) for a, i in zip(axes, idx)},
            "quality": None if Q is None else float(Q[idx]),
            "placements_at_this_tolerance": int(len(best)),
        }
    return out


def _gather_chunks(store, ranges, keys, compute, threads, progress, dask=None, flat=None):
    """The results of every chunk ``(k, start, stop)`` of ``ranges``: its verified file where it is on disk,
    else a Dask task (``dask(missing chunk numbers)`` -> placements computed; the workers write the files),
    else ``compute(start)`` here, ``threads`` chunks at a time, each written as it comes. With ``flat`` (an
    adaptive level), each chunk also holds the flat grid indices it answers, checked on reading. Returns
    (results by chunk, placements computed by this run, placements read from disk)."""
    keys = keys + (("flat",) if flat is not None else ())

    def read(k, start, stop):
        got = store.read_chunk(k, start, stop, keys)
        return got if got is not None and (flat is None or np.array_equal(got["flat"], flat[start:stop])) else None

    parts = {k: got for k, start, stop in ranges if (got := read(k, start, stop)) is not None}
    from_disk = sum(stop - start for k, start, stop in ranges if k in parts)
    if progress:
        progress(from_disk)
    missing = [k for k, _, _ in ranges if k not in parts]
    computed = 0
    if dask is not None and missing:
        computed = dask(missing)
        for k, start, stop in ranges:
            if k in missing:
                parts[k] = read(k, start, stop)
                if parts[k] is None:
                    raise RuntimeError(f"{store.chunk_path(k)}: the Dask task for chunk {k} left no valid file")
    todo = [r for r in ranges if r[0] not in parts]
    results = map_in_threads(lambda r: compute(r[1]), todo, threads, key=lambda r: r[2] - r[1])
    for (k, start, stop), res in zip(todo, results):
        if flat is not None:
            res["flat"] = flat[start:stop]
        store.write_chunk(k, start, stop, res)  # a chunk file exists only when complete
        parts[k] = res
        computed += stop - start
        if progress:
            progress(stop - start)
    return parts, computed, from_disk


def _run_adaptive(spec, out: Path, scene, geo, axes, pl, size, samples_out, progress, scheduler, polish,
                  threads) -> dict:  # fmt: skip
    """``--adaptive``: ``afc_jax._adaptive.refine`` over the grid, each level solved in chunks that are stored
    in ``DIR/chunks/level_LL/`` (resumable), locally or as Dask tasks."""
    h = coarse_step(pl.shape)
    digest = _spec_hash({"spec": spec, "adaptive": {"coarse_step": h, "polish": polish}})
    keys = results(geo)
    base = base_batch(scene, geo)
    static = static_axes(axes)
    levels: list[dict] = []
    with SweepStore(out, digest) as store:
        try:
            size = store.resume_chunking(size)
        except StoreConflict as e:
            raise SpecError(str(e)) from None
        store.write_stamp(spec, size)

        def solve(flat):
            name = f"level_{len(levels):02d}"
            part = store.part(name)
            ranges = [(k, start, min(start + size, len(flat))) for k, start in enumerate(range(0, len(flat), size))]
            sub = Subset(pl, flat)
            dask = None
            if scheduler is not None:
                from ._dask import run_chunks_on_dask

                def dask(missing):
                    flats = {k: flat[start:stop] for k, start, stop in ranges if k in missing}
                    return run_chunks_on_dask(scheduler, spec, out.resolve(), size, missing, progress,
                                              digest=digest, part=name, flats=flats)  # fmt: skip

            compute = lambda start: _compute_chunk(base, geo, static, sub, start, size)  # noqa: E731
            got, _, from_disk = _gather_chunks(part, ranges, keys, compute, threads, progress, dask, flat)
            levels.append({"solved": int(len(flat)), "from_disk": int(from_disk)})
            return {key: np.concatenate([got[k][key] for k, _, _ in ranges]) for key in keys}

        t0 = time.perf_counter()
        arrays, solved = refine(solve, pl.shape, periodic_axes(axes), keys, h, polish)
        elapsed = time.perf_counter() - t0
        arrays = dict(arrays)
        arrays["evaluated"] = solved
        arrays.update({f"axis_{a.name}": a.values for a in axes})
        tolerant = _tolerances(arrays, axes)
        arrays["axes_json"] = np.array(json.dumps([{"name": a.name, "kind": a.kind, "index": a.index} for a in axes]))
        atomic_savez(out / "sweep.npz", compressed=True, **arrays)
        if samples_out:
            write_samples(out, scene, base, geo, static, pl, pl.shape, arrays, samples_out)
        n = int(solved.sum())
        from_disk = sum(lv["from_disk"] for lv in levels)
        extra = {
            "chunk": size,
            "threads": threads,
            "adaptive": {"coarse_step": h, "polish_rounds": polish, "evaluated": n,
                         "evaluated_fraction": round(float(solved.mean()), 6), "levels": levels},
            "evaluated": n,
            "resumed_from_disk": from_disk,
            "scheduler": None if scheduler is None else str(getattr(scheduler, "scheduler", scheduler)),
        }  # fmt: skip
        return _write_summary(out, spec, pl, arrays, n - from_disk, elapsed, tolerant, extra)


def _run(store, spec, scene, geo, axes, pl, size, samples_out, progress, scheduler, threads) -> dict:
    out = store.out
    shape, P = pl.shape, len(pl)
    base = base_batch(scene, geo)
    keys = results(geo)
    static = static_axes(axes)
    ranges = [(k, start, min(start + size, P)) for k, start in enumerate(range(0, P, size))]
    t0 = time.perf_counter()
    dask = None
    if scheduler is not None:  # every missing chunk as a task on a Dask cluster; workers write the files
        from ._dask import run_chunks_on_dask

        dask = lambda missing: run_chunks_on_dask(scheduler, spec, out.resolve(), size, missing, progress)  # noqa: E731
    compute = lambda start: _compute_chunk(base, geo, static, pl, start, size)  # noqa: E731
    parts, computed, _ = _gather_chunks(store, ranges, keys, compute, threads, progress, dask)
    elapsed = time.perf_counter() - t0
    arrays = {key: np.concatenate([parts[k][key] for k, _, _ in ranges]) for key in keys}
    arrays = {key: v.reshape(shape + v.shape[1:]) for key, v in arrays.items()}
    arrays.update({f"axis_{a.name}": a.values for a in axes})
    tolerant = _tolerances(arrays, axes) if pl.samples is None else {}
    estimates = None
    if pl.samples is not None:
        arrays["sample_values"] = pl.take(np.arange(P))
        estimates = _estimates(arrays, axes, pl.sampling)
    arrays["axes_json"] = np.array(json.dumps([{"name": a.name, "kind": a.kind, "index": a.index} for a in axes]))
    atomic_savez(out / "sweep.npz", compressed=True, **arrays)
    if samples_out:
        write_samples(out, scene, base, geo, static, pl, shape, arrays, samples_out)
    extra = {
        "chunk": size,
        "threads": threads,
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
        "resumed_from_disk": P - computed,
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

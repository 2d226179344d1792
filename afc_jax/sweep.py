"""Placement sweeps: ``afc-jax sweep SPEC.json --out DIR`` (first part of the sweep issue).

A spec holds a base scene (the note's format; objects need ``radius``) and the axes to vary::

    {"scene": {...},
     "axes": [{"name": "a0", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 72}},
              {"name": "y2", "kind": "object_position", "object": 2, "direction": [0, 1], "values": [0.0, 0.1]},
              {"name": "mu", "kind": "mu", "values": [0.5, 1.0]}],
     "samples": null, "seed": 0}

``values`` is a list or ``{"start", "stop", "num"}`` (``numpy.linspace``; ``"endpoint"`` defaults to false
for the periodic rim angles and azimuths, true otherwise). The grid is the Cartesian product of the axes; ``"samples": N`` draws N seeded
random placements instead (each axis uniform over its range, or over its list for ``finger_object``).
Axis kinds and what they move: see ``afc_jax._placement`` (``finger_angle``, ``finger_azimuth``,
``finger_elevation``, ``finger_object`` take ``"finger"``; ``object_position`` takes ``"object"`` and
``"direction"`` and moves the object's fingers and object contacts with it; ``mu`` sets every contact's mu).
Placements are made on the device (``_placement.place``) and solved in chunks sized from a memory budget;
each chunk is written to ``DIR/chunks/`` as it finishes, so a sweep that is interrupted resumes from the
chunks already written when it is run again with the same spec and DIR.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._afc import analyse_batch_impl
from ._placement import KINDS, place
from ._scene import SceneError, pack, parse_scene

RESULTS = ("first_kind", "first_kind_all", "second_kind", "quality_first", "quality_second", "undecided")


class SpecError(ValueError):
    """A sweep spec is invalid; the message names the field."""


def _axis_values(ax: dict, where: str) -> np.ndarray:
    vals = ax.get("values")
    if isinstance(vals, list) and vals:
        return np.asarray(vals, float)
    if isinstance(vals, dict) and {"start", "stop", "num"} <= set(vals):
        endpoint = vals.get("endpoint", ax["kind"] not in ("finger_angle", "finger_azimuth"))  # periodic: no endpoint
        return np.linspace(float(vals["start"]), float(vals["stop"]), int(vals["num"]), endpoint=bool(endpoint))
    raise SpecError(f"{where}.values: must be a non-empty list or {{start, stop, num}}")


def load_spec(spec: dict):
    """Validate a spec; returns (scene, radii, axes [(name, kind, index, values, direction)], samples, seed)."""
    try:
        scene = parse_scene(spec["scene"])
    except KeyError:
        raise SpecError("scene: missing required field") from None
    except SceneError as e:
        raise SpecError(f"scene.{e}") from None
    if scene.radii is None:
        raise SpecError("scene.objects[*].radius: a sweep needs every object's radius to place fingers")
    axes = []
    for k, ax in enumerate(spec.get("axes", [])):
        where = f"axes[{k}]"
        kind = ax.get("kind")
        if kind not in KINDS:
            raise SpecError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
        if (kind == "finger_angle") != (scene.dim == 2) and kind in ("finger_angle", "finger_azimuth",
                                                                     "finger_elevation"):
            raise SpecError(f"{where}.kind: {kind} does not apply to a {scene.dim}D scene")
        index, direction = -1, ()
        if kind == "object_position":
            index = ax.get("object")
            if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < scene.m:
                raise SpecError(f"{where}.object: must be an object index 0..{scene.m - 1}, got {index!r}")
            d = ax.get("direction")
            try:
                d = np.asarray(d, float)
            except (TypeError, ValueError):
                d = np.zeros(0)
            if d.shape != (scene.dim,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
                raise SpecError(f"{where}.direction: must be a non-zero finite {scene.dim}-vector, got {ax.get('direction')!r}")
            direction = tuple(float(x) for x in d / np.linalg.norm(d))
        elif kind != "mu":
            index = ax.get("finger")
            if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < scene.n:
                raise SpecError(f"{where}.finger: must be a finger index 0..{scene.n - 1}, got {index!r}")
        vals = _axis_values(ax, where)
        if not np.all(np.isfinite(vals)):
            raise SpecError(f"{where}.values: must be finite numbers")
        if kind == "finger_object" and not np.all((vals == np.round(vals)) & (vals >= 0) & (vals < scene.m)):
            raise SpecError(f"{where}.values: object indices must be integers 0..{scene.m - 1}")
        if kind == "mu" and np.any(vals < 0):
            raise SpecError(f"{where}.values: mu must be >= 0")
        axes.append((str(ax.get("name", f"{kind}{index}")), kind, index, vals, direction))
    if not axes:
        raise SpecError("axes: a sweep needs at least one axis")
    samples = spec.get("samples")
    if samples is not None and (not isinstance(samples, int) or samples < 1):
        raise SpecError(f"samples: must be a positive integer or null, got {samples!r}")
    return scene, scene.radii, axes, samples, int(spec.get("seed", 0))


def placements(axes, samples, seed) -> tuple[np.ndarray, tuple[int, ...]]:
    """All axis-value vectors (P, n_axes) and the result shape (grid shape, or (samples,))."""
    if samples is None:
        shape = tuple(len(a[3]) for a in axes)
        grids = np.meshgrid(*[a[3] for a in axes], indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1), shape
    rng = np.random.default_rng(seed)
    cols = []
    for _, kind, _, vals, _ in axes:
        cols.append(rng.choice(vals, samples) if kind == "finger_object" else rng.uniform(vals.min(), vals.max(), samples))
    return np.stack(cols, axis=1), (samples,)


class Placements:
    """The axis-value vectors of a sweep, by flat index, without materialising a grid: ``take(idx)``
    returns (len(idx), n_axes) values. Random samples are drawn once, in full (seeded), on first use."""

    def __init__(self, axes, samples, seed):
        self.axes, self.samples, self.seed = axes, samples, seed
        self.shape = (samples,) if samples is not None else tuple(len(a[3]) for a in axes)
        self._drawn = None

    def __len__(self) -> int:
        return int(np.prod(self.shape))

    def take(self, idx) -> np.ndarray:
        idx = np.asarray(idx, np.int64)
        if self.samples is not None:
            if self._drawn is None:
                self._drawn = placements(self.axes, self.samples, self.seed)[0]
            return self._drawn[idx]
        sub = np.unravel_index(idx, self.shape)
        return np.stack([a[3][i] for a, i in zip(self.axes, sub)], axis=1)


def _place_all(base, radii, values, axes):
    """Every placement of ``values`` (P, n_axes) as a batch of scenes, built on the device."""
    return jax.vmap(place, in_axes=(None, None, None, 0))(base, radii, axes, values)


def _solve_chunk_impl(base, radii, values, axes, careful=False):
    res = analyse_batch_impl(_place_all(base, radii, values, axes), careful=careful)
    undecided = ~(res.first_decided & res.second_decided)
    return dict(first_kind=res.first_per_object, first_kind_all=res.first_kind, second_kind=res.second_kind,
                quality_first=res.quality_first, quality_second=res.quality_second, undecided=undecided)


_solve_chunk = jax.jit(_solve_chunk_impl, static_argnames=("axes", "careful"))


def _solve(base, radii, vals, axes, careful=False):
    """One chunk on one device, or sharded over the local devices when there are several
    (``afc_jax.distributed.solve_sharded``; ``AFC_JAX_MULTI_DEVICE=0`` turns that off)."""
    from .distributed import use_multi_device

    if use_multi_device():
        from .distributed import solve_sharded

        return solve_sharded(base, radii, vals, axes, careful)
    return _solve_chunk(base, radii, vals, axes, careful=careful)


def chunk_size(scene, memory_mb: float) -> int:
    """Placements per chunk from a memory budget (tableaux, programs and results, with a 3x margin)."""
    q, c, h = (3, 2, 2) if scene.dim == 2 else (6, 3, scene.friction_edges)
    R = max(q + c * scene.r, q * scene.m)
    N = (scene.n + scene.r) * h
    per = (scene.m + 1) * 2 * q * ((R + 2) * (N + 1) + R * N + R) * 8 * 3
    return int(max(256, min(1 << 20, memory_mb * 2**20 // per)))


def _spec_hash(spec: dict) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


_place_batch = jax.jit(_place_all, static_argnames="axes")


def _placed_scenes(scene, base, radii, static_axes, vals) -> list[dict]:
    """Full scenes (the note's format) of the given placements, built with the same device code."""
    placed = jax.device_get(_place_batch(base, radii, vals, static_axes))
    out = []
    for b in range(len(vals)):
        s = scene.to_json()
        for i, o in enumerate(s["objects"]):
            o["position"] = placed.positions[b, i].tolist()
        for j, f in enumerate(s["fingers"]):
            f.update(object=int(placed.finger_objects[b, j]), point=placed.finger_points[b, j].tolist(),
                     normal=placed.finger_normals[b, j].tolist(), mu=float(placed.finger_mu[b, j]))
        for t, c in enumerate(s["object_contacts"]):
            c.update(point=placed.contact_points[b, t].tolist(), normal=placed.contact_normals[b, t].tolist(),
                     mu=float(placed.contact_mu[b, t]))
        out.append(s)
    return out


def write_samples(out: Path, scene, base, radii, static_axes, pl: Placements, shape, arrays, count: int,
                  seed: int = 0) -> int:
    """``out/samples.jsonl``: a seeded random sample of the sweep's placements as full scenes, each with
    its grid index and verdicts, for re-checking a sweep with another tool. Returns the number written."""
    pick = np.sort(np.random.default_rng(seed).choice(len(pl), min(count, len(pl)), replace=False))
    scenes = _placed_scenes(scene, base, radii, static_axes, pl.take(pick))
    with open(out / "samples.jsonl", "w") as fh:
        for flat, s in zip(pick, scenes):
            idx = np.unravel_index(flat, shape)
            rec = {"grid_index": [int(i) for i in idx], "scene": s,
                   "first_kind": bool(arrays["first_kind_all"][idx]),
                   "per_object": [bool(v) for v in arrays["first_kind"][idx]],
                   "second_kind": bool(arrays["second_kind"][idx]),
                   "quality_first": float(arrays["quality_first"][idx]),
                   "quality_second": float(arrays["quality_second"][idx])}
            fh.write(json.dumps(rec) + "\n")
    return len(pick)


def _compute_chunk(base, radii, static_axes, pl: Placements, start: int, size: int) -> dict:
    """Results of placements ``start .. start + size - 1`` (the last chunk is padded to ``size`` with its
    first placement: one shape, one compilation). A chunk with an unfinished program is solved again with
    the careful settings, which replace the unfinished placements' results."""
    n = min(size, len(pl) - start)
    vals = np.zeros((size, len(pl.axes)))
    vals[:n] = pl.take(np.arange(start, start + n))
    vals[n:] = vals[0]
    res = jax.device_get(_solve(base, radii, vals, static_axes))
    if res["undecided"][:n].any():
        again = jax.device_get(_solve(base, radii, vals, static_axes, careful=True))
        use = res["undecided"] & ~again["undecided"]
        res = {key: np.where(use.reshape(use.shape + (1,) * (v.ndim - 1)), again[key], v) for key, v in res.items()}
    return {key: np.asarray(v)[:n] for key, v in res.items()}


def recompute_chunk(spec: dict, k: int, size: int) -> dict:
    """Chunk ``k`` of a sweep with chunks of ``size`` placements, computed afresh (to check files on disk)."""
    scene, radii, axes, samples, seed = load_spec(spec)
    base = jax.tree_util.tree_map(lambda x: x[0], pack([scene]))
    return _compute_chunk(base, radii, tuple((kind, i, d) for _, kind, i, _, d in axes),
                          Placements(axes, samples, seed), k * size, size)


def count_placements(axes, samples) -> int:
    """Number of placements of a sweep, without making them."""
    return samples if samples is not None else int(np.prod([len(a[3]) for a in axes]))


def run_sweep(spec: dict, out: str | Path, *, memory_mb: float = 1024, samples_out: int = 1000,
              progress=None, scheduler=None) -> dict:
    """Run (or resume) a sweep into ``out``; returns the summary written to ``out/sweep.json``.
    ``samples_out`` placements (0 for none) are written to ``out/samples.jsonl`` as full scenes.
    ``scheduler``: a Dask scheduler address (or ``distributed.Client``): the missing chunks run as tasks on
    its workers, which must see ``out`` at the same path (see ``afc_jax.distributed``)."""
    scene, radii, axes, samples, seed = load_spec(spec)
    out = Path(out)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    digest = _spec_hash(spec)
    stamp = out / "spec.json"
    pl = Placements(axes, samples, seed)
    shape, P = pl.shape, len(pl)
    size = min(chunk_size(scene, memory_mb), P)
    if stamp.exists():
        old = json.loads(stamp.read_text())
        if old.get("hash") != digest:
            raise SpecError(f"{out}: holds chunks of a different spec; use another --out or remove it")
        size = int(old.get("chunk", size))  # resume with the chunking the chunks on disk were written with
    stamp.write_text(json.dumps({"hash": digest, "chunk": size, "spec": spec}, indent=1))
    base = jax.tree_util.tree_map(lambda x: x[0], pack([scene]))
    static_axes = tuple((kind, index, d) for _, kind, index, _, d in axes)
    t0 = time.perf_counter()
    computed = 0
    if scheduler is not None:  # every missing chunk as a task on a Dask cluster; workers write the files
        from .distributed import run_chunks_on_dask

        missing = [k for k in range(-(-P // size)) if not (out / "chunks" / f"chunk_{k:06d}.npz").exists()]
        if progress:
            progress(P - sum(min(size, P - k * size) for k in missing))
        computed = run_chunks_on_dask(scheduler, spec, out.resolve(), size, missing, progress)
    for k, start in enumerate(range(0, P, size)):
        path = out / "chunks" / f"chunk_{k:06d}.npz"
        n = min(size, P - start)
        if path.exists():
            if progress and scheduler is None:
                progress(n)
            continue
        res = _compute_chunk(base, radii, static_axes, pl, start, size)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **res)
        os.replace(tmp, path)  # a chunk file exists only when complete
        computed += n
        if progress:
            progress(n)
    elapsed = time.perf_counter() - t0
    parts = [np.load(out / "chunks" / f"chunk_{k:06d}.npz") for k in range(-(-P // size))]
    arrays = {key: np.concatenate([p[key] for p in parts]) for key in RESULTS}
    arrays = {key: v.reshape(shape + v.shape[1:]) for key, v in arrays.items()}
    arrays.update({f"axis_{a[0]}": a[3] for a in axes})
    arrays["axes_json"] = np.array(json.dumps([{"name": a[0], "kind": a[1], "index": a[2]} for a in axes]))
    np.savez_compressed(out / "sweep.npz", **arrays)
    if samples_out:
        write_samples(out, scene, base, radii, static_axes, pl, shape, arrays, samples_out)
    summary = {
        "spec": spec, "placements": P, "shape": list(shape), "chunk": size,
        "computed_now": computed, "resumed_from_disk": P - computed, "seconds_this_run": round(elapsed, 3),
        "placements_per_s_this_run": round(computed / elapsed, 1) if computed and elapsed > 0 else None,
        "counts": {"first_kind": int(arrays["first_kind_all"].sum()), "second_kind": int(arrays["second_kind"].sum()),
                   "undecided": int(arrays["undecided"].sum())},
        "precision": str(jnp.zeros(()).dtype), "jax": jax.__version__, "devices": [str(d) for d in jax.devices()],
        "scheduler": None if scheduler is None else str(getattr(scheduler, "scheduler", scheduler)),
    }
    (out / "sweep.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary

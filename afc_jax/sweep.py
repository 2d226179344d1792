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
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._afc import analyse_batch_impl
from ._config import float64
from ._placement import KINDS, place
from ._scene import SceneError, pack, parse_scene
from ._store import StoreConflict, SweepStore, atomic_savez, atomic_write_text
from ._scene import _check_keys as _scene_check_keys

RESULTS = ("first_kind", "first_kind_all", "second_kind", "quality_first", "quality_second", "undecided")


class SpecError(ValueError):
    """A sweep spec is invalid; the message names the field."""


SPEC_KEYS = ("scene", "axes", "samples", "seed", "name", "comment")
AXIS_KEYS = ("name", "kind", "finger", "object", "direction", "values")
RANGE_KEYS = ("start", "stop", "num", "endpoint")
MAX_AXIS_VALUES = 10**7  # values of one axis


def _check_keys(d: dict, allowed: tuple[str, ...], where: str) -> None:
    try:
        _scene_check_keys(d, allowed, where)
    except SceneError as e:
        raise SpecError(str(e)) from None


def _int(x, where: str, *, low: int) -> int:
    if type(x) is not int or x < low:
        raise SpecError(f"{where}: must be an integer >= {low}, got {x!r}")
    return x


def _real(x, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x):
        raise SpecError(f"{where}: must be a finite number, got {x!r}")
    return float(x)


def _axis_values(ax: dict, where: str) -> np.ndarray:
    vals = ax.get("values")
    if isinstance(vals, list) and vals:
        if len(vals) > MAX_AXIS_VALUES:
            raise SpecError(f"{where}.values: at most {MAX_AXIS_VALUES} values per axis, got {len(vals)}")
        return np.asarray([_real(v, f"{where}.values[{k}]") for k, v in enumerate(vals)], float)
    if isinstance(vals, dict):
        _check_keys(vals, RANGE_KEYS, f"{where}.values")
        missing = [k for k in ("start", "stop", "num") if k not in vals]
        if missing:
            raise SpecError(f"{where}.values.{missing[0]}: missing required field (a range needs start, stop, num)")
        start, stop = _real(vals["start"], f"{where}.values.start"), _real(vals["stop"], f"{where}.values.stop")
        num = _int(vals["num"], f"{where}.values.num", low=1)
        if num > MAX_AXIS_VALUES:
            raise SpecError(f"{where}.values.num: at most {MAX_AXIS_VALUES} values per axis, got {num}")
        endpoint = vals.get("endpoint", ax["kind"] not in ("finger_angle", "finger_azimuth"))  # periodic: no endpoint
        if not isinstance(endpoint, bool):
            raise SpecError(f"{where}.values.endpoint: must be true or false, got {endpoint!r}")
        return np.linspace(start, stop, num, endpoint=endpoint)
    raise SpecError(f"{where}.values: must be a non-empty list of numbers or {{start, stop, num}}, got {vals!r}")


def load_spec(spec: dict):
    """Validate a spec; returns (scene, radii, axes [(name, kind, index, values, direction)], samples, seed).
    Every error is a :class:`SpecError` naming the field."""
    if not isinstance(spec, dict):
        raise SpecError(f"a sweep spec must be a JSON object, got {type(spec).__name__}")
    _check_keys(spec, SPEC_KEYS, "")
    try:
        scene = parse_scene(spec["scene"])
    except KeyError:
        raise SpecError("scene: missing required field") from None
    except SceneError as e:
        raise SpecError(f"scene.{e}" if e.field else f"scene: {e}") from None
    if scene.radii is None:
        raise SpecError("scene.objects[*].radius: a sweep needs every object's radius to place fingers")
    axes_in = spec.get("axes")
    if not isinstance(axes_in, list) or not axes_in:
        raise SpecError(f"axes: must be a non-empty list of axes, got {axes_in!r}")
    axes, names = [], set()
    for k, ax in enumerate(axes_in):
        where = f"axes[{k}]"
        if not isinstance(ax, dict):
            raise SpecError(f"{where}: must be a JSON object, got {ax!r}")
        _check_keys(ax, AXIS_KEYS, where)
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
        if kind == "finger_object" and not np.all((vals == np.round(vals)) & (vals >= 0) & (vals < scene.m)):
            raise SpecError(f"{where}.values: object indices must be integers 0..{scene.m - 1}")
        if kind == "mu" and np.any(vals < 0):
            raise SpecError(f"{where}.values: mu must be >= 0")
        name = ax.get("name", f"{kind}{index}")
        if not isinstance(name, str) or not name:
            raise SpecError(f"{where}.name: must be a non-empty string, got {name!r}")
        if name in names:
            raise SpecError(f"{where}.name: axis name {name!r} is used twice; give each axis its own name")
        names.add(name)
        axes.append((name, kind, index, vals, direction))
    samples = spec.get("samples")
    if samples is not None:
        samples = _int(samples, "samples", low=1)
    seed = _int(spec.get("seed", 0), "seed", low=0)
    return scene, scene.radii, axes, samples, seed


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
    lines = []
    for flat, s in zip(pick, scenes):
        idx = np.unravel_index(flat, shape)
        rec = {"grid_index": [int(i) for i in idx], "scene": s,
               "first_kind": bool(arrays["first_kind_all"][idx]),
               "per_object": [bool(v) for v in arrays["first_kind"][idx]],
               "second_kind": bool(arrays["second_kind"][idx]),
               "quality_first": float(arrays["quality_first"][idx]),
               "quality_second": float(arrays["quality_second"][idx])}
        lines.append(json.dumps(rec) + "\n")
    atomic_write_text(out / "samples.jsonl", "".join(lines))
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


@float64
def recompute_chunk(spec: dict, k: int, size: int) -> dict:
    """Chunk ``k`` of a sweep with chunks of ``size`` placements, computed afresh (to check files on disk)."""
    scene, radii, axes, samples, seed = load_spec(spec)
    base = jax.tree_util.tree_map(lambda x: x[0], pack([scene]))
    return _compute_chunk(base, radii, tuple((kind, i, d) for _, kind, i, _, d in axes),
                          Placements(axes, samples, seed), k * size, size)


def count_placements(axes, samples) -> int:
    """Number of placements of a sweep, without making them."""
    return samples if samples is not None else int(np.prod([len(a[3]) for a in axes]))


# A sweep beyond these is refused unless the caller says yes (``confirm=True``; the CLI's ``--yes``).
LIMIT_PLACEMENTS = 10**8
LIMIT_DISK_BYTES = 20 * 2**30


def estimate(scene, P: int) -> dict:
    """Rough size of a sweep before it runs: placements, disk for the chunk files, and time on a 2-core CPU
    (from the programs' tableau sizes; calibrated on three discs with three fingers, about 10^4/s)."""
    q, c, h = (3, 2, 2) if scene.dim == 2 else (6, 3, scene.friction_edges)
    R = max(q + c * scene.r, q * scene.m)
    N = (scene.n + scene.r) * h
    work = (scene.m + 1) * 2 * q * (R + 2) * (N + 1) * R
    per_placement_bytes = scene.m + 3 + 16 + 4
    return {"placements": P, "disk_bytes": P * per_placement_bytes, "seconds": P * work / 3e8}


def _human(x: float, unit: str) -> str:
    for prefix in ("", "k", "M", "G", "T", "P"):
        if abs(x) < 1000:
            return f"{x:.3g} {prefix}{unit}"
        x /= 1000
    return f"{x:.3g} E{unit}"


def check_size(scene, P: int, confirm: bool) -> dict:
    """The estimate of :func:`estimate`; raises :class:`SpecError` beyond the limits unless ``confirm``."""
    est = estimate(scene, P)
    if not confirm and (P > LIMIT_PLACEMENTS or est["disk_bytes"] > LIMIT_DISK_BYTES):
        raise SpecError(f"the sweep has {P:,} placements (about {_human(est['disk_bytes'], 'B')} of chunk files and "
                        f"{_human(est['seconds'] / 3600, 'h')} on a 2-core CPU), beyond the limit of "
                        f"{LIMIT_PLACEMENTS:,} placements or {_human(LIMIT_DISK_BYTES, 'B')}: reduce the axes, use "
                        "\"samples\", or confirm (--yes)")
    return est


@float64
def run_sweep(spec: dict, out: str | Path, *, memory_mb: float = 1024, samples_out: int = 1000,
              progress=None, scheduler=None, confirm: bool = False) -> dict:
    """Run (or resume) a sweep into ``out``; returns the summary written to ``out/sweep.json``.
    ``samples_out`` placements (0 for none) are written to ``out/samples.jsonl`` as full scenes.
    ``scheduler``: a Dask scheduler address (or ``distributed.Client``): the missing chunks run as tasks on
    its workers, which must see ``out`` at the same path (see ``afc_jax.distributed``).
    One process writes a folder at a time (a second one gets :class:`afc_jax._store.StoreBusy`); sweeps
    beyond :data:`LIMIT_PLACEMENTS` need ``confirm=True``."""
    if not (isinstance(memory_mb, (int, float)) and memory_mb > 0):
        raise SpecError(f"memory_mb: must be a positive number, got {memory_mb!r}")
    if type(samples_out) is not int or samples_out < 0:
        raise SpecError(f"samples_out: must be an integer >= 0, got {samples_out!r}")
    scene, radii, axes, samples, seed = load_spec(spec)
    pl = Placements(axes, samples, seed)
    shape, P = pl.shape, len(pl)
    check_size(scene, P, confirm)
    out = Path(out)
    with SweepStore(out, _spec_hash(spec)) as store:
        try:
            size = store.resume_chunking(min(chunk_size(scene, memory_mb), P))
        except StoreConflict as e:
            raise SpecError(str(e)) from None
        store.write_stamp(spec, size)
        return _run(store, spec, scene, radii, axes, pl, size, samples_out, progress, scheduler)


def _run(store, spec, scene, radii, axes, pl, size, samples_out, progress, scheduler) -> dict:
    out = store.out
    shape, P = pl.shape, len(pl)
    base = jax.tree_util.tree_map(lambda x: x[0], pack([scene]))
    static_axes = tuple((kind, index, d) for _, kind, index, _, d in axes)
    ranges = [(k, start, min(start + size, P)) for k, start in enumerate(range(0, P, size))]
    t0 = time.perf_counter()
    computed = 0
    parts: dict[int, dict] = {}
    for k, start, stop in ranges:
        got = store.read_chunk(k, start, stop, RESULTS)
        if got is not None:
            parts[k] = got
    if scheduler is not None:  # every missing chunk as a task on a Dask cluster; workers write the files
        from .distributed import run_chunks_on_dask

        missing = [k for k, _, _ in ranges if k not in parts]
        if progress:
            progress(P - sum(stop - start for k, start, stop in ranges if k in missing))
        computed = run_chunks_on_dask(scheduler, spec, out.resolve(), size, missing, progress)
        for k, start, stop in ranges:
            if k in missing:
                got = store.read_chunk(k, start, stop, RESULTS)
                if got is None:
                    raise RuntimeError(f"{store.chunk_path(k)}: the Dask task for chunk {k} left no valid file")
                parts[k] = got
    for k, start, stop in ranges:
        if k in parts:
            if progress and scheduler is None:
                progress(stop - start)
            continue
        res = _compute_chunk(base, radii, static_axes, pl, start, size)
        store.write_chunk(k, start, stop, res)  # a chunk file exists only when complete
        parts[k] = res
        computed += stop - start
        if progress:
            progress(stop - start)
    elapsed = time.perf_counter() - t0
    arrays = {key: np.concatenate([parts[k][key] for k, _, _ in ranges]) for key in RESULTS}
    arrays = {key: v.reshape(shape + v.shape[1:]) for key, v in arrays.items()}
    arrays.update({f"axis_{a[0]}": a[3] for a in axes})
    arrays["axes_json"] = np.array(json.dumps([{"name": a[0], "kind": a[1], "index": a[2]} for a in axes]))
    atomic_savez(out / "sweep.npz", compressed=True, **arrays)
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
    atomic_write_text(out / "sweep.json", json.dumps(summary, indent=1) + "\n")
    return summary

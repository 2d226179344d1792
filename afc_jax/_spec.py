"""Sweep specs: validation (every error names the field), the placements of a grid or a random sample,
sizes and limits. Host side; see ``afc_jax.sweep`` for the format."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import NamedTuple

import numpy as np

from ._contacts import program_shape
from ._placement import KINDS
from ._scene import SceneError, parse_scene
from ._scene import _check_keys as _scene_check_keys


class SpecError(ValueError):
    """A sweep spec is invalid; the message names the field."""


class Axis(NamedTuple):
    """One validated axis of a sweep: its ``name``, ``kind``, the finger or object ``index`` it moves (-1
    for ``mu``), its ``values`` and, for ``object_position``, the unit ``direction``."""

    name: str
    kind: str
    index: int
    values: np.ndarray
    direction: tuple


def static_axes(axes) -> tuple:
    """(kind, index, direction) of every axis: the static part the jitted placement code takes."""
    return tuple((a.kind, a.index, a.direction) for a in axes)


SPEC_KEYS = ("scene", "axes", "samples", "seed", "sampling", "margin", "verdicts_only", "name", "comment")
SAMPLINGS = ("random", "sobol")
SOBOL_REPLICATES = 8  # independent scrambles of a Sobol sample: the spread of their fractions gives the CI
AXIS_KEYS = ("name", "kind", "finger", "object", "direction", "values", "sites")
MAX_TABLE_VALUES = 10_000  # values of an object_position axis on shaped objects (contacts made per value)
DEFAULT_SITES = 256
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
        periodic = ("finger_angle", "finger_azimuth", "finger_perimeter")
        endpoint = vals.get("endpoint", ax["kind"] not in periodic)  # periodic: no endpoint
        if not isinstance(endpoint, bool):
            raise SpecError(f"{where}.values.endpoint: must be true or false, got {endpoint!r}")
        return np.linspace(start, stop, num, endpoint=endpoint)
    raise SpecError(f"{where}.values: must be a non-empty list of numbers or {{start, stop, num}}, got {vals!r}")


DIMS = {"finger_angle": 2, "finger_perimeter": 2, "finger_azimuth": 3, "finger_elevation": 3}


def load_spec(spec: dict, base_dir=None):
    """Validate a spec; returns (scene, geometry, axes [(name, kind, index, values, direction)], samples,
    seed), ``geometry`` a :class:`afc_jax._placement.Geometry`. Every error is a :class:`SpecError` naming
    the field. Mesh files are read relative to ``base_dir`` (the spec's folder)."""
    if not isinstance(spec, dict):
        raise SpecError(f"a sweep spec must be a JSON object, got {type(spec).__name__}")
    _check_keys(spec, SPEC_KEYS, "")
    try:
        scene = parse_scene(spec["scene"], base_dir)
    except KeyError:
        raise SpecError("scene: missing required field") from None
    except SceneError as e:
        raise SpecError(f"scene.{e}" if e.field else f"scene: {e}") from None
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
        if DIMS.get(kind, scene.dim) != scene.dim:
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
                raise SpecError(
                    f"{where}.direction: must be a non-zero finite {scene.dim}-vector, got {ax.get('direction')!r}"
                )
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
        if kind == "finger_site":
            sites = ax.get("sites", int(vals.max()) + 1 if np.all(vals >= 0) else 1)
            _int(sites, f"{where}.sites", low=1)
            if not np.all((vals == np.round(vals)) & (vals >= 0) & (vals < sites)):
                raise SpecError(f"{where}.values: site numbers must be integers 0..{sites - 1}")
        elif "sites" in ax:
            raise SpecError(f"{where}.sites: applies only to finger_site axes")
        name = ax.get("name", f"{kind}{index}")
        if not isinstance(name, str) or not name:
            raise SpecError(f"{where}.name: must be a non-empty string, got {name!r}")
        if name in names:
            raise SpecError(f"{where}.name: axis name {name!r} is used twice; give each axis its own name")
        names.add(name)
        axes.append(Axis(name, kind, index, vals, direction))
    samples = spec.get("samples")
    if samples is not None:
        samples = _int(samples, "samples", low=1)
    seed = _int(spec.get("seed", 0), "seed", low=0)
    sampling_of(spec)
    raw = spec["scene"].get("scene", spec["scene"]) if isinstance(spec["scene"], dict) else {}
    margins = spec.get("margin", False)
    if not isinstance(margins, bool):
        raise SpecError(f"margin: must be true or false, got {margins!r}")
    verdicts_only = spec.get("verdicts_only", False)
    if not isinstance(verdicts_only, bool):
        raise SpecError(f"verdicts_only: must be true or false, got {verdicts_only!r}")
    if verdicts_only and margins:
        raise SpecError("verdicts_only: the margins need Q; a spec asks for one or the other")
    geo = _geometry(scene, axes_in, axes, raw)
    return scene, dataclasses.replace(geo, margins=margins, verdicts_only=verdicts_only), axes, samples, seed


def _geometry(scene, axes_in, axes, raw: dict):
    """The surfaces the finger axes place on and, for a shaped object moved with automatic contacts, the
    object contacts at each value of its axis."""
    from ._placement import FINGER_KINDS, Geometry
    from ._shapes import round_shape, surfaces

    shapes = list(scene.shapes) if scene.shapes is not None else [None] * scene.m
    for k, (_, kind, index, _, _) in enumerate(axes):
        if kind not in FINGER_KINDS:
            continue
        need = range(scene.m) if kind == "finger_object" else [int(scene.finger_objects[index])]
        for i in need:
            if shapes[i] is None:
                raise SpecError(
                    f"scene.objects[{i}]: axes[{k}] ({kind}) places a finger on this object's surface: give it "
                    'a "shape" or a "radius"'
                )
    sites = max([int(ax.get("sites", a.values.max() + 1)) for ax, a in zip(axes_in, axes) if a.kind == "finger_site"]
                or [1])  # fmt: skip
    filled = [s if s is not None else round_shape(scene.dim, scene.positions[i], 0.0) for i, s in enumerate(shapes)]
    surf = surfaces(filled, scene.dim, sites=sites)
    d = scene.dim
    table = dict(
        table_values=np.zeros(1), table_objects=np.zeros((1, 0, 2), np.int32), table_points=np.zeros((1, 0, d)),
        table_normals=np.zeros((1, 0, d)), table_mu=np.zeros((1, 0)), table_mask=np.zeros((1, 0), bool),
    )  # fmt: skip
    moving = [k for k, a in enumerate(axes) if a.kind == "object_position"]
    shaped = [k for k in moving if _touches_shaped(scene, shapes, axes[k][2])]
    if shaped and raw.get("object_contacts") != "auto":
        k = shaped[0]
        raise SpecError(
            f'axes[{k}]: moving a box, polygon, cylinder or mesh needs "object_contacts": "auto" in the scene, '
            "so that the object contacts follow the surfaces"
        )
    if shaped:
        if len(moving) > 1:
            raise SpecError(f"axes[{moving[1]}]: one object_position axis at most when objects with shapes move")
        table = _contact_table(scene, shapes, axes, moving[0], raw)
    from ._shapes import ROUND

    round_only = all(
        s is not None and s.kind == ROUND and np.allclose(s.centre, scene.positions[i], rtol=0, atol=0)
        for i, s in enumerate(shapes)
    )
    return Geometry(surfaces=surf, table_axis=moving[0] if shaped else -1, round_only=round_only, **table)


def _touches_shaped(scene, shapes, i: int) -> bool:
    """Whether object i or an object in contact with it is anything but a disc or sphere."""
    from ._shapes import ROUND

    pairs = [(int(a), int(b)) for a, b in scene.contact_objects]
    near = {i} | {b for a, b in pairs if a == i} | {a for a, b in pairs if b == i}
    return any(shapes[j] is not None and shapes[j].kind != ROUND for j in near)


def _contact_table(scene, shapes, axes, k: int, raw: dict) -> dict:
    """Automatic object contacts at every value of ``axes[k]`` (an object_position axis), padded."""
    import warnings

    from ._auto_contacts import auto_contacts, scene_size
    from ._scene import DEFAULT_CONTACT_MU, DEFAULT_CONTACT_TOLERANCE

    name, _, i, vals, direction = axes[k]
    if len(vals) > MAX_TABLE_VALUES:
        raise SpecError(f"axes[{k}].values: at most {MAX_TABLE_VALUES} values when a shaped object moves")
    tol = float(raw.get("contact_tolerance", DEFAULT_CONTACT_TOLERANCE)) * scene_size(shapes)
    base_pairs = {tuple(int(x) for x in p) for p in scene.contact_objects}
    rows, lost = [], []
    for j, v in enumerate(vals):
        moved = list(shapes)
        moved[i] = shapes[i].moved(v * np.asarray(direction))
        try:
            found = auto_contacts(moved, scene.dim, tol)
        except SceneError as e:
            raise SpecError(f"axes[{k}].values[{j}] = {v:g}: {e.message}") from None
        pairs = {(a, b) for a, b, _, _ in found}
        if base_pairs - pairs:
            lost.append((v, sorted(base_pairs - pairs)))
        rows.append(found)
    if lost:
        warnings.warn(
            f"axes[{k}] ({name}): object {i} separates from its neighbours at {len(lost)} of {len(vals)} values "
            f"(first at {lost[0][0]:g}: pairs {lost[0][1]} no longer touch); those contacts are dropped there",
            stacklevel=3,
        )
    C = max(1, max(len(r) for r in rows))
    V, d = len(vals), scene.dim
    objs = np.zeros((V, C, 2), np.int32)
    objs[..., 1] = min(1, scene.m - 1)
    pts, nrm = np.zeros((V, C, d)), np.zeros((V, C, d))
    nrm[..., 0] = 1
    mask = np.zeros((V, C), bool)
    for j, found in enumerate(rows):
        for c, (a, b, p, n) in enumerate(found):
            objs[j, c], pts[j, c], nrm[j, c], mask[j, c] = (a, b), p, n, True
    mu = np.full((V, C), float(raw.get("contact_mu", DEFAULT_CONTACT_MU)))
    return dict(table_values=np.asarray(vals, float), table_objects=objs, table_points=pts, table_normals=nrm,
                table_mu=mu, table_mask=mask)  # fmt: skip


def sampling_of(spec: dict) -> str:
    """The spec's ``"sampling"`` (``"random"``, the default, or ``"sobol"``: scrambled Sobol points in
    :data:`SOBOL_REPLICATES` independent replicates, scipy's ``scipy.stats.qmc``), validated."""
    sampling = spec.get("sampling", "random")
    if sampling not in SAMPLINGS:
        raise SpecError(f"sampling: must be one of {', '.join(SAMPLINGS)}, got {sampling!r}")
    if sampling == "sobol":
        if spec.get("samples") is None:
            raise SpecError('sampling: "sobol" draws "samples" placements; the spec has no "samples"')
        try:
            import scipy.stats.qmc  # noqa: F401
        except ImportError:
            raise SpecError("sampling: \"sobol\" needs scipy: pip install 'afc-jax[sampling]'") from None
    return sampling


def _unit_sample(d: int, samples: int, seed: int, sampling: str) -> np.ndarray:
    """(samples, d) points in [0, 1)^d: seeded uniform, or Sobol replicates interleaved (sample k is point
    k // R of replicate k % R, so every prefix holds all replicates)."""
    if sampling == "random":
        return np.random.default_rng(seed).random((samples, d))
    import warnings

    from scipy.stats import qmc

    R = SOBOL_REPLICATES
    per = -(-samples // R)
    out = np.empty((per * R, d))
    for r, rng in enumerate(np.random.default_rng(seed).spawn(R)):
        with warnings.catch_warnings():  # the balance warning for sizes that are not powers of two
            warnings.simplefilter("ignore", UserWarning)
            out[r::R] = qmc.Sobol(d, scramble=True, seed=rng).random(per)
    return out[:samples]


def placements(axes, samples, seed, sampling: str = "random") -> tuple[np.ndarray, tuple[int, ...]]:
    """All axis-value vectors (P, n_axes) and the result shape (grid shape, or (samples,))."""
    if samples is None:
        shape = tuple(len(a.values) for a in axes)
        grids = np.meshgrid(*[a.values for a in axes], indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1), shape
    if sampling == "random":  # the draws of earlier versions, kept so that old sweeps resume
        rng = np.random.default_rng(seed)
        cols = [rng.choice(vals, samples) if kind == "finger_object" else rng.uniform(vals.min(), vals.max(), samples)
                for _, kind, _, vals, _ in axes]  # fmt: skip
        return np.stack(cols, axis=1), (samples,)
    u = _unit_sample(len(axes), samples, seed, sampling)
    cols = []
    for a, (_, kind, _, vals, _) in enumerate(axes):
        if kind == "finger_object":
            cols.append(np.asarray(vals)[np.minimum((u[:, a] * len(vals)).astype(int), len(vals) - 1)])
        else:
            cols.append(vals.min() + u[:, a] * (vals.max() - vals.min()))
    return np.stack(cols, axis=1), (samples,)


class Placements:
    """The axis-value vectors of a sweep, by flat index, without materialising a grid: ``take(idx)``
    returns (len(idx), n_axes) values. Random samples are drawn once, in full (seeded), on first use."""

    def __init__(self, axes, samples, seed, sampling: str = "random"):
        self.axes, self.samples, self.seed, self.sampling = axes, samples, seed, sampling
        self.shape = (samples,) if samples is not None else tuple(len(a.values) for a in axes)
        self._drawn = None

    def __len__(self) -> int:
        return int(np.prod(self.shape))

    def take(self, idx) -> np.ndarray:
        idx = np.asarray(idx, np.int64)
        if self.samples is not None:
            if self._drawn is None:
                self._drawn = placements(self.axes, self.samples, self.seed, self.sampling)[0]
            return self._drawn[idx]
        sub = np.unravel_index(idx, self.shape)
        return np.stack([a.values[i] for a, i in zip(self.axes, sub)], axis=1)


def count_placements(axes, samples) -> int:
    """Number of placements of a sweep, without making them."""
    return samples if samples is not None else int(np.prod([len(a.values) for a in axes]))


def _spec_hash(spec: dict) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def chunk_size(scene, memory_mb: int | float) -> int:
    """Placements per chunk from a memory budget (tableaux, programs and results, with a 3x margin)."""
    q, R, N = program_shape(scene.dim, scene.friction_edges, scene.m, scene.n, scene.r)
    per = (scene.m + 1) * 2 * q * ((R + 2) * (N + 1) + R * N + R) * 8 * 3
    return int(max(256, min(1 << 20, memory_mb * 2**20 // per)))


# A sweep beyond these is refused unless the caller says yes (``confirm=True``; the CLI's ``--yes``).
LIMIT_PLACEMENTS = 10**8
LIMIT_DISK_BYTES = 20 * 2**30


def estimate(scene, P: int) -> dict:
    """Rough size of a sweep before it runs: placements, disk for the chunk files, and time on a 2-core CPU
    (from the programs' tableau sizes; calibrated on three discs with three fingers, about 10^4/s)."""
    q, R, N = program_shape(scene.dim, scene.friction_edges, scene.m, scene.n, scene.r)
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
        raise SpecError(
            f"the sweep has {P:,} placements (about {_human(est['disk_bytes'], 'B')} of chunk files and "
            f"{_human(est['seconds'] / 3600, 'h')} on a 2-core CPU), beyond the limit of "
            f"{LIMIT_PLACEMENTS:,} placements or {_human(LIMIT_DISK_BYTES, 'B')}: reduce the axes, use "
            '"samples", or confirm (--yes)'
        )
    return est

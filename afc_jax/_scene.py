"""Scenes: validation of the JSON scene format (``docs/model.md``), the batched scene pytree,
and padding of mixed-size scenes into a few bucketed shapes.

Validation is host-side and plain Python (it must name the field that is wrong); everything after
:func:`pack` is arrays.
"""

from __future__ import annotations

import dataclasses
import json
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Sequence

import jax
import numpy as np
from jaxtyping import ArrayLike, Bool, Float, Int

from ._plain_scene import plain_block, plain_fields
from ._pytree import pytree, static
from ._auto_contacts import auto_contacts, scene_size
from ._contacts import kinds_apart, model_sizes, program_shape
from ._shapes import ROUND, object_mass, parse_shape, round_shape
from ._validate import (  # noqa: F401  (SceneError and the limits are re-exported)
    MAX_MAGNITUDE,
    MAX_EDGES,
    MAX_MASS_RATIO,
    MAX_OFFSET,
    MIN_EDGES,
    MIN_POSITIVE,
    SceneError,
    _check_keys,
    _get,
    _index,
    _is_number,
    _list,
    _number,
    _show,
    _unit,
    _vector,
    valid_edges,
)


@dataclass(frozen=True)
class Scene:
    """One validated scene (host side, numpy). Normals are unit vectors pointing into the object
    that receives the force; an object contact ``(i, l)`` carries the force of l on i."""

    dim: int
    positions: np.ndarray  # (m, d)
    masses: np.ndarray  # (m,)
    inertias: np.ndarray  # (m, k, k), k = 1 in 2D, 3 in 3D
    finger_objects: np.ndarray  # (n,) int
    finger_points: np.ndarray  # (n, d)
    finger_normals: np.ndarray  # (n, d), unit
    finger_mu: np.ndarray  # (n,)
    contact_objects: np.ndarray  # (r, 2) int
    contact_points: np.ndarray  # (r, d)
    contact_normals: np.ndarray  # (r, d), unit
    contact_mu: np.ndarray  # (r,)
    friction_edges: int = 8
    radii: np.ndarray | None = None  # (m,) when every object is a disc or sphere
    shapes: tuple | None = None  # (m,) Shape or None per object (afc_jax._shapes), when any has one

    @property
    def m(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n(self) -> int:
        return int(self.finger_points.shape[0])

    @property
    def r(self) -> int:
        return int(self.contact_points.shape[0])

    @property
    def edges_per_contact(self) -> int:
        return 2 if self.dim == 2 else self.friction_edges

    def __eq__(self, other) -> bool:
        return isinstance(other, Scene) and self.to_json() == other.to_json()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_json(), sort_keys=True))

    def to_json(self) -> dict:
        """The scene in the scene format of ``docs/model.md``."""
        objs = []
        for i in range(self.m):
            o: dict[str, Any] = {"position": self.positions[i].tolist(), "mass": float(self.masses[i])}
            o["inertia"] = float(self.inertias[i, 0, 0]) if self.dim == 2 else self.inertias[i].tolist()
            shape = self.shapes[i] if self.shapes is not None else None
            if shape is not None and shape.kind == ROUND:
                o["radius"] = float(shape.radius)
            elif shape is not None:
                o["shape"] = shape.spec
            objs.append(o)
        out: dict[str, Any] = {"dim": self.dim}
        if self.dim == 3:
            out["friction_edges"] = self.friction_edges
        out["objects"] = objs
        out["fingers"] = [
            {
                "object": int(self.finger_objects[j]),
                "point": self.finger_points[j].tolist(),
                "normal": self.finger_normals[j].tolist(),
                "mu": float(self.finger_mu[j]),
            }
            for j in range(self.n)
        ]
        out["object_contacts"] = [
            {
                "objects": [int(a) for a in self.contact_objects[t]],
                "point": self.contact_points[t].tolist(),
                "normal": self.contact_normals[t].tolist(),
                "mu": float(self.contact_mu[t]),
            }
            for t in range(self.r)
        ]
        return out


def _inertia(x, dim: int, where: str) -> np.ndarray | float:
    if dim == 2:
        return _number(x, where, positive=True)
    if _is_number(x):
        raise SceneError(where, "in 3D must be a 3x3 matrix or its diagonal (3 numbers), got a scalar")
    x = _list(x, where)
    if len(x) == 3 and all(_is_number(v) for v in x):
        a, b, c = (_number(v, f"{where}[{k}]", positive=True) for k, v in enumerate(x))
        return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])
    if len(x) != 3:
        raise SceneError(where, f"in 3D must be a 3x3 matrix or its diagonal (3 numbers), got {len(x)} entries")
    H = np.array([_vector(row, 3, f"{where}[{k}]") for k, row in enumerate(x)])
    scale = float(np.max(np.abs(H)))
    if not np.allclose(H, H.T, rtol=0, atol=1e-9 * max(scale, 1e-300)):
        raise SceneError(where, "must be a symmetric matrix")
    ev = np.linalg.eigvalsh(0.5 * (H + H.T))
    if not ev[0] > 1e-12 * max(scale, 1e-300):
        raise SceneError(where, f"must be positive definite; smallest eigenvalue {ev[0]:.3g}")
    return 0.5 * (H + H.T)


MAX_SCENE_BYTES = 2**30  # memory for one scene's programs beyond which it is refused


def program_bytes(dim: int, m: int, n: int, r: int, h: int) -> int:
    """Memory of one scene's linear programs (float64 tableaux, eqs 13 and 15), about."""
    q, R, N = program_shape(dim, h, m, n, r)
    return 8 * 3 * (m + 1) * 2 * q * (R + 2) * (max(1, N) + 1)


SCENE_KEYS = (
    "dim", "friction_edges", "objects", "fingers", "object_contacts", "contact_mu", "contact_tolerance", "name",
    "comment",
)  # fmt: skip
OBJECT_KEYS = ("position", "mass", "inertia", "radius", "shape", "density", "name")
FINGER_KEYS = ("object", "point", "normal", "direction", "mu", "name")
DEFAULT_CONTACT_MU = 0.5  # mu of automatic object contacts without a scene-level contact_mu
DEFAULT_CONTACT_TOLERANCE = 1e-6  # gap (relative to the scene's size) within which shapes touch
CONTACT_KEYS = ("objects", "point", "normal", "mu")


def _check_resolution(dim, pos, mass, iner, groups) -> None:
    """Refuse a scene so far from the origin, for its size, that float64 cannot resolve its levers (a point
    1e50 away from the origin with parts 1 across has no lever left at all)."""
    J = [float(x) if dim == 2 else float(x[0, 0] + x[1, 1] + x[2, 2]) / 2 for x in iner]
    low = math.sqrt(sum(J) / sum(mass))  # L >= this: a cheap test first, the exact one only when it fails
    biggest = max(map(abs, itertools.chain.from_iterable([*pos, *(p for _, pts, _ in groups for p in pts)])))
    if biggest <= MAX_OFFSET * low:
        return
    P = np.asarray(pos, float).reshape(-1, dim)
    w = np.asarray(mass, float)
    pG = (w[:, None] * P).sum(0) / w.sum()
    L = float(np.sqrt(((w * ((P - pG) ** 2).sum(1)).sum() + sum(J)) / w.sum()))
    where = [("objects", P, "position")] + [(n, np.asarray(x, float).reshape(-1, dim), f) for n, x, f in groups]
    for name, X, field in where:
        if not len(X):
            continue
        far = np.abs(X).max(axis=1)
        k = int(np.argmax(far))
        if far[k] > MAX_OFFSET * L:
            raise SceneError(
                f"{name}[{k}].{field}",
                f"lies {far[k]:.3g} from the origin, {far[k] / L:.3g} times the "
                f"scene's size (radius of gyration {L:.3g}): float64 cannot resolve its levers there; "
                "move the scene nearer the origin",
            )


def _check_mass_ratio(mass, fields) -> None:
    """Refuse a scene whose masses span more than MAX_MASS_RATIO. Each contact's rows of A V hold terms in
    1 / m of both objects; with masses far apart the heavy side's terms fall to the size of the checks'
    tolerances (1e-7 relative), and random searches found a wrong verdict at a span of 4.2e7 (docs/model.md)."""
    lo = min(range(len(mass)), key=mass.__getitem__)
    hi = max(range(len(mass)), key=mass.__getitem__)
    if mass[hi] > MAX_MASS_RATIO * mass[lo]:
        raise SceneError(
            f"objects[{lo}].{fields[lo]}",
            f"{mass[lo]:.3g} is {mass[hi] / mass[lo]:.3g} times lighter than objects[{hi}] ({mass[hi]:.3g}); "
            f"masses may differ by a factor of at most {MAX_MASS_RATIO:g} (beyond it the heavier object's terms in "
            "the contact constraints fall below what float64 tolerances resolve): an object that much heavier "
            "acts as a fixed one, so leave it out or treat the parts as separate scenes",
        )


def scene_sizes(data: Any) -> tuple[int, int, int, int, int] | None:
    """``(dim, edges_per_contact, m, n, r)`` of a scene in the scene format as its JSON gives them, without
    validating it: what the chunks of a batch depend on, known before the (slower) :func:`parse_scene`. None
    where they cannot be read off (automatic object contacts, a field of the wrong type)."""
    if isinstance(data, dict) and "scene" in data and "objects" not in data:
        data = data["scene"]
    if not isinstance(data, dict):
        return None
    dim, h = data.get("dim"), data.get("friction_edges", 8)
    objects, fingers, contacts = data.get("objects"), data.get("fingers", []), data.get("object_contacts", [])
    # a pyramid size that validation refuses is no size (it would widen a merged shape, ``group``)
    if type(dim) is not int or dim not in (2, 3) or not valid_edges(h):
        return None
    if not (isinstance(objects, list) and objects and isinstance(fingers, list) and isinstance(contacts, list)):
        return None
    return dim, (2 if dim == 2 else h), len(objects), len(fingers), len(contacts)


def _fits(dim: int, m: int, n: int, r: int, h: int) -> bool:
    return program_bytes(dim, m, n, r, h) <= MAX_SCENE_BYTES


def plain_scenes(datas: list) -> list[Scene | None]:
    """:func:`parse_scene` of many scenes at once where they are in the plain form (``_plain_scene.plain_block``:
    the same Scenes, about twice as fast for a file of small scenes); None for each scene that must go
    through :func:`parse_scene` alone (not the plain form, or refused: that names the field)."""
    try:
        block = plain_block(datas, _fits)
    except Exception:  # noqa: BLE001 (a bug of the fast path: the scenes go the number-by-number way)
        return [None] * len(datas)
    out: list[Scene | None] = []
    for fields in block:
        if fields is None:
            out.append(None)
            continue
        scene = object.__new__(Scene)  # the frozen dataclass's __init__ sets its 15 fields one by one (6 us)
        scene.__dict__.update(fields)
        out.append(scene)
    return out


def parse_scene(data: Any, base_dir: str | Path | None = None) -> Scene:
    """Validate one scene in the scene format of ``docs/model.md`` (a dict) and return a :class:`Scene`.

    Raises :class:`SceneError` naming the field that is wrong. A dict of the form
    ``{"scene": {...}, ...}`` (as in the sample case files) is unwrapped. Mesh files named by the scene are
    read relative to ``base_dir`` (the scene file's folder; the working directory if None).
    """
    if isinstance(data, Scene):
        return data
    if isinstance(data, dict) and "scene" in data and "objects" not in data:
        data = data["scene"]
    if not isinstance(data, dict):
        raise SceneError("", f"a scene must be a JSON object (a dict) or a Scene, got {_show(data)}")
    _check_keys(data, SCENE_KEYS, "")
    dim = _get(data, "dim", "")
    if type(dim) is not int or dim not in (2, 3):
        raise SceneError("dim", f"must be the integer 2 or 3, got {_show(dim)}")
    h = data.get("friction_edges", 8)
    if not valid_edges(h):  # checked in 2D too, where cones have their two exact edges
        raise SceneError("friction_edges", f"must be an integer >= {MIN_EDGES} (and <= {MAX_EDGES}), got {_show(h)}")
    fields = plain_fields(data, dim)  # the plain form's fast path: None where the path below must look
    if fields is not None:
        m, n, r = len(fields["masses"]), len(fields["finger_mu"]), len(fields["contact_mu"])
        if program_bytes(dim, m, n, r, h if dim == 3 else 2) <= MAX_SCENE_BYTES:
            return Scene(**fields, friction_edges=h if dim == 3 else 2)
    objects = _list(_get(data, "objects", ""), "objects")
    if not objects:
        raise SceneError("objects", "a scene needs at least one object")
    pos, mass, iner, shapes = [], [], [], []
    for i, o in enumerate(objects):
        w = f"objects[{i}]"
        if not isinstance(o, dict):
            raise SceneError(w, f"must be a JSON object, got {_show(o)}")
        _check_keys(o, OBJECT_KEYS, w)
        centre = _vector(o["position"], dim, w, ".position") if "position" in o else None
        shape = None
        if "shape" in o:
            if "radius" in o:
                raise SceneError(f"{w}.radius", "give either radius (a disc or sphere) or shape, not both")
            shape = parse_shape(o["shape"], dim, centre, f"{w}.shape", base_dir)
        elif "radius" in o:
            r = _number(o["radius"], w, ".radius", positive=True)
            if centre is None:
                raise SceneError(f"{w}.position", "missing required field")
            shape = round_shape(dim, centre, r)
        p, mm, I = object_mass(o, centre, shape, dim, w, _inertia)
        if "shape" in o and "density" not in o and shape.inside_depth(p) <= 0:
            raise SceneError(f"{w}.position", f"the mass centre {p} is not inside the object's shape")
        pos.append(p)
        mass.append(mm)
        iner.append(I)
        shapes.append(shape)
    m = len(objects)
    fingers = _list(data.get("fingers", []), "fingers")
    fo, fp, fn, fm = [], [], [], []
    for j, f in enumerate(fingers):
        w = f"fingers[{j}]"
        if not isinstance(f, dict):
            raise SceneError(w, f"must be a JSON object, got {_show(f)}")
        _check_keys(f, FINGER_KEYS, w)
        fo.append(_index(_get(f, "object", w), m, w, ".object"))
        if "direction" in f:
            for k in ("point", "normal"):
                if k in f:
                    raise SceneError(f"{w}.{k}", "give either direction or point and normal, not both")
            u = _unit(f["direction"], dim, w, ".direction")
            if shapes[fo[-1]] is None:
                raise SceneError(f"{w}.direction", f"object {fo[-1]} has no shape (or radius) to place a finger on")
            point, normal = shapes[fo[-1]].ray(pos[fo[-1]], u, f"{w}.direction")
            fp.append(point.tolist())
            fn.append(normal.tolist())
        else:
            fp.append(_vector(_get(f, "point", w), dim, w, ".point"))
            fn.append(_unit(_get(f, "normal", w), dim, w, ".normal"))
        fm.append(_number(_get(f, "mu", w), w, ".mu", nonneg=True))
    contacts = data.get("object_contacts", [])
    co, cp, cn, cm = [], [], [], []
    if contacts == "auto":
        co, cp, cn, cm = _auto(data, dim, shapes)
        contacts = []
    elif "contact_mu" in data or "contact_tolerance" in data:
        key = "contact_mu" if "contact_mu" in data else "contact_tolerance"
        raise SceneError(key, 'applies only with "object_contacts": "auto"')
    contacts = _list(contacts, "object_contacts")
    for t, c in enumerate(contacts):
        w = f"object_contacts[{t}]"
        if not isinstance(c, dict):
            raise SceneError(w, f"must be a JSON object, got {_show(c)}")
        _check_keys(c, CONTACT_KEYS, w)
        pair = _list(_get(c, "objects", w), f"{w}.objects")
        if len(pair) != 2:
            raise SceneError(f"{w}.objects", f"must list exactly 2 object indices, got {len(pair)}")
        a, b = (_index(pair[k], m, w, f".objects[{k}]") for k in range(2))
        if a == b:
            raise SceneError(f"{w}.objects", f"an object contact needs two different objects, got [{a}, {b}]")
        co.append((a, b))
        cp.append(_vector(_get(c, "point", w), dim, w, ".point"))
        cn.append(_unit(_get(c, "normal", w), dim, w, ".normal"))
        cm.append(_number(_get(c, "mu", w), w, ".mu", nonneg=True))
    need = program_bytes(dim, m, len(fingers), len(co), int(h) if dim == 3 else 2)
    if need > MAX_SCENE_BYTES:
        raise SceneError(
            "",
            f"too large to analyse: its {(m + 1) * (12 if dim == 3 else 6)} linear programs need "
            f"about {need / 2**30:.1f} GiB (limit {MAX_SCENE_BYTES / 2**30:.0f} GiB; m = {m} objects, "
            f"{len(fingers)} fingers, {len(co)} object contacts)",
        )
    _check_mass_ratio(mass, ["density" if "density" in o else "mass" for o in objects])
    _check_resolution(dim, pos, mass, iner, [("fingers", fp, "point"), ("object_contacts", cp, "point")])
    d = dim
    return Scene(
        dim=dim,
        positions=np.array(pos, float).reshape(m, d),
        masses=np.array(mass, float),
        inertias=np.array(iner, float).reshape(m, 1, 1) if dim == 2 else np.stack(iner),
        finger_objects=np.array(fo, np.int32).reshape(-1),
        finger_points=np.array(fp, float).reshape(-1, d),
        finger_normals=np.array(fn, float).reshape(-1, d),
        finger_mu=np.array(fm, float).reshape(-1),
        contact_objects=np.array(co, np.int32).reshape(-1, 2),
        contact_points=np.array(cp, float).reshape(-1, d),
        contact_normals=np.array(cn, float).reshape(-1, d),
        contact_mu=np.array(cm, float).reshape(-1),
        friction_edges=int(h) if dim == 3 else 2,
        radii=np.array([x.radius for x in shapes]) if all(x is not None and x.kind == ROUND for x in shapes) else None,
        shapes=tuple(shapes) if any(x is not None for x in shapes) else None,
    )


def _auto(data: dict, dim: int, shapes: list) -> tuple[list, list, list, list]:
    """Object contacts from the shapes (``"object_contacts": "auto"``)."""
    missing = [i for i, x in enumerate(shapes) if x is None]
    if missing:
        raise SceneError(f"objects[{missing[0]}].shape", 'automatic object contacts need every object\'s shape')
    mu = _number(data.get("contact_mu", DEFAULT_CONTACT_MU), "contact_mu", nonneg=True)
    rel = _number(data.get("contact_tolerance", DEFAULT_CONTACT_TOLERANCE), "contact_tolerance", positive=True)
    found = auto_contacts(list(shapes), dim, rel * scene_size(shapes))
    return (
        [(a, b) for a, b, _, _ in found],
        [p.tolist() for _, _, p, _ in found],
        [n.tolist() for _, _, _, n in found],
        [mu] * len(found),
    )


# ---------------------------------------------------------------------------------- batched pytree


@pytree
class SceneBatch:
    """A batch of scenes of one padded shape: leading batch axes ``*b`` (none for the one scene a builder
    sees under ``jax.vmap``); sizes are static fields. Arrays are numpy on the host, jax inside jit.

    Padded objects, fingers and object contacts carry ``*_mask == False`` and change no verdict. ``edges``:
    each 3D scene's own pyramid edges (``friction_edges`` of its JSON, at most the batch's
    ``friction_edges``; the columns after them are zero, so scenes of several edge counts share one
    compiled shape); None: every scene has ``friction_edges``. 2D scenes have 2 edges per contact.
    """

    positions: Float[ArrayLike, "*b M d"]
    masses: Float[ArrayLike, "*b M"]
    inertias: Float[ArrayLike, "*b M k k"]
    object_mask: Bool[ArrayLike, "*b M"]
    finger_objects: Int[ArrayLike, "*b F"]
    finger_points: Float[ArrayLike, "*b F d"]
    finger_normals: Float[ArrayLike, "*b F d"]
    finger_mu: Float[ArrayLike, "*b F"]
    finger_mask: Bool[ArrayLike, "*b F"]
    contact_objects: Int[ArrayLike, "*b C 2"]
    contact_points: Float[ArrayLike, "*b C d"]
    contact_normals: Float[ArrayLike, "*b C d"]
    contact_mu: Float[ArrayLike, "*b C"]
    contact_mask: Bool[ArrayLike, "*b C"]
    dim: int = static()
    friction_edges: int = static()
    edges: Int[ArrayLike, "*b"] | None = None


def bucket_size(x: int) -> int:
    """Padded size for a count: 0-4 exact, then 6, 8, 12, 16, 24, 32, ... (about 1.5x steps)."""
    if x <= 4:
        return x
    b = 4
    while b < x:
        b = b * 3 // 2 if (b & (b - 1)) == 0 else b * 4 // 3
    return b


def pack(
    scenes: Sequence[Scene],
    *,
    M: int | None = None,
    F: int | None = None,
    C: int | None = None,
    H: int | None = None,
    dtype=np.float64,
) -> SceneBatch:
    """Stack scenes of one dim into a padded :class:`SceneBatch`: M objects, F fingers, C object contacts
    and, in 3D, pyramids of H edges (default: the largest of each among the scenes); a 3D scene with fewer
    ``friction_edges`` gets zero columns after its own edges (``SceneBatch.edges``)."""
    if not scenes:
        raise ValueError("pack: no scenes")
    dim = scenes[0].dim
    if any(s.dim != dim for s in scenes):
        raise ValueError("pack: all scenes of a batch must share dim; use group()")
    own = np.fromiter((s.edges_per_contact for s in scenes), np.int32, len(scenes))
    h = 2 if dim == 2 else int(own.max()) if H is None else int(H)
    if dim == 3 and not valid_edges(h):
        raise ValueError(f"pack: H must be from {MIN_EDGES} to {MAX_EDGES}, got {H!r}")
    if own.max() > h:
        b = int(np.argmax(own > h))
        raise ValueError(f"pack: scene {b} has friction_edges {own[b]}, more than the padding H = {h}")
    sizes = {
        "m": np.fromiter((len(s.positions) for s in scenes), np.int64, len(scenes)),
        "n": np.fromiter((len(s.finger_points) for s in scenes), np.int64, len(scenes)),
        "r": np.fromiter((len(s.contact_points) for s in scenes), np.int64, len(scenes)),
    }
    M = M if M is not None else int(sizes["m"].max())
    F = F if F is not None else int(sizes["n"].max())
    C = C if C is not None else int(sizes["r"].max())
    if F + C == 0:
        F = 1  # one masked finger slot: the LPs need at least one column (no contact: no AFC)
    over = (sizes["m"] > M) | (sizes["n"] > F) | (sizes["r"] > C)
    if over.any():
        b = int(np.argmax(over))
        s = scenes[b]
        raise ValueError(f"pack: scene {b} has (m, n, r) = {(s.m, s.n, s.r)}, larger than the padding {(M, F, C)}")
    a = _blank(len(scenes), dim, M, F, C)
    # each field of all scenes at once: its rows concatenated, scattered to (scene, slot) (a slice
    # assignment per scene and field took 3.1 ms for 206 3D scenes)
    for count, mask, fields in (
        ("m", "object_mask", ("positions", "masses", "inertias")),
        ("n", "finger_mask", ("finger_objects", "finger_points", "finger_normals", "finger_mu")),
        ("r", "contact_mask", ("contact_objects", "contact_points", "contact_normals", "contact_mu")),
    ):
        counts = sizes[count]
        total = int(counts.sum())
        if not total:
            continue
        b = np.repeat(np.arange(len(scenes)), counts)
        j = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        a[mask][b, j] = True
        for name in fields:
            a[name][b, j] = np.concatenate([getattr(s, name) for s in scenes])
    a["edges"] = own
    return _batch(a, dim, h, dtype)


def blank_batch(dim: int, h: int, B: int, M: int, F: int, C: int, dtype=np.float64) -> SceneBatch:
    """A batch of ``B`` empty slots with the arrays' shapes and dtypes of ``pack(..., M=M, F=F, C=C)`` for
    scenes of this ``dim`` and ``edges_per_contact`` ``h`` (every mask False): names a compiled shape."""
    return _batch(dict(_blank(B, dim, M, F if F + C else 1, C), edges=np.full(B, h, np.int32)), dim, h, dtype)


def _blank(B: int, d: int, M: int, F: int, C: int) -> dict[str, np.ndarray]:
    """The padding of ``pack``: what an empty slot holds (unit masses and inertias, unit normals)."""
    k = 1 if d == 2 else 3
    a = dict(
        positions=np.zeros((B, M, d)),
        masses=np.ones((B, M)),
        inertias=np.tile(np.eye(k), (B, M, 1, 1)),
        object_mask=np.zeros((B, M), bool),
        finger_objects=np.zeros((B, F), np.int32),
        finger_points=np.zeros((B, F, d)),
        finger_normals=np.zeros((B, F, d)),
        finger_mu=np.zeros((B, F)),
        finger_mask=np.zeros((B, F), bool),
        contact_objects=np.zeros((B, C, 2), np.int32),
        contact_points=np.zeros((B, C, d)),
        contact_normals=np.zeros((B, C, d)),
        contact_mu=np.zeros((B, C)),
        contact_mask=np.zeros((B, C), bool),
    )
    a["finger_normals"][..., 0] = 1
    a["contact_objects"][..., 1] = min(1, M - 1)
    a["contact_normals"][..., 0] = 1
    return a


def _batch(a: dict[str, np.ndarray], dim: int, h: int, dtype) -> SceneBatch:
    floats = ("positions", "masses", "inertias", "finger_points", "finger_normals", "finger_mu", "contact_points",
              "contact_normals", "contact_mu")  # fmt: skip
    arrays = {k: np.asarray(v, dtype) if k in floats else v for k, v in a.items()}
    return SceneBatch(**arrays, dim=dim, friction_edges=h)


def _pow2(x: int, low: int) -> int:
    return max(low, 1 << max(x - 1, 0).bit_length()) if x > 0 else 0


def coarse_edges(dim: int, h: int) -> int:
    """A 3D pyramid's edges rounded up to 4, 8, 16, 32 or 64 (:func:`coarse_key`); 2 in 2D."""
    return h if dim == 2 else _pow2(h, 4)


def coarse_key(key: tuple) -> tuple:
    """A padded shape rounded up to few values (3D pyramid edges 4, 8, 16, 32, 64; objects 1, 2, 4, ...;
    fingers 4, 8, 16, ...; object contacts 0, 2, 4, ...): what small calls use, so that a loop of ``check``
    over scenes of many sizes compiles a handful of times."""
    dim, h, M, F, C = key
    return (dim, coarse_edges(dim, h), _pow2(M, 1), _pow2(F, 4), _pow2(C, 2))


SECONDS_PER_WORK = 4e-10
"""Seconds per unit of ``_pivot_work`` on one core, measured 2026-12-22 (2-core AMD VM) solving every
direction of the 3D mixed file's programs (2,555 scenes, three shapes): 3.6e-10 with the loops as one
kernel (the CLI), 4.6e-10 kernel by kernel (2.4e-10 and 3.4e-10 where programs stop at their first
infeasible direction); 8e-10 before the dual engine's lanes-first loop."""
COMPILE_SECONDS = 1.0  # about what a new padded shape costs (compiled, or read from the persistent cache)


def solve_seconds(key: tuple) -> float:
    """Rough time to solve one scene padded to ``key = (dim, edges, M, F, C)`` on one core: its (M + 1) 2q
    programs, each about R pivots over an (R + 2) x (N + 1) tableau."""
    dim, h, M, F, C = key
    q, R, N = program_shape(dim, h, M, F, C)
    return SECONDS_PER_WORK * (M + 1) * 2 * q * _pivot_work(R, N)


def _pivot_work(R: int, N: int) -> int:
    """solve_seconds' model of one program: about R pivots over an (R + 2) x (N + 1) tableau."""
    return (R + 2) * (max(1, N) + 1) * R


SPLIT_COMPILE_SECONDS = 2.0  # measured: what solving the two kinds apart adds to a 3D shape's compilation


def _compilation_cache_configured() -> bool:
    """Whether this process has JAX's persistent compilation cache (the CLI's, or the user's own)."""
    return bool(jax.config.jax_compilation_cache_dir)


def split_kinds(key: tuple, scenes: Sequence) -> bool:
    """Whether a group of ``scenes`` padded to ``key`` solves its first- and second-kind programs apart
    (each at its own row count, ``afc_jax._afc.analyse_batch_impl``) or in one call padded to the larger.
    Apart is faster to run and slower to compile (by about ``SPLIT_COMPILE_SECONDS`` where nothing serves
    compiled programs; loading one from JAX's persistent compilation cache costs the same either way):
    apart when the time the padding would add to solving these scenes' real objects is the larger."""
    dim, h, M, F, C = key
    q, c, _ = model_sizes(dim, h)
    _, R, N = program_shape(dim, h, M, F, C)
    R1, R2 = q + c * C, q * M
    if not kinds_apart(R1, R2):  # solved in one call anyway
        return True
    saved = 0.0 if _compilation_cache_configured() else SPLIT_COMPILE_SECONDS
    padding = lambda rows: _pivot_work(R, N) - _pivot_work(rows, N)  # noqa: E731  (what padding rows adds)
    extra = SECONDS_PER_WORK * 2 * q * (padding(R1) * sum(s.m for s in scenes) + padding(R2) * len(scenes))
    return extra > saved


def group(scenes: Sequence, *, min_group: int = 512) -> dict[tuple, list[int]]:
    """Group scene indices by padded shape key ``(dim, edges, M, F, C)`` (scenes: anything with the
    :class:`Scene` attributes ``dim``, ``edges_per_contact``, ``m``, ``n`` and ``r``).

    Sizes are bucketed (:func:`bucket_size`); then buckets of one dim are merged, the merge that costs
    least first, for as long as the time it adds to solving their scenes at the larger, elementwise
    maximum shape (:func:`solve_seconds`; in 3D the larger pyramid too, ``SceneBatch.edges``) is below the
    compilation it saves (``COMPILE_SECONDS``). So a file of many small mixed scenes compiles a few times,
    a large uniform batch keeps its tight shape, and a small scene does not pay for the largest one when
    there are many of them. A call with fewer than ``min_group`` scenes in all uses the coarse shapes of
    :func:`coarse_key` (a loop of ``check`` over scenes of many sizes compiles a handful of times).
    """
    exact: dict[tuple, list[int]] = {}
    for k, s in enumerate(scenes):
        key = (s.dim, s.edges_per_contact, bucket_size(s.m), bucket_size(s.n), bucket_size(s.r))
        exact.setdefault(key, []).append(k)
    if len(scenes) < min_group:
        out: dict[tuple, list[int]] = {}
        heads: dict[tuple, list[tuple]] = {}
        for key in exact:
            heads.setdefault((key[0], coarse_edges(*key[:2])), []).append(key)
        for head, keys in heads.items():
            merged = coarse_key(head + tuple(max(k[i] for k in keys) for i in (2, 3, 4)))
            out[merged] = sorted(i for k in keys for i in exact[k])
        return out
    groups = [(key, idx) for key, idx in exact.items()]
    cost = lambda key, n: n * solve_seconds(key)  # noqa: E731
    pairs: dict[tuple, tuple] = {}  # (ki, ni, kj, nj) -> (extra, km): each pair's cost is worked out once

    def merge_cost(ki, ni, kj, nj):
        got = pairs.get((ki, ni, kj, nj))
        if got is None:
            km = ki[:1] + tuple(max(ki[d], kj[d]) for d in (1, 2, 3, 4))
            got = pairs[ki, ni, kj, nj] = (cost(km, ni + nj) - cost(ki, ni) - cost(kj, nj), km)
        return got

    while True:
        best = None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                (ki, ii), (kj, ij) = groups[i], groups[j]
                if ki[0] != kj[0]:
                    continue
                extra, km = merge_cost(ki, len(ii), kj, len(ij))
                if extra < COMPILE_SECONDS and (best is None or extra < best[0]):
                    best = (extra, i, j, km)
        if best is None:
            break
        _, i, j, km = best
        merged = (km, groups[i][1] + groups[j][1])
        groups = [g for k, g in enumerate(groups) if k not in (i, j)] + [merged]
    out = {}
    for key, idx in groups:
        out.setdefault(key, []).extend(idx)
    return {k: sorted(v) for k, v in out.items()}


def unpack(batch: SceneBatch, template: Scene, b: int | None = None) -> Scene:
    """The inverse of :func:`pack`: scene ``b`` of a (host) batch as a :class:`Scene`, padding dropped.
    ``template`` (the scene the batch was made from) gives what the arrays do not hold: the objects'
    shapes, moved with their mass centres."""
    row = batch if b is None else jax.tree_util.tree_map(lambda x: np.asarray(x)[b], batch)
    om, fm, cm = (np.asarray(x, bool) for x in (row.object_mask, row.finger_mask, row.contact_mask))
    pos = np.asarray(row.positions, float)[om]
    shapes = template.shapes
    if shapes is not None:
        shapes = tuple(
            None if sh is None else sh.moved(pos[i] - template.positions[i]) if np.any(pos[i] != template.positions[i])
            else sh
            for i, sh in enumerate(shapes)
        )  # fmt: skip
    f = lambda x, mask: np.asarray(x)[mask]  # noqa: E731
    return dataclasses.replace(
        template,
        positions=pos,
        masses=f(row.masses, om),
        inertias=f(row.inertias, om),
        finger_objects=f(row.finger_objects, fm).astype(np.int32),
        finger_points=f(row.finger_points, fm),
        finger_normals=f(row.finger_normals, fm),
        finger_mu=f(row.finger_mu, fm),
        contact_objects=f(row.contact_objects, cm).astype(np.int32),
        contact_points=f(row.contact_points, cm),
        contact_normals=f(row.contact_normals, cm),
        contact_mu=f(row.contact_mu, cm),
        shapes=shapes,
    )

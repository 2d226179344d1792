"""The fast path of scene validation: scenes in the plain form (objects with position, mass, inertia and an
optional radius; fingers with object, point, normal and mu; explicit object contacts), checked a field list
at a time instead of number by number.

It only ever accepts: anything it does not recognise, or that fails a check, returns None, and
``_scene.parse_scene`` then validates the scene number by number and names the field that is wrong. What
it accepts it turns into exactly the arrays that the number-by-number path makes (``tests/test_plain_scene.py``
compares them bit for bit, and checks that it refuses what that path refuses). Validating 20,000 scenes of
three discs in a list (2-core AMD VM, one thread): 100-110 us a scene against 130-140 us.

Two forms of it: :func:`plain_fields` for one scene (``parse_scene``), and :func:`plain_block` for many
at once (a file's scenes, ``afc_jax.analyse``'s dicts), which makes the same tests with numpy across all
their numbers (39-53 against 88-103 us a scene for those 20,000 scenes; for one scene alone it costs about
3.5x ``plain_fields``, so that stays).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from itertools import chain
from operator import itemgetter

import numpy as np

from ._shapes import round_shape, round_shapes
from ._validate import MAX_MAGNITUDE, MAX_MASS_RATIO, MAX_OFFSET, MIN_POSITIVE, valid_edges

SCENE_KEYS = frozenset(("dim", "friction_edges", "objects", "fingers", "object_contacts", "name", "comment"))
OBJECT_KEYS = frozenset(("position", "mass", "inertia", "radius", "name"))
FINGER_KEYS = frozenset(("object", "point", "normal", "mu", "name"))
CONTACT_KEYS = frozenset(("objects", "point", "normal", "mu"))
_NUMBERS = frozenset((float, int, np.float64))  # the other path reads a float subclass as a float
_INT = frozenset((int,))


_object = itemgetter("position", "mass", "inertia")
_finger = itemgetter("object", "point", "normal", "mu")
_contact = itemgetter("objects", "point", "normal", "mu")
_FIELDS = {_object: 3, _finger: 4, _contact: 4}


def _columns(items: list, allowed: frozenset, get: itemgetter) -> list | None:
    """The fields ``get`` picks of each item, one tuple per field (empty for no items), or None where an
    item is not a dict, lacks one of those fields or has a field not in ``allowed``."""
    for x in items:
        if type(x) is not dict or not allowed.issuperset(x):
            return None
    try:
        return list(zip(*map(get, items))) if items else [()] * _FIELDS[get]
    except KeyError:
        return None


def _items(data: dict) -> tuple | None:
    """``(objects, object columns, finger columns, contact columns)`` of a dict scene (``_columns``), or
    None where the objects, fingers or object contacts are not in the plain form."""
    objects = data.get("objects")
    fingers = data.get("fingers", [])
    contacts = data.get("object_contacts", [])
    if type(objects) is not list or not objects or type(fingers) is not list or type(contacts) is not list:
        return None
    o_cols = _columns(objects, OBJECT_KEYS, _object)
    f_cols = _columns(fingers, FINGER_KEYS, _finger)
    c_cols = _columns(contacts, CONTACT_KEYS, _contact)
    if o_cols is None or f_cols is None or c_cols is None:
        return None
    return objects, o_cols, f_cols, c_cols


def _fields(data: dict, dim: int) -> dict | None:
    """The arrays of :class:`_scene.Scene` for a dict scene whose ``dim`` (2 or 3) is already checked, or None
    (not the plain form, or something the number-by-number path must name)."""
    items = _items(data)
    if items is None:
        return None
    objects, (pos, mass, iner), (fo, fp, fn, fm), (pairs, cp, cn, cm) = items
    radius = [o["radius"] for o in objects if "radius" in o]
    m, n, r = len(objects), len(fo), len(pairs)
    # every vector (a diagonal inertia in 3D; a full matrix is checked for symmetry by the other path) and
    # every scalar, each in one list: one type test, one range test and one array for all of them
    vectors = pos + fp + cp + fn + cn + (iner if dim == 3 else ())
    for v in vectors:
        if type(v) is not list or len(v) != dim:
            return None
    for pair in pairs:
        if type(pair) is not list or len(pair) != 2:
            return None
    scalars = mass + (iner if dim == 2 else ()) + tuple(radius) + fm + cm
    numbers = [*chain.from_iterable(vectors), *scalars]
    # bool is not int here (type(), not isinstance); strings, None and the like fall to the other path
    if not set(map(type, numbers)) <= _NUMBERS:
        return None
    ints = [*fo, *chain.from_iterable(pairs)]
    if ints and (not set(map(type, ints)) <= _INT or min(ints) < 0 or max(ints) >= m):
        return None
    if any(a == b for a, b in pairs):
        return None
    try:  # the sum is NaN or inf if any number is (then max() could not be trusted), or overflows: refused
        if not (math.isfinite(sum(numbers)) and max(map(abs, numbers)) <= MAX_MAGNITUDE):
            return None
    except OverflowError:
        return None
    k = len(scalars) - n - r  # masses, 2D inertias and radii: positive; the friction coefficients: >= 0
    if min(scalars[:k]) < MIN_POSITIVE or min(scalars[k:], default=0.0) < 0:
        return None
    if dim == 3 and min(chain.from_iterable(iner)) < MIN_POSITIVE:
        return None
    # the scene-wide checks of ``parse_scene``, conservatively (where in doubt, the other path decides): the
    # masses' span, and the distance from the origin against a lower bound of the radius of gyration
    if max(mass) > 0.5 * MAX_MASS_RATIO * min(mass):
        return None
    J = sum(iner) if dim == 2 else sum(map(sum, iner)) / 2
    if max(map(abs, chain.from_iterable(pos + fp + cp))) > 0.5 * MAX_OFFSET * math.sqrt(J / sum(mass)):
        return None
    norms = [math.hypot(*v) for v in fn + cn]  # then c / norm, as the number-by-number path
    if not min(norms, default=1.0) > 1e-12:
        return None
    V = np.array(vectors, float).reshape(-1, dim)
    S = np.array(scalars, float)
    N = V[m + n + r : m + 2 * n + 2 * r]
    N /= np.array(norms).reshape(-1, 1)
    if dim == 2:
        inertias = S[m : 2 * m].reshape(m, 1, 1)
    else:
        inertias = np.zeros((m, 3, 3))
        inertias[:, [0, 1, 2], [0, 1, 2]] = V[m + 2 * n + 2 * r :]
    shapes = radii = None
    if radius:
        rad = iter(S[(2 * m if dim == 2 else m) : k].tolist())
        shapes = tuple(round_shape(dim, V[i], next(rad)) if "radius" in o else None for i, o in enumerate(objects))
        if len(radius) == m:
            radii = S[(2 * m if dim == 2 else m) : k]
    P, FP, CP, FN, CN = V[:m], V[m : m + n], V[m + n : m + n + r], N[:n], N[n:]
    return dict(
        dim=dim,
        positions=P,
        masses=S[:m],
        inertias=inertias,
        finger_objects=np.array(fo, np.int32).reshape(-1),
        finger_points=FP,
        finger_normals=FN,
        finger_mu=S[k : k + n],
        contact_objects=np.array(pairs, np.int32).reshape(-1, 2),
        contact_points=CP,
        contact_normals=CN,
        contact_mu=S[k + n :],
        radii=radii,
        shapes=shapes,
    )


def plain_fields(data: dict, dim: int) -> dict | None:
    """:func:`_fields` where the scene has no key of the other forms (``friction_edges`` is the caller's)."""
    if not data.keys() <= SCENE_KEYS:
        return None
    return _fields(data, dim)


def _row(data) -> tuple | None:
    """One scene's part of :func:`plain_block`: ``((dim, h), m, n, r, has_radius, vectors, scalars, fo, pairs)``
    with the vectors and scalars in the order of :func:`_fields`, or None (not the plain form: the caller
    validates it alone). The values are checked by :func:`_group_fields`, for all scenes of a block at once."""
    if type(data) is not dict:
        return None
    if "scene" in data and "objects" not in data:
        data = data["scene"]
        if type(data) is not dict:
            return None
    if not data.keys() <= SCENE_KEYS:
        return None
    dim, h = data.get("dim"), data.get("friction_edges", 8)
    if type(dim) is not int or dim not in (2, 3) or not valid_edges(h):
        return None
    items = _items(data)
    if items is None:
        return None
    objects, (pos, mass, iner), (fo, fp, fn, fm), (pairs, cp, cn, cm) = items
    has_radius = tuple(["radius" in o for o in objects])
    radius = tuple([o["radius"] for o in objects if "radius" in o]) if True in has_radius else ()
    vectors = pos + fp + cp + fn + cn + (iner if dim == 3 else ())
    scalars = mass + (iner if dim == 2 else ()) + radius + fm + cm
    return (dim, h), len(objects), len(fo), len(pairs), has_radius, vectors, scalars, fo, pairs


_LIST = frozenset((list,))


def _typed(vectors: Sequence, scalars: Sequence, fo: Sequence, pairs: Sequence, dim: int) -> bool:
    """The type tests of a block (or of one scene): each vector a list of ``dim`` numbers, each scalar a
    number, each finger's object an integer and each object pair a list of two integers."""
    return (
        set(map(type, vectors)) <= _LIST
        and set(map(len, vectors)) <= {dim}
        and set(map(type, chain.from_iterable(vectors))) <= _NUMBERS
        and set(map(type, scalars)) <= _NUMBERS
        and set(map(type, pairs)) <= _LIST
        and set(map(len, pairs)) <= {2}
        and set(map(type, chain(fo, *pairs))) <= _INT
    )


def _arrays_ok(row: tuple) -> bool:
    """Whether one scene's numbers make float64 and int64 arrays (a huge integer does not)."""
    try:
        np.array(row[5], float), np.array(row[6], float), np.array(row[7], np.int64), np.array(row[8], np.int64)
    except (OverflowError, ValueError, TypeError):
        return False
    return True


def _those(key: tuple, rows: list[tuple], ok, fits: Callable[..., bool]) -> list[dict | None]:
    """:func:`_group_fields` of the rows marked ``ok``, None for the others."""
    keep = [row for row, good in zip(rows, ok) if good]
    if len(keep) == len(rows):  # nothing refused, yet the group failed: leave every scene to the caller
        return [None] * len(rows)
    got = iter(_group_fields(key, keep, fits) if keep else ())
    return [next(got) if good else None for good in ok]


def _group_fields(key: tuple, rows: list[tuple], fits: Callable[..., bool]) -> list[dict | None]:
    """:func:`_fields` (with ``friction_edges``) for the scenes of one ``(dim, friction_edges)`` at once,
    with numpy across all their numbers: each scene is accepted by the same tests on the same values,
    and gets the same arrays; None for a scene that is refused (the caller validates it alone)."""
    dim, h = key
    edges = h if dim == 3 else 2
    fit = {size: fits(dim, *size, edges) for size in {x[1:4] for x in rows}}
    vectors = list(chain.from_iterable([x[5] for x in rows]))
    scalars = list(chain.from_iterable([x[6] for x in rows]))
    fo = list(chain.from_iterable([x[7] for x in rows]))
    pairs = list(chain.from_iterable([x[8] for x in rows]))
    if not (_typed(vectors, scalars, fo, pairs, dim) and all(fit.values())):
        return _those(key, rows, [fit[x[1:4]] and _typed(*x[5:9], dim) for x in rows], fits)
    try:
        V = np.array(vectors, float).reshape(-1, dim)
        S = np.array(scalars, float)
        FO = np.array(fo, np.int64)
        CO = np.array(pairs, np.int64).reshape(-1, 2)
    except (OverflowError, ValueError, TypeError):
        return _those(key, rows, [_arrays_ok(x) for x in rows], fits)
    # per scene: its vectors [positions m, finger points n, contact points r, finger normals n, contact
    # normals r, 3D inertias m] and scalars [masses m, 2D inertias m, radii, finger mu n, contact mu r];
    # ``part`` and ``kind`` say which each vector and scalar is; ``np.repeat(scene, ...)`` whose it is
    B = len(rows)
    M, Nf, R = (np.array([x[j] for x in rows], np.int64) for j in (1, 2, 3))
    Kr = np.array([sum(x[4]) for x in rows], np.int64)  # radii
    Lv, Ls = np.array([len(x[5]) for x in rows], np.int64), np.array([len(x[6]) for x in rows], np.int64)
    part = np.repeat(np.tile([0, 1, 2, 3], B), np.stack([M, Nf + R, Nf + R, M if dim == 3 else 0 * M], 1).ravel())
    kind = np.repeat(np.tile([0, 1, 2, 3], B), np.stack([M, M if dim == 2 else 0 * M, Kr, Nf + R], 1).ravel())
    scene = np.arange(B)
    normal = part == 2
    with np.errstate(all="ignore"):  # the refused scenes' values may be anything
        # finite, at most MAX_MAGNITUDE (what rounds to it may be an integer above it: refused, the number
        # by number path decides), masses, inertias and radii positive, friction coefficients >= 0
        absV = np.abs(V).max(1)
        bad_v = ~np.isfinite(V).all(1) | (absV >= MAX_MAGNITUDE) | ((part == 3) & (V.min(1) < MIN_POSITIVE))
        bad_s = ~np.isfinite(S) | (np.abs(S) >= MAX_MAGNITUDE) | np.where(kind < 3, S < MIN_POSITIVE, S < 0)
        norms = np.array(list(map(math.hypot, *V[normal].T.tolist())), float).reshape(-1)
        bad_v[normal] |= ~(norms > 1e-12)
        bad = np.bincount(np.repeat(scene, Lv)[bad_v], minlength=B)
        bad += np.bincount(np.repeat(scene, Ls)[bad_s], minlength=B)
        if FO.size:
            bad += np.bincount(np.repeat(scene, Nf)[(FO < 0) | (FO >= np.repeat(M, Nf))], minlength=B)
        if CO.size:
            wrong = (CO < 0).any(1) | (CO >= np.repeat(M, R)[:, None]).any(1) | (CO[:, 0] == CO[:, 1])
            bad += np.bincount(np.repeat(scene, R)[wrong], minlength=B)
        # the scene-wide tests of ``_fields`` (conservative bounds of ``parse_scene``'s, so that a last bit
        # of a sum in another order changes only which path validates a scene, not the Scene): the masses'
        # span, and the distance from the origin against a lower bound of the radius of gyration
        starts = np.cumsum(M) - M
        masses = S[kind == 0]
        span = np.maximum.reduceat(masses, starts) > 0.5 * MAX_MASS_RATIO * np.minimum.reduceat(masses, starts)
        J = np.add.reduceat(S[kind == 1] if dim == 2 else V[part == 3].sum(1) / 2, starts)
        lever = np.maximum.reduceat(np.where(part <= 1, absV, 0.0), np.cumsum(Lv) - Lv)
        far = ~(lever <= 0.5 * MAX_OFFSET * np.sqrt(J / np.add.reduceat(masses, starts)))
    ok = (bad == 0) & ~span & ~far
    if not ok.all():
        return _those(key, rows, ok.tolist(), fits)
    if normal.any():
        V[normal] /= norms[:, None]
    if dim == 3:
        inertia3 = np.zeros((int(M.sum()), 3, 3))
        inertia3[:, [0, 1, 2], [0, 1, 2]] = V[part == 3]
    FO, CO = FO.astype(np.int32), CO.astype(np.int32)
    round_ = iter(())
    if Kr.any():
        round_objects = np.fromiter(chain.from_iterable([x[4] for x in rows]), bool, int(M.sum()))
        round_ = iter(round_shapes(dim, V[part == 0][round_objects], S[kind == 2].tolist()))
    out = []
    v = s = f = c = i3 = 0  # where each scene's vectors, scalars, fingers, contacts and 3D inertias start
    for _, m, n, r, has_radius, vec, sca, *_ in rows:
        k = len(sca) - n - r
        r0 = 2 * m if dim == 2 else m
        P = V[v : v + m]
        shapes = tuple([next(round_) if x else None for x in has_radius]) if k > r0 else None
        out.append(
            dict(
                dim=dim,
                positions=P,
                masses=S[s : s + m],
                inertias=S[s + m : s + 2 * m].reshape(m, 1, 1) if dim == 2 else inertia3[i3 : i3 + m],
                finger_objects=FO[f : f + n],
                finger_points=V[v + m : v + m + n],
                finger_normals=V[v + m + n + r : v + m + 2 * n + r],
                finger_mu=S[s + k : s + k + n],
                contact_objects=CO[c : c + r],
                contact_points=V[v + m + n : v + m + n + r],
                contact_normals=V[v + m + 2 * n + r : v + m + 2 * n + 2 * r],
                contact_mu=S[s + k + n : s + k + n + r],
                friction_edges=edges,
                radii=S[s + r0 : s + k] if k - r0 == m else None,
                shapes=shapes,
            )
        )
        v, s, f, c, i3 = v + len(vec), s + len(sca), f + n, c + r, i3 + m
    return out


def plain_block(datas: list, fits: Callable[..., bool]) -> list[dict | None]:
    """:func:`plain_fields` (with ``friction_edges``) for many scenes at once: the scenes of one dimension
    and ``friction_edges`` are checked and turned into arrays together. None for a scene that is not in
    the plain form or that a check refuses: the caller validates those one at a time, which names the field.
    ``fits(dim, m, n, r, edges_per_contact)``: whether scenes of these sizes may be analysed at all."""
    rows = [_row(d) for d in datas]
    groups: dict[tuple, list[int]] = {}
    for i, row in enumerate(rows):
        if row is not None:
            groups.setdefault(row[0], []).append(i)
    out: list[dict | None] = [None] * len(datas)
    for key, idx in groups.items():
        for i, fields in zip(idx, _group_fields(key, [rows[i] for i in idx], fits)):
            out[i] = fields
    return out

"""The fast path of scene validation: scenes in the plain form (objects with position, mass, inertia and an
optional radius; fingers with object, point, normal and mu; explicit object contacts), checked a field list
at a time instead of number by number.

It only ever accepts: anything it does not recognise, or that fails a check, returns None, and
``_scene.parse_scene`` then validates the scene number by number and names the field that is wrong. What
it accepts it turns into exactly the arrays that the number-by-number path makes (``tests/test_plain_scene.py``
compares them bit for bit, and checks that it refuses what that path refuses). Validating 20,000 scenes of
three discs in a list (2-core AMD VM, one thread): 100-110 us a scene against 130-140 us.
"""

from __future__ import annotations

import math
from itertools import chain
from operator import itemgetter

import numpy as np

from ._shapes import round_shape
from ._validate import MAX_MAGNITUDE, MAX_MASS_RATIO, MAX_OFFSET, MIN_POSITIVE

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


def _fields(data: dict, dim: int) -> dict | None:
    """The arrays of :class:`_scene.Scene` for a dict scene whose ``dim`` (2 or 3) is already checked, or None
    (not the plain form, or something the number-by-number path must name)."""
    objects = data["objects"]
    fingers = data.get("fingers", [])
    contacts = data.get("object_contacts", [])
    if type(objects) is not list or not objects or type(fingers) is not list or type(contacts) is not list:
        return None
    o_cols = _columns(objects, OBJECT_KEYS, _object)
    f_cols = _columns(fingers, FINGER_KEYS, _finger)
    c_cols = _columns(contacts, CONTACT_KEYS, _contact)
    if o_cols is None or f_cols is None or c_cols is None:
        return None
    (pos, mass, iner), (fo, fp, fn, fm), (pairs, cp, cn, cm) = o_cols, f_cols, c_cols
    radius = [o["radius"] for o in objects if "radius" in o]
    m, n, r = len(objects), len(fingers), len(contacts)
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

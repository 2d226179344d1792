"""Validation helpers of the scene and spec formats: every error names the field that is wrong."""

from __future__ import annotations

import difflib
import math


class SceneError(ValueError):
    """A scene failed validation. ``field`` names the offending field, e.g. ``fingers[2].normal``."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}" if field else message)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# Magnitudes afc-jax accepts: every number of a scene within [-MAX, MAX], masses and inertias at least
# MIN_POSITIVE. Beyond these the products formed by the programs (mass x length^2, ...) leave float64.
MAX_MAGNITUDE = 1e100
MIN_POSITIVE = 1e-100
MAX_OFFSET = 1e10  # how far from the origin, in the scene's own size, a point may lie (float64 levers)
MAX_MASS_RATIO = 1e6  # how many times heavier than the lightest object another may be (docs/model.md)
MIN_EDGES, MAX_EDGES = 3, 64  # a 3D friction pyramid's edges (``friction_edges``)


def valid_edges(h) -> bool:
    """Whether ``h`` is a ``friction_edges`` a scene may give: an integer from MIN_EDGES to MAX_EDGES."""
    return type(h) is int and MIN_EDGES <= h <= MAX_EDGES


def _number(x, where: str, suffix: str = "", *, positive=False, nonneg=False) -> float:
    if (
        type(x) is float
        and math.isfinite(x)
        and abs(x) <= MAX_MAGNITUDE
        and (x >= MIN_POSITIVE if positive else (x >= 0 if nonneg else True))
    ):
        return x  # fast path
    where = where + suffix
    if not _is_number(x):
        raise SceneError(where, f"must be a number, got {_show(x)}")
    try:
        v = float(x)
    except OverflowError:
        v = math.inf if x > 0 else -math.inf  # an int too large for a float
    if not math.isfinite(v):
        raise SceneError(where, f"must be finite, got {v}")
    if positive and not v > 0:
        raise SceneError(where, f"must be positive, got {v}")
    if nonneg and v < 0:
        raise SceneError(where, f"must be >= 0, got {v}")
    if abs(v) > MAX_MAGNITUDE:
        raise SceneError(
            where,
            f"magnitude {v:.3g} is outside what afc-jax solves in float64 "
            f"(|x| <= {MAX_MAGNITUDE:g}): express the scene in other units",
        )
    if positive and v < MIN_POSITIVE:
        raise SceneError(
            where, f"{v:.3g} is too small for float64 products (>= {MIN_POSITIVE:g}): express the scene in other units"
        )
    return v


def _check_keys(d: dict, allowed: tuple[str, ...], where: str) -> None:
    """Unknown keys are errors (a misspelt key must not be read as 'absent'), with the closest valid name."""
    for key in d:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            hint = f"; did you mean `{close[0]}`?" if close else f"; valid fields: {', '.join(allowed)}"
            raise SceneError(f"{where}.{key}" if where else str(key), f"unknown field{hint}")


def _vector(x, d: int, where: str, suffix: str = "") -> list:
    if type(x) is list and len(x) == d:  # fast path: plain numbers within range (NaN and inf fail the test)
        for c in x:
            if not ((type(c) is float or type(c) is int) and -MAX_MAGNITUDE <= c <= MAX_MAGNITUDE):
                break
        else:
            return x
    where = where + suffix
    if not isinstance(x, (list, tuple)):
        raise SceneError(where, f"must be a list of {d} numbers, got {_show(x)}")
    if len(x) != d:
        raise SceneError(where, f"must have {d} components (dim = {d}), got {len(x)}")
    return [_number(v, f"{where}[{k}]") for k, v in enumerate(x)]


def _unit(x, d: int, where: str, suffix: str = "") -> list:
    v = _vector(x, d, where, suffix)
    norm = math.hypot(*v)
    if not norm > 1e-12:
        raise SceneError(where + suffix, "is a zero vector; a contact normal must be non-zero")
    return [c / norm for c in v]


def _index(x, m: int, where: str, suffix: str = "") -> int:
    if type(x) is int and 0 <= x < m:
        return x  # fast path
    where = where + suffix
    if not (isinstance(x, int) and not isinstance(x, bool)):
        if isinstance(x, float) and x.is_integer():
            x = int(x)
        else:
            raise SceneError(where, f"must be an object index (integer), got {_show(x)}")
    if not 0 <= x < m:
        raise SceneError(where, f"object index {x} is out of range: the scene has {m} object(s), indices 0..{m - 1}")
    return x


def _get(d: dict, key: str, where: str):
    try:
        return d[key]
    except KeyError:
        raise SceneError(f"{where}.{key}" if where else key, "missing required field") from None


def _list(x, where: str) -> list:
    if not isinstance(x, list):
        raise SceneError(where, f"must be a list, got {_show(x)}")
    return x


def _show(x) -> str:
    s = repr(x)
    return s if len(s) <= 40 else s[:37] + "..."



"""Placement tolerance from a grid sweep (host side, numpy): for every placement, the largest change of the
finger angles (degrees, the maximum over the angle axes: an L-infinity box) that keeps the kind, measured in
the grid's own coordinates (a distance transform of the set where the kind fails).

A placement's tolerance t means: every grid placement whose angles differ from it by at most t degrees on
every angle axis (the other axes fixed) has the kind. Periodic angle axes (a full turn) wrap around; beyond
the ends of a partial range nothing is known, so it counts as failing (conservative). The resolution is the
grid's: a tolerance is a multiple of an axis step, and failing islands smaller than a step are not seen.
"""

from __future__ import annotations

import numpy as np

ANGLE_KINDS = ("finger_angle", "finger_azimuth", "finger_elevation")


def _step_and_period(kind: str, values: np.ndarray) -> tuple[float, bool]:
    v = np.asarray(values, float)
    if len(v) < 2:
        return 0.0, False
    steps = np.diff(v)
    step = float(steps.mean())
    if not np.allclose(steps, step, rtol=1e-9, atol=1e-12):
        raise ValueError("placement tolerance needs evenly spaced angle values")
    full_turn = bool(abs(v[-1] + step - v[0] - 360.0) < 1e-6 * max(step, 1))
    periodic = kind in ("finger_angle", "finger_azimuth") and full_turn
    return abs(step), periodic


def _shift(a: np.ndarray, axis: int, by: int, periodic: bool, fill: bool) -> np.ndarray:
    if periodic:
        return np.roll(a, by, axis=axis)
    out = np.full_like(a, fill)
    src = [slice(None)] * a.ndim
    dst = [slice(None)] * a.ndim
    n = a.shape[axis]
    if by > 0:
        src[axis], dst[axis] = slice(0, n - by), slice(by, n)
    else:
        src[axis], dst[axis] = slice(-by, n), slice(0, n + by)
    out[tuple(dst)] = a[tuple(src)]
    return out


def tolerance(holds: np.ndarray, axes: list[tuple[str, np.ndarray]]) -> np.ndarray:
    """Tolerance in degrees (0 where the kind fails) of every placement of a grid ``holds`` (bool, one axis
    per entry of ``axes``, each ``(kind, values)``); only angle axes are varied."""
    holds = np.asarray(holds, bool)
    info = [_step_and_period(k, v) if k in ANGLE_KINDS else (0.0, False) for k, v in axes]
    moving = [a for a, (step, _) in enumerate(info) if step > 0]
    tol = np.zeros(holds.shape)
    if not moving or not holds.any():
        return tol
    limits = {a: (holds.shape[a] // 2 if info[a][1] else holds.shape[a]) for a in moving}
    events: dict[float, list[int]] = {}
    for a in moving:
        for r in range(1, limits[a] + 1):
            events.setdefault(round(r * info[a][0], 9), []).append(a)
    covered = ~holds  # the failing set dilated by the current box: x covered <=> its box holds a failure
    pending = holds.copy()  # placements whose box is still clean
    previous = 0.0
    for t in sorted(events):
        for a in events[t]:
            covered = covered | _shift(covered, a, 1, info[a][1], True) | _shift(covered, a, -1, info[a][1], True)
        newly = pending & covered
        tol[newly] = previous  # the largest box that was still clean
        pending &= ~covered
        previous = t
        if not pending.any():
            break
    tol[pending] = previous  # clean over the whole range explored
    return np.where(holds, tol, 0.0)

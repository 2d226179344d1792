"""The one host-side loop behind ``check``, sweeps and the optimiser: solve, solve again with the LP
engine's careful settings where a program did not finish, keep the better answer.

A program that ends ``MAX_ITER`` or ``NUMERICAL`` gives no verdict (``afc_jax._lp.unfinished``). The
careful settings (Bland's rule from the first pivot, a longer cap, a stricter pivot tolerance) are slower,
so they are used only for the items (scenes, placements, starts) that need them, and an item's careful
answer replaces its first one only when it has fewer unfinished programs; what is still unfinished then is
reported as undecided by the caller, never turned into a verdict.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np

Results = TypeVar("Results", dict, list)


def solve_with_careful_rerun(
    solve: Callable[[np.ndarray, bool], Results], n: int, unfinished: Callable[[Results], np.ndarray]
) -> Results:
    """``solve(idx, careful)`` answers the items ``idx`` (an index array) as a dict of numpy arrays with a
    leading item axis, or as a list with one entry per item; ``unfinished(results)`` counts each item's
    unfinished programs. Solves all ``n`` items, then the unfinished ones carefully, and returns the
    merged results (the careful answer where it has fewer unfinished programs)."""
    out = solve(np.arange(n), False)
    bad = np.asarray(unfinished(out))
    idx = np.flatnonzero(bad)
    if not len(idx):
        return out
    again = solve(idx, True)
    better = np.asarray(unfinished(again)) < bad[idx]
    if isinstance(out, list):
        for j in np.flatnonzero(better):
            out[idx[j]] = again[j]
        return out
    merged = {}
    for key, v in out.items():
        v = np.array(v)
        v[idx[better]] = np.asarray(again[key])[better]
        merged[key] = v
    return merged

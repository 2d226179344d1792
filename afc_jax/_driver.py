"""The one host-side loop behind ``check``, sweeps and the optimiser: solve, solve again with the LP
engine's careful settings where a program did not finish, keep the better answer.

A program that ends ``MAX_ITER`` or ``NUMERICAL`` gives no verdict (``afc_jax._lp.unfinished``). The
careful settings (Bland's rule from the first pivot, a longer cap, a stricter pivot tolerance) are slower,
so they are used only for the items (scenes, placements, starts) that need them, and an item's careful
answer replaces its first one only when it has fewer unfinished programs; what is still unfinished then is
reported as undecided by the caller, never turned into a verdict.

The settings are tried in ``levels``, each a read-only mapping of keyword arguments for the caller's
jobs: by default :data:`ORDINARY` then :data:`CAREFUL`. ``afc-jax check --no-distance`` (the analysis
without details or distances) starts with :data:`FAST` (no in-call spare re-solve: a compiled program a
third smaller, which loads and runs faster) and re-runs only the scenes that need it with :data:`ORDINARY`,
then :data:`CAREFUL`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import TypeVar

import numpy as np

Results = TypeVar("Results", dict, list)

FAST = MappingProxyType({"careful": False, "spare": False})  # the dual simplex method alone
ORDINARY = MappingProxyType({"careful": False, "spare": True})  # and a primal re-solve, in the call, of what it left
CAREFUL = MappingProxyType({"careful": True, "spare": False})  # every program again with the careful settings
LEVELS = (ORDINARY, CAREFUL)


def solve_with_careful_rerun(
    solve: Callable[[np.ndarray, Mapping], Results],
    n: int,
    unfinished: Callable[[Results], np.ndarray],
    levels: Sequence[Mapping] = LEVELS,
) -> Results:
    """``solve(idx, level)`` answers the items ``idx`` (an index array) with the settings ``level`` (one of
    ``levels``) as a dict of numpy arrays with a leading item axis, or as a list with one entry per item;
    ``unfinished(results)`` counts each item's unfinished programs. Solves all ``n`` items with the first
    level, then the still unfinished ones with each next level in turn, and returns the merged results (a
    later answer where it has fewer unfinished programs)."""
    out = solve(np.arange(n), levels[0])
    bad = np.array(unfinished(out))
    for level in levels[1:]:
        idx = np.flatnonzero(bad)
        if not len(idx):
            break
        again = solve(idx, level)
        left = np.asarray(unfinished(again))
        better = left < bad[idx]
        bad[idx[better]] = left[better]
        if isinstance(out, list):
            for j in np.flatnonzero(better):
                out[idx[j]] = again[j]
            continue
        merged = {}  # a new dict of new arrays, only where something is merged (the caller's stay as they are)
        for key, v in out.items():
            v = np.array(v)
            v[idx[better]] = np.asarray(again[key])[better]
            merged[key] = v
        out = merged
    return out

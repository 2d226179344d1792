"""Compiled programs of the host-side jobs, a bounded number at a time.

XLA's CPU backend maps every kernel of a compiled program into memory on its own: one shape of the
analysis adds about 1,000-2,000 memory mappings to the process, and JAX keeps each program a jitted
function has compiled for as long as that function lives. Linux lets a process hold about 65,000
mappings (``vm.max_map_count``), so a long session that compiled a few dozen shapes would crash inside
XLA's next compilation. The host-side drivers (:func:`afc_jax.analyse`, ``check``, sweeps) therefore
call their jitted jobs through :class:`ShapeCache`: one fresh jitted wrapper per shape, of which the
``MAX_PROGRAMS`` most recently used are kept (all jobs together); an evicted shape's program, and the
memory it maps, go with its wrapper. A shape needed again is traced again (and compiled again, or read
from the persistent compilation cache where one is configured).

The public jitted functions (:func:`afc_jax.analyse_batch`, :func:`afc_jax.quality`, ...) are ordinary
``jax.jit`` functions: inside a user's own program, the user's JAX caches apply.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Callable

import jax
import numpy as np

MAX_PROGRAMS = 16
"""Compiled shapes kept by all :class:`ShapeCache` jobs together (about 16,000-30,000 mappings on the CPU backend)."""

_lock = threading.Lock()
_programs: OrderedDict = OrderedDict()


def _leaf_key(x):
    dtype = getattr(x, "dtype", None)
    return (np.shape(x), str(dtype) if dtype is not None else type(x).__name__, bool(getattr(x, "weak_type", False)))


class ShapeCache:
    """``fn`` jitted once per shape of its arguments (pytree structure, leaf shapes and dtypes, the
    static keyword arguments and the 64-bit setting), the compiled programs bounded by ``MAX_PROGRAMS``.

    ``cache(*args, **static)`` calls ``jax.jit(functools.partial(fn, **static))(*args)``."""

    def __init__(self, fn: Callable, name: str | None = None):
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "job")

    def __call__(self, *args, **static):
        leaves, tree = jax.tree.flatten(args)
        key = (
            self.name,
            tuple(sorted(static.items())),
            tree,
            tuple(_leaf_key(x) for x in leaves),
            bool(jax.config.jax_enable_x64),
        )
        with _lock:
            jitted = _programs.pop(key, None)
            if jitted is None:
                jitted = jax.jit(functools.partial(self.fn, **static))
            _programs[key] = jitted
            while len(_programs) > MAX_PROGRAMS:
                _programs.popitem(last=False)
        return jitted(*args)


def programs_held() -> int:
    """How many compiled shapes the host-side jobs hold now (at most ``MAX_PROGRAMS``)."""
    with _lock:
        return len(_programs)

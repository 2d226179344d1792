"""Precision scoping and host threads for the host-side entry points.

The library never changes JAX's process-wide configuration. Functions decorated with :func:`float64`
run with ``jax.enable_x64(True)`` as a context (thread-local, restored on exit), so verdicts are
computed in float64 whatever the caller's setting, and the caller's own arrays keep their dtype.
"""

from __future__ import annotations

import functools
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor

import jax


def float64(fn):
    """Run ``fn`` with 64-bit JAX types enabled, for the duration of the call only."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


def enable_compilation_cache(path: str | os.PathLike | None = None) -> str | None:
    """Turn on afc-jax's caches for this process (public as ``afc_jax.enable_caches``): JAX's persistent
    compilation cache and the store of traced programs (``afc_jax._compiled``) in ``path`` (default
    ``$AFC_JAX_CACHE_DIR``, else ``~/.cache/afc-jax``; an empty ``$AFC_JAX_CACHE_DIR`` disables them). A
    warm process then starts a known shape in a fraction of a second instead of 2-10 s. This changes a
    process-wide JAX setting, so the library never calls it on its own; the CLI and the sweep tasks on Dask
    workers do, for the processes they own. A compilation cache the process configured itself is kept (and
    only the program store is added). Returns the folder, or None when nothing was turned on."""
    if path is None:
        path = os.environ.get("AFC_JAX_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "afc-jax"))
    path = os.fspath(path)
    if not path:
        return None
    try:
        os.makedirs(path, exist_ok=True)
        if not jax.config.jax_compilation_cache_dir:
            jax.config.update("jax_compilation_cache_dir", path)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    except Exception:  # a cache is an optimisation only
        return None
    from ._compiled import enable_program_store

    enable_program_store(os.path.join(path, "programs"))
    return path


def host_threads() -> int:
    """Host threads that run jitted chunks side by side by default: the CPU cores this process may use (up
    to 8) on the CPU backend, where XLA runs one call of the LP engine on one core; 1 on an accelerator,
    whose one stream gains nothing from more."""
    if jax.default_backend() != "cpu":
        return 1
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def map_in_threads(
    fn: Callable, items: Iterable, threads: int, key: Callable | None = None, prepare: Callable | None = None
) -> Iterator:
    """``fn`` over ``items`` in order, with up to ``threads`` calls running at once (a thread pool; at most
    2 x threads items taken ahead, so that a long list is not built in memory). Each call runs with the
    caller's 64-bit setting (``jax.enable_x64`` is thread-local). ``key(item)`` names the compiled shape an
    item needs: for the first item of each shape, ``prepare(item)`` (which compiles its program without
    running it) runs in the calling thread and ``fn(item)`` in the pool, so that the pool solves earlier
    items while the next shape is compiled or loaded; without ``prepare`` that first item runs in the
    calling thread. Either way compilation (and the write to the persistent cache) never happens in a
    worker thread and never two at once (with jax 0.10, compiling in pool threads crashed two test
    processes, once in the cache writer, once in XLA)."""
    if threads <= 1:
        yield from map(fn, items)
        return
    x64 = bool(jax.config.jax_enable_x64)
    done: set = set()

    def run(item):
        with jax.enable_x64(x64):
            return fn(item)

    with ThreadPoolExecutor(threads, thread_name_prefix="afc-jax") as pool:
        window: deque = deque()
        for item in items:
            k = None if key is None else key(item)
            if key is not None and k not in done:  # a new shape: compiled here, in the calling thread
                fut: Future = Future()
                try:
                    if prepare is None:
                        fut.set_result(fn(item))
                    else:
                        prepare(item)
                        fut = pool.submit(run, item)
                except Exception as e:  # re-raised in order, like a pool future (Ctrl-C stops at once)
                    fut.set_exception(e)
                done.add(k)
                window.append(fut)
            else:
                window.append(pool.submit(run, item))
            if len(window) >= 2 * threads:
                yield window.popleft().result()
        while window:
            yield window.popleft().result()

"""Precision scoping and host threads for the host-side entry points.

The library never changes JAX's process-wide configuration. Functions decorated with :func:`float64`
run with ``jax.enable_x64(True)`` as a context (thread-local, restored on exit), so verdicts are
computed in float64 whatever the caller's setting, and the caller's own arrays keep their dtype.
"""

from __future__ import annotations

import functools
import os
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

import jax


def float64(fn):
    """Run ``fn`` with 64-bit JAX types enabled, for the duration of the call only."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


def enable_compilation_cache() -> None:
    """Persistent XLA cache (``$AFC_JAX_CACHE_DIR``, default ``~/.cache/afc-jax``; empty disables), for
    processes that afc-jax owns (the CLI, sweep chunk tasks on Dask workers). It is left alone where the
    process has configured a cache of its own."""
    path = os.environ.get("AFC_JAX_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "afc-jax"))
    if not path or jax.config.jax_compilation_cache_dir:
        return
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    except Exception:  # a cache is an optimisation only
        pass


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


_FIRST_CALLS = threading.Lock()  # held by the first call of each shape: one compilation at a time


def map_in_threads(fn: Callable, items: Iterable, threads: int, key: Callable | None = None) -> Iterator:
    """``fn`` over ``items`` in order, with up to ``threads`` calls running at once (a thread pool; at most
    2 x threads items taken ahead, so that a long list is not built in memory). Each call runs with the
    caller's 64-bit setting (``jax.enable_x64`` is thread-local). ``key(item)`` names the compiled shape an
    item needs: until a call of that shape has finished, calls of new shapes run one at a time, so that
    no two threads compile (and write to the persistent cache) at once. (Two threads compiling at once
    aborted the process once in jax 0.10's cache writer.)"""
    if threads <= 1:
        yield from map(fn, items)
        return
    x64 = bool(jax.config.jax_enable_x64)
    done: set = set()

    def run(item):
        with jax.enable_x64(x64):
            k = None if key is None else key(item)
            if key is None or k in done:
                return fn(item)
            with _FIRST_CALLS:
                out = fn(item)
            done.add(k)
            return out

    with ThreadPoolExecutor(threads, thread_name_prefix="afc-jax") as pool:
        window: deque = deque()
        for item in items:
            window.append(pool.submit(run, item))
            if len(window) >= 2 * threads:
                yield window.popleft().result()
        while window:
            yield window.popleft().result()

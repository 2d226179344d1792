"""Precision scoping for the host-side entry points.

The library never changes JAX's process-wide configuration. Functions decorated with :func:`float64`
run with ``jax.enable_x64(True)`` as a context (thread-local, restored on exit), so verdicts are
computed in float64 whatever the caller's setting, and the caller's own arrays keep their dtype.
"""

from __future__ import annotations

import functools
import os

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

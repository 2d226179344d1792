import json
import os
import sys
import tempfile
from pathlib import Path

import pytest

import jax

import afc_jax  # noqa: F401

# Verdicts are tested in float64 (the library's host entry points scope it themselves; the traceable
# functions tested directly compute in the precision of their inputs). float32 is tested in a subprocess.
jax.config.update("jax_enable_x64", True)

# JAX's persistent compilation cache for the test processes (the library never turns it on by itself): the
# suite compiles the same padded shapes in many modules (each module's end drops the compiled programs) and
# in both pytest-xdist workers; compiling one costs 10-40 s on a 2-core machine, loading it well under one.
# Tests of the caches themselves run in subprocesses with caches of their own.
_CACHE_ROOT = os.environ.get("AFC_JAX_CACHE_DIR") or os.path.join(tempfile.gettempdir(), "afc-jax-tests")
TEST_JAX_CACHE = os.path.join(_CACHE_ROOT, "tests-jax")
if not jax.config.jax_compilation_cache_dir:
    jax.config.update("jax_compilation_cache_dir", TEST_JAX_CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))


@pytest.fixture(scope="session")
def public_cases():
    return [json.loads(line) for line in (TESTS / "data" / "public.jsonl").read_text().splitlines() if line.strip()]


def key_ours(rep: dict) -> tuple:
    """(first kind, per object, second kind) of an afc_jax report."""
    return (rep["first_kind"]["holds"], tuple(rep["first_kind"]["per_object"]), rep["second_kind"]["holds"])


def key_ref(o: dict) -> tuple:
    """The same of an oracle answer or a reference record of public.jsonl."""
    return (o["first_kind"], tuple(o["per_object"]), o["second_kind"])


def degenerate_family(rng, count: int) -> list[dict]:
    """The paper-like degenerate family: collinear chains with fingers on the axes, mu on the boundary values."""
    from afc_jax import generate as gen

    return [
        gen.random_scene(
            rng,
            int(rng.choice([2, 3])),
            int(rng.integers(1, 5)),
            int(rng.integers(2, 9)),
            degenerate=True,
            mu=float(rng.choice([0.0, 0.5, 1.0])),
        )
        for _ in range(count)
    ]


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """Drop JAX's compiled programs after each test module. The suite compiles several hundred programs in
    one process; XLA's CPU JIT keeps each one's code mapped, and the full suite crashed twice in
    compilation near the same test (a process has at most vm.max_map_count = 65530 mappings here)."""
    yield
    import gc

    import jax

    jax.clear_caches()
    gc.collect()

"""Minimal reproducer of an XLA:CPU deadlock with batched LAPACK calls (jaxlib 0.10.x, small machines).

Mechanism: jaxlib's CPU LAPACK kernels (``lapack_*_ffi``) split a batch with ``jax::ParallelBatchMap``,
which schedules sub-tasks on XLA's intra-op thread pool and then blocks in ``BlockingCounter::Wait``.
When XLA's thunk executor starts as many *independent* batched LAPACK calls of one program as the pool
has threads, each call occupies a pool thread and waits for sub-tasks that can only run on those same,
now all blocked, threads: a thread-pool starvation deadlock (0% CPU, the main thread in
``BlockUntilReady``). The fewer cores, the smaller the pool and the likelier it is.

Run: ``python sweeps/hang_repro.py [--calls K] [--batch B] [--seconds S]``. It repeats one jitted program
holding K independent batched factorisations (SVD, LU inverse, Cholesky, eigh) of B small matrices each
and reports ``hung`` if a call does not return within 20 s (with every thread's stack, by faulthandler),
else ``no hang in N calls``. Exit status 3 on a hang. Afterwards rerun it on a new jaxlib to see whether
the deadlock is still there (jax 0.11.x is said to compile the parallel path out).
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import sys
import threading
import time

import jax
import jax.numpy as jnp


def program(k: int):
    ops = [
        lambda x: jnp.linalg.svd(x, compute_uv=False),
        jnp.linalg.inv,
        lambda x: jnp.linalg.cholesky(x @ jnp.swapaxes(x, 1, 2) + 10 * jnp.eye(x.shape[1])),
        lambda x: jnp.linalg.eigh(x + jnp.swapaxes(x, 1, 2))[0],
    ]

    @jax.jit
    def f(xs):
        return sum(jnp.sum(ops[i % len(ops)](xs[i])) for i in range(k))

    return f


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calls", type=int, default=8, help="independent batched LAPACK calls in the program")
    p.add_argument("--batch", type=int, default=2048, help="matrices per call")
    p.add_argument("--size", type=int, default=12, help="matrix size")
    p.add_argument("--seconds", type=float, default=60.0, help="stop after this long without a hang")
    a = p.parse_args(argv)
    f = program(a.calls)
    key = jax.random.PRNGKey(0)
    xs = jax.random.normal(key, (a.calls, a.batch, a.size, a.size)) + 3 * jnp.eye(a.size)
    done = threading.Event()
    n = 0

    def watchdog():
        last = -1
        while not done.wait(20.0):
            if n == last:
                print(f"hung: call {n + 1} did not return within 20 s; stacks follow", flush=True)
                faulthandler.dump_traceback(all_threads=True)
                os._exit(3)
            last = n

    threading.Thread(target=watchdog, daemon=True).start()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < a.seconds:
        f(xs + n * 1e-9).block_until_ready()
        n += 1
    done.set()
    print(
        f"no hang in {n} calls ({a.calls} independent batched LAPACK calls of {a.batch} "
        f"{a.size}x{a.size} matrices each, jax {jax.__version__}, {os.cpu_count()} CPUs)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Running a sweep's chunks on many devices and many machines (host side).

- Many local devices: ``solve_sharded`` splits a chunk over all local JAX devices with ``jax.shard_map``
  over a one-axis ``Mesh`` (each device runs its own simplex loops on its slice; no communication). Every
  placement is solved by the same operations as on one device, so results are bit-identical.
- Many machines: ``run_chunks_on_dask`` submits one task per missing chunk to a Dask distributed
  scheduler. Each task recomputes its chunk from the spec and writes ``DIR/chunks/chunk_K.npz`` itself
  (atomically: a temporary file, then a rename), so DIR must be a directory that every worker sees at the
  same path (a shared file system). A task whose worker dies is run again by the scheduler (Dask's
  ``distributed.scheduler.allowed-failures``, default 3, plus ``retries`` here for task errors); a chunk
  that is already on disk is skipped, so nothing is computed twice after a restart and nothing is lost.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import jax
import numpy as np


def local_devices() -> list:
    return list(jax.local_devices())


@functools.lru_cache(maxsize=None)
def _sharded_solver(axes, careful, n_dev):
    from jax.sharding import Mesh, PartitionSpec as P

    from .sweep import _solve_chunk_impl

    mesh = Mesh(np.array(local_devices()[:n_dev]), ("d",))

    def body(base, radii, values):
        return _solve_chunk_impl(base, radii, values, axes, careful)

    f = jax.shard_map(body, mesh=mesh, in_specs=(P(), P(), P("d")), out_specs=P("d"), check_vma=False)
    return jax.jit(f)


def solve_sharded(base, radii, values, axes, careful=False, devices: int | None = None) -> dict:
    """``_solve_chunk`` with the chunk's placements split over ``devices`` local devices (default all).
    ``values`` (size, n_axes) is padded to a multiple of the device count; results are cut back."""
    n_dev = devices or len(local_devices())
    size = values.shape[0]
    pad = (-size) % n_dev
    if pad:
        values = np.concatenate([values, np.repeat(values[:1], pad, axis=0)])
    out = _sharded_solver(axes, careful, n_dev)(base, radii, values)
    return {k: v[:size] for k, v in out.items()}


def _dask_task(spec: dict, out: str, k: int, size: int) -> int:
    """One chunk on a worker: skip it if it is on disk, else compute and write it. Returns placements done."""
    from .cli import _enable_compilation_cache
    from .sweep import recompute_chunk

    _enable_compilation_cache()  # a restarted worker reuses the compiled solver
    path = Path(out) / "chunks" / f"chunk_{k:06d}.npz"
    if path.exists():
        return 0
    res = recompute_chunk(spec, k, size)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **res)
    os.replace(tmp, path)
    return int(len(res["undecided"]))


def run_chunks_on_dask(address, spec: dict, out: Path, size: int, missing: list[int], progress=None,
                       retries: int = 3) -> int:
    """Run the ``missing`` chunks as tasks on the Dask scheduler at ``address`` (a string such as
    ``tcp://host:8786``, or a ``distributed.Client``). Returns the placements computed by this run."""
    try:
        from distributed import Client, as_completed
    except ImportError as e:  # pragma: no cover - the extra is not installed
        raise RuntimeError("afc-jax sweep --scheduler needs dask distributed: pip install 'afc-jax[cluster]'") from e
    client = address if isinstance(address, Client) else Client(address)
    try:
        futures = [client.submit(_dask_task, spec, str(out), k, size, key=f"afc-chunk-{k}-{out.name}-{os.getpid()}",
                                 retries=retries, pure=False) for k in missing]
        done = 0
        for fut in as_completed(futures):
            n = fut.result()
            done += n
            if progress:
                progress(n)
        return done
    finally:
        if not isinstance(address, Client):
            client.close()

"""Running a sweep's chunks on many devices and many machines (host side).

- Many local devices: ``solve_sharded`` splits a chunk into one contiguous slice per local JAX device and
  runs the jitted solver on every device at once (one host thread each; no communication). Every
  placement is solved by the same operations as on one device, so results are bit-identical. It is used
  for accelerators only (see ``use_multi_device``): with two host CPU devices (XLA_FLAGS
  --xla_force_host_platform_device_count=2) both this and a single ``jax.shard_map`` over a device mesh
  hung the XLA CPU runtime after a few chunks (jaxlib 0.10.2), so CPU hosts scale out with processes
  (Dask workers) instead. The GPU path could not be run here (no GPU was lent to this task).
- Many machines: ``run_chunks_on_dask`` submits one task per missing chunk to a Dask distributed
  scheduler. Each task recomputes its chunk from the spec and writes ``DIR/chunks/chunk_K.npz`` itself
  (atomically: a temporary file, then a rename), so DIR must be a directory that every worker sees at the
  same path (a shared file system). A task whose worker dies is run again by the scheduler (Dask's
  ``distributed.scheduler.allowed-failures``, default 3, plus ``retries`` here for task errors); a chunk
  that is already on disk is skipped, so nothing is computed twice after a restart and nothing is lost.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np


def local_devices() -> list:
    return list(jax.local_devices())


def use_multi_device() -> bool:
    """Split chunks over the local devices: when there are several and they are accelerators, or when
    ``AFC_JAX_MULTI_DEVICE=1`` (``0`` turns it off)."""
    flag = os.environ.get("AFC_JAX_MULTI_DEVICE")
    if flag is not None:
        return flag == "1" and len(local_devices()) > 1
    return len(local_devices()) > 1 and jax.default_backend() != "cpu"


def solve_sharded(base, radii, values, axes, careful=False, devices: int | None = None) -> dict:
    """``_solve_chunk`` with the chunk's placements split over ``devices`` local devices (default all):
    each device gets one contiguous slice, solved by its own jitted call, all devices at once (one host
    thread per device). Results are concatenated back in order."""
    from concurrent.futures import ThreadPoolExecutor

    from .sweep import _solve_chunk

    devs = local_devices()[: devices or len(local_devices())]
    parts = np.array_split(np.arange(values.shape[0]), len(devs))

    def run(dev, idx):
        if len(idx) == 0:
            return None
        b, r, v = jax.device_put((base, radii, values[idx]), dev)
        return jax.device_get(_solve_chunk(b, r, v, axes, careful=careful))

    with ThreadPoolExecutor(len(devs)) as pool:
        outs = [o for o in pool.map(run, devs, parts) if o is not None]
    return {k: np.concatenate([o[k] for o in outs]) for k in outs[0]}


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
    try:
        client = address if isinstance(address, Client) else Client(address)
    except (OSError, ValueError) as e:  # OSError includes the connection timeout
        raise RuntimeError(f"scheduler {address!r}: cannot connect: {e}") from None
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

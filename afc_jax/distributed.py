"""Running a sweep's chunks on many devices and many machines (host side).

- Many local devices: ``solve_sharded`` shards a chunk's placements over the local JAX devices with
  ``jax.sharding`` (a one-axis ``Mesh``, ``jax.shard_map``, placements split along the axis, the scene
  replicated, no communication), in pieces of 2,048 placements per device. Every placement is solved by
  the same operations as on one device, so results are bit-identical. Used whenever there are several
  local devices (``use_multi_device``). Pieces, because larger device slices (~4,000 placements and up)
  hung the XLA CPU runtime on two forced host CPU devices (jaxlib 0.10.2). The GPU path has not been run
  on a GPU yet.
- Many machines (``afc_jax._dask``): ``run_chunks_on_dask`` submits one task per missing chunk to a Dask distributed
  scheduler. Each task recomputes its chunk from the spec and writes ``DIR/chunks/chunk_K.npz`` itself
  (atomically: a temporary file, then a rename), so DIR must be a directory that every worker sees at the
  same path (a shared file system). A task whose worker dies is run again by the scheduler (Dask's
  ``distributed.scheduler.allowed-failures``, default 3, plus ``retries`` here for task errors); a chunk
  that is already on disk is skipped, so nothing is computed twice after a restart and nothing is lost.
"""

from __future__ import annotations

import functools
import os

import jax
import numpy as np

from ._placement import solve_placements


def local_devices() -> list:
    return list(jax.local_devices())


def use_multi_device() -> bool:
    """Shard chunks over the local devices whenever there are several (GPUs, or host CPU devices made
    with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``); ``AFC_JAX_MULTI_DEVICE=0`` turns it
    off."""
    return os.environ.get("AFC_JAX_MULTI_DEVICE", "1") != "0" and len(local_devices()) > 1


def device_batch() -> int:
    """Placements per device per sharded call: ``AFC_JAX_DEVICE_BATCH`` (a positive integer), else 2048."""
    text = os.environ.get("AFC_JAX_DEVICE_BATCH", "2048")
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"AFC_JAX_DEVICE_BATCH: must be a positive integer (placements per device), got {text!r}")
    return value


@functools.cache
def _sharded_solver(devs: tuple, axes, careful: bool):
    """The chunk solver as one ``jax.shard_map`` over a one-axis mesh of ``devs``: placements split along
    the mesh axis, the scene and its geometry replicated, no communication."""
    from jax.sharding import Mesh, PartitionSpec

    mesh = Mesh(np.array(devs), ("devices",))
    body = functools.partial(solve_placements, axes=axes, careful=careful)
    fn = jax.shard_map(
        body,
        mesh=mesh,
        in_specs=(PartitionSpec(), PartitionSpec(), PartitionSpec("devices")),
        out_specs=PartitionSpec("devices"),
        check_vma=False,
    )
    return mesh, jax.jit(fn)


def solve_sharded(
    base, geo, values, axes, careful=False, devices: int | None = None, per_device: int | None = None
) -> dict:
    """``afc_jax._placement.solve_placements`` with the chunk's placements sharded over ``devices`` local
    devices (default all) with ``jax.sharding``: the chunk is cut into pieces of ``per_device`` placements
    per device (default 2048, or ``AFC_JAX_DEVICE_BATCH``; the last piece padded with its first placement,
    so one shape and one compilation), each piece is one ``shard_map`` call over the device mesh. Every placement is
    solved by the same operations as on one device, so results are bit-identical.

    Why pieces: on two forced host CPU devices (jaxlib 0.10.2) a device slice of about 4,000
    placements or more hung the XLA CPU runtime within a few chunks (with shard_map and with one thread
    per device alike), while slices of 2,048 ran 110,592-placement sweeps to the end every time.
    """
    from jax.sharding import NamedSharding, PartitionSpec

    devs = tuple(local_devices()[: devices or len(local_devices())])
    step = per_device or device_batch()
    mesh, fn = _sharded_solver(devs, axes, bool(careful))
    P = values.shape[0]
    piece = step * len(devs)
    pieces = -(-P // piece)
    padded = np.concatenate([values, np.repeat(values[:1], pieces * piece - P, axis=0)], axis=0)
    rep = NamedSharding(mesh, PartitionSpec())
    split = NamedSharding(mesh, PartitionSpec("devices"))
    b, r = jax.device_put((base, geo), rep)
    outs = []
    for k in range(pieces):
        v = jax.device_put(padded[k * piece : (k + 1) * piece], split)
        outs.append(jax.device_get(fn(b, r, v)))
    return {key: np.concatenate([o[key] for o in outs])[:P] for key in outs[0]}

"""Sweep chunks as tasks on a Dask distributed cluster (the ``cluster`` extra). Each task recomputes its
chunk from the spec and writes the verified chunk file itself, so DIR must be on a file system every
worker sees at the same path; a task whose worker dies is run again elsewhere."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._chunks import recompute_chunk, results
from ._config import enable_compilation_cache
from ._spec import _spec_hash, count_placements, load_spec
from ._store import SweepStore


def _dask_task(spec: dict, out: str, k: int, size: int, digest: str | None = None, part: str | None = None,
               flat=None) -> int:
    """One chunk on a worker: skip it if a verified file is on disk, else compute and write it (the driver
    holds the folder's lock; each worker writes only its own chunks). With ``part`` and ``flat``: chunk k of
    an adaptive sweep's level (the placements at those flat indices). Returns the chunk's placement count.
    The driver submits only chunks missing when the run began, so a file found here was written by an
    earlier attempt of this same task (a worker that died after writing, before its result came back): those
    placements were computed by this run too."""
    enable_compilation_cache()  # a restarted worker reuses the compiled solver
    _, geo, axes, samples, _ = load_spec(spec)
    store = SweepStore(out, digest or _spec_hash(spec))
    keys = results(geo)
    if part is not None:
        store, keys = store.part(part), keys + ("flat",)
        start, stop = k * size, k * size + len(flat)
    else:
        P = count_placements(axes, samples)
        start, stop = k * size, min((k + 1) * size, P)
    got = store.read_chunk(k, start, stop, keys)
    if got is not None and (flat is None or np.array_equal(got["flat"], flat)):
        return stop - start
    res = recompute_chunk(spec, k, size, flat)
    if flat is not None:
        res["flat"] = np.asarray(flat, np.int64)
    store.write_chunk(k, start, stop, res)
    return int(len(res["undecided"]))


def run_chunks_on_dask(
    address,
    spec: dict,
    out: Path,
    size: int,
    missing: list[int],
    progress=None,
    retries: int = 3,
    *,
    digest: str | None = None,
    part: str | None = None,
    flats: dict | None = None,
) -> int:
    """Run the ``missing`` chunks as tasks on the Dask scheduler at ``address`` (a string such as
    ``tcp://host:8786``, or a ``distributed.Client``). Returns the placements computed by this run. For an
    adaptive level: its store ``part`` and ``flats`` (chunk -> flat indices), with the sweep's ``digest``."""
    try:
        from distributed import Client, as_completed
    except ImportError as e:  # pragma: no cover - the extra is not installed
        raise RuntimeError("afc-jax sweep --scheduler needs dask distributed: pip install 'afc-jax[cluster]'") from e
    try:
        client = address if isinstance(address, Client) else Client(address)
    except (OSError, ValueError) as e:  # OSError includes the connection timeout
        raise RuntimeError(f"scheduler {address!r}: cannot connect: {e}") from None
    try:
        futures = [
            client.submit(
                _dask_task,
                spec,
                str(out),
                k,
                size,
                digest,
                part,
                None if flats is None else flats[k],
                key=f"afc-chunk-{part or ''}-{k}-{out.name}-{os.getpid()}",
                retries=retries,
                pure=False,
            )
            for k in missing
        ]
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

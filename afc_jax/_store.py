"""The on-disk store of a sweep: one writer per folder, atomic files, verified chunks.

Layout of ``DIR``: ``.lock`` (held by the process writing DIR), ``spec.json`` (the spec, its hash and the
chunking: written atomically, and only for a validated spec), ``chunks/chunk_NNNNNN.npz`` (the results of
one contiguous range of placements, with a ``_meta`` record: spec hash, chunk index, placement range and a
SHA-256 of the arrays), then ``sweep.npz`` / ``sweep.json`` (written atomically). A chunk that is
truncated, of another spec or range, or whose checksum fails is reported (a :class:`StoreWarning` naming
the file) and computed again.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import uuid
import warnings
import zipfile
from pathlib import Path

import numpy as np


class StoreWarning(UserWarning):
    """A chunk file on disk was unusable and is recomputed."""


class StoreBusy(RuntimeError):
    """Another process holds the sweep folder."""


class StoreConflict(ValueError):
    """The sweep folder holds chunks of another spec."""


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def atomic_write_text(path: Path, text: str) -> None:
    tmp = _tmp_name(path)
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_savez(path: Path, compressed: bool = False, **arrays) -> None:
    tmp = _tmp_name(path)
    with open(tmp, "wb") as f:
        (np.savez_compressed if compressed else np.savez)(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class SweepStore:
    """``DIR`` of one sweep (see the module docstring). Use as a context manager to hold its lock."""

    def __init__(self, out: str | Path, digest: str):
        self.out = Path(out)
        self.digest = digest
        self.chunks = self.out / "chunks"
        self.stamp = self.out / "spec.json"
        self._lock = None

    # -- the writer's lock
    def __enter__(self) -> SweepStore:
        self.chunks.mkdir(parents=True, exist_ok=True)
        fh = open(self.out / ".lock", "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            if e.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise StoreBusy(
                    f"{self.out}: another afc-jax sweep ({holder}) is writing this folder; wait for it "
                    "to finish or use another output folder"
                ) from None
            raise
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}")
        fh.flush()
        self._lock = fh
        return self

    def __exit__(self, *exc) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    # -- the spec stamp
    def chunk_files(self) -> list[Path]:
        return sorted(self.chunks.rglob("chunk_*.npz"))

    def part(self, name: str) -> SweepStore:
        """The chunks of one part of the sweep (an adaptive sweep's level) in ``chunks/NAME/``: the same
        spec hash and checks; the lock stays with this store."""
        sub = SweepStore(self.out, self.digest)
        sub.chunks = self.chunks / name
        sub.chunks.mkdir(parents=True, exist_ok=True)
        return sub

    def resume_chunking(self, size: int) -> int:
        """Check the stamp against this spec; returns the chunk size to use (the one the chunks on disk were
        written with). A folder of another spec is refused if it holds chunks, else taken over."""
        if self.stamp.exists():
            try:
                old = json.loads(self.stamp.read_text())
            except (OSError, ValueError):
                old = {}
            if old.get("hash") != self.digest:
                if self.chunk_files():
                    raise StoreConflict(
                        f"{self.out}: holds chunks of a different spec; use another output folder or remove it"
                    )
            elif isinstance(old.get("chunk"), int) and old["chunk"] > 0:
                return int(old["chunk"])
        return size

    def write_stamp(self, spec: dict, size: int) -> None:
        atomic_write_text(self.stamp, json.dumps({"hash": self.digest, "chunk": size, "spec": spec}, indent=1))

    # -- chunks
    def chunk_path(self, k: int) -> Path:
        return self.chunks / f"chunk_{k:06d}.npz"

    def write_chunk(self, k: int, start: int, stop: int, arrays: dict) -> None:
        meta = {"spec": self.digest, "chunk": k, "start": start, "stop": stop, "sha256": checksum(arrays)}
        atomic_savez(self.chunk_path(k), **arrays, _meta=np.array(json.dumps(meta)))

    def read_chunk(self, k: int, start: int, stop: int, keys) -> dict | None:
        """The arrays of chunk k if its file is complete and verified, else None (with a warning when a file
        was there but unusable; the file is then removed so that it is recomputed)."""
        path = self.chunk_path(k)
        if not path.exists():
            return None
        why = None
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {key: z[key] for key in z.files if key != "_meta"}
                meta = json.loads(str(z["_meta"])) if "_meta" in z.files else None
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
            why = f"cannot be read ({type(e).__name__}: {e})"
        else:
            if meta is None:
                why = "has no _meta record"
            elif meta.get("spec") != self.digest:
                why = "belongs to another spec"
            elif (meta.get("chunk"), meta.get("start"), meta.get("stop")) != (k, start, stop):
                why = (
                    f"holds chunk {meta.get('chunk')} (placements {meta.get('start')}..{meta.get('stop')}), "
                    f"not chunk {k} ({start}..{stop})"
                )
            elif meta.get("sha256") != checksum(arrays):
                why = "fails its checksum"
            elif set(keys) - set(arrays) or any(len(arrays[key]) != stop - start for key in keys):
                why = "does not hold the expected arrays"
        if why is None:
            return arrays
        warnings.warn(f"{path} {why}: computing it again", StoreWarning, stacklevel=3)
        try:
            path.unlink()
        except OSError:
            pass
        return None

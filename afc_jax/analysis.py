"""Host-side driver: analyse a list of scenes of any sizes in a few jitted calls, and report.

Scenes are grouped by bucketed shape (``_scene.group``), padded, and sent through
:func:`afc_jax.analyse_batch` in fixed-size chunks (so each shape compiles once).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import jax
import numpy as np

from ._afc import AFCResult, analyse_batch
from ._lp import STATUS_NAMES
from ._scene import Scene, bucket_size, group, pack

CHUNK_SCENES = 2048

_PER_OBJECT = ("first_per_object", "first_per_object_decided", "quality_first_per_object", "z_first", "status_first")


def _chunk_size(n: int, chunk_scenes: int) -> int:
    """Batch size for a group of n scenes: a power of two up to ``chunk_scenes`` (few shapes, little padding)."""
    b = 16
    while b < n and b < chunk_scenes:
        b *= 2
    return min(b, chunk_scenes)


def _rows(res: AFCResult, part: list[int], scenes) -> list[dict]:
    """Per-scene dicts of Python values from a batch result (padding removed)."""
    fields = {name: np.asarray(getattr(res, name)).tolist() for name in res.__dataclass_fields__}
    rows = []
    for b, k in enumerate(part):
        row = {name: v[b] for name, v in fields.items()}
        m = scenes[k].m
        for name in _PER_OBJECT:
            row[name] = row[name][:m]
        rows.append(row)
    return rows


def _undecided(row: dict) -> int:
    """Number of programs of a scene that ended MAX_ITER or NUMERICAL."""
    return sum(c not in (0, 1) for zs in row["status_first"] for c in zs) + \
        sum(c not in (0, 1) for c in row["status_second"])


class Analyser:
    """Streaming driver: ``add`` scenes as they are read, ``finish`` for their rows in input order.

    Scenes are buffered by bucketed shape and solved in chunks of ``chunk_scenes`` (dispatch is
    asynchronous, so packing the next chunk overlaps the solve of the last). With ``eager=True`` a full
    buffer is solved as soon as it fills, so that a caller reading a huge file holds at most a few chunks
    of results in flight. Leftover buffers are merged into few shapes (``_scene.group``) at the end. Scenes with
    a program that ended ``MAX_ITER`` or ``NUMERICAL`` are run again with the LP engine's careful
    settings; what is still undecided then is reported as undecided.
    """

    def __init__(self, *, chunk_scenes: int = CHUNK_SCENES, progress: Callable[[int], None] | None = None,
                 eager: bool = False):
        self.eager = eager
        self.chunk_scenes = chunk_scenes
        self.progress = progress
        self.scenes: list[Scene] = []
        self.buffers: dict[tuple, list[int]] = {}
        self.pending: list[tuple[list[int], AFCResult, bool]] = []
        self.done: list[tuple[list[int], list[dict]]] = []

    def _collect_one(self) -> None:
        part, res, careful = self.pending.pop(0)
        self.done.append((part, _rows(jax.device_get(res), part, self.scenes)))
        if self.progress is not None and not careful:
            self.progress(len(part))

    def _submit(self, key, part, careful=False):
        _, _, M, F, C = key
        bs = _chunk_size(len(part), self.chunk_scenes)
        chunk = [self.scenes[k] for k in part]
        chunk += [chunk[0]] * (bs - len(chunk))  # pad the batch with copies: same shape every call
        # dispatch is asynchronous: the next chunk is packed while this one is solved
        self.pending.append((part, analyse_batch(pack(chunk, M=M, F=F, C=C), careful=careful), careful))
        if len(self.pending) > 1:
            self._collect_one()

    def add(self, scene: Scene) -> int:
        k = len(self.scenes)
        self.scenes.append(scene)
        key = (scene.dim, scene.edges_per_contact, bucket_size(scene.m), bucket_size(scene.n), bucket_size(scene.r))
        buf = self.buffers.setdefault(key, [])
        buf.append(k)
        if self.eager and len(buf) >= self.chunk_scenes:
            self._submit(key, buf)
            self.buffers[key] = []
        return k

    def _drain(self, out: list) -> list[int]:
        unconverged = []
        while self.pending:
            self._collect_one()
        for part, rows in self.done:
            for k, row in zip(part, rows):
                bad = _undecided(row)
                if out[k] is not None and bad >= _undecided(out[k]):
                    continue  # a careful re-run that did no better keeps the first answer
                out[k] = row
                if bad:
                    unconverged.append(k)
        self.done = []
        return unconverged

    def _submit_grouped(self, idx: list[int], careful: bool) -> None:
        for key, members in group([self.scenes[k] for k in idx]).items():
            members = [idx[j] for j in members]
            for start in range(0, len(members), self.chunk_scenes):
                self._submit(key, members[start:start + self.chunk_scenes], careful)

    def finish(self) -> list[dict]:
        leftovers = [k for buf in self.buffers.values() for k in buf]
        self.buffers = {}
        self._submit_grouped(sorted(leftovers), careful=False)
        out: list[dict | None] = [None] * len(self.scenes)
        retry = self._drain(out)
        if retry:
            self._submit_grouped(sorted(retry), careful=True)
            self._drain(out)
        return out  # type: ignore[return-value]


def analyse_arrays(scenes: Sequence[Scene], *, chunk_scenes: int = CHUNK_SCENES,
                   progress: Callable[[int], None] | None = None) -> list[dict]:
    """Analyse scenes; return, per scene, a dict of Python values (the fields of :class:`AFCResult`,
    unpadded). ``progress(k)`` is called with the number of scenes finished in each chunk."""
    an = Analyser(chunk_scenes=chunk_scenes, progress=progress)
    for s in scenes:
        an.add(s)
    return an.finish()


def _verdict(holds: bool, decided: bool) -> bool | None:
    return holds if decided else None


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def necessary_conditions(scene: Scene, rank_DB: int, rank_DO: int) -> dict:
    """The paper's counting conditions, eqs (16)-(20), and the uniqueness condition (9)."""
    m, n, r = scene.m, scene.n, scene.r
    q, c = (3, 2) if scene.dim == 2 else (6, 3)
    if scene.dim == 2:
        fk = {"bound": "n >= 2 (eq 17)", "holds": n >= 2}
        sk = {"bound": f"n > (3m - 2r)/2 = {(3 * m - 2 * r) / 2:g} (eq 20)", "holds": 2 * n > 3 * m - 2 * r}
    else:
        fk = {"bound": "n >= 3 (eq 16)", "holds": n >= 3}
        sk = {"bound": f"n > 2m - r = {2 * m - r} (eq 19)", "holds": n > 2 * m - r}
    return {
        "first_kind_fingers": fk,
        "second_kind_rank_DB": {"bound": f"rank D_B = qm = {q * m} (eq 18)", "holds": rank_DB == q * m},
        "second_kind_fingers": sk,
        "unique_object_forces": {"bound": f"rank D_O = cr = {c * r} (eq 9)", "holds": rank_DO == c * r},
    }


def report(scene: Scene, row: dict, *, details: bool = False) -> dict:
    """JSON-ready verdicts for one scene (the ``afc-jax check --json`` record, without file/index)."""
    per_obj = [_verdict(h, d) for h, d in zip(row["first_per_object"], row["first_per_object_decided"])]
    first = {"holds": _verdict(row["first_kind"], row["first_decided"]), "per_object": per_obj,
             "quality": row["quality_first"], "quality_per_object": row["quality_first_per_object"]}
    second = {"holds": _verdict(row["second_kind"], row["second_decided"]), "quality": row["quality_second"]}
    rank_DB, rank_DO = row["rank_DB"], row["rank_DO"]
    out = {"dim": scene.dim, "m": scene.m, "n": scene.n, "r": scene.r,
           "first_kind": first, "second_kind": second, "rank_DB": rank_DB, "rank_DO": rank_DO,
           "necessary": necessary_conditions(scene, rank_DB, rank_DO)}
    codes = {c for zs in row["status_first"] for c in zs} | set(row["status_second"])
    bad = sorted(STATUS_NAMES[c] for c in codes if c not in (0, 1))
    if bad:
        out["lp_warning"] = ("some linear programs did not converge (" + ", ".join(bad)
                             + "); verdicts that depend on them are null")
    if details:
        out["z_first"] = [[_finite(v) for v in zs] for zs in row["z_first"]]
        out["z_second"] = [_finite(v) for v in row["z_second"]]
        out["lp_iterations"] = row["iterations"]
    return out


def analyse(scenes: Sequence[Scene], *, details: bool = False, chunk_scenes: int = CHUNK_SCENES,
            progress: Callable[[int], None] | None = None) -> list[dict]:
    """Verdicts for a list of validated scenes, as JSON-ready dicts (see :func:`report`)."""
    rows = analyse_arrays(scenes, chunk_scenes=chunk_scenes, progress=progress)
    return [report(s, r, details=details) for s, r in zip(scenes, rows)]


def check(scene_json: dict, **kw) -> dict:
    """Validate and analyse one scene given as a JSON dict (the note's format)."""
    from ._scene import parse_scene

    return analyse([parse_scene(scene_json)], **kw)[0]

"""Host-side driver: analyse a list of scenes of any sizes in a few jitted calls, and report.

Scenes are grouped by bucketed shape (``_scene.group``), padded, and sent through
:func:`afc_jax.analyse_batch` in fixed-size chunks (so each shape compiles once).
"""

from __future__ import annotations

import functools
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import numpy as np

from ._afc import AFCResult, analyse_batch_impl
from ._compiled import ShapeCache, held_or_pending, load_in_background, store as _compiled_store
from ._config import float64, host_threads, map_in_threads
from ._distance import distance
from ._contacts import call_scenes, model_sizes
from ._driver import CAREFUL, FAST, ORDINARY, solve_with_careful_rerun
from ._lp import OPTIMAL, Status, unfinished
from ._scene import (
    Scene,
    SceneError,
    blank_batch,
    group,
    pack,
    parse_scene,
    plain_scenes,
    program_bytes,
    solve_seconds,
    split_kinds,
)

CHUNK_SCENES = 4096
_analyse_job = ShapeCache(analyse_batch_impl, "analyse", exportable=True)
_distance_job = ShapeCache(
    lambda b, need, careful, split_kinds: distance(
        b, differentiable=False, careful=careful, need=need, split_kinds=split_kinds
    ),
    "distance",
    exportable=True,
)

_PER_OBJECT = ("first_per_object", "first_per_object_decided", "quality_first_per_object", "z_first", "status_first")


BATCH_BYTES = 2**29  # memory of the programs of one batch, about (a huge scene is solved alone)


def _chunk_size(n: int, chunk_scenes: int, per_scene_bytes: int = 0) -> int:
    """Batch size for a group of n scenes: a power of two up to ``chunk_scenes`` (few shapes, little
    padding), and small enough that the batch's programs fit in BATCH_BYTES."""
    cap = max(1, min(chunk_scenes, BATCH_BYTES // max(per_scene_bytes, 1)))
    b = 16 if cap >= 16 else 1
    while b < n and b < cap:
        b *= 2
    return min(b, cap)


MAX_ANTICIPATED = 8  # shapes ``Analyser.anticipate`` loads at most (of the 16 that ``_compiled`` holds)


class _Sizes(NamedTuple):
    """What the chunk plan needs of a scene (``_scene.group``, ``split_kinds``, ``program_bytes``)."""

    dim: int
    edges_per_contact: int
    m: int
    n: int
    r: int


def _plan(
    scenes: Sequence, threads: int, chunk_scenes: int, singles: bool = False
) -> list[tuple[tuple, list[int], int, bool]]:
    """``(key, part, size, split)`` per chunk of ``scenes`` (anything with dim, edges_per_contact, m, n, r):
    grouped by padded shape ``key`` (``_scene.group``), each group in chunks of one ``size`` (``part``: the
    positions of the chunk's scenes, at most ``size``), so that each shape is traced and compiled once: a
    power of two from 16 for small groups (few sizes across calls), else equal chunks, a multiple of the
    threads in number and of 16 scenes in size; with ``singles``, a group of fewer than 16 scenes in chunks
    of one scene (a re-run pass: one shape whatever the count, and no copies solved for padding).
    ``split``: whether the group solves its two kinds apart (``_scene.split_kinds``)."""
    out = []
    groups = group(scenes)
    # the most work first: its chunks keep both cores busy while the next shapes are loaded or compiled
    # in the calling thread (a small shape first left the pool idle, waiting for the next shape's load)
    for key in sorted(groups, key=lambda k: -len(groups[k]) * solve_seconds(k)):
        members = groups[key]
        dim, h, M, F, C = key
        split = split_kinds(key, [scenes[k] for k in members])
        per = program_bytes(dim, M, F, C, h)
        # at most the scenes whose tableaux fit the cache (``_contacts.call_scenes``)
        chunk_cap = min(chunk_scenes, call_scenes(*key))
        n, cap = len(members), max(1, min(chunk_cap, BATCH_BYTES // max(per, 1)))
        if singles and n < 16:
            step = 1
        elif n < 512:  # one chunk (a power of two) unless memory says otherwise, then chunks of one
            # size: a second shape to compile would cost more than the second thread saves
            step = _chunk_size(n, chunk_cap, per)
        else:
            k = threads * -(-(-(-n // cap)) // threads)  # a multiple of the threads
            step = min(cap, -(-(-(-n // k)) // 16) * 16)
        for start in range(0, n, step):
            out.append((key, members[start : start + step], step, split))
    return out


def _stored_loads(plan: list, kw: dict) -> list[tuple[tuple, Callable[[], bool]]]:
    """``((key, size, split), load)`` for the first ``MAX_ANTICIPATED`` shapes of a :func:`_plan` whose
    analysis executable (LP settings ``kw``) the program store keeps (``ShapeCache.loader``)."""
    out = []
    for item in list(dict.fromkeys((key, size, split) for key, _, size, split in plan))[:MAX_ANTICIPATED]:
        (dim, h, M, F, C), size, split = item
        load = _analyse_job.loader(blank_batch(dim, h, size, M, F, C), split_kinds=split, **kw)
        if load is not None:
            out.append((item, load))
    return out


_SUMMARY = (
    "first_per_object",
    "first_per_object_decided",
    "first_kind",
    "first_decided",
    "second_kind",
    "second_decided",
    "quality_first_per_object",
    "quality_first",
    "quality_second",
    "quality_first_unitless",
    "quality_second_unitless",
    "rank_DB",
    "rank_DO",
)
_DETAILS = ("z_first", "z_second", "status_first", "status_second", "iterations")


def _rows(res: AFCResult, part: list[int], scenes, details: bool = True, quality: bool = True) -> list[dict]:
    """Per-scene dicts of Python values from a batch result (padding removed). Without ``details`` only
    the fields a report needs are converted (the per-direction arrays are the costly part), plus the
    LP status codes of scenes with an unfinished program. ``undecided`` counts those programs. Without
    ``quality`` (verdicts only) the quality fields are None."""
    st1, st2 = np.asarray(res.status_first), np.asarray(res.status_second)
    undecided = (unfinished(st1).sum(axis=(1, 2)) + unfinished(st2).sum(axis=1)).tolist()
    need1, need2 = st1 != int(OPTIMAL), st2 != int(OPTIMAL)  # once per batch (an IntEnum per scene: 19 us)
    names = _SUMMARY + (_DETAILS if details else ())
    if not quality:
        names = tuple(name for name in names if not name.startswith("quality_"))
    per_object = [name for name in _PER_OBJECT if name in names]
    fields = {name: np.asarray(getattr(res, name)).tolist() for name in names}
    if not quality:
        fields.update({name: [None] * len(part) for name in _SUMMARY if name.startswith("quality_")})
        fields["quality_first_per_object"] = [[None] * scenes[k].m for k in part]
    rows = []
    for b, k in enumerate(part):
        row = {name: v[b] for name, v in fields.items()}
        row["undecided"] = undecided[b]
        if undecided[b] and not details:
            row["status_first"], row["status_second"] = st1[b].tolist(), st2[b].tolist()
        row["_need"] = (need1[b], need2[b])  # for the distances; removed by finish
        m = scenes[k].m
        for name in per_object:
            row[name] = row[name][:m]
        rows.append(row)
    return rows


class Analyser:
    """Driver: ``add`` scenes as they are read, ``finish`` for their rows in input order.

    At ``finish`` the scenes are grouped into few padded shapes (``_scene.group``) and solved in chunks
    of at most ``chunk_scenes`` (``_batches``), ``threads`` chunks at a time (without details or distances,
    without the LP engine's in-call spare re-solve). Scenes with a program that ended ``MAX_ITER`` or
    ``NUMERICAL`` are regrouped and run again (with it, where the first pass went without), then with the
    careful settings (``afc_jax._driver``); what is still undecided then is reported as undecided.
    After :meth:`anticipate` (the CLI), each planned chunk is solved in the background as soon as its
    last scene is added, while the caller reads the rest (call :meth:`skip` for a record that is not a
    scene); ``finish`` then solves only what is left.
    """

    def __init__(
        self,
        *,
        chunk_scenes: int = CHUNK_SCENES,
        progress: Callable[[int], None] | None = None,
        details: bool = True,
        distances: bool = True,
        threads: int | None = None,
        quality: bool = True,
    ):
        if threads is not None and (type(threads) is not int or threads < 1):
            raise ValueError(f"threads: must be a positive integer, got {threads!r}")
        _check_quality(quality, details, distances)
        self.threads = host_threads() if threads is None else threads
        self.details = details
        self.distances = distances
        self.quality = quality
        # verdicts only: each program's q + 1 positively spanning directions instead of its 2q
        # (``analyse_batch_impl(spanning=True)``); passed only when set, so that the default keeps one key
        self._span = {} if quality else {"spanning": True}
        # every direction's value where the rows show them (details); else each program stops at its first
        # infeasible direction (the verdicts and Q are the same) and the distances solve the directions it
        # left (``SKIPPED``) with those it found infeasible: a feasible one has distance 0 either way
        self._all = details
        # Without details, a first pass without the in-call spare re-solve (``afc_jax._driver.FAST``): its
        # compiled program is a third smaller and loads faster, and stopping at the first infeasible
        # direction leaves almost nothing unfinished (no scene of the benchmark's files). Solving every
        # direction leaves more (14 of its 2,555 3D scenes), and a re-run pass for them cost more than it saved.
        self._levels = (ORDINARY, CAREFUL) if self._all else (FAST, ORDINARY, CAREFUL)
        self.chunk_scenes = chunk_scenes
        self.progress = progress
        self.scenes: list[Scene] = []
        self._preloads: list[threading.Thread] = []
        # the first pass's chunk shape of each scene, ``(key, size, split)``: the distances solve the failing
        # scenes at these shapes, whose executables start loading as soon as a chunk shows a failing scene
        self._shape_of: dict[int, tuple] = {}
        self._distance_loads: dict[tuple, threading.Thread | None] = {}
        # chunks solved while the rest is read (``anticipate``, then ``add`` and ``skip``): the chunks planned
        # from the sizes, by the record position of their last scene; per record position, its scene's index
        # (None: not a scene); the chunks started, as (part, shape, future)
        self._ahead: dict[int, list[tuple]] = {}
        self._record_scene: list[int | None] = []
        self._started: list[tuple] = []
        self._pool: ThreadPoolExecutor | None = None
        self._solving: threading.Semaphore | None = None

    def add(self, scene: Scene) -> int:
        self.scenes.append(scene)
        self._advance(len(self.scenes) - 1)
        return len(self.scenes) - 1

    def skip(self) -> None:
        """Count a record that is not a scene (an invalid one), so that the records stay in step with the
        sizes given to :meth:`anticipate`."""
        self._advance(None)

    def _advance(self, k: int | None) -> None:
        """The next record is scene ``k`` (None: not a scene); start the chunks of the plan it completes."""
        self._record_scene.append(k)
        for chunk in self._ahead.pop(len(self._record_scene) - 1, ()):
            self._start(*chunk)

    def _start(self, key: tuple, records: list[int], sizes: list[tuple], size: int, split: bool) -> None:
        """Solve a planned chunk (its scenes' record positions and the sizes it was planned with) in the
        background now, at its planned shape, with the records that are the scenes it was planned for: a
        record found invalid is left out (its slot padded), and one with other sizes than its JSON gave is
        left to ``finish`` (a chunk left to ``finish`` whole was planned again there, often at a shape not
        loaded: a file of 20,000 scenes with one bad one compiled a new shape in its first run)."""
        part = [self._record_scene[p] for p in records]
        part = [k for k, want in zip(part, sizes) if k is not None and _sizes_of(self.scenes[k]) == want]
        if not part:
            return
        part, batch = self._chunk(part, key, size)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="afc-jax-ahead")
            # one thread fewer than the cores solves while the main thread reads (the reading is the longer
            # part, and with all cores solving it ran slower: line3 file, 2 cores, 5.53-5.57 s against
            # 5.75-6.44 s); ``finish`` lets the last one in for the chunks still queued
            self._solving = threading.Semaphore(max(1, self.threads - 1))
        level = self._levels[0]
        kw = dict(level, all_directions=self._all or level["careful"], split_kinds=split, **self._span)
        future = self._pool.submit(_solve_if_held, batch, kw, self._solving)
        self._started.append((part, (key, size, split), future))

    def _batches(self, idx: list[int], plan: list | None = None, record: bool = False):
        """``(part, batch, split)`` for ``scenes[idx]``, in the chunks of their :func:`_plan` (made here unless
        given; each chunk's last slots padded with its first scene: one shape per group). ``record``: keep
        each scene's chunk shape."""
        if plan is None:
            plan = _plan([self.scenes[k] for k in idx], self.threads, self.chunk_scenes)
        for key, part, size, split in plan:
            part = [idx[j] for j in part]
            if record:
                for k in part:
                    self._shape_of[k] = (key, size, split)
            yield (*self._chunk(part, key, size), split)

    def _chunk(self, part: list[int], key: tuple, size: int):
        """``(part, batch)``: ``scenes[part]`` packed at shape ``key``, padded to ``size`` with its first scene."""
        dim, h, M, F, C = key
        chunk = [self.scenes[j] for j in part]
        chunk += [chunk[0]] * (size - len(part))  # same shape
        return part, pack(chunk, M=M, F=F, C=C, H=h)

    def _distance_batches(self, idx: list[int]):
        """``(part, batch, split)`` for the distances of ``scenes[idx]``: grouped by their first-pass chunk
        shape and packed densely in chunks of that shape (so its executable can be loaded ahead:
        ``_anticipate_distances``), the most work first."""
        by: dict[tuple, list[int]] = {}
        for k in idx:
            by.setdefault(self._shape_of[k], []).append(k)
        for (key, size, split), members in sorted(by.items(), key=lambda kv: -len(kv[1]) * solve_seconds(kv[0][0])):
            for start in range(0, len(members), size):
                yield (*self._chunk(members[start : start + size], key, size), split)

    def _anticipate_distances(self, shape: tuple) -> None:
        """Start loading, in a background thread, the stored distance executable of a first-pass chunk
        ``shape`` (``(key, size, split)``) once one of its scenes fails a kind (nothing where none is kept)."""
        if shape in self._distance_loads or _compiled_store() is None:
            return
        (dim, h, M, F, C), size, split = shape
        blank = blank_batch(dim, h, size, M, F, C)
        load = _distance_job.loader(blank, _needed_directions([], [], blank), careful=False, split_kinds=split)
        self._distance_loads[shape] = None if load is None else load_in_background([load], "afc-jax-preload-distance")

    def anticipate(self, sizes: Sequence[tuple | None]) -> list[threading.Thread]:
        """Start loading, in background threads (two where the analysis has two or more), the stored
        executables of the shapes that scenes of these ``(dim, edges_per_contact, m, n, r)`` sizes will need
        (None: not known before the scene is validated), so that the loads (0.25-1 s a shape) overlap each
        other and the reading and validation that follows (a load releases the GIL). Returns the threads.
        Nothing is traced or compiled: a shape without a stored executable, or one not needed after all (a
        scene that turns out to be invalid can change the chunks), costs at most a load. For the CLI, which
        knows every scene's sizes from its JSON before validating them."""
        known = [_Sizes(*s) for s in sizes if s is not None]
        if not known or _compiled_store() is None:
            return []
        plan = _plan(known, self.threads, self.chunk_scenes)
        with jax.enable_x64(True):  # as ``finish`` runs
            stored = _stored_loads(plan, dict(self._levels[0], all_directions=self._all, **self._span))
        loads, held = [load for _, load in stored], {item for item, _ in stored}
        if not loads:
            return []
        # the chunks of the shapes being loaded are solved as soon as their scenes are read (``_start``)
        records = [p for p, s in enumerate(sizes) if s is not None]
        for key, part, size, split in plan:
            if (key, size, split) in held:
                chunk = (key, [records[j] for j in part], [tuple(known[j]) for j in part], size, split)
                self._ahead.setdefault(records[part[-1]], []).append(chunk)

        return self._load_in_background(loads)

    def _load_in_background(self, loads: list) -> list[threading.Thread]:
        """``loads`` (of ``ShapeCache.loader``, in the order needed) in two background threads that take them
        in turn (one where the analysis has one thread): loads overlap (``_compiled._Gate``)."""
        lanes = max(1, min(2, self.threads, len(loads)))
        threads = [load_in_background(loads[k::lanes]) for k in range(lanes)]
        self._preloads += threads
        return threads

    def _load_ahead(self, plan: list, kw: dict) -> None:
        """Start loading the stored executables of a pass's shapes that are neither held nor being loaded,
        in the background (``_load_in_background``): the re-run passes' shapes (``afc_jax._driver``) loaded
        one by one in the main thread before (0.3-0.9 s each for large 3D shapes; a file of 500 large
        scenes with ten values of ``friction_edges`` loaded 14 of them). At most ``MAX_ANTICIPATED``, so
        that none evicts another before it is used."""
        if _compiled_store() is None:
            return
        loads = [load for _, load in _stored_loads(plan, kw) if not held_or_pending(load.key)]
        if loads:
            self._load_in_background(loads)

    def _solve(self, idx: np.ndarray, level) -> list[dict]:
        """Rows of ``scenes[idx]``, in that order (batches solved ``threads`` at a time), with the LP
        settings ``level`` (``afc_jax._driver``)."""
        out: list = [None] * len(idx)
        pos = {int(k): j for j, k in enumerate(idx)}
        kw = dict(level, all_directions=self._all or level["careful"], **self._span)
        solve = lambda pb: (pb[0], jax.device_get(_analyse_job(pb[1], split_kinds=pb[2], **kw)))  # noqa: E731
        prepare = lambda pb: _analyse_job.prepare(pb[1], split_kinds=pb[2], **kw)  # noqa: E731
        first = level is self._levels[0]

        def take(part, res):
            rows = _rows(res, part, self.scenes, self.details, self.quality)
            for k, row in zip(part, rows):
                out[pos[k]] = row
            if first and self.distances and not all(r["first_kind"] and r["second_kind"] for r in rows):
                self._anticipate_distances(self._shape_of[part[0]])
            if self.progress is not None and first:
                self.progress(len(part))

        rest = [int(k) for k in idx]
        if first and self._started:  # the chunks solved while the scenes were read
            self._solving.release()  # the reading is over: every thread of the pool solves what is queued
            done = set()
            for part, shape, future in self._started:
                res = future.result()
                if res is None:  # its shape was not loaded after all: solved below
                    continue
                for k in part:
                    self._shape_of[k] = shape
                take(part, res)
                done.update(part)
            self._started = []
            rest = [k for k in rest if k not in done]
        # a re-run pass (``afc_jax._driver``) has a few scenes of each shape: in chunks of 16 every empty slot
        # (a copy of a scene) solved its programs again (a file of 500 large scenes spent 7 s of its 15 on
        # ten scenes' careful re-run); a scene at a time is one shape whatever the count (chunks of a power
        # of two from 1 compiled up to four shapes where 16 compiled one: 112 against 98 s cold)
        plan = _plan([self.scenes[k] for k in rest], self.threads, self.chunk_scenes, singles=not first)
        self._load_ahead(plan, kw)
        batches = self._batches(rest, plan, record=first)
        for part, res in map_in_threads(solve, batches, self.threads, key=_shape_key, prepare=prepare):
            take(part, res)
        return out

    def _distances(self, out: list[dict]) -> None:
        """Distances to AFC (``afc_jax._distance``) of the scenes where a kind fails; 0 where it holds."""
        for row in out:
            row["distance_first_per_object"] = [0.0] * len(row["first_per_object"])
            row["distance_first"] = row["distance_second"] = 0.0
        idx = [k for k, row in enumerate(out) if not (row["first_kind"] and row["second_kind"])]

        def solve(pb):
            part, batch, split = pb
            need = _needed_directions(out, part, batch)
            d = jax.device_get(_distance_job(batch, need, careful=False, split_kinds=split))
            if not np.all(d.converged[: len(part)]):
                again = jax.device_get(_distance_job(batch, need, careful=True, split_kinds=split))
                d = jax.tree_util.tree_map(
                    lambda a, b: np.where(np.reshape(d.converged, (-1,) + (1,) * (a.ndim - 1)), a, b), d, again
                )
            return part, d

        def prepare(pb):
            part, batch, split = pb
            _distance_job.prepare(batch, _needed_directions(out, part, batch), careful=False, split_kinds=split)

        batches = self._distance_batches(idx)
        for part, d in map_in_threads(solve, batches, self.threads, key=_shape_key, prepare=prepare):
            for b, k in enumerate(part):
                row, m = out[k], self.scenes[k].m
                if not d.converged[b]:  # still unfinished: no distance rather than a wrong one
                    row["distance_first"] = row["distance_second"] = None
                    row["distance_first_per_object"] = [None] * m
                    continue
                # the LP verdict is the truth: where a kind holds its distance is 0 (only the directions
                # the analysis did not find feasible were solved; the others have D_k = 0 exactly)
                per = np.where(row["first_per_object"], 0.0, np.asarray(d.first_per_object[b, :m]))
                row["distance_first_per_object"] = per.tolist()
                row["distance_first"] = 0.0 if row["first_kind"] else float(d.first[b])
                row["distance_second"] = 0.0 if row["second_kind"] else float(d.second[b])

    @float64
    def finish(self) -> list[dict]:
        out = solve_with_careful_rerun(
            self._solve, len(self.scenes), lambda rows: [r["undecided"] for r in rows], self._levels
        )
        if self.distances:
            self._distances(out)
        for row in out:
            row.pop("_need", None)
        for thread in [*self._preloads, *self._distance_loads.values()]:
            if thread is not None:  # done by now (loads of shapes not needed after all)
                thread.join()
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        return out


def _check_quality(quality: bool, details: bool, distances: bool) -> None:
    """``quality=False`` (verdicts only) solves other directions than Q, the details and the distances need."""
    if not quality and details:
        raise ValueError("details: the per-direction values need quality=True (quality=False solves other directions)")
    if not quality and distances:
        raise ValueError("distances: the distances to AFC need quality=True (pass distances=False for verdicts only)")


def analyse_arrays(
    scenes: Sequence[Scene],
    *,
    chunk_scenes: int = CHUNK_SCENES,
    details: bool = True,
    progress: Callable[[int], None] | None = None,
    distances: bool = True,
    threads: int | None = None,
    quality: bool = True,
) -> list[dict]:
    """Analyse scenes; return, per scene, a dict of Python values (the fields of :class:`AFCResult`,
    unpadded; without ``details`` not the per-direction ones; with ``distances`` the distances to AFC;
    without ``quality`` the verdicts only, quality fields None). ``progress(k)`` is called with the number of
    scenes finished in each chunk."""
    an = Analyser(chunk_scenes=chunk_scenes, progress=progress, details=details, distances=distances, threads=threads,
                  quality=quality)  # fmt: skip
    for s in scenes:
        an.add(s)
    return an.finish()


def _sizes_of(scene: Scene) -> tuple[int, int, int, int, int]:
    """``(dim, edges_per_contact, m, n, r)``, as ``_scene.scene_sizes`` reads them off a scene's JSON."""
    return scene.dim, scene.edges_per_contact, scene.m, scene.n, scene.r


def _solve_if_held(batch, kw: dict, solving: threading.Semaphore):
    """The first pass's analysis of one chunk in a worker thread (in float64, like ``finish``; while one of
    the ``solving`` permits is held), or None where its shape's program is not held or loaded (it is then
    solved in ``finish``: never compiled here)."""
    with solving, jax.enable_x64(True):
        res = _analyse_job.call_if_held(batch, **kw)
        return None if res is None else jax.device_get(res)


def _shape_key(part_batch) -> tuple:
    """The compiled shape a (part, batch, split) item of ``Analyser._batches`` needs."""
    batch = part_batch[1]
    shape = (batch.dim, batch.friction_edges, batch.masses.shape, batch.finger_mu.shape, batch.contact_mu.shape)
    return shape + (part_batch[2],)


def _needed_directions(rows: list[dict], part: list[int], batch) -> tuple[np.ndarray, np.ndarray]:
    """The directions of a distance batch whose program was not found feasible (``distance``'s ``need``):
    (B, M, 2q) and (B, 2q); padded objects and the chunk's padding scenes need none."""
    B, M = batch.masses.shape
    nd = 2 * model_sizes(batch.dim, batch.friction_edges)[0]
    first, second = np.zeros((B, M, nd), bool), np.zeros((B, nd), bool)
    for b, k in enumerate(part):
        n1, n2 = rows[k]["_need"]
        m = min(M, len(n1))
        first[b, :m] = n1[:m]
        second[b] = n2
    return first, second


def _verdict(holds: bool, decided: bool) -> bool | None:
    return holds if decided else None


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def necessary_conditions(scene: Scene, rank_DB: int, rank_DO: int) -> dict:
    """The paper's counting conditions, eqs (16)-(20), and the uniqueness condition (9)."""
    return _necessary(scene.dim, scene.friction_edges, scene.m, scene.n, scene.r, rank_DB, rank_DO)


def _necessary(dim: int, h: int, m: int, n: int, r: int, rank_DB: int, rank_DO: int) -> dict:
    (fk, fk_holds), (sk, sk_holds), (db, qm), (do, cr) = _bounds(dim, h, m, n, r)
    return {
        "first_kind_fingers": {"bound": fk, "holds": fk_holds},
        "second_kind_rank_DB": {"bound": db, "holds": rank_DB == qm},
        "second_kind_fingers": {"bound": sk, "holds": sk_holds},
        "unique_object_forces": {"bound": do, "holds": rank_DO == cr},
    }


@functools.lru_cache(maxsize=4096)
def _bounds(dim: int, h: int, m: int, n: int, r: int) -> tuple:
    """What :func:`necessary_conditions` says for a scene's sizes, formatted once per size."""
    q, c, _ = model_sizes(dim, h)
    if dim == 2:
        fk = ("n >= 2 (eq 17)", n >= 2)
        sk = (f"n > (3m - 2r)/2 = {(3 * m - 2 * r) / 2:g} (eq 20)", 2 * n > 3 * m - 2 * r)
    else:
        fk = ("n >= 3 (eq 16)", n >= 3)
        sk = (f"n > 2m - r = {2 * m - r} (eq 19)", n > 2 * m - r)
    return fk, sk, (f"rank D_B = qm = {q * m} (eq 18)", q * m), (f"rank D_O = cr = {c * r} (eq 9)", c * r)


def report(scene: Scene, row: dict, *, details: bool = False) -> dict:
    """JSON-ready verdicts for one scene (the ``afc-jax check --json`` record, without file/index)."""
    per_obj = [_verdict(h, d) for h, d in zip(row["first_per_object"], row["first_per_object_decided"])]
    first = {
        "holds": _verdict(row["first_kind"], row["first_decided"]),
        "per_object": per_obj,
        "quality": row["quality_first"],
        "quality_per_object": row["quality_first_per_object"],
        "quality_unitless": row["quality_first_unitless"],
    }
    second = {
        "holds": _verdict(row["second_kind"], row["second_decided"]),
        "quality": row["quality_second"],
        "quality_unitless": row["quality_second_unitless"],
    }
    if "distance_first" in row:
        for part, key in ((first, "first"), (second, "second")):
            decided = part["holds"] is not None and row[f"distance_{key}"] is not None
            part["distance"] = row[f"distance_{key}"] if decided else None
            part["margin"] = (part["quality_unitless"] if part["holds"] else -part["distance"]) if decided else None
        first["distance_per_object"] = row["distance_first_per_object"]
    rank_DB, rank_DO = row["rank_DB"], row["rank_DO"]
    dim, m, n, r = scene.dim, scene.m, scene.n, scene.r
    out = {
        "dim": dim,
        "m": m,
        "n": n,
        "r": r,
        "first_kind": first,
        "second_kind": second,
        "rank_DB": rank_DB,
        "rank_DO": rank_DO,
        "necessary": _necessary(dim, scene.friction_edges, m, n, r, rank_DB, rank_DO),
    }
    if row["undecided"]:
        codes = {c for zs in row["status_first"] for c in zs} | set(row["status_second"])
        bad = sorted(Status(c).message for c in codes if unfinished(c))
        out["lp_warning"] = (
            "some linear programs did not converge (" + ", ".join(bad) + "); verdicts that depend on them are null"
        )
    if details:
        out["z_first"] = [[_finite(v) for v in zs] for zs in row["z_first"]]
        out["z_second"] = [_finite(v) for v in row["z_second"]]
        out["lp_iterations"] = row["iterations"]
    return out


def analyse(
    scenes: Sequence[Scene | dict],
    *,
    details: bool = False,
    chunk_scenes: int = CHUNK_SCENES,
    progress: Callable[[int], None] | None = None,
    distances: bool | None = None,
    threads: int | None = None,
    quality: bool = True,
) -> list[dict]:
    """Verdicts for a list of scenes (:class:`Scene` objects or dicts in the scene format; a dict is
    validated first and a bad one raises :class:`SceneError` naming its index and field), as JSON-ready
    dicts (see :func:`report`); ``distances`` (default: with ``quality``) adds each kind's distance to AFC
    and signed margin. ``quality=False``: the verdicts only, from q + 1 programs per object and for the
    group instead of 2q (about a third less work where AFC holds); every quality is None then, and
    ``details`` and ``distances`` are not available. ``threads``: batches solved side by side (default:
    the CPU cores, up to 8; 1 on an accelerator)."""
    distances = quality if distances is None else distances  # checked with the others by ``Analyser``
    scenes = list(scenes)
    fast = iter(plain_scenes([s for s in scenes if not isinstance(s, Scene)]))  # dicts in the plain form
    scenes = [s if isinstance(s, Scene) else next(fast) or _as_scene(s, k) for k, s in enumerate(scenes)]
    rows = analyse_arrays(scenes, chunk_scenes=chunk_scenes, details=details, progress=progress, distances=distances,
                          threads=threads, quality=quality)  # fmt: skip
    return [report(s, r, details=details) for s, r in zip(scenes, rows)]


def _as_scene(s, k: int) -> Scene:
    if isinstance(s, Scene):
        return s
    try:
        return parse_scene(s)
    except SceneError as e:
        raise SceneError(f"scenes[{k}].{e.field}" if e.field else f"scenes[{k}]", e.message) from None


def check(scene: Scene | dict, **kw) -> dict:
    """Analyse one scene: a :class:`Scene` (e.g. from ``afc_jax.mujoco.scene_from_mujoco``) or a dict in the
    scene format (validated; a bad one raises :class:`SceneError` naming the field)."""
    return analyse([parse_scene(scene)], **kw)[0]

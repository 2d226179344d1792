"""Compiled programs of the host-side jobs, a bounded number at a time.

XLA's CPU backend maps every kernel of a compiled program into memory on its own: one shape of the
analysis adds about 1,000-2,000 memory mappings to the process, and JAX keeps each program a jitted
function has compiled for as long as that function lives. Linux lets a process hold about 65,000
mappings (``vm.max_map_count``), so a long session that compiled a few dozen shapes would crash inside
XLA's next compilation. The host-side drivers (:func:`afc_jax.analyse`, ``check``, sweeps) therefore
call their jitted jobs through :class:`ShapeCache`: one fresh jitted wrapper per shape, of which the
``MAX_PROGRAMS`` most recently used are kept (all jobs together); an evicted shape's program, and the
memory it maps, go with its wrapper. A shape needed again is traced again (and compiled again, or read
from the persistent compilation cache where one is configured).

Where a process owns its JAX set-up (the CLI, sweep tasks on Dask workers: :func:`enable_program_store`),
a job marked ``exportable`` also keeps each shape's traced program on disk (``jax.export``, StableHLO):
a later process loads it in about 0.2 s instead of tracing and lowering the job again (about 1 s for one
shape of the analysis, 0.6 s for its distances), and the persistent compilation cache then serves the
compiled code. Where XLA compiled a shape in this process, its executable is kept too (``*.xla``): a
later process loads that in 0.3-0.45 s instead of 0.55-0.85 s for the program, its lowering and the
persistent cache's executable (3D shape of the analysis); it is kept a second time under the name of the
program XLA compiled (``_twin``), so that a version of afc_jax whose sources changed but whose program did
not loads it too, instead of taking it from the persistent cache. A stored program is named by a digest of
everything it depends on: afc_jax's source files, the jax and jaxlib versions, the backend, the job, its
static arguments, the argument shapes and dtypes, the 64-bit setting and ``loops_in_one_kernel`` (an
executable also by the CPU's model and flags and ``XLA_FLAGS``); a file that does not load is ignored and
written again. Like JAX's own cache, the folder must be writable by its user only: loading an executable
unpickles it.

The public jitted functions (:func:`afc_jax.analyse_batch`, :func:`afc_jax.quality`, ...) are ordinary
``jax.jit`` functions: inside a user's own program, the user's JAX caches apply.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib
import json
import os
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from ._lp import loops_in_one_kernel

MAX_PROGRAMS = 16
"""Compiled shapes kept by all :class:`ShapeCache` jobs together (about 16,000-30,000 mappings on the CPU backend)."""

_lock = threading.Lock()


class _Gate:
    """Compilation runs alone (with jax 0.10, two at once crashed test processes: ``_config.map_in_threads``);
    loads of stored executables (``ShapeCache.loader``, deserialisation only: no tracing, lowering or
    persistent cache) may overlap each other, and release the GIL."""

    def __init__(self):
        self._cond = threading.Condition()
        self._loads = 0
        self._compiling = False

    @contextlib.contextmanager
    def load(self):
        with self._cond:
            while self._compiling:
                self._cond.wait()
            self._loads += 1
        try:
            yield
        finally:
            with self._cond:
                self._loads -= 1
                self._cond.notify_all()

    @contextlib.contextmanager
    def compile(self):
        with self._cond:
            while self._compiling or self._loads:
                self._cond.wait()
            self._compiling = True
        try:
            yield
        finally:
            with self._cond:
                self._compiling = False
                self._cond.notify_all()


_gate = _Gate()
_programs: OrderedDict = OrderedDict()
_pending: dict = {}  # key -> threading.Event: shapes a background thread (``load_in_background``) will load
_store: Path | None = None
_MAGIC = b"afc-jax program 1\n"


def enable_program_store(path: str | os.PathLike | None) -> bool:
    """Keep the traced programs of exportable jobs in ``path`` (``None`` turns it off). Needs the
    ``flatbuffers`` package (jax.export's serialisation). Returns whether the store is on."""
    global _store
    if path is None:
        _store = None
        return False
    try:
        import flatbuffers  # noqa: F401  (jax.export's serialisation needs it)

        Path(path).mkdir(parents=True, exist_ok=True)
    except (ImportError, OSError):
        _store = None
        return False
    if _store != Path(path):  # pruned once per folder and process (Dask tasks turn the store on per chunk)
        _prune(Path(path))
    _store = Path(path)
    return True


def store() -> Path | None:
    """The folder of the program store, or None where it is off."""
    return _store


def _prune(store: Path, days: float = 30.0) -> None:
    """Remove stored programs not used for ``days`` (those of earlier afc-jax versions, shapes no longer
    analysed); each load marks its file as used."""
    limit = time.time() - days * 86400
    for p in [*store.glob("*.jaxexp"), *store.glob("*.xla")]:
        try:
            if p.stat().st_mtime < limit:
                p.unlink()
        except OSError:
            pass


@functools.cache
def _source_digest() -> str:
    """sha256 of afc_jax's Python sources: a stored program is valid only for the code that traced it."""
    h = hashlib.sha256()
    root = Path(__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _out_recipe(out) -> tuple[dict, list]:
    """A job's output as (recipe, leaves): a dict of arrays, or a dataclass of arrays (``afc_jax._pytree``)."""
    if isinstance(out, dict):
        return {"kind": "dict", "keys": list(out)}, list(out.values())
    if dataclasses.is_dataclass(out):  # its static fields (sizes: ``_pytree.static``) go into the recipe
        fields = dataclasses.fields(out)
        statics = {f.name: getattr(out, f.name) for f in fields if f.metadata.get("static", False)}
        names = [f.name for f in fields if f.name not in statics]
        cls = type(out)
        recipe = {"kind": "class", "class": f"{cls.__module__}:{cls.__qualname__}", "keys": names}
        if statics:
            recipe["static"] = statics
        return recipe, [getattr(out, n) for n in names]
    raise TypeError(f"{type(out).__name__}: an exportable job returns a dict or a dataclass of arrays")


def _rebuild(recipe: dict, values) -> object:
    kw = dict(zip(recipe["keys"], values))
    if recipe["kind"] == "dict":
        return kw
    kw.update(recipe.get("static", {}))
    module, name = recipe["class"].split(":")
    return getattr(importlib.import_module(module), name)(**kw)


def _write(path: Path, header: dict, blob: bytes) -> None:
    """``path`` (atomic): the magic line, a JSON header (with the payload's sha256) and the payload; nothing
    if it cannot be written (a read-only cache: the program is used, not kept)."""
    head = json.dumps({**header, "sha256": hashlib.sha256(blob).hexdigest()}).encode()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_bytes(_MAGIC + len(head).to_bytes(8, "little") + head + blob)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def _read(path: Path) -> tuple[dict, bytes] | None:
    try:
        data = path.read_bytes()
        if not data.startswith(_MAGIC):
            return None
        data = data[len(_MAGIC) :]
        n = int.from_bytes(data[:8], "little")
        header, blob = json.loads(data[8 : 8 + n]), data[8 + n :]
        if header.pop("sha256", None) != hashlib.sha256(blob).hexdigest():
            return None
        return header, blob
    except (OSError, ValueError):  # absent, damaged or foreign: made again
        return None


def _export(fn, static: dict, tree, leaves):
    """Trace ``fn`` for these argument shapes with ``jax.export``: (output recipe, ``Exported``), or None
    where it cannot be exported (the caller then jits ``fn`` as usual)."""
    from jax import export

    recipe: dict = {}

    def flat(*xs):
        r, vals = _out_recipe(fn(*jax.tree.unflatten(tree, xs), **static))
        recipe.update(r)
        return tuple(vals)

    try:
        return recipe, export.export(jax.jit(flat))(*leaves)
    except Exception:
        return None


@functools.cache
def _machine_tag() -> str:
    """What a compiled executable depends on beyond its program: the backend's version, the CPU (model and
    instruction-set flags: code for one CPU may not run on another sharing the cache folder) and XLA_FLAGS."""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = "".join(sorted({line for line in f if line.startswith(("model name", "flags"))}))
    except OSError:
        import platform

        cpu = platform.processor() + platform.machine()
    client = jax.devices()[0].client
    return repr((client.platform, client.platform_version, cpu, os.environ.get("XLA_FLAGS", "")))


def _compile(lowered):
    """The executable of ``lowered`` (``jax.jit(exported.call).lower(...)``), and whether XLA compiled it
    here (False where JAX's persistent cache served it: such an executable cannot be serialised again, see
    ``_keep_executable``)."""
    from jax import monitoring

    hits = []

    def listen(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            hits.append(event)

    monitoring.register_event_listener(listen)
    try:
        call = lowered.compile()  # compiled (or loaded) here, not at the first run
    finally:
        monitoring.unregister_event_listener(listen)
    return call, not hits


def _twin(exe: Path, lowered) -> Path | None:
    """Where the store also keeps the executable of ``exe``'s shape under the name of the program XLA
    compiles (its StableHLO without source locations, with the versions and ``_machine_tag``), so that an
    afc_jax whose sources changed but whose program did not (most releases, for most shapes) loads the
    executable an earlier version kept, instead of compiling it again or taking it from JAX's persistent
    cache (which serves an executable that cannot be kept: without a kept one, every later process would
    lower and fetch it again, about 0.55 s a shape more than a load). None where the program cannot be
    read off."""
    import io

    try:
        from jax._src.lib.mlir import passmanager

        module = lowered.compiler_ir("stablehlo")
        with module.context:
            bare = module.operation.clone()
            passmanager.PassManager.parse("builtin.module(strip-debuginfo)").run(bare)
            out = io.BytesIO()
            bare.write_bytecode(file=out)
    except Exception:  # an internal API that moved: no twin, the executable is kept under its key alone
        return None
    h = hashlib.sha256(out.getvalue())
    h.update(repr((jax.__version__, jax.lib.__version__, _machine_tag())).encode())
    return exe.with_name(f"{exe.name.rsplit('-', 1)[0]}-ir-{h.hexdigest()[:32]}.xla")


def _keep_executable(path: Path, recipe: dict, call, twin: Path | None = None) -> None:
    """Write the compiled executable ``call`` to ``path`` and to its ``twin`` (pickled by
    ``jax.experimental.serialize_executable``, zlib-compressed). Only for executables XLA compiled in this
    process: with jax 0.10.2, one serialised after the persistent cache served it loaded, then failed at its
    first run ("NOT_FOUND: Function broadcast_remainder_fusion.2 not found")."""
    import pickle
    import zlib

    from jax.experimental import serialize_executable

    try:
        blob = zlib.compress(pickle.dumps(serialize_executable.serialize(call)), 1)
    except Exception:  # not serialisable here: used, not kept
        return
    if twin is not None:
        _write(twin, recipe, blob)
        recipe = {**recipe, "twin": twin.name}
    _write(path, recipe, blob)


def _open_executable(path: Path) -> tuple[dict, bytes, Callable] | None:
    """(header, payload, loaded executable) of a stored executable (``_keep_executable``), or None where
    there is none or it does not load (it is then removed, and made again from the program); a load marks
    the file, and the twin its header names, as used (kept by ``_prune``)."""
    import pickle
    import zlib

    from jax.experimental import serialize_executable

    got = _read(path)
    if got is None:
        return None
    header, blob = got
    try:
        call = serialize_executable.deserialize_and_load(*pickle.loads(zlib.decompress(blob)))
    except Exception:
        path.unlink(missing_ok=True)
        return None
    for used in (path, *([path.with_name(header["twin"])] if header.get("twin") else [])):
        try:
            os.utime(used)
        except OSError:
            pass
    return header, blob, call


def _adopt(twin: Path, exe: Path, recipe: dict) -> Callable | None:
    """The entry of the executable kept as ``twin`` (``_twin``), now kept as ``exe`` too (with this
    program's output ``recipe``); None where there is none or it does not load."""
    got = _open_executable(twin)
    if got is None:
        return None
    _, blob, call = got
    _write(exe, {**recipe, "twin": twin.name}, blob)
    return lambda xs: _rebuild(recipe, call(*xs))


def _load_executable(path: Path) -> Callable | None:
    """The entry of a stored executable, or None (``_open_executable``)."""
    got = _open_executable(path)
    if got is None:
        return None
    recipe, _, call = got
    return lambda xs: _rebuild(recipe, call(*xs))


def _stored_entry(fn, static: dict, tree, leaves, path: Path, exe: Path | None) -> Callable | None:
    """The entry of one shape from the store: its compiled executable (``exe``: about 0.3 s less to load
    than the program, which is lowered again and its executable read from the persistent cache; None: not
    kept), else its traced program (``path``), else traced now and written, lowered, and then the
    executable kept under the lowered program's own name (``_twin``: an earlier version's), else compiled;
    None where it cannot be exported."""
    from jax import export

    entry = _load_executable(exe) if exe is not None else None
    if entry is not None:
        return entry
    exported = None
    got = _read(path)
    if got is not None:
        recipe, blob = got
        try:
            exported = export.deserialize(bytearray(blob))
        except Exception:  # a stored program that no longer loads: traced again
            pass
        else:
            try:
                os.utime(path)  # used: kept by _prune
            except OSError:
                pass
    if exported is None:
        got = _export(fn, static, tree, leaves)
        if got is None:
            return None
        recipe, exported = got
        try:
            _write(path, recipe, bytes(exported.serialize()))
        except Exception:  # not serialisable here: used, not kept
            pass
    lowered = jax.jit(exported.call).lower(*leaves)
    twin = _twin(exe, lowered) if exe is not None else None
    if twin is not None:
        entry = _adopt(twin, exe, recipe)
        if entry is not None:
            return entry
    call, fresh = _compile(lowered)
    if fresh and exe is not None:
        _keep_executable(exe, recipe, call, twin)
    return lambda xs: _rebuild(recipe, call(*xs))


def _leaf_key(x):
    dtype = getattr(x, "dtype", None)
    return (np.shape(x), str(dtype) if dtype is not None else type(x).__name__, bool(getattr(x, "weak_type", False)))


class ShapeCache:
    """``fn`` jitted once per shape of its arguments (pytree structure, leaf shapes and dtypes, the
    static keyword arguments and the 64-bit setting), the compiled programs bounded by ``MAX_PROGRAMS``.

    ``cache(*args, **static)`` calls ``jax.jit(functools.partial(fn, **static))(*args)``."""

    def __init__(self, fn: Callable, name: str | None = None, *, exportable: bool = False):
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "job")
        self.exportable = exportable

    def __call__(self, *args, **static):
        leaves, entry = self._get(args, static)
        return entry(leaves)

    def prepare(self, *args, **static) -> None:
        """Compile (or load) the program of these arguments' shape without running it: the host drivers
        call it in their own thread, then run the program in a worker thread (``map_in_threads``)."""
        self._get(args, static)

    def call_if_held(self, *args, **static):
        """``self(*args, **static)`` where this shape's program is held or being loaded in the background
        (``load_in_background``: then after that load), else None: it never traces or compiles, so it may
        run in a worker thread (``Analyser`` solves the chunks read so far while it reads the rest)."""
        leaves, tree = jax.tree.flatten(args)
        key = self._key(leaves, tree, static)
        with _lock:
            entry = _programs.get(key)
            pending = _pending.get(key) if entry is None else None
        if pending is not None:
            pending.wait()
            with _lock:
                entry = _programs.get(key)
        return None if entry is None else entry(leaves)

    def loader(self, *args, **static) -> Callable[[], bool] | None:
        """A call that loads this shape's compiled executable from the program store without tracing or
        compiling anything, and returns whether the shape is held then; None where the store keeps no
        executable of it. The CLI makes these while it reads the scenes and runs them in a background thread
        (a load releases the GIL), for shapes it expects to need: a shape not needed after all costs only
        its load. Everything but the load itself runs here, in the calling thread: a thread that needs the
        GIL often while another runs Python waits for it up to 5 ms each time."""
        leaves, tree = jax.tree.flatten(args)
        key = self._key(leaves, tree, static)
        exe = self._paths(key)[1]
        if exe is None or not exe.exists():
            return None

        def load() -> bool:
            with _gate.load():
                with _lock:
                    if key in _programs:
                        return True
                entry = _load_executable(exe)
                if entry is None:
                    return False
                _hold(key, entry)
            return True

        load.key = key
        return load

    def _key(self, leaves, tree, static: dict) -> tuple:
        return (
            self.name,
            tuple(sorted(static.items())),
            tree,
            tuple(_leaf_key(x) for x in leaves),
            bool(jax.config.jax_enable_x64),
            loops_in_one_kernel(),  # the LP engine's lane counts depend on it
        )

    def _paths(self, key) -> tuple[Path | None, Path | None]:
        """Where the store keeps this shape's traced program and its compiled executable (None: not kept;
        the executable only for a one-device backend, where it is loaded)."""
        store = _store
        if not self.exportable or store is None:
            return None, None
        text = repr((key, jax.__version__, jax.lib.__version__, jax.default_backend(), _source_digest()))
        if " at 0x" in text:  # a part of the name is not stable across processes
            return None, None
        stem = self.name.replace(" ", "_")
        program = store / f"{stem}-{hashlib.sha256(text.encode()).hexdigest()[:32]}.jaxexp"
        exe = None
        if len(jax.devices()) == 1:
            exe = store / f"{stem}-{hashlib.sha256((text + _machine_tag()).encode()).hexdigest()[:32]}.xla"
        return program, exe

    def _get(self, args, static: dict):
        leaves, tree = jax.tree.flatten(args)
        key = self._key(leaves, tree, static)
        with _lock:
            entry = _programs.pop(key, None)
            if entry is not None:
                _programs[key] = entry
            pending = _pending.get(key) if entry is None else None
        if pending is not None:  # a background load of this shape has not run yet: wait for it
            pending.wait()
            with _lock:
                entry = _programs.get(key)
        if entry is None:
            with _gate.compile():  # never two compilations at once, nor one beside a load (``_Gate``)
                with _lock:
                    entry = _programs.get(key)
                if entry is None:
                    entry = self._entry(key, static, tree, leaves)
            _hold(key, entry)
        return leaves, entry

    def _entry(self, key, static: dict, tree, leaves) -> Callable:
        program, exe = self._paths(key)
        if program is not None:
            entry = _stored_entry(self.fn, static, tree, leaves, program, exe)
            if entry is not None:
                return entry
        jitted = jax.jit(functools.partial(self.fn, **static))
        compiled = jitted.lower(*jax.tree.unflatten(tree, leaves)).compile()  # here, not at the first run
        return lambda leaves: compiled(*jax.tree.unflatten(tree, leaves))


def held_or_pending(key) -> bool:
    """Whether a shape's program is held, or a background load of it is queued (``load_in_background``)."""
    with _lock:
        return key in _programs or key in _pending


def load_in_background(loads: list[Callable[[], bool]], name: str = "afc-jax-preload") -> threading.Thread:
    """Run ``loads`` (of :meth:`ShapeCache.loader`) one after another in a daemon thread, started here.
    Until a shape's load has run, a call that needs the shape waits for that load rather than for the
    store's lock: the loading thread took that lock again for its next load before the waiting thread
    woke (measured: the first batch of a 3D file waited 0.36 s for a second shape it did not need)."""
    events = []
    with _lock:
        for load in loads:
            events.append(_pending.setdefault(load.key, threading.Event()))

    def run():
        for load, done in zip(loads, events):
            try:
                load()
            finally:
                with _lock:
                    if _pending.get(load.key) is done:
                        del _pending[load.key]
                done.set()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    return thread


def _hold(key, entry) -> None:
    """Keep a shape's entry as the most recently used, evicting the oldest beyond ``MAX_PROGRAMS``."""
    with _lock:
        _programs[key] = entry
        while len(_programs) > MAX_PROGRAMS:
            _programs.popitem(last=False)


def programs_held() -> int:
    """How many compiled shapes the host-side jobs hold now (at most ``MAX_PROGRAMS``)."""
    with _lock:
        return len(_programs)

"""Host-side reading of scene files: ``.json`` (one scene) and ``.jsonl`` (one scene per line)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Iterator
from itertools import islice

import orjson  # about twice as fast as the standard library on scene files

from ._scene import Scene, SceneError, parse_scene, plain_scenes, scene_sizes


def dumps(obj) -> str:
    """Compact JSON for one output record."""
    return orjson.dumps(obj).decode()


class FileError(OSError):
    """A scene file cannot be read at all (missing, unreadable, or not JSON where one scene is expected)."""


@dataclass
class Record:
    """One scene of a file: ``scene`` when valid, else ``error`` (a message naming the field)."""

    file: str
    index: int
    scene: Scene | None = None
    error: str | None = None
    raw: object = None


def absolute_files(scene, base_dir: str | Path):
    """A copy of a scene dict (or a spec holding one under "scene") whose mesh ``file`` paths, relative to
    ``base_dir`` (the folder of the file that names them), are made absolute; anything else unchanged."""
    if not isinstance(scene, dict):
        return scene
    if "scene" in scene and "objects" not in scene:
        return {**scene, "scene": absolute_files(scene["scene"], base_dir)}
    objects = scene.get("objects")
    if not isinstance(objects, list):
        return scene
    out = []
    for o in objects:
        shape = o.get("shape") if isinstance(o, dict) else None
        if isinstance(shape, dict) and isinstance(shape.get("file"), str) and not Path(shape["file"]).is_absolute():
            o = {**o, "shape": {**shape, "file": str((Path(base_dir) / shape["file"]).resolve())}}
        out.append(o)
    return {**scene, "objects": out}


def _base_dir(file: str) -> Path | None:
    """The folder a scene file's relative mesh paths are read from (None for standard input)."""
    return Path(file).parent if file != "<stdin>" else None


_UNREAD = object()  # a line that is not JSON for orjson (``_parse`` reads it again and says why)


def _parse(
    file: str, index: int, text: str | None, obj=_UNREAD, keep_raw=False, lineno: int = 1, base: Path | None = None
) -> Record:
    """The record of one scene: ``obj`` as decoded (JSON ``null`` is None), or ``_UNREAD`` to decode
    ``text`` here (and say where it is not JSON)."""
    try:
        if obj is _UNREAD:
            obj = orjson.loads(text)
    except orjson.JSONDecodeError:
        try:  # the standard library reads what orjson refuses (1e999 as inf: then validation names it)
            obj = json.loads(text)
        except json.JSONDecodeError as e:  # and its message says where
            return Record(
                file, index, error=f"scene {index}: malformed JSON: {e.msg} (line {lineno}, column {e.colno})"
            )
        except ValueError as e:
            return Record(file, index, error=f"scene {index}: malformed JSON: {e}")
    try:
        return Record(file, index, scene=parse_scene(obj, base), raw=obj if keep_raw else None)
    except SceneError as e:
        return Record(file, index, error=f"scene {index}: {e}", raw=obj if keep_raw else None)
    except Exception as e:  # noqa: BLE001 (a bug, here or in shapely, trimesh, MuJoCo: this scene only)
        error = f"scene {index}: internal error while reading it, please report it: {type(e).__name__}: {e}"
        return Record(file, index, error=error, raw=obj if keep_raw else None)


def _read_text(path: str | Path) -> tuple[str, str, bool]:
    """(name, text, is_jsonl) of a file, or of standard input for ``-`` (read as JSONL unless the whole
    input is one JSON value). A UTF-8 byte-order mark is accepted."""
    if str(path) == "-":
        import sys

        try:
            text = sys.stdin.buffer.read().decode("utf-8-sig")
        except (OSError, UnicodeDecodeError) as e:
            raise FileError(f"<stdin>: cannot read standard input: {e}") from e
        jsonl = True
        first = next((line for line in text.splitlines() if line.strip()), "")
        try:
            orjson.loads(first)
        except orjson.JSONDecodeError:
            try:
                json.loads(text)
                jsonl = False
            except json.JSONDecodeError:
                pass
        return "<stdin>", text, jsonl
    path = Path(path)
    try:
        return str(path), path.read_bytes().decode("utf-8-sig"), path.suffix == ".jsonl"
    except (OSError, UnicodeDecodeError) as e:
        raise FileError(f"{path}: cannot read file: {e}") from e


BLOCK = 256  # scenes validated together (``_scene.plain_scenes``: 20,000 scenes of three discs, 2-core AMD
# VM, 39-53 us a scene against 88-103 us one by one; from 64 to 1024 scenes a block about the same)
HELD_TEXT = 32 * 2**20  # a .jsonl file up to this size is decoded once (``SceneFile.sizes``), not twice


def _decode(line: str):
    try:
        return orjson.loads(line)
    except orjson.JSONDecodeError:
        return _UNREAD


class SceneFile:
    """A scene file (or standard input) read into memory and not yet decoded: :meth:`sizes` reads off each
    scene's sizes without validating it, :meth:`records` validates. :func:`open_scene_file` makes one."""

    def __init__(self, name: str, text: str, jsonl: bool):
        self.name, self.text, self.jsonl, self.base = name, text, jsonl, _base_dir(name)
        self._items: list | None = None  # a .json file's scenes, decoded once
        self._decoded: list | None = None  # a small .jsonl file's scenes as ``sizes`` decoded them

    def _json_items(self) -> list:
        """The scenes of a ``.json`` file (one, or a list), decoded once; FileError if it is not JSON."""
        if self._items is None:
            try:
                obj = json.loads(self.text)
            except json.JSONDecodeError as e:
                raise FileError(f"{self.name}: malformed JSON: {e.msg} (line {e.lineno}, column {e.colno})") from e
            self._items = obj if isinstance(obj, list) else [obj]
        return self._items

    def _lines(self) -> Iterator[tuple[int, str]]:
        return ((lineno, line) for lineno, line in enumerate(self.text.splitlines(), start=1) if line.strip())

    def sizes(self) -> list[tuple | None]:
        """Per scene, ``(dim, edges_per_contact, m, n, r)`` as its JSON gives them (``_scene.scene_sizes``;
        None where they cannot be read off before validation)."""
        if self.jsonl:  # each line decoded here; the decoded scenes are kept for records only for a file
            out = []  # of at most HELD_TEXT characters (they take about 5x its memory), else decoded again
            held = [] if len(self.text) <= HELD_TEXT else None
            for _, line in self._lines():
                obj = _decode(line)
                out.append(None if obj is _UNREAD else scene_sizes(obj))
                if held is not None:
                    held.append(obj)
            self._decoded = held
            return out
        try:
            return [scene_sizes(item) for item in self._json_items()]
        except FileError:  # records says so
            return []

    def records(self, *, keep_raw: bool = False) -> Iterator[Record]:
        """A :class:`Record` per scene, in file order (see :func:`read_records`). The scenes are validated
        :data:`BLOCK` at a time (``_scene.plain_scenes``), the rest one by one (``_parse``)."""
        if not self.jsonl:
            items = self._json_items()
            for start in range(0, len(items), BLOCK):
                yield from self._block(start, items[start : start + BLOCK], None, keep_raw)
            return
        held, self._decoded = self._decoded, None
        lines = self._lines()
        k = 0
        while block := list(islice(lines, BLOCK)):
            if held is not None:
                objs = held[k : k + len(block)]
                held[k : k + len(block)] = [None] * len(block)  # let go of the decoded scenes as they go
            else:
                objs = [_decode(line) for _, line in block]
            yield from self._block(k, objs, block, keep_raw)
            k += len(block)

    def _block(self, start: int, objs: list, lines: list | None, keep_raw: bool) -> Iterator[Record]:
        """The records of scenes ``start, start + 1, ...`` decoded as ``objs`` (from ``lines``, ``(lineno,
        text)`` each, of a .jsonl file; None for a .json file's items)."""
        for j, (obj, scene) in enumerate(zip(objs, plain_scenes(objs))):
            if scene is not None:
                yield Record(self.name, start + j, scene=scene, raw=obj if keep_raw else None)
                continue
            lineno, line = lines[j] if lines is not None else (1, None)
            yield _parse(self.name, start + j, line, obj=obj, keep_raw=keep_raw, lineno=lineno, base=self.base)


def open_scene_file(path: str | Path) -> SceneFile:
    """Read a ``.json`` or ``.jsonl`` file (``-``: standard input, JSONL) into a :class:`SceneFile`. Raises
    :class:`FileError` if it cannot be read."""
    return SceneFile(*_read_text(path))


def read_records(path: str | Path, *, keep_raw: bool = False) -> Iterator[Record]:
    """Yield a :class:`Record` per scene of a ``.json`` or ``.jsonl`` file (``-``: standard input, JSONL),
    in file order.

    A ``.jsonl`` file has one scene per non-blank line; a bad line gives a Record with ``error`` and the
    others are still read. A ``.json`` file holds one scene (or a list of scenes). Raises
    :class:`FileError` if the file cannot be read.
    """
    yield from open_scene_file(path).records(keep_raw=keep_raw)


def load_scenes(path: str | Path) -> list[Scene]:
    """All scenes of a file; raises :class:`SceneError` (naming the scene and field) on the first bad one."""
    out = []
    for rec in read_records(path):
        if rec.error is not None:
            raise SceneError("", f"{rec.file}: {rec.error}")
        out.append(rec.scene)
    return out

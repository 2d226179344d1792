"""The command line as a user runs it."""

import json
import os
import subprocess
import sys

from afc_jax.cli import main
from conftest import ROOT

EXPECTED = {  # file: (first kind, second kind)
    "paper_case1.json": (False, False),
    "paper_case2.json": (True, False),
    "paper_case3.json": (True, True),
    "line4_two_fingers.json": (True, False),
    "two_discs_three_fingers.json": (True, False),
    "spheres2_four_fingers.json": (True, False),
    "spheres2_six_fingers.json": (True, True),
    "line3_three_fingers_second_kind.json": (True, True),
}


def test_check_json_records(capsys):
    files = [str(ROOT / "examples" / name) for name in EXPECTED]
    assert main(["check", "--json", "--quiet", *files]) == 0
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(out) == len(files)
    for rec, name in zip(out, EXPECTED):
        assert rec["file"].endswith(name) and rec["index"] == 0
        assert (rec["first_kind"]["holds"], rec["second_kind"]["holds"]) == EXPECTED[name]
        assert set(rec) >= {"file", "index", "first_kind", "second_kind", "rank_DB", "rank_DO", "necessary"}
        assert set(rec["first_kind"]) >= {"holds", "per_object", "quality"}
        assert isinstance(rec["rank_DB"], int)
        assert (rec["second_kind"]["quality"] > 0) == rec["second_kind"]["holds"]


def test_output_written_in_blocks_is_the_same(capsys, monkeypatch):
    """check writes its lines in blocks (``WRITE_BLOCK``): with blocks of 2 lines, a table of 11 lines and
    the JSON of 10 scenes (3 of them bad) come out whole and in order."""
    import afc_jax.cli as cli

    batch = str(ROOT / "examples" / "batch_with_errors.jsonl")
    outs = {}
    for block in (1024, 2):
        monkeypatch.setattr(cli, "WRITE_BLOCK", block)
        for fmt in (["--json"], []):
            assert main(["check", "--quiet", "--no-distance", *fmt, batch]) == 1
            outs[block, bool(fmt)] = capsys.readouterr().out
    for fmt in (True, False):
        assert outs[2, fmt] == outs[1024, fmt]
        assert len(outs[2, fmt].splitlines()) == len(EXPECTED) + 3 + (not fmt)
        assert outs[2, fmt].endswith("\n") and "\n\n" not in outs[2, fmt]


def test_verdicts_only(capsys):
    """``--verdicts-only``: the same verdicts as a full check, null qualities, no distances, '-' for Q in the
    table; with ``--details`` a usage error."""
    files = [str(ROOT / "examples" / name) for name in EXPECTED]
    assert main(["check", "--json", "--quiet", "--verdicts-only", *files]) == 0
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["first_kind"]["holds"], r["second_kind"]["holds"]) for r in out] == list(EXPECTED.values())
    for r in out:
        assert r["first_kind"]["quality"] is None and r["second_kind"]["quality"] is None
        assert "distance" not in r["first_kind"] and "margin" not in r["second_kind"]
    assert main(["check", "--verdicts-only", files[2]]) == 0
    row = capsys.readouterr().out.splitlines()[1].split()
    assert row[5:10] == ["yes", "+++", "-", "yes", "-"]
    assert main(["check", "--verdicts-only", "--details", files[2]]) == 2
    assert "--details" in capsys.readouterr().err


def test_table_output(capsys):
    assert main(["check", str(ROOT / "examples" / "paper_case3.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[0] == "scene" and len(lines) == 2
    assert "yes" in lines[1]


def test_bundled_batch_with_errors(capsys):
    rc = main(["check", "--json", str(ROOT / "examples" / "batch_with_errors.jsonl")])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 1
    lines = (ROOT / "examples" / "batch_with_errors.jsonl").read_text().splitlines()
    assert sum("error" in o for o in out) == 3 and len(out) == len(lines) == len(EXPECTED) + 3


def test_an_internal_error_in_one_scene_leaves_the_others_their_answers(capsys, monkeypatch):
    """An unexpected exception while reading one scene (a 2D disc on a box raised AttributeError from
    shapely in a fresh process) is reported on that scene's row; the other scenes are answered."""
    import afc_jax.io as io

    parse = io.parse_scene

    def flaky(obj, base=None):
        if len(obj.get("objects", [])) == 3:
            raise AttributeError("module 'shapely' has no attribute 'ops'")
        return parse(obj, base)

    monkeypatch.setattr(io, "parse_scene", flaky)
    rc = main(["check", "--json", "--no-distance", str(ROOT / "examples" / "batch_with_errors.jsonl")])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    internal = [o for o in out if "internal error" in o.get("error", "")]
    assert rc == 1 and internal and "AttributeError: module 'shapely'" in internal[0]["error"]
    assert any("first_kind" in o for o in out) and len(out) == len(EXPECTED) + 3


def test_console_script_quick_exit_keeps_every_output(tmp_path):
    """The console script ends without interpreter teardown (``afc_jax.cli.run``): what it printed to a
    pipe, the exit status of a batch with bad scenes, the compilation cache it filled and a sweep's files
    must all be there afterwards."""
    cache = tmp_path / "cache"
    env = dict(os.environ, AFC_JAX_CACHE_DIR=str(cache))
    exe = [sys.executable, "-m", "afc_jax.cli"]
    batch = ROOT / "examples" / "batch_with_errors.jsonl"
    p = subprocess.run(exe + ["check", "--json", str(batch)], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 1, p.stderr  # bad scenes reported, the others answered
    out = [json.loads(line) for line in p.stdout.splitlines()]
    assert len(out) == len(batch.read_text().splitlines()) and sum("error" in o for o in out) == 3
    assert any(cache.iterdir())  # the compiled programs were written before the process ended
    spec = {
        "scene": json.loads((ROOT / "examples" / "line4_two_fingers.json").read_text()),
        "axes": [{"name": "a", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 24}}],
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    sweep = exe + ["sweep", str(tmp_path / "spec.json"), "--out", str(tmp_path / "out"), "--quiet", "--samples", "0"]
    for resumed in (0, 24):
        p = subprocess.run(sweep, capture_output=True, text=True, env=env, timeout=300)
        assert p.returncode == 0, p.stderr
        summary = json.loads((tmp_path / "out" / "sweep.json").read_text())
        assert summary["placements"] == 24 and summary["resumed_from_disk"] == resumed


def test_console_script_runs():
    env = dict(os.environ, AFC_JAX_CACHE_DIR="")
    exe = [sys.executable, "-m", "afc_jax.cli"]
    p = subprocess.run(
        exe + ["check", "--json", str(ROOT / "examples" / "paper_case2.json")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout)
    assert rec["first_kind"]["holds"] is True and rec["second_kind"]["holds"] is False


def test_the_console_script_keeps_freed_memory_for_the_next_buffers():
    """``afc-jax`` (``cli._keep_freed_memory``) has glibc's allocator serve buffers of up to 32 MB from the
    heap and keep what is freed, so a compiled program's next call does not fault its pages in again; a
    16 MB array is then not a mapping of its own, as it is by default (the control: the same process
    before the call). Importing afc_jax or calling ``main`` changes nothing of the allocator."""
    import platform

    import pytest

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("glibc only")
    code = (
        "import numpy as np, afc_jax.cli as cli\n"
        "def mappings():\n"
        "    out = 0\n"
        "    for line in open('/proc/self/maps'):\n"
        "        lo, hi = (int(x, 16) for x in line.split()[0].split('-'))\n"
        "        out += hi - lo >= 16 << 20 and len(line.split()) < 6\n"  # anonymous, not the heap
        "    return out\n"
        "n0 = mappings(); a = np.ones(2**21); n1 = mappings(); del a\n"
        "cli._keep_freed_memory()\n"
        "b = np.ones(2**21); n2 = mappings()\n"
        "print(n1 - n0, n2 - n0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1", "0"], out.stdout + out.stderr


def test_a_file_decoded_once_or_twice_gives_the_same_records(monkeypatch):
    """``SceneFile.sizes`` keeps the scenes it decoded for ``records`` in a small file (``io.HELD_TEXT``) and
    decodes a large one again: the records (scenes, errors, raw JSON) are the same either way."""
    from afc_jax import io

    batch = ROOT / "examples" / "batch_with_errors.jsonl"
    got = []
    for held in (io.HELD_TEXT, 0):
        monkeypatch.setattr(io, "HELD_TEXT", held)
        f = io.open_scene_file(batch)
        sizes = f.sizes()
        assert (f._decoded is not None) == bool(held)
        got.append((sizes, [(r.index, r.scene, r.error, r.raw) for r in f.records(keep_raw=True)]))
        assert f._decoded is None
    assert got[0] == got[1]
    assert sum(r[2] is not None for r in got[0][1]) == 3

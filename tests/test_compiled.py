"""A long session that analyses many shapes keeps a bounded number of compiled programs (each maps about
1,000-2,000 regions of memory on the CPU backend; a Linux process may hold about 65,000)."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT

SCRIPT = """
import gc, sys, afc_jax, afc_jax._compiled as c
from afc_jax import io
c.MAX_PROGRAMS = 2  # one shape's analysis and distance programs
maps = lambda: sum(1 for _ in open("/proc/self/maps"))
counts = []
for name in sys.argv[1:]:
    afc_jax.analyse(io.load_scenes(name))
    gc.collect()
    counts.append(maps())
    assert c.programs_held() <= 2
print(*counts)
"""


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="counts memory mappings in /proc (Linux)")
def test_compiled_programs_of_evicted_shapes_release_their_memory():
    files = ["spheres2_four_fingers", "cylinder_on_box", "line3_three_fingers_second_kind", "hex_nut_on_box",
             "books_on_a_shelf"]  # fmt: skip
    paths = [str(ROOT / "examples" / f"{f}.json") for f in files]
    r = subprocess.run([sys.executable, "-c", SCRIPT, *paths], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    counts = [int(x) for x in r.stdout.split()]
    # four shapes (the cylinder's and the nut's share one), one held at a time: the first fills both slots
    # (analysis and distances), so after it the count stops growing (unbounded, each new shape adds
    # 700-1,400 mappings to the highest count so far)
    for i in range(2, len(counts)):
        assert counts[i] < max(counts[:i]) + 300, counts


STORE_SCRIPT = """
import json, sys, jax, afc_jax, afc_jax._compiled as c, afc_jax.analysis as an
from afc_jax import io
assert afc_jax.enable_caches(sys.argv[1]) == sys.argv[1]  # JAX's compilation cache and the program store
assert jax.config.jax_compilation_cache_dir == sys.argv[1] and c._store is not None
modes = sys.argv[2].split(",")
if "no-tracing" in modes:
    def boom(*a, **k):
        raise AssertionError("traced although the program was stored")
    an._analyse_job.fn = an._distance_job.fn = boom
if "new-version" in modes:  # afc_jax's sources changed (a new key for every shape), its programs did not
    c._source_digest = lambda: "a later version"
    def no_compile(*a, **k):
        raise AssertionError("compiled although an executable of the same program was kept")
    c._compile = no_compile
rows = afc_jax.analyse([s for f in sys.argv[3:] for s in io.load_scenes(f)])
print(json.dumps(rows, sort_keys=True, default=str))
"""


def _run_store(store, mode, files):
    r = subprocess.run([sys.executable, "-c", STORE_SCRIPT, str(store), mode, *files], capture_output=True,
                       text=True, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout


def test_stored_programs_are_loaded_instead_of_traced_and_give_the_same_answers(tmp_path):
    """``afc_jax.enable_caches``: a later process loads the analysis and distance programs an earlier one
    stored (it cannot trace: the jobs' functions raise), and its rows equal the first process's; damaged
    files are ignored and written again."""
    files = [str(ROOT / "examples" / f"{f}.json") for f in ("paper_case1", "paper_case3", "cylinder_on_box")]
    store = tmp_path / "programs"
    first = _run_store(tmp_path, "trace", files)
    programs = sorted(p.name.split("-")[0] for p in store.glob("*.jaxexp"))
    assert "analyse" in programs and "distance" in programs, programs  # paper case 1 fails: distances
    assert _run_store(tmp_path, "no-tracing", files) == first
    for k, p in enumerate(sorted(store.iterdir())):
        data = p.read_bytes()
        p.write_bytes(data[:100] if k % 2 else data[:-10] + b"0123456789")  # damaged: cut, or its end changed
    assert _run_store(tmp_path, "trace", files) == first
    assert _run_store(tmp_path, "no-tracing", files) == first  # written anew


def test_executables_are_kept_only_where_xla_compiled_them(tmp_path):
    """The store also keeps each shape's compiled executable (``*.xla``): a later process loads it without
    the program. One that JAX's persistent cache served is not kept (it would fail at its first run)."""
    files = [str(ROOT / "examples" / "paper_case3.json")]
    store = tmp_path / "programs"
    first = _run_store(tmp_path, "trace", files)
    exes = sorted(store.glob("*.xla"))
    assert exes, sorted(store.iterdir())
    for p in store.glob("*.jaxexp"):
        p.unlink()
    assert _run_store(tmp_path, "no-tracing", files) == first  # the executables alone: nothing traced
    for p in exes:
        p.unlink()
    assert _run_store(tmp_path, "trace", files) == first  # compiled from JAX's cache now
    assert not list(store.glob("*.xla")) and list(store.glob("*.jaxexp"))


def test_a_version_with_new_sources_and_the_same_programs_loads_the_kept_executables(tmp_path):
    """After an upgrade that changed afc_jax's sources but not a shape's program, the store's key of the
    shape is new; its executable is found under the program's own name (``_compiled._twin``) and loaded, not
    compiled or taken from JAX's cache (whose executable cannot be kept, so that every later process paid
    for lowering and fetching it again), and kept under the new key: the next process loads it directly."""
    files = [str(ROOT / "examples" / "paper_case3.json")]
    store = tmp_path / "programs"
    first = _run_store(tmp_path, "trace", files)
    before = set(store.glob("*.xla"))
    assert any("-ir-" in p.name for p in before), sorted(before)
    assert _run_store(tmp_path, "new-version", files) == first  # traced for the new key, nothing compiled
    added = set(store.glob("*.xla")) - before
    assert added and not any("-ir-" in p.name for p in added), sorted(added)
    assert _run_store(tmp_path, "new-version,no-tracing", files) == first
    twins = sorted(store.glob("*-ir-*.xla"))
    weeks_ago = time.time() - 20 * 86400  # not yet pruned (30 days)
    for p in twins:
        os.utime(p, (weeks_ago, weeks_ago))
    assert _run_store(tmp_path, "new-version,no-tracing", files) == first
    assert all(p.stat().st_mtime > weeks_ago + 86400 for p in twins)  # used with their key's file: kept


def test_programs_unused_for_a_month_are_removed(tmp_path):
    from afc_jax import _compiled

    old, recent = tmp_path / "analyse-old.jaxexp", tmp_path / "analyse-recent.jaxexp"
    old.write_bytes(b"x")
    recent.write_bytes(b"x")
    os.utime(old, (time.time() - 31 * 86400,) * 2)
    saved = _compiled._store
    try:
        assert _compiled.enable_program_store(tmp_path)
        assert not old.exists() and recent.exists()
    finally:
        _compiled._store = saved


def test_a_small_group_compiles_one_chunk_size_and_one_solve_for_both_kinds(monkeypatch):
    """A group of a few dozen large scenes (capped by memory to chunks of less than all of them) is sent in
    chunks of one size (the last padded), so its shape compiles once; and without a compilation cache its
    two kinds share one LP call (compiling dominates such a call). A large group keeps them apart, and so
    does any group where a compilation cache serves the programs (the CLI's processes)."""
    import numpy as np

    import afc_jax
    from afc_jax import _scene
    from afc_jax import generate as gen
    from afc_jax._scene import group, split_kinds

    # an earlier test may have run the CLI in this process, which turns JAX's compilation cache on
    monkeypatch.setattr(_scene, "_compilation_cache_configured", lambda: False)
    rng = np.random.default_rng(5)
    scenes = [afc_jax.parse_scene(gen.random_scene(rng, 3, int(rng.integers(3, 6)), 14, friction_edges=12))
              for _ in range(61)]  # fmt: skip
    an = afc_jax.analysis.Analyser()
    for s in scenes:
        an.add(s)
    batches = list(an._batches(list(range(len(scenes)))))
    assert len(batches) > 1 and len({b.masses.shape[0] for _, b, _ in batches}) == 1
    assert sorted(k for part, _, _ in batches for k in part) == list(range(len(scenes)))
    assert not any(split for _, _, split in batches)
    (key,) = group(scenes)
    assert split_kinds(key, scenes * 100)
    monkeypatch.setattr(_scene, "_compilation_cache_configured", lambda: True)
    assert split_kinds(key, scenes)


ANTICIPATE_SCRIPT = """
import sys, afc_jax, afc_jax._compiled as c, afc_jax.analysis as an
from afc_jax import io
afc_jax.enable_caches(sys.argv[1])
files = [io.open_scene_file(f) for f in sys.argv[2:]]
analyser = an.Analyser(details=False)  # as the CLI's check: the first pass of afc_jax.analyse (STORE_SCRIPT)
threads = analyser.anticipate([size for f in files for size in f.sizes()])
assert threads
for thread in threads:
    thread.join()
held = c.programs_held()
entry = an._analyse_job._entry
def boom(key, static, *a):  # the first pass's shapes were all anticipated; a re-run's are not
    assert static["careful"] or static["spare"], "a shape was loaded or compiled after anticipate"
    return entry(key, static, *a)
an._analyse_job._entry = boom
dentry = an._distance_job._entry
def dboom(key, static, *a):  # the distances' shapes are those of the first pass: loaded once a scene failed
    assert static["careful"], "a distance shape was loaded or compiled in the main thread"
    return dentry(key, static, *a)
an._distance_job._entry = dboom
for f in files:
    for rec in f.records():
        analyser.add(rec.scene)
rows = analyser.finish()
assert analyser._distance_loads and all(t is not None for t in analyser._distance_loads.values())
print(held, len({an._shape_key(item) for item in analyser._batches(list(range(len(rows))))}))
"""


def test_the_shapes_a_file_needs_are_loaded_while_it_is_read(tmp_path):
    """``Analyser.anticipate`` (the CLI's ``check``): from the sizes the scenes' JSON gives, before they are
    validated, the stored executables of every shape the batch's first pass will use are loaded in a
    background thread, and ``finish`` then loads and compiles nothing for it (a re-run of the few scenes
    it leaves unfinished, ``afc_jax._driver``, has shapes of its own: scene 35 of these needs one); the
    distances' executables are loaded in the background too, once a chunk shows a failing scene."""
    files = [str(ROOT / "examples" / f"{f}.json") for f in ("paper_case1", "paper_case3", "spheres2_four_fingers")]
    lines = tmp_path / "scenes.jsonl"
    from afc_jax import generate as gen

    scenes = gen.random_scenes(40, seed=11)  # 2D and 3D, m = 1..4: several shapes
    lines.write_text("".join(__import__("json").dumps(s) + "\n" for s in scenes))
    _run_store(tmp_path, "trace", files + [str(lines)])  # stores the executables (the same chunks)
    r = subprocess.run([sys.executable, "-c", ANTICIPATE_SCRIPT, str(tmp_path), *files, str(lines)],
                       capture_output=True, text=True, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    held, shapes = map(int, r.stdout.split())
    assert held == shapes >= 2


def test_scene_sizes_read_off_the_json_are_those_of_the_validated_scene():
    """``_scene.scene_sizes`` gives, without validating, the (dim, edges_per_contact, m, n, r) that
    ``parse_scene`` will give (the chunks of a batch depend on them); None where contacts are automatic or
    a field has the wrong type."""
    import json

    import afc_jax
    from afc_jax import generate as gen
    from afc_jax._scene import scene_sizes

    raw = [json.loads(p.read_text()) for p in sorted((ROOT / "examples").glob("*.json"))]
    raw += gen.random_scenes(30, seed=3)
    seen = 0
    for data in raw:
        got = scene_sizes(data)
        if got is None:
            continue
        s = afc_jax.parse_scene(data, ROOT / "examples")
        assert got == (s.dim, s.edges_per_contact, s.m, s.n, s.r), data.get("name")
        seen += 1
    assert seen >= 30
    assert scene_sizes({"dim": 3, "objects": [{}], "object_contacts": "auto"}) is None
    assert scene_sizes({"dim": "3", "objects": [{}]}) is None
    assert scene_sizes({"scene": {"dim": 2, "friction_edges": 12, "objects": [{}], "fingers": [{}]}}) == (2, 2, 1, 1, 0)
    # a pyramid size validation refuses gives no sizes (it would widen the merged shape of its group)
    for h in (2, 65):
        assert scene_sizes({"dim": 3, "friction_edges": h, "objects": [{}]}) is None


def test_the_shape_with_the_most_work_is_solved_first():
    """``analysis._plan`` lists its groups by the work they hold (scenes x the solve time of one padded
    scene), most first, whatever order the file gives: the pool then solves the largest shape's chunks
    while the next shapes are loaded or compiled, instead of waiting for them after a small shape; every
    scene is in exactly one chunk."""
    from afc_jax._scene import group, solve_seconds
    from afc_jax.analysis import _plan, _Sizes

    small = [_Sizes(2, 2, 1, 3, 0)] * 600  # many cheap 2D scenes, first in the file
    large = [_Sizes(3, 8, 4, 12, 3)] * 40  # few large 3D ones: more work in all
    # 4-edge cones, so many that solving them at the large scenes' shape (8 edges and more of everything)
    # would cost more than a compilation: a group of their own
    mid = [_Sizes(3, 4, 2, 6, 1)] * 700
    scenes = small + mid + large
    groups = group(scenes)
    work = {k: len(v) * solve_seconds(k) for k, v in groups.items()}
    assert list(groups)[0] != max(work, key=work.get)  # the file's order is not the order of work
    plan = _plan(scenes, 2, 4096)
    keys = list(dict.fromkeys(key for key, _, _, _ in plan))
    assert keys == sorted(work, key=lambda k: -work[k]) and len(keys) == 3
    assert sorted(j for _, part, _, _ in plan for j in part) == list(range(len(scenes)))


def test_a_call_waits_for_the_background_load_of_its_shape():
    """A shape whose load ``load_in_background`` has queued is taken from that load, not compiled, even
    while the loading thread goes on to its next shapes (it used to take the store's lock again first,
    and the waiting call then waited for loads it did not need)."""
    import threading

    import jax
    import numpy as np

    import afc_jax._compiled as c

    job = c.ShapeCache(lambda x: x + 1.0, "test-wait")
    x = np.zeros(3)
    leaves, tree = jax.tree.flatten((x,))
    key = job._key(leaves, tree, {})
    order = []

    def load_mine():
        time.sleep(0.3)
        c._hold(key, lambda xs: ("loaded", xs))
        order.append("mine")
        return True

    def load_other():
        time.sleep(1.0)
        order.append("other")
        return True

    load_mine.key = key
    load_other.key = ("another shape",)

    def boom(*a, **k):
        raise AssertionError("compiled a shape whose load was queued")

    job._entry = boom
    thread = c.load_in_background([load_mine, load_other])
    assert isinstance(thread, threading.Thread)
    got = job(x)
    assert got[0] == "loaded" and order == ["mine"]  # before the second load ended
    thread.join()
    assert order == ["mine", "other"] and not c._pending


def test_loads_overlap_and_a_compilation_runs_alone():
    """``_compiled._gate``: loads of stored executables may run at once (they release the GIL: two
    threads loaded eight large 3D executables in 2.4-3.1 s against 4.1-4.9 s one after another), a
    compilation waits for them and they wait for it."""
    import threading

    import afc_jax._compiled as c

    both_in = threading.Barrier(3, timeout=10)
    events = []

    def load():
        with c._gate.load():
            both_in.wait()  # raises BrokenBarrierError unless the other load is inside too
            events.append("load")
            time.sleep(0.2)

    threads = [threading.Thread(target=load) for _ in range(2)]
    for t in threads:
        t.start()
    both_in.wait()  # both loads are inside
    with c._gate.compile():  # entered only once both loads have left
        events.append("compile")
    for t in threads:
        t.join()
    assert events == ["load", "load", "compile"]

    inside = threading.Event()

    def waiting_load():
        with c._gate.load():
            inside.set()

    with c._gate.compile():
        t = threading.Thread(target=waiting_load)
        t.start()
        assert not inside.wait(0.3)  # a load waits for the compilation
    assert inside.wait(10)
    t.join()
    assert c._gate._loads == 0 and not c._gate._compiling


def test_a_rerun_loads_its_shapes_in_the_background_and_pads_nothing(monkeypatch):
    """A re-run pass (``_driver``: the careful settings for scenes whose programs did not finish) starts
    loading its shapes' stored executables in two background threads, in the order needed, and solves its
    few scenes a scene at a time (in chunks of 16, each empty slot, a copy of a scene, solved its programs
    again: ten scenes' careful re-run took 7 s of a 15 s file)."""
    import threading

    import numpy as np

    import afc_jax
    import afc_jax.analysis as an
    from afc_jax import generate as gen
    from afc_jax._driver import CAREFUL

    rng = np.random.default_rng(3)
    analyser = an.Analyser(threads=2)
    for k in range(40):
        analyser.add(afc_jax.parse_scene(gen.random_scene(rng, 2 + k % 2, 1 + k % 3, 4)))
    loaded = []

    def fake_loader(batch, **static):
        def load():
            loaded.append((threading.current_thread().name, batch.masses.shape, static["careful"]))
            return False  # nothing kept: the shape is compiled as usual

        load.key = ("fake", batch.masses.shape, tuple(sorted(static.items())))
        return load

    monkeypatch.setattr(an, "_compiled_store", lambda: "somewhere")
    monkeypatch.setattr(an._analyse_job, "loader", fake_loader)
    sizes = []
    job = an._analyse_job.__call__
    monkeypatch.setattr(type(an._analyse_job), "__call__", lambda self, b, **kw: sizes.append(b.masses.shape[0])
                        or job(b, **kw))  # fmt: skip
    idx = np.array([0, 1, 2, 5, 9])  # 2D m = 1, 2, 3 and 3D m = 2, 3 (two 3D m=3), in padded groups
    rows = analyser._solve(idx, CAREFUL)
    for t in analyser._preloads:
        t.join()
    assert len(rows) == 5 and all(r["first_kind"] is not None for r in rows)
    plan = an._plan([analyser.scenes[k] for k in idx], 2, analyser.chunk_scenes, singles=True)
    assert sizes == [1] * 5 and sorted(sizes) == sorted(size for _, _, size, _ in plan)  # nothing padded
    assert {name for name, _, _ in loaded} <= {t.name for t in analyser._preloads}
    assert len(loaded) == len({key for key, _, _, _ in plan}) and all(careful for _, _, careful in loaded)
    assert len(analyser._preloads) == 2


STREAM_SCRIPT = """
import sys, afc_jax.analysis as an
from afc_jax.cli import main
ahead = []
start = an.Analyser._start
def spy(self, *args):
    start(self, *args)
    ahead.append(len(self._started))
an.Analyser._start = spy
rc = main(["check", "--json", "--quiet", "--no-distance", *sys.argv[1:]])
print("AHEAD", len(ahead), max(ahead, default=0), file=sys.stderr)
sys.exit(rc)
"""


def test_chunks_are_solved_while_the_file_is_read(tmp_path):
    """``afc-jax check`` with stored executables solves each planned chunk in the background as soon as its
    last scene is read (``Analyser.skip`` keeps invalid records in step with the sizes); a chunk with an
    invalid record is solved at its planned shape without it (a scene with other sizes than its JSON gave
    would be left to ``finish``). The output is the same as a process that solved nothing ahead (the
    first, with no stored executables)."""
    import json

    import numpy as np

    from afc_jax import generate as gen

    rng = np.random.default_rng(4)
    lines = [json.dumps(gen.random_scene(rng, 2, 3, 3)) for _ in range(1100)]  # one shape, chunks of 560
    lines[20] = "{not json"
    bad = gen.random_scene(rng, 2, 3, 3)
    bad["fingers"][0]["mu"] = -1.0
    lines[700] = json.dumps(bad)  # its sizes read off, then found invalid: its chunk is solved without it
    path = tmp_path / "scenes.jsonl"
    path.write_text("\n".join(lines) + "\n")
    env = dict(os.environ, AFC_JAX_CACHE_DIR=str(tmp_path / "cache"))
    outs, ahead = [], []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-c", STREAM_SCRIPT, str(path)], capture_output=True, text=True,
                           env=env, timeout=900)  # fmt: skip
        assert r.returncode == 1, r.stderr[-3000:]  # two invalid records
        outs.append(r.stdout)
        ahead.append([int(x) for x in r.stderr.split("AHEAD")[1].split()])
    assert ahead[0] == [0, 0]  # nothing stored yet: nothing solved ahead
    assert ahead[1] == [2, 2]  # both chunks solved while the rest was read, the second without its bad record
    assert outs[0] == outs[1]
    rows = [json.loads(x) for x in outs[1].splitlines()]
    assert len(rows) == 1100 and sum("error" in x for x in rows) == 2


SAMPLES_SCRIPT = """
import json, sys, afc_jax, afc_jax._chunks as ch
from afc_jax import generate as gen
from afc_jax.sweep import run_sweep
assert afc_jax.enable_caches(sys.argv[1]) == sys.argv[1]
if sys.argv[2] == "no-tracing":
    def boom(*a, **k):
        raise AssertionError("traced although the program was stored")
    ch._solve_placements.fn = ch._place_batch.fn = boom
s = gen.paper_case(3)
spec = {"scene": s, "axes": [{"name": "a", "kind": "finger_angle", "finger": 0,
                              "values": {"start": 0, "stop": 360, "num": 90}}]}
run_sweep(spec, sys.argv[3], samples_out=12)
print(open(sys.argv[3] + "/samples.jsonl").read())
"""


def test_a_sweeps_samples_are_placed_by_a_stored_program(tmp_path):
    """The placements a sweep writes as full scenes (``samples.jsonl``) are made by a stored program too (a
    dataclass output: its static fields, the sizes, are kept in the program's recipe), so a later sweep
    of the same scene traces nothing and writes the same samples."""

    def run(mode, out):
        r = subprocess.run([sys.executable, "-c", SAMPLES_SCRIPT, str(tmp_path / "cache"), mode, str(tmp_path / out)],
                           capture_output=True, text=True, timeout=900)  # fmt: skip
        assert r.returncode == 0, r.stderr[-3000:]
        return r.stdout

    first = run("trace", "a")
    assert len(first.strip().splitlines()) == 12
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "cache" / "programs").glob("*.jaxexp")) == [
        "place", "sweep_chunk"]  # fmt: skip
    assert run("no-tracing", "b") == first


def test_a_dataclass_output_keeps_its_static_fields_through_the_recipe():
    import json

    import numpy as np

    import afc_jax
    from afc_jax import generate as gen
    from afc_jax._compiled import _out_recipe, _rebuild

    batch = afc_jax.pack([afc_jax.parse_scene(gen.paper_case(3))])
    recipe, leaves = _out_recipe(batch)
    back = _rebuild(json.loads(json.dumps(recipe)), leaves)  # as the store's header keeps the recipe
    assert type(back) is type(batch) and (back.dim, back.friction_edges) == (batch.dim, batch.friction_edges)
    assert len(leaves) == len(recipe["keys"]) and "dim" not in recipe["keys"]
    for name in recipe["keys"]:
        np.testing.assert_array_equal(getattr(back, name), getattr(batch, name))


def test_pyramids_of_several_sizes_share_few_shapes(monkeypatch):
    """3D scenes whose ``friction_edges`` differ share padded shapes (``SceneBatch.edges``): a small call
    rounds the edges up to 4, 8 or 16 (``_scene.coarse_key``), a large one merges edge counts where solving
    at the larger costs less than a compilation and keeps them apart where it costs more; and a library
    call over scenes with 3 to 16 edges compiles one analysis per coarse shape, with HiGHS's verdicts."""
    import jax
    import numpy as np

    import afc_jax
    import afc_jax.analysis as an
    from afc_jax import generate as gen
    from afc_jax._scene import group, solve_seconds
    from afc_jax.analysis import _Sizes
    from highs_oracle import oracle

    small = [_Sizes(3, h, 2, 6, 1) for h in range(3, 17) for _ in range(10)]
    assert sorted(key[1] for key in group(small)) == [4, 8, 16]
    cheap = [_Sizes(3, 6, 2, 6, 1)] * 600 + [_Sizes(3, 12, 2, 6, 1)] * 600
    dear = [_Sizes(3, 6, 4, 14, 3)] * 600 + [_Sizes(3, 12, 4, 14, 3)] * 600
    assert 600 * (solve_seconds((3, 12, 4, 16, 3)) - solve_seconds((3, 6, 4, 16, 3))) > 1.0  # a compilation
    assert list(group(cheap)) == [(3, 12, 2, 6, 1)]
    assert sorted(group(dear)) == [(3, 6, 4, 16, 3), (3, 12, 4, 16, 3)]

    keys = []
    get = an._analyse_job._get

    def record(args, static):
        if not (static.get("careful") or static.get("spare")):  # the first pass (a re-run pass adds shapes)
            keys.append((args[0].friction_edges, an._analyse_job._key(*jax.tree.flatten(args), static)))
        return get(args, static)

    monkeypatch.setattr(an._analyse_job, "_get", record)
    rng = np.random.default_rng(8)
    dicts = [gen.random_scene(rng, 3, 2, int(rng.integers(3, 7)), friction_edges=h) for h in (3, 5, 6, 7, 8, 4)]
    rows = afc_jax.analyse(dicts, distances=False)
    assert len(set(keys)) == 2 and {h for h, _ in keys} == {4, 8}  # edges 4 (3 and 4) and 8 (5 to 8)
    for d, row in zip(dicts, rows):
        ref = oracle(d)
        assert row["first_kind"]["per_object"] == ref["per_object"]
        assert row["second_kind"]["holds"] == ref["second_kind"]

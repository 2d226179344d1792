"""Reliability: strict input, a sweep store that cannot be corrupted, clean exits, one API."""

import copy
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import jax
import numpy as np
import pytest

import afc_jax
from afc_jax import SceneError, generate as gen
from afc_jax._store import StoreBusy, StoreWarning, SweepStore, atomic_savez
from afc_jax.cli import main
from afc_jax.sweep import SpecError, _spec_hash, run_sweep
from conftest import ROOT

SCENE = gen.paper_case(3)
SPEC = {
    "scene": gen.paper_case(2),
    "axes": [
        {"name": "a_left", "kind": "finger_angle", "finger": 0, "values": {"start": 150, "stop": 210, "num": 12}},
        {"name": "a_right", "kind": "finger_angle", "finger": 1, "values": {"start": -30, "stop": 30, "num": 11}},
    ],
}


def with_(base, path, value):
    s = copy.deepcopy(base)
    node = s
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return s


# ------------------------------------------------------------------------------------------ strict input


@pytest.mark.parametrize(
    "path, bad_key, hint",
    [
        ((), "object_contact", "object_contacts"),
        ((), "friction_edge", "friction_edges"),
        (("objects", 0), "radus", "radius"),
        (("fingers", 1), "normals", "normal"),
        (("object_contacts", 0), "objcts", "objects"),
    ],
)
def test_misspelt_keys_are_errors_with_the_closest_name(path, bad_key, hint):
    s = copy.deepcopy(SCENE)
    node = s
    for k in path:
        node = node[k]
    node[bad_key] = node.pop(hint, 1) if bad_key != "object_contact" else s.pop("object_contacts")
    with pytest.raises(SceneError) as e:
        afc_jax.parse_scene(s)
    assert e.value.field.endswith(bad_key) and f"did you mean `{hint}`" in str(e.value)


@pytest.mark.parametrize(
    "path, value, field, words",
    [
        (("dim",), 2.0, "dim", "integer 2 or 3"),
        (("dim",), True, "dim", "integer 2 or 3"),
        (("objects", 0, "position"), [1e308, 1e308], "objects[0].position[0]", "outside what afc-jax solves"),
        (("objects", 0, "mass"), 1e-308, "objects[0].mass", "too small"),
        (("objects", 0, "mass"), 1e200, "objects[0].mass", "outside what afc-jax solves"),
        (("objects", 1, "mass"), 1e-7, "objects[1].mass", "times lighter than objects[0]"),  # beyond 1e6
        (("fingers", 0, "point"), [float("inf"), -float("inf")], "fingers[0].point[0]", "finite"),
        (("friction_edges",), 10**6, "friction_edges", "<= 64"),
    ],
)
def test_malformed_values_name_the_field(path, value, field, words):
    with pytest.raises(SceneError) as e:
        afc_jax.parse_scene(with_(SCENE, path, value))
    assert e.value.field == field and words in e.value.message


def test_a_huge_scene_is_refused_with_its_memory():
    s = gen.random_scene(np.random.default_rng(0), 3, 50, 100)
    with pytest.raises(SceneError, match="too large to analyse.*GiB"):
        afc_jax.parse_scene(s)
    big = gen.random_scene(np.random.default_rng(0), 2, 50, 100)  # 0.3 GiB of programs: answered, one at a time
    b = afc_jax.parse_scene(big)
    assert afc_jax.analysis._chunk_size(1, 4096, afc_jax._scene.program_bytes(2, b.m, b.n, b.r, 2)) == 1


def test_bad_scenes_of_a_file_are_reported_and_the_others_answered(tmp_path, capsys):
    lines = [
        json.dumps(SCENE),
        json.dumps(with_(SCENE, ("dim",), 2.0)),
        json.dumps(SCENE).replace('"object_contacts"', '"object_contact"'),
        '{"dim": 2, "objects": [{"position": [1e999, -1e999], "mass": 1, "inertia": 1}]}',
        json.dumps(SCENE),
    ]
    path = tmp_path / "mixed.jsonl"
    path.write_text("\n".join(lines) + "\n")
    listed = tmp_path / "list.json"
    listed.write_text("[" + ", ".join(lines) + "]")
    for f in (path, listed):
        assert main(["check", "--json", "--quiet", str(f)]) == 1
        recs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
        assert [("error" in r) for r in recs] == [False, True, True, True, False]
        assert "dim" in recs[1]["error"] and "object_contacts" in recs[2]["error"]
        assert "objects[0].position[0]: must be finite" in recs[3]["error"]
        assert recs[0]["second_kind"]["holds"] is True


def test_bom_and_stdin(tmp_path):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(SCENE).encode())
    text = "\n".join(json.dumps(s) for s in (SCENE, gen.paper_case(1)))
    for args, stdin in ((["check", "--json", str(path)], None), (["check", "--json", "-"], text)):
        p = subprocess.run(
            [sys.executable, "-m", "afc_jax.cli", *args],
            input=stdin,
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=300,
        )
        assert p.returncode == 0, p.stderr
        recs = [json.loads(x) for x in p.stdout.splitlines()]
        assert recs[0]["second_kind"]["holds"] is True
    assert [r["second_kind"]["holds"] for r in recs] == [True, False] and recs[0]["file"] == "<stdin>"


# ------------------------------------------------------------------------------------------ sweep specs


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda s: s.update(sample=100), "sample: unknown field; did you mean `samples`"),
        (lambda s: s["axes"][0]["values"].update(num=0), "axes[0].values.num: must be an integer >= 1"),
        (lambda s: s["axes"][0]["values"].update(num=1e12), "axes[0].values.num: must be an integer"),
        (lambda s: s["axes"][0]["values"].update(num=10**12), "at most"),
        (lambda s: s.update(samples=True), "samples: must be an integer"),
        (lambda s: s.update(seed=-1), "seed: must be an integer >= 0"),
        (lambda s: s.update(axes={}), "axes: must be a non-empty list"),
        (lambda s: s["axes"][1].update(name="a_left"), "used twice"),
        (lambda s: s["axes"][0].update(fingr=0), "did you mean `finger`"),
    ],
)
def test_bad_specs_are_refused_before_anything_is_written(tmp_path, change, words):
    spec = copy.deepcopy(SPEC)
    change(spec)
    with pytest.raises(SpecError) as e:
        run_sweep(spec, tmp_path / "out")
    assert words in str(e.value)
    assert not (tmp_path / "out").exists()
    run_sweep(SPEC, tmp_path / "out", samples_out=0)  # the corrected spec then runs in that folder


def test_a_sweep_beyond_the_limit_needs_confirmation(tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    spec["axes"] = [
        {"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 10**6}}
        for f in (0, 1)
    ]
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "1,000,000,000,000 placements" in err and "--yes" in err
    assert not (tmp_path / "o").exists()
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--samples", "-3"]) == 2
    assert "--samples" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ the store


def test_one_writer_per_folder(tmp_path, capsys):
    with SweepStore(tmp_path, _spec_hash(SPEC)):
        with pytest.raises(StoreBusy, match="another afc-jax sweep"):
            run_sweep(SPEC, tmp_path)
        path = tmp_path.parent / "spec_busy.json"
        path.write_text(json.dumps(SPEC))
        assert main(["sweep", str(path), "--out", str(tmp_path), "--quiet", "--samples", "0"]) == 2
        assert "another afc-jax sweep (pid" in capsys.readouterr().err
    run_sweep(SPEC, tmp_path, samples_out=0)  # free again


def test_two_processes_with_different_specs_never_mix(tmp_path):
    other = copy.deepcopy(SPEC)
    other["axes"][1]["values"]["stop"] = 40
    specs = []
    for k, s in enumerate((SPEC, other)):
        specs.append(tmp_path / f"spec{k}.json")
        specs[-1].write_text(json.dumps(s))
    out = tmp_path / "out"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "afc_jax.cli",
                "sweep",
                str(p),
                "--out",
                str(out),
                "--quiet",
                "--samples",
                "0",
                "--memory-mb",
                "0.05",
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for p in specs
    ]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    ok = [k for k, (rc, _) in enumerate(results) if rc == 0]
    assert len(ok) >= 1
    for k, (rc, err) in enumerate(results):
        if rc != 0:
            assert rc == 2 and ("another afc-jax sweep" in err or "different spec" in err), err
    winner = (SPEC, other)[ok[-1]]
    data = np.load(out / "sweep.npz")
    np.testing.assert_allclose(
        data["axis_a_right"], np.linspace(-30, winner["axes"][1]["values"]["stop"], 11, endpoint=False)
    )
    assert json.loads((out / "sweep.json").read_text())["spec"] == winner
    clean = tmp_path / "clean"
    run_sweep(winner, clean, samples_out=0)
    for key in ("first_kind", "second_kind", "quality_first"):
        np.testing.assert_array_equal(data[key], np.load(clean / "sweep.npz")[key])


def test_bad_chunks_are_recomputed_with_a_warning(tmp_path):
    spec = copy.deepcopy(SPEC)
    spec["axes"][0]["values"]["num"] = 80  # 880 placements: four chunks of 256 (the smallest chunk)
    run_sweep(spec, tmp_path, memory_mb=0.05, samples_out=0)
    good = dict(np.load(tmp_path / "sweep.npz"))
    chunks = sorted((tmp_path / "chunks").glob("chunk_*.npz"))
    assert len(chunks) >= 3
    chunks[1].write_bytes(chunks[0].read_bytes())  # a chunk replaced by another chunk
    chunks[2].write_bytes(chunks[2].read_bytes()[:100])  # a truncated chunk
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        again = run_sweep(spec, tmp_path, memory_mb=0.05, samples_out=0)
    msgs = [str(x.message) for x in w if issubclass(x.category, StoreWarning)]
    assert any(chunks[1].name in m and "holds chunk 0" in m for m in msgs)
    assert any(chunks[2].name in m and "cannot be read" in m for m in msgs)
    assert again["computed_now"] == 2 * again["chunk"]
    for key, v in good.items():
        np.testing.assert_array_equal(np.load(tmp_path / "sweep.npz")[key], v)
    # a third run finds every chunk verified
    assert run_sweep(spec, tmp_path, memory_mb=0.05, samples_out=0)["computed_now"] == 0


def test_a_spec_stamp_without_chunks_is_taken_over(tmp_path):
    run_sweep(SPEC, tmp_path, samples_out=0)
    for c in (tmp_path / "chunks").glob("*.npz"):
        c.unlink()
    other = copy.deepcopy(SPEC)
    other["axes"][0]["values"]["num"] = 5
    assert run_sweep(other, tmp_path, samples_out=0)["placements"] == 5 * 11


def test_final_files_are_replaced_atomically(tmp_path, monkeypatch):
    run_sweep(SPEC, tmp_path, samples_out=0)
    before = (tmp_path / "sweep.npz").read_bytes()

    def broken_savez(f, **arrays):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        atomic_savez(tmp_path / "sweep.npz", compressed=True, x=np.zeros(3))
    assert (tmp_path / "sweep.npz").read_bytes() == before


# ------------------------------------------------------------------------------------------ clean exits


def test_broken_pipe_is_a_quiet_exit(tmp_path):
    path = tmp_path / "many.jsonl"
    # 600 scenes of one 2D shape: about 0.5 MB of output, far more than a pipe holds
    path.write_text("\n".join(json.dumps(s) for s in gen.random_scenes(600, seed=1, dims=(2,))) + "\n")
    p = subprocess.run(
        f"{sys.executable} -m afc_jax.cli check --json --quiet {path} | head -1",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert len(p.stdout.splitlines()) == 1 and json.loads(p.stdout)["index"] == 0
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr


def test_ctrl_c_in_a_sweep_says_how_to_resume(tmp_path):
    spec = copy.deepcopy(SPEC)
    spec["axes"][0]["values"]["num"] = 3000
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "afc_jax.cli",
            "sweep",
            str(path),
            "--out",
            str(tmp_path / "o"),
            "--quiet",
            "--memory-mb",
            "0.2",
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "AFC_JAX_CACHE_DIR": ""},
        # a shell's background job (`cmd &`) starts with SIGINT ignored, and Python then installs no
        # KeyboardInterrupt handler: give the child the default disposition, however pytest was started
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 300
    while time.time() < deadline and not list((tmp_path / "o" / "chunks").glob("chunk_*.npz")):
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 130 and "interrupted: rerun the same command to resume" in err
    assert "Traceback" not in err
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet", "--samples", "0"]) == 0


@pytest.mark.parametrize(
    "args, words",
    [
        (["--starts", "0"], "--starts"),
        (["--steps", "-1"], "--steps"),
        (["--lr", "0"], "--lr"),
        (["--seed", "-1"], "--seed"),
    ],
)
def test_optimise_arguments_are_checked_up_front(tmp_path, capsys, args, words):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(gen.line_of_discs(2)))
    argv = ["optimise", str(path), "--fingers", "3", "--out", str(tmp_path / "o"), *args]
    assert main(argv) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_help_documents_the_spec_and_the_columns(capsys):
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "finger_azimuth" in out and '"values"' in out and "sweep.npz" in out
    with pytest.raises(SystemExit):
        main(["check", "--help"])
    out = capsys.readouterr().out
    assert "Q_second" in out and "rkB" in out and "undecided" in out


# ------------------------------------------------------------------------------------------ one API


def test_check_and_analyse_take_scenes_or_dicts():
    scene = afc_jax.parse_scene(SCENE)
    a, b = afc_jax.check(scene), afc_jax.check(SCENE)
    assert a == b and a["second_kind"]["holds"] is True
    reps = afc_jax.analyse([SCENE, scene])
    assert reps[0] == reps[1] == a
    with pytest.raises(SceneError, match=r"scenes\[1\]\.dim"):
        afc_jax.analyse([SCENE, with_(SCENE, ("dim",), 4)])


# ------------------------------------------------------------------------------------------ the hang


@pytest.mark.parametrize("dim", [2, 3])
def test_the_jitted_analysis_makes_no_lapack_call(dim):
    """Batched LAPACK calls deadlock XLA:CPU's thread pool (sweeps/hang_repro.py): none may be compiled in."""
    scenes = [afc_jax.parse_scene(s) for s in gen.random_scenes(32, seed=4, dims=(dim,))]
    batch = afc_jax.pack(scenes)
    for fn in (afc_jax.analyse_batch, lambda b: afc_jax.quality(b), lambda b: afc_jax.quality(b, 1e-3)):
        text = jax.jit(fn).lower(batch).compile().as_text().lower()
        assert 'custom_call_target="lapack' not in text and " custom-call(" not in text


# ------------------------------------------------------------------------------------------ pictures


def test_a_kind_that_holds_nowhere_is_said_so_and_the_backend_is_left_alone(tmp_path):
    run_sweep(SPEC, tmp_path, samples_out=0)  # case 2's end fingers: the first kind in places, never the second
    from afc_jax import plot

    texts = lambda fig: [t.get_text() for t in fig.axes[0].texts]  # noqa: E731
    assert "the second kind holds nowhere\nin this sweep" in texts(plot.heatmap(tmp_path / "sweep.npz", "second"))
    assert texts(plot.heatmap(tmp_path / "sweep.npz", "first", tmp_path / "h.png")) == []
    assert (tmp_path / "h.png").stat().st_size > 1000
    code = (
        "import matplotlib; matplotlib.use('svg'); from afc_jax import plot, generate as g; "
        "plot.draw_scene(g.paper_case(3), 's.png'); print(matplotlib.get_backend())"
    )
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.stdout.strip() == "svg", p.stderr


def test_sweep_and_optimise_take_a_scene_too(tmp_path):
    from afc_jax.optimise import optimise

    scene = afc_jax.parse_scene(SPEC["scene"])
    a = run_sweep(SPEC, tmp_path / "a", samples_out=0)
    b = run_sweep({**SPEC, "scene": scene}, tmp_path / "b", samples_out=0)
    assert a["counts"] == b["counts"]
    np.testing.assert_array_equal(np.load(tmp_path / "a" / "sweep.npz")["quality_first"],
                                  np.load(tmp_path / "b" / "sweep.npz")["quality_first"])
    small = dict(starts=4, steps=3, seed=1)
    r1 = optimise(gen.line_of_discs(2), 3, "second", **small)
    r2 = optimise(afc_jax.parse_scene(gen.line_of_discs(2)), 3, "second", **small)
    assert r1.success_rate == r2.success_rate and r1.best_quality == r2.best_quality
    with pytest.raises(ValueError, match="^kind must be"):  # library messages carry no CLI prefix
        optimise(gen.line_of_discs(2), 3, "third")


def test_scenes_compare_and_hash_by_content():
    a, b = afc_jax.parse_scene(SCENE), afc_jax.parse_scene(copy.deepcopy(SCENE))
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != afc_jax.parse_scene(gen.paper_case(1))


def test_a_scene_too_far_from_the_origin_for_its_size_is_refused():
    far = copy.deepcopy(SCENE)
    for o in far["objects"]:
        o["position"][0] += 1e50
    for c in far["fingers"] + far["object_contacts"]:
        c["point"][0] += 1e50
    with pytest.raises(SceneError) as e:
        afc_jax.parse_scene(far)
    assert e.value.field == "objects[0].position" and "move the scene nearer the origin" in e.value.message
    near = copy.deepcopy(SCENE)
    for o in near["objects"]:
        o["position"][0] += 1e6
    for c in near["fingers"] + near["object_contacts"]:
        c["point"][0] += 1e6
    assert afc_jax.check(near)["second_kind"]["holds"] is True  # a million sizes away is still resolved

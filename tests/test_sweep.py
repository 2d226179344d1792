"""Placement sweeps: device-built placements against host-built scenes, resume, spec errors."""

import copy
import json
import math

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from afc_jax.cli import main
from afc_jax.sweep import SpecError, run_sweep

SPEC = {"scene": gen.paper_case(2), "axes": [
    {"name": "a_left", "kind": "finger_angle", "finger": 0, "values": {"start": 150, "stop": 210, "num": 24}},
    {"name": "a_right", "kind": "finger_angle", "finger": 1, "values": {"start": -30, "stop": 30, "num": 23}},
    {"name": "mu", "kind": "mu", "values": [0.5, 1.0]}]}


def host_scene(a_left, a_right, mu):
    s = gen.paper_case(2)
    s["fingers"] = [gen.finger_on_disc(s, 0, a_left, mu), gen.finger_on_disc(s, 2, a_right, mu)]
    s["object_contacts"] = [{**c, "mu": mu} for c in s["object_contacts"]]
    return s


def test_grid_matches_host_built_scenes(tmp_path):
    summary = run_sweep(SPEC, tmp_path, memory_mb=1)  # a tiny budget: several chunks
    assert summary["placements"] == 24 * 23 * 2 and summary["chunk"] < summary["placements"]
    data = np.load(tmp_path / "sweep.npz")
    assert data["first_kind"].shape == (24, 23, 2, 3) and data["second_kind"].shape == (24, 23, 2)
    grid = [(i, j, k) for i in range(24) for j in range(23) for k in range(2)]
    scenes = [host_scene(data["axis_a_left"][i], data["axis_a_right"][j], data["axis_mu"][k]) for i, j, k in grid]
    reps = afc_jax.analyse([afc_jax.parse_scene(s) for s in scenes])
    for (i, j, k), r in zip(grid, reps):
        assert bool(data["first_kind_all"][i, j, k]) == r["first_kind"]["holds"]
        assert list(data["first_kind"][i, j, k]) == r["first_kind"]["per_object"]
        assert bool(data["second_kind"][i, j, k]) == r["second_kind"]["holds"]
        assert data["quality_first"][i, j, k] == pytest.approx(r["first_kind"]["quality"], rel=1e-9, abs=1e-12)
    assert data["first_kind_all"].any() and not data["first_kind_all"].all()
    assert not data["undecided"].any()


def test_resume_computes_only_missing_chunks(tmp_path):
    first = run_sweep(SPEC, tmp_path, memory_mb=1)
    before = dict(np.load(tmp_path / "sweep.npz"))
    chunks = sorted((tmp_path / "chunks").glob("chunk_*.npz"))
    chunks[1].unlink()  # as if killed before this chunk was written
    again = run_sweep(SPEC, tmp_path, memory_mb=1)
    assert again["computed_now"] == first["chunk"]
    assert again["resumed_from_disk"] == first["placements"] - first["chunk"]
    after = np.load(tmp_path / "sweep.npz")
    for key, v in before.items():
        np.testing.assert_array_equal(after[key], v)
    other = copy.deepcopy(SPEC)
    other["axes"][2]["values"] = [0.7]
    with pytest.raises(SpecError, match="different spec"):
        run_sweep(other, tmp_path)


def test_3d_sphere_angles_and_finger_object(tmp_path):
    from examples_spheres import spheres_scene

    spec = {"scene": spheres_scene(), "axes": [
        {"name": "az", "kind": "finger_azimuth", "finger": 1, "values": [0.0, 45.0, 90.0, 180.0]},
        {"name": "el", "kind": "finger_elevation", "finger": 1, "values": [-60.0, 0.0, 30.0]},
        {"name": "obj", "kind": "finger_object", "finger": 1, "values": [0, 1]}]}
    run_sweep(spec, tmp_path)
    data = np.load(tmp_path / "sweep.npz")
    for i, az in enumerate(data["axis_az"]):
        for j, el in enumerate(data["axis_el"]):
            for k, obj in enumerate(data["axis_obj"]):
                s = spheres_scene()
                o = s["objects"][int(obj)]
                u = np.array([math.cos(math.radians(el)) * math.cos(math.radians(az)),
                              math.cos(math.radians(el)) * math.sin(math.radians(az)), math.sin(math.radians(el))])
                s["fingers"][1] = {"object": int(obj), "point": (np.array(o["position"]) + o["radius"] * u).tolist(),
                                   "normal": (-u).tolist(), "mu": s["fingers"][1]["mu"]}
                r = afc_jax.check(s)
                assert bool(data["first_kind_all"][i, j, k]) == r["first_kind"]["holds"]
                assert bool(data["second_kind"][i, j, k]) == r["second_kind"]["holds"]


def test_random_samples_and_cli(tmp_path, capsys):
    spec = copy.deepcopy(SPEC)
    spec["samples"] = 300
    spec["seed"] = 5
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["placements"] == 300 and out["shape"] == [300]
    grid = copy.deepcopy(SPEC)
    grid["axes"] = grid["axes"][:2]
    path.write_text(json.dumps(grid))
    assert main(["sweep", str(path), "--out", str(tmp_path / "grid"), "--quiet"]) == 0
    assert (tmp_path / "grid" / "heatmap_first.png").stat().st_size > 1000
    assert (tmp_path / "grid" / "scene.png").stat().st_size > 1000
    # samples.jsonl: full scenes with their verdicts, re-checked by the scene path and by HiGHS
    recs = [json.loads(line) for line in (tmp_path / "grid" / "samples.jsonl").read_text().splitlines()]
    assert len(recs) == min(1000, 24 * 23)
    reps = afc_jax.analyse([afc_jax.parse_scene(r["scene"]) for r in recs])
    for r, rep in zip(recs, reps):
        assert (r["first_kind"], r["per_object"], r["second_kind"]) == \
            (rep["first_kind"]["holds"], rep["first_kind"]["per_object"], rep["second_kind"]["holds"])
    from highs_oracle import oracle

    for r in recs[:: max(1, len(recs) // 20)]:
        ref = oracle(r["scene"])
        assert (ref["first_kind"], ref["second_kind"]) == (r["first_kind"], r["second_kind"])
    data = np.load(tmp_path / "grid" / "sweep.npz")
    i, j = recs[5]["grid_index"]
    assert bool(data["second_kind"][i, j]) == recs[5]["second_kind"]


@pytest.mark.parametrize("change,words", [
    (lambda s: s["axes"][0].update(kind="spin"), "axes[0].kind"),
    (lambda s: s["axes"][0].update(finger=9), "axes[0].finger"),
    (lambda s: s["axes"][0].update(values=[]), "axes[0].values"),
    (lambda s: s["axes"][2].update(values=[-1.0]), "axes[2].values"),
    (lambda s: s["axes"][0].update(kind="finger_azimuth"), "does not apply"),
    (lambda s: s["scene"]["objects"][0].pop("radius"), "radius"),
    (lambda s: s["scene"]["fingers"][0].update(mu=-1), "scene.fingers[0].mu"),
])
def test_spec_errors(tmp_path, change, words):
    spec = copy.deepcopy(SPEC)
    change(spec)
    with pytest.raises(SpecError, match=words.replace("[", r"\[").replace("]", r"\]")):
        run_sweep(spec, tmp_path)

"""Sweeps and the optimiser on shapes: device placements against host-built scenes (rays, perimeter,
surface sites), a box sliding along its neighbour with automatic contacts, and a grasp search on boxes."""

import copy
import json
import warnings

import numpy as np
import pytest

import afc_jax
from afc_jax.optimise import optimise
from afc_jax.sweep import SpecError, run_sweep
from conftest import ROOT, key_ours

BOOKS = json.loads((ROOT / "examples" / "books_on_a_shelf.json").read_text())
STACK = json.loads((ROOT / "examples" / "stacked_boxes.json").read_text())


def _compare(out, scenes_at):
    """Every placement of a finished sweep against the host-built scene ``scenes_at(index)``."""
    data = np.load(out / "sweep.npz")
    shape = data["second_kind"].shape
    grid = list(np.ndindex(*shape))
    reps = afc_jax.analyse([afc_jax.parse_scene(scenes_at(idx)) for idx in grid])
    for idx, r in zip(grid, reps):
        assert list(data["first_kind"][idx]) == r["first_kind"]["per_object"], idx
        assert bool(data["second_kind"][idx]) == r["second_kind"]["holds"], idx
        assert data["quality_second"][idx] == pytest.approx(r["second_kind"]["quality"], rel=1e-9, abs=1e-12)
    return data


def test_finger_angles_on_boxes_place_like_rays_on_the_host(tmp_path):
    spec = {
        "scene": BOOKS,
        "axes": [
            {"name": "a0", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 16}},
            {"name": "a1", "kind": "finger_angle", "finger": 1, "values": {"start": 5, "stop": 365, "num": 12}},
        ],
    }
    run_sweep(spec, tmp_path, samples_out=5)
    vals = [np.linspace(0, 360, 16, endpoint=False), np.linspace(5, 365, 12, endpoint=False)]

    def host(idx):
        s = copy.deepcopy(BOOKS)
        for f, v in zip((0, 1), (vals[0][idx[0]], vals[1][idx[1]])):
            a = np.radians(v)
            s["fingers"][f]["direction"] = [np.cos(a), np.sin(a)]
        return s

    data = _compare(tmp_path, host)
    assert data["first_kind_all"].any() and not data["first_kind_all"].all()
    sample = json.loads((tmp_path / "samples.jsonl").read_text().splitlines()[0])
    again = afc_jax.check(sample["scene"])  # samples are full scenes, shapes included
    assert again["second_kind"]["holds"] == sample["second_kind"] and "shape" in sample["scene"]["objects"][0]


def test_perimeter_and_site_axes_place_on_the_surface(tmp_path):
    spec = {
        "scene": BOOKS,
        "axes": [{"name": "s2", "kind": "finger_perimeter", "finger": 2, "values": {"start": 0, "stop": 1, "num": 40}}],
    }
    run_sweep(spec, tmp_path / "p", samples_out=0)
    shape = afc_jax.parse_scene(BOOKS).shapes[1]
    from afc_jax import _surface
    from afc_jax._shapes import surfaces

    surf = surfaces([shape], 2)

    def host(idx):
        s = copy.deepcopy(BOOKS)
        p, n = _surface.perimeter_point(surf, 0, idx[0] / 40, xp=np)
        s["fingers"][2] = {"object": 1, "point": p.tolist(), "normal": n.tolist(), "mu": 0.5}
        return s

    _compare(tmp_path / "p", host)
    spec = {
        "scene": STACK,
        "axes": [
            {
                "name": "site",
                "kind": "finger_site",
                "finger": 3,
                "sites": 30,
                "values": {"start": 0, "stop": 29, "num": 30},
            }
        ],
    }
    run_sweep(spec, tmp_path / "s", samples_out=0)
    top = afc_jax.parse_scene(STACK).shapes[1]
    pts, nrm = top.sites(30, seed=0)

    def host3(idx):
        s = copy.deepcopy(STACK)
        s["fingers"][3] = {"object": 1, "point": pts[idx[0]].tolist(), "normal": nrm[idx[0]].tolist(), "mu": 0.5}
        return s

    data = _compare(tmp_path / "s", host3)
    assert data["second_kind"].any() and not data["second_kind"].all()


def test_a_box_sliding_along_its_neighbour_keeps_its_contacts_right(tmp_path):
    spec = {
        "scene": BOOKS,
        "axes": [
            {
                "name": "y1",
                "kind": "object_position",
                "object": 1,
                "direction": [0, 1],
                "values": {"start": -1.0, "stop": 1.0, "num": 9},
            },
            {"name": "a0", "kind": "finger_angle", "finger": 0, "values": [170.0, 200.0]},
        ],
    }
    run_sweep(spec, tmp_path, samples_out=0)
    ys = np.linspace(-1, 1, 9)

    def host(idx):
        s = copy.deepcopy(BOOKS)
        s["objects"][1]["position"][1] += ys[idx[0]]
        s["fingers"][2]["direction"] = BOOKS["fingers"][2]["direction"]
        a = np.radians([170.0, 200.0][idx[1]])
        s["fingers"][0]["direction"] = [np.cos(a), np.sin(a)]
        # the middle book's finger keeps its point relative to the book: its ray from the moved centre
        return s

    data = _compare(tmp_path, host)
    assert len(set(data["quality_second"][:, 0].round(9))) > 1  # the patch changes as the book slides
    apart = copy.deepcopy(spec)
    apart["axes"][0]["values"] = [0.0, 2.5, 3.5]  # 3.5 > 3: the middle book no longer touches its neighbours
    with pytest.warns(UserWarning, match="separates from its neighbours at 1 of 3 values"):
        afc_jax.sweep.load_spec(apart)
    apart["axes"][0]["direction"] = [1, 0]
    apart["axes"][0]["values"] = [0.0, 0.5]  # into the third book
    with pytest.raises(SpecError, match=r"axes\[0\]\.values\[1\] = 0.5: objects 1 and 2 overlap"):
        afc_jax.sweep.load_spec(apart)
    explicit = copy.deepcopy(spec)
    explicit["scene"] = afc_jax.parse_scene(BOOKS).to_json()
    with pytest.raises(SpecError, match='needs "object_contacts": "auto"'):
        afc_jax.sweep.load_spec(explicit)


def test_finger_axes_need_a_shape_and_the_right_dimension():
    scene = {
        "dim": 2,
        "objects": [{"position": [0, 0], "mass": 1, "inertia": 1}],
        "fingers": [{"object": 0, "point": [1, 0], "normal": [-1, 0], "mu": 1}],
    }
    with pytest.raises(SpecError, match=r"scene.objects\[0\]: axes\[0\] \(finger_angle\) places a finger"):
        afc_jax.sweep.load_spec({"scene": scene, "axes": [{"kind": "finger_angle", "finger": 0, "values": [0.0]}]})
    with pytest.raises(SpecError, match="finger_perimeter does not apply to a 3D scene"):
        afc_jax.sweep.load_spec({"scene": STACK, "axes": [{"kind": "finger_perimeter", "finger": 0, "values": [0.1]}]})
    with pytest.raises(SpecError, match="site numbers must be integers 0..9"):
        afc_jax.sweep.load_spec(
            {"scene": STACK, "axes": [{"kind": "finger_site", "finger": 0, "sites": 10, "values": [3, 10]}]}
        )


def test_the_optimiser_finds_grasps_on_boxes_and_checks_them_exactly():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = optimise(BOOKS, 3, "second", starts=24, steps=80, seed=1)
    assert out.successes > 0
    best = afc_jax.parse_scene(out.best)
    rep = afc_jax.check(best)
    assert rep["second_kind"]["holds"] and rep["second_kind"]["quality"] == pytest.approx(out.best_quality)
    shapes = best.shapes
    for o, p, n in zip(best.finger_objects, best.finger_points, best.finger_normals):
        assert abs(shapes[o].inside_depth(p)) < 1e-9  # on its book's surface
        assert shapes[o].inside_depth(p + 1e-3 * n) > 0  # pushing inward
        others = [shapes[j].inside_depth(p) for j in range(best.m) if j != o]
        assert max(others) < -0.05 * min(s.size for s in shapes) + 1e-12  # clear of the other books
    assert key_ours(rep)[2]


def _in_units(scene: dict, s: float, k: float, shift) -> dict:
    """A 2D shape scene with lengths x s, masses x k, moved by shift (in the new units)."""
    out = copy.deepcopy(scene)
    for o in out["objects"]:
        o["position"] = (np.asarray(o["position"]) * s + shift).tolist()
        o["density"] *= k / s**2
        o["shape"]["size"] = [v * s for v in o["shape"]["size"]]
    return out


def test_a_perimeter_sweep_through_the_corners_is_the_same_in_any_units(tmp_path):
    """Grid values that land exactly on a box's corner (s = 1/8 on a 1 x 3 book) put the finger on the edge
    that starts there in any units: in millimetres or inches, rounding had moved it to the edge before, and
    about 100 of the books' 96 x 96 placements changed verdicts."""
    spec = json.loads((ROOT / "sweeps" / "specs" / "books_three_fingers.json").read_text())
    for ax in spec["axes"]:
        ax["values"]["num"] = 24  # corners at 3/24, 12/24 and 15/24
    runs = []
    for n, (s, k, shift) in enumerate([(1.0, 1.0, 0.0), (1e-3, 1e-3, 10.0), (0.0254, 0.4536, -3.0)]):
        sp = dict(spec, scene=_in_units(spec["scene"], s, k, shift))
        run_sweep(sp, tmp_path / str(n), samples_out=0)
        runs.append(np.load(tmp_path / str(n) / "sweep.npz"))
    assert runs[0]["first_kind"].any() and not runs[0]["first_kind"].all()
    for r in runs[1:]:
        for key in ("first_kind", "second_kind", "undecided"):
            assert np.array_equal(r[key], runs[0][key]), key

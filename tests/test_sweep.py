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

SPEC = {
    "scene": gen.paper_case(2),
    "axes": [
        {"name": "a_left", "kind": "finger_angle", "finger": 0, "values": {"start": 150, "stop": 210, "num": 24}},
        {"name": "a_right", "kind": "finger_angle", "finger": 1, "values": {"start": -30, "stop": 30, "num": 23}},
        {"name": "mu", "kind": "mu", "values": [0.5, 1.0]},
    ],
}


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


def test_a_sweep_of_verdicts_only_gives_the_verdicts_of_the_full_sweep(tmp_path, capsys):
    """``"verdicts_only": true`` (the CLI's ``--verdicts-only``): the same verdict arrays as the full sweep,
    on a grid and adaptively, no quality stored, the most tolerant placement without Q, samples with null
    qualities, a verdict heat map; with ``"margin"`` or not a bool, an error naming the field."""
    from afc_jax import plot

    spec = {  # paper case 3, two of its four fingers moved: both kinds hold somewhere and fail somewhere
        "scene": gen.paper_case(3),
        "axes": [
            {"name": "a0", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 24}},
            {"name": "a1", "kind": "finger_angle", "finger": 1, "values": {"start": 0, "stop": 360, "num": 23}},
        ],
    }
    full = run_sweep(spec, tmp_path / "full", samples_out=20)
    fast = run_sweep({**spec, "verdicts_only": True}, tmp_path / "fast", samples_out=20)
    a, b = np.load(tmp_path / "full" / "sweep.npz"), np.load(tmp_path / "fast" / "sweep.npz")
    assert "quality_first" in a.files and "quality_first" not in b.files and "quality_second" not in b.files
    for key in ("first_kind", "first_kind_all", "second_kind", "undecided", "tolerance_first", "tolerance_second"):
        np.testing.assert_array_equal(b[key], a[key], key)
    assert fast["counts"] == full["counts"] and 0 < a["second_kind"].sum() <= a["first_kind_all"].sum() < 24 * 23
    for kind in ("first", "second"):
        assert fast["tolerance"][kind]["quality"] is None
        assert fast["tolerance"][kind]["tolerance_deg"] == full["tolerance"][kind]["tolerance_deg"]
    recs = [json.loads(x) for x in (tmp_path / "fast" / "samples.jsonl").read_text().splitlines()]
    assert len(recs) == 20 and all(r["quality_first"] is None and r["quality_second"] is None for r in recs)
    fig = plot.heatmap(tmp_path / "fast" / "sweep.npz", "first")
    assert "verdicts only" in fig.axes[0].get_title()
    adaptive = run_sweep({**spec, "verdicts_only": True}, tmp_path / "adaptive", samples_out=0, adaptive=True)
    assert adaptive["counts"] == full["counts"]
    np.testing.assert_array_equal(np.load(tmp_path / "adaptive" / "sweep.npz")["second_kind"], a["second_kind"])
    with pytest.raises(SpecError, match="verdicts_only: the margins need Q"):
        run_sweep({**SPEC, "verdicts_only": True, "margin": True}, tmp_path / "both")
    with pytest.raises(SpecError, match="verdicts_only: must be true or false, got 'yes'"):
        run_sweep({**SPEC, "verdicts_only": "yes"}, tmp_path / "bad")
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "cli"), "--quiet", "--verdicts-only"]) == 0
    assert json.loads(capsys.readouterr().out)["counts"] == full["counts"]
    assert (tmp_path / "cli" / "heatmap_second.png").exists()
    assert "quality_first" not in np.load(tmp_path / "cli" / "sweep.npz").files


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

    spec = {
        "scene": spheres_scene(),
        "axes": [
            {"name": "az", "kind": "finger_azimuth", "finger": 1, "values": [0.0, 45.0, 90.0, 180.0]},
            {"name": "el", "kind": "finger_elevation", "finger": 1, "values": [-60.0, 0.0, 30.0]},
            {"name": "obj", "kind": "finger_object", "finger": 1, "values": [0, 1]},
        ],
    }
    run_sweep(spec, tmp_path)
    data = np.load(tmp_path / "sweep.npz")
    for i, az in enumerate(data["axis_az"]):
        for j, el in enumerate(data["axis_el"]):
            for k, obj in enumerate(data["axis_obj"]):
                s = spheres_scene()
                o = s["objects"][int(obj)]
                u = np.array(
                    [
                        math.cos(math.radians(el)) * math.cos(math.radians(az)),
                        math.cos(math.radians(el)) * math.sin(math.radians(az)),
                        math.sin(math.radians(el)),
                    ]
                )
                s["fingers"][1] = {
                    "object": int(obj),
                    "point": (np.array(o["position"]) + o["radius"] * u).tolist(),
                    "normal": (-u).tolist(),
                    "mu": s["fingers"][1]["mu"],
                }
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
        assert (r["first_kind"], r["per_object"], r["second_kind"]) == (
            rep["first_kind"]["holds"],
            rep["first_kind"]["per_object"],
            rep["second_kind"]["holds"],
        )
    from highs_oracle import oracle

    for r in recs[:: max(1, len(recs) // 20)]:
        ref = oracle(r["scene"])
        assert (ref["first_kind"], ref["second_kind"]) == (r["first_kind"], r["second_kind"])
    data = np.load(tmp_path / "grid" / "sweep.npz")
    i, j = recs[5]["grid_index"]
    assert bool(data["second_kind"][i, j]) == recs[5]["second_kind"]


@pytest.mark.parametrize(
    "change,words",
    [
        (lambda s: s["axes"][0].update(kind="spin"), "axes[0].kind"),
        (lambda s: s["axes"][0].update(finger=9), "axes[0].finger"),
        (lambda s: s["axes"][0].update(values=[]), "axes[0].values"),
        (lambda s: s["axes"][2].update(values=[-1.0]), "axes[2].values"),
        (lambda s: s["axes"][0].update(kind="finger_azimuth"), "does not apply"),
        (lambda s: s["scene"]["objects"][0].pop("radius"), "radius"),
        (lambda s: s["scene"]["fingers"][0].update(mu=-1), "scene.fingers[0].mu"),
    ],
)
def test_spec_errors(tmp_path, change, words):
    spec = copy.deepcopy(SPEC)
    change(spec)
    with pytest.raises(SpecError, match=words.replace("[", r"\[").replace("]", r"\]")):
        run_sweep(spec, tmp_path)


def test_object_position_moves_fingers_and_contacts(tmp_path):
    """Moving disc 1 of three up or down: its finger and both contacts follow; verdicts equal host-built scenes."""

    def host(dy, a1):
        s = gen.chain_of_discs([(0.0, 0.0), (2.0, dy), (4.0, 0.0)])
        s["fingers"] = [gen.finger_on_disc(s, 0, 180.0), gen.finger_on_disc(s, 1, a1), gen.finger_on_disc(s, 2, 0.0)]
        return s

    spec = {
        "scene": host(0.0, 90.0),
        "axes": [
            {
                "name": "dy",
                "kind": "object_position",
                "object": 1,
                "direction": [0, 2],
                "values": [-0.6, -0.2, 0.0, 0.3, 0.7],
            },
            {"name": "a1", "kind": "finger_angle", "finger": 1, "values": {"start": 0, "stop": 360, "num": 24}},
        ],
    }
    run_sweep(spec, tmp_path, samples_out=20)
    data = np.load(tmp_path / "sweep.npz")
    grid = [(i, j) for i in range(5) for j in range(24)]
    reps = afc_jax.analyse([afc_jax.parse_scene(host(data["axis_dy"][i], data["axis_a1"][j])) for i, j in grid])
    for (i, j), r in zip(grid, reps):
        assert bool(data["first_kind_all"][i, j]) == r["first_kind"]["holds"]
        assert bool(data["second_kind"][i, j]) == r["second_kind"]["holds"]
        assert data["quality_second"][i, j] == pytest.approx(r["second_kind"]["quality"], rel=1e-9, abs=1e-12)
    assert len(set(data["first_kind_all"].any(axis=1))) == 2 or len(set(data["second_kind"].any(axis=1))) == 2
    for line in open(tmp_path / "samples.jsonl"):  # samples carry the moved scene itself
        rec = json.loads(line)
        i, j = rec["grid_index"]
        want = host(data["axis_dy"][i], data["axis_a1"][j])
        np.testing.assert_allclose(rec["scene"]["objects"][1]["position"], want["objects"][1]["position"], atol=1e-12)
        for c, w in zip(rec["scene"]["object_contacts"], want["object_contacts"]):
            np.testing.assert_allclose(c["point"], w["point"], atol=1e-12)
            np.testing.assert_allclose(c["normal"], w["normal"], atol=1e-12)
        assert afc_jax.check(rec["scene"])["second_kind"]["holds"] == rec["second_kind"]


@pytest.mark.parametrize(
    "axis, words",
    [
        ({"kind": "object_position", "object": 5, "direction": [1, 0], "values": [0.0]}, "axes[0].object"),
        ({"kind": "object_position", "object": 0, "direction": [0, 0], "values": [0.0]}, "axes[0].direction"),
        ({"kind": "object_position", "object": 0, "direction": [1, 0, 0], "values": [0.0]}, "axes[0].direction"),
        ({"kind": "object_position", "object": 0, "direction": [1, 0], "values": [float("nan")]}, "axes[0].values"),
    ],
)
def test_object_position_spec_errors(axis, words):
    from afc_jax.sweep import load_spec

    with pytest.raises(SpecError, match=words.replace("[", r"\[").replace("]", r"\]")):
        load_spec({"scene": gen.paper_case(2), "axes": [axis]})


def test_resume_keeps_the_chunking_of_the_first_run(tmp_path):
    """A resumed sweep with another memory budget still reads and completes the chunks written before."""
    first = run_sweep(SPEC, tmp_path, memory_mb=1, samples_out=0)
    before = dict(np.load(tmp_path / "sweep.npz"))
    sorted((tmp_path / "chunks").glob("chunk_*.npz"))[-1].unlink()
    again = run_sweep(SPEC, tmp_path, memory_mb=4096, samples_out=0)
    assert again["chunk"] == first["chunk"] and 0 < again["computed_now"] < first["placements"]
    after = np.load(tmp_path / "sweep.npz")
    for key, v in before.items():
        np.testing.assert_array_equal(after[key], v)


def test_slices_and_marginals(tmp_path, capsys):
    """A three-axis grid: heat maps of a slice equal the sliced arrays; marginals.png is written."""
    from afc_jax.plot import reduce_grid

    path = tmp_path / "spec.json"
    path.write_text(json.dumps(SPEC))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--slice", "mu=0.9"]) == 0
    assert (out / "marginals.png").stat().st_size > 1000 and (out / "heatmap_second.png").stat().st_size > 1000
    data = np.load(out / "sweep.npz")
    Q, axes, how = reduce_grid(data, "first", {"mu": 0.9})
    np.testing.assert_array_equal(Q, data["quality_first"][:, :, 1])
    assert how == "mu = 1" and [a["kind"] for a in axes] == ["finger_angle", "finger_angle", "mu"]
    Q, _, how = reduce_grid(data, "first")
    np.testing.assert_array_equal(Q, data["quality_first"].max(axis=2))
    assert how == "max over mu"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--slice", "a_left=3"]) == 2
    assert "not an axis after the first two" in capsys.readouterr().err


def _text_outside(fig) -> list[str]:
    """What of a Figure's panels (ticks, labels, titles, legends) leaves it, and which axis (tick labels and
    label) runs into another panel's frame."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # labels are placed where the tick labels leave room only when drawn
    renderer = canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    panels = [ax for ax in fig.axes if ax.get_visible()]
    bad = []
    boxes = [(f"panel {k}", ax.get_tightbbox(renderer)) for k, ax in enumerate(panels)]
    boxes += [(repr(t.get_text()), t.get_window_extent(renderer)) for t in fig.texts if t.get_text()]
    for what, b in boxes:
        if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > W + 0.5 or b.y1 > H + 0.5:
            bad.append(f"{what} leaves the picture: {b}")
    for k, ax in enumerate(panels):
        for axis in (ax.xaxis, ax.yaxis):
            b = axis.get_tightbbox(renderer)
            for j, other in enumerate(panels):
                if b is not None and j != k and b.overlaps(other.get_window_extent(renderer)):
                    bad.append(f"an axis of panel {k} runs into panel {j}: {b}")
    return bad


def test_the_pictures_keep_their_texts_inside(tmp_path):
    """The grid pictures are laid out with fixed margins (not tight_layout): long tick labels (positions in
    millimetres), a colour bar's offset (Q of 1e-8 in millimetres and grams), two-line titles and every map
    kind stay inside the picture, clear of the neighbouring panels."""
    from afc_jax import plot

    mm = gen.paper_case(2)
    for o in mm["objects"]:
        o["position"] = [1000.0 * x - 12500.0 for x in o["position"]]
        o["radius"], o["mass"], o["inertia"] = 1000.0 * o["radius"], 1000.0 * o["mass"], 1e9 * o["inertia"]
    for c in mm["fingers"] + mm["object_contacts"]:
        c["point"] = [1000.0 * x - 12500.0 for x in c["point"]]
    specs = {
        "angles": {**SPEC, "margin": True},
        "millimetres": {
            "scene": mm,
            "axes": [
                {"name": "x_right", "kind": "object_position", "object": 2, "direction": [1, 0],
                 "values": {"start": -20000, "stop": 20000, "num": 5}},  # tick labels of six characters
                {"name": "a_left", "kind": "finger_angle", "finger": 0,
                 "values": {"start": 150, "stop": 210, "num": 6}},
            ],
        },
    }  # fmt: skip
    for name, spec in specs.items():
        out = tmp_path / name
        run_sweep(spec, out, samples_out=0)
        npz = out / "sweep.npz"
        figs = [plot.heatmap(npz, k) for k in ("first", "second")]
        figs += [plot.heatmap(npz, "first", at={"mu": 0.5})] if name == "angles" else []
        figs += [plot.margin_map(npz, k) for k in ("first", "second")] if name == "angles" else []
        figs += [plot.tolerance_map(npz, "first")] if name == "angles" else []
        figs.append(plot.marginals(npz, out / "m.png"))
        for fig in figs:
            assert _text_outside(fig) == [], name
    summary = run_sweep({**SPEC, "samples": 200, "seed": 1}, tmp_path / "samples", samples_out=0)
    assert _text_outside(plot.sample_marginals(summary, tmp_path / "samples" / "m.png")) == []
    # the check itself fails on a crowded picture
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5))
    a, b = fig.subplots(1, 2)
    a.set_ylabel("a long label that cannot fit"), b.set_ylabel("fraction of placements with AFC")
    assert _text_outside(fig)

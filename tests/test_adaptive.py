"""Adaptive boundary refinement: exact on regions wider than the coarse step, what it misses, and the
adaptive sweep of case 2 against the full grid."""

import json

import numpy as np

from afc_jax._adaptive import coarse_step, refine
from afc_jax.sweep import run_sweep

KEYS = ("first_kind_all", "second_kind", "quality_first")


def synthetic(shape, inside):
    """A solve function over a grid whose verdicts are ``inside(index arrays)``; counts the calls."""
    calls = []

    def solve(flat):
        calls.append(len(flat))
        idx = np.unravel_index(flat, shape)
        a = inside(*idx)
        return {"first_kind_all": a, "second_kind": a & (idx[0] % 2 == 0) | a, "quality_first": a * 1.0}

    return solve, calls


def test_regions_wider_than_the_coarse_step_are_found_exactly():
    shape = (256, 200)
    disc = lambda i, j: (i - 100) ** 2 + (j - 90) ** 2 < 40**2  # noqa: E731
    ring = lambda i, j: disc(i, j) & ~((i - 100) ** 2 + (j - 90) ** 2 < 20**2)  # noqa: E731
    for inside in (disc, ring):
        solve, calls = synthetic(shape, inside)
        out, solved = refine(solve, shape, [True, False], KEYS, h=16)
        truth = inside(*np.indices(shape))
        assert np.array_equal(out["first_kind_all"], truth)
        assert solved.mean() < 0.2 and sum(calls) == solved.sum()


def test_what_lies_strictly_inside_a_coarse_cell_is_missed():
    shape = (128, 128)
    tiny = lambda i, j: (abs(i - 37) < 3) & (abs(j - 45) < 3)  # noqa: E731  5 x 5, between the corners
    solve, _ = synthetic(shape, tiny)
    out, _ = refine(solve, shape, [False, False], KEYS, h=16)
    assert not out["first_kind_all"].any()  # the documented limit: narrower than h, touching no corner
    out, _ = refine(solve, shape, [False, False], KEYS, h=4)
    assert np.array_equal(out["first_kind_all"], tiny(*np.indices(shape)))


def test_coarse_step_keeps_32_values_per_axis():
    assert coarse_step((1440, 1440)) == 32 and coarse_step((144, 144, 144)) == 4 and coarse_step((48, 48)) == 1


def test_adaptive_case2_equals_the_full_grid(tmp_path):
    spec = json.loads(open("sweeps/specs/case2_end_fingers.json").read())
    for a in spec["axes"]:
        a["values"]["num"] = 256
    full = run_sweep(spec, tmp_path / "full", samples_out=0)
    ad = run_sweep(spec, tmp_path / "adaptive", samples_out=0, adaptive=True)
    a, b = np.load(tmp_path / "adaptive" / "sweep.npz"), np.load(tmp_path / "full" / "sweep.npz")
    for key in ("first_kind_all", "second_kind", "first_kind"):
        assert np.array_equal(a[key], b[key])
    assert ad["evaluated"] == a["evaluated"].sum() < 0.1 * full["placements"]
    ev = a["evaluated"]
    assert np.array_equal(a["quality_first"][ev], b["quality_first"][ev])  # solved placements are exact


def test_polish_brackets_a_boundary_the_parents_step_over():
    """A wavy boundary with teeth one step wide: the parent rule fills some tooth tips wrongly; polish
    rounds solve the filled placements next to the boundary until the map is exact."""
    shape = (96, 96)
    wavy = lambda i, j: j < 40 + 3 * (i % 4 == 1) + 10 * np.sin(i / 9.0)  # noqa: E731
    truth = wavy(*np.indices(shape))
    solve, calls = synthetic(shape, wavy)
    out, solved = refine(solve, shape, [False, False], KEYS, h=8)
    assert not np.array_equal(out["first_kind_all"], truth)  # the teeth fool the parents
    out, solved = refine(solve, shape, [False, False], KEYS, h=8, polish=20)
    assert np.array_equal(out["first_kind_all"], truth) and solved.mean() < 0.5


def test_adaptive_sweep_resumes_from_its_level_chunks(tmp_path):
    spec = json.loads(open("sweeps/specs/case2_end_fingers.json").read())
    for a in spec["axes"]:
        a["values"]["num"] = 128
    first = run_sweep(spec, tmp_path / "a", samples_out=0, adaptive=True, memory_mb=2)
    assert first["resumed_from_disk"] == 0 and first["computed_now"] == first["evaluated"]
    files = sorted((tmp_path / "a" / "chunks").rglob("chunk_*.npz"))
    assert len(files) > 3 and len({f.parent.name for f in files}) > 1  # several levels, several chunks
    lost = files[1::2]
    for f in lost:
        f.unlink()
    ref = dict(np.load(tmp_path / "a" / "sweep.npz"))
    again = run_sweep(spec, tmp_path / "a", samples_out=0, adaptive=True, memory_mb=2)
    assert 0 < again["computed_now"] < first["evaluated"] and again["resumed_from_disk"] > 0
    assert again["computed_now"] + again["resumed_from_disk"] == first["evaluated"]
    new = np.load(tmp_path / "a" / "sweep.npz")
    for key, v in ref.items():
        np.testing.assert_array_equal(new[key], v, err_msg=key)
    assert run_sweep(spec, tmp_path / "a", samples_out=0, adaptive=True, memory_mb=2)["computed_now"] == 0

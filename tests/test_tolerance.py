"""Placement tolerance (a distance transform of the failing set in the grid's angles) against brute force,
and the estimates of random-sample sweeps (fractions with Wilson intervals, per-axis marginals)."""

import itertools
import json

import numpy as np
import pytest

from afc_jax import generate as gen
from afc_jax._tolerance import tolerance
from afc_jax.sweep import run_sweep


def brute_force(holds, axes):
    """max t such that every grid point within t degrees on every angle axis (others fixed) holds."""
    steps, periodic = [], []
    for kind, v in axes:
        step = float(v[1] - v[0]) if kind.startswith("finger_") and kind != "finger_object" else 0.0
        steps.append(step)
        periodic.append(kind in ("finger_angle", "finger_azimuth") and abs(v[-1] + step - v[0] - 360) < 1e-9)
    out = np.zeros(holds.shape)
    shape = holds.shape
    for x in itertools.product(*map(range, shape)):
        if not holds[x]:
            continue
        best = 0.0
        cands = sorted({r * s for s in steps if s for r in range(1, max(shape) + 1)})
        for t in cands:
            ok, exhausted = True, True
            ranges = []
            for a, (n, s) in enumerate(zip(shape, steps)):
                r = int(round(t / s)) if s else 0
                r = int(np.floor(t / s + 1e-9)) if s else 0
                lim = n // 2 if periodic[a] else n
                if r < lim:
                    exhausted = False
                r = min(r, lim)
                ranges.append([x[a] + k for k in range(-r, r + 1)])
            for y in itertools.product(*ranges):
                inside = all(periodic[a] or 0 <= y[a] < shape[a] for a in range(len(shape)))
                yy = tuple(y[a] % shape[a] for a in range(len(shape)))
                if not inside or not holds[yy]:
                    ok = False
                    break
            if not ok:
                break
            best = t
            if exhausted:
                break
        out[x] = best
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tolerance_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    a = np.arange(0, 360, 30.0)  # a full turn: periodic
    b = np.linspace(-40, 40, 9)  # a partial range: its ends count as failing
    holds = rng.random((12, 9, 2)) < 0.8
    axes = [("finger_angle", a), ("finger_elevation", b), ("mu", np.array([0.5, 1.0]))]
    assert np.array_equal(tolerance(holds, axes), brute_force(holds, axes))


def test_case2_most_tolerant_placement_is_the_papers(tmp_path):
    spec = json.loads(open("sweeps/specs/case2_end_fingers.json").read())
    spec["axes"][0]["values"] = {"start": 150, "stop": 210, "num": 61, "endpoint": True}
    spec["axes"][1]["values"] = {"start": -30, "stop": 30, "num": 61, "endpoint": True}
    s = run_sweep(spec, tmp_path, samples_out=0)
    best = s["tolerance"]["first"]
    assert best["placement"] == {"angle_left": 180.0, "angle_right": 0.0} and best["tolerance_deg"] == 6.0
    data = np.load(tmp_path / "sweep.npz")
    assert data["tolerance_first"].shape == (61, 61) and s["tolerance"]["second"] is None


def test_random_sample_sweeps_report_fractions_and_marginals(tmp_path):
    scene = gen.line_of_discs(3)
    scene["fingers"] = [gen.finger_on_disc(scene, i, 90.0) for i in (0, 1, 2, 0)]
    axes = [{"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 360}}
            for f in range(4)]  # fmt: skip
    s = run_sweep({"scene": scene, "axes": axes, "samples": 3000, "seed": 2}, tmp_path, samples_out=0)
    data = np.load(tmp_path / "sweep.npz")
    for kind, field in (("first", "first_kind_all"), ("second", "second_kind")):
        est = s["estimates"][kind]
        k = int(data[field].sum())
        assert est["count"] == k and est["fraction"] == k / 3000
        lo, hi = est["ci95"]
        assert lo < k / 3000 < hi and hi - lo < 0.05
        for name, m in est["marginals"].items():
            assert sum(m["count"]) == 3000 and len(m["fraction"]) == len(m["bin_edges"]) - 1
            col = data["sample_values"][:, [a["name"] for a in axes].index(name)]
            inside = (col >= m["bin_edges"][0]) & (col < m["bin_edges"][1])
            assert m["fraction"][0] == pytest.approx(data[field][inside].mean(), abs=1e-6)


def test_sobol_samples_agree_with_a_large_random_sample_and_are_tighter(tmp_path):
    """Scrambled Sobol replicates: the t interval over the replicates overlaps the Wilson interval of a
    10x larger random sample, is narrower than a random sample's of the same size, and the points fill the
    box evenly (every axis bin gets its share)."""
    pytest.importorskip("scipy")
    spec = json.loads(open("sweeps/specs/line3_three_fingers.json").read())
    big = run_sweep({**spec, "samples": 40000, "seed": 5}, tmp_path / "big", samples_out=0)["estimates"]
    same = run_sweep({**spec, "samples": 4096, "seed": 3}, tmp_path / "random", samples_out=0)["estimates"]
    s = run_sweep({**spec, "samples": 4096, "sampling": "sobol", "seed": 3}, tmp_path / "sobol", samples_out=0)
    assert s["estimates"]["sampling"] == "sobol"
    for kind in ("first", "second"):
        est = s["estimates"][kind]
        (lo, hi), (blo, bhi), (rlo, rhi) = est["ci95"], big[kind]["ci95"], same[kind]["ci95"]
        assert est["ci_method"] == "t over 8 Sobol replicates" and lo <= est["fraction"] <= hi
        assert lo < bhi and blo < hi and hi - lo < rhi - rlo
    counts = s["estimates"]["first"]["marginals"][spec["axes"][0]["name"]]["count"]
    assert max(counts) - min(counts) <= 0.01 * 4096  # low discrepancy: about 4096/12 in each bin
    again = run_sweep({**spec, "samples": 4096, "sampling": "sobol", "seed": 3}, tmp_path / "again", samples_out=0)
    assert again["estimates"] == s["estimates"]


@pytest.mark.parametrize(
    "extra, message",
    [({"sampling": "halton", "samples": 10}, "sampling: must be one of random, sobol"),
     ({"sampling": "sobol"}, 'sampling: "sobol" draws "samples"')],
)  # fmt: skip
def test_bad_sampling_is_named(extra, message):
    from afc_jax.sweep import SpecError, load_spec

    spec = json.loads(open("sweeps/specs/case2_end_fingers.json").read())
    with pytest.raises(SpecError, match=message):
        load_spec({**spec, **extra})

"""Scenes of 5-8 discs or 4-5 spheres with up to 14 fingers, written in millimetres and grams and away from the
origin: every verdict decided, and equal to the independent HiGHS oracle (on the same scenes in SI units)
wherever the oracle's verdict is robust (unchanged with mu x 0.97 and x 1.03)."""

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from conftest import key_ours, key_ref
from highs_oracle import OracleUnknown, oracle
from test_units import rescale


@pytest.fixture(scope="module")
def large():
    rng = np.random.default_rng(17)
    si = []
    for k in range(36):
        dim = 2 if k % 3 else 3
        m = int(rng.integers(5, 9)) if dim == 2 else int(rng.integers(4, 6))
        n = int(rng.integers(m, 15))
        s = gen.random_scene(rng, dim, m, n, degenerate=bool(k % 9 == 0))
        si.append(s)
    for m in (5, 6, 7, 8):  # lines of discs: end fingers (first kind only), plus one finger per disc (both kinds)
        s = gen.end_fingers(gen.line_of_discs(m, mu=0.8), mu=0.8)
        si.append(s)
        s = gen.end_fingers(gen.line_of_discs(m, mu=0.8), mu=0.8)
        s["fingers"] += [gen.finger_on_disc(s, i, 80.0 if i % 2 == 0 else 280.0, mu=0.8) for i in range(m)]
        si.append(s)
    scenes = [rescale(s, 1000.0, 1000.0, 3.0) for s in si]  # mm and g, three object sizes from the origin
    return si, afc_jax.analyse(scenes)


@pytest.mark.slow
def test_large_scenes_in_real_units_are_decided_and_right(large):
    scenes, reports = large  # the oracle judges the scenes in SI units: the verdicts do not depend on units
    assert all(None not in (r["first_kind"]["holds"], r["second_kind"]["holds"], *r["first_kind"]["per_object"])
               for r in reports)
    robust = agree = 0
    for s, r in zip(scenes, reports):
        try:
            ref = key_ref(oracle(s))
            if not ref == key_ref(oracle(s, 0.97)) == key_ref(oracle(s, 1.03)):
                continue
        except OracleUnknown:
            continue
        robust += 1
        agree += key_ours(r) == ref
    assert robust >= 0.7 * len(scenes)
    assert agree == robust
    # the set is not trivial: each kind holds somewhere and fails somewhere
    for kind in ("first_kind", "second_kind"):
        assert {r[kind]["holds"] for r in reports} == {True, False}

"""Verdicts do not depend on units or on where the scene is; Q transforms as docs/model.md says.

A change of units (lengths x s, masses x k, inertias x k s^2) multiplies each program's right-hand side by
a positive factor once its torque rows are divided by s, so the verdicts are exactly invariant; the
program values transform as z_translation -> k z, z_rotation -> k s z, and Q_unitless is unchanged.
"""

import copy

import jax
import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from conftest import degenerate_family, key_ours

UNITS = {  # name: (length factor s, mass factor k, shift in object sizes)
    "mm_g": (1000.0, 1000.0, 0.0),
    "m_kg_1mm_parts": (1e-3, 1e-9, 0.0),
    "inch_pound": (1 / 0.0254, 1 / 0.45359237, 0.0),
    "shifted_10_sizes": (1.0, 1.0, 10.0),
    "um_mg_far": (1e6, 1e6, 50.0),
}


def rescale(scene, s, k, shift):
    sc = copy.deepcopy(scene)
    off = np.full(sc["dim"], shift * s * 2.0)  # objects of the generated scenes are about 2 units across
    for o in sc["objects"]:
        o["position"] = (np.asarray(o["position"]) * s + off).tolist()
        o["inertia"] = (np.asarray(o["inertia"]) * k * s * s).tolist()
        o["mass"] *= k
        if "radius" in o:
            o["radius"] *= s
    for f in sc["fingers"] + sc["object_contacts"]:
        f["point"] = (np.asarray(f["point"]) * s + off).tolist()
    return sc


@pytest.fixture(scope="module")
def oracle_style():
    scenes = gen.random_scenes(400, seed=11)
    scenes += degenerate_family(np.random.default_rng(3), 40)  # collinear chains, fingers on the axes
    return scenes, afc_jax.analyse(scenes, details=True)


@pytest.mark.parametrize("units", sorted(UNITS))
def test_verdicts_identical_in_every_unit_system(oracle_style, units):
    scenes, base = oracle_style
    s, k, shift = UNITS[units]
    out = afc_jax.analyse([rescale(x, s, k, shift) for x in scenes], details=True)
    assert sum(None in (r["first_kind"]["holds"], r["second_kind"]["holds"]) for r in out) == 0
    assert [key_ours(r) for r in out] == [key_ours(r) for r in base]
    assert [(r["rank_DB"], r["rank_DO"]) for r in out] == [(r["rank_DB"], r["rank_DO"]) for r in base]
    for a, b, sc in zip(base, out, scenes):
        for kind in ("first_kind", "second_kind"):
            qa, qb = a[kind]["quality_unitless"], b[kind]["quality_unitless"]
            assert qb == pytest.approx(qa, rel=1e-7, abs=1e-12)
        if shift:  # far from the origin, rounding of the levers moves degenerate programs (verdicts stay)
            continue
        q = 3 if sc["dim"] == 2 else 6
        d = sc["dim"]
        factor = np.array([k if (e % q) < d else k * s for e in range(2 * q)])
        za, zb = np.array(a["z_second"], float), np.array(b["z_second"], float)
        fin = np.isfinite(za)
        assert np.array_equal(fin, np.isfinite(zb))
        np.testing.assert_allclose(zb[fin], za[fin] * factor[fin], rtol=1e-7)


@pytest.mark.parametrize("units", ["mm_g", "um_mg_far"])
def test_verdicts_only_identical_in_other_units(oracle_style, units):
    """``quality=False`` (q + 1 directions, mixing forces and torques) gives the full analysis's verdicts
    in other units and far from the origin too."""
    scenes, base = oracle_style
    out = afc_jax.analyse([rescale(x, *UNITS[units]) for x in scenes], quality=False)
    assert [key_ours(r) for r in out] == [key_ours(r) for r in base]


def test_quality_of_a_mass_change_scales_as_one_over_k(oracle_style):
    scenes, base = oracle_style
    out = afc_jax.analyse([rescale(x, 1.0, 1000.0, 0.0) for x in scenes[:100]])
    for a, b in zip(base, out):
        for kind in ("first_kind", "second_kind"):
            assert b[kind]["quality"] == pytest.approx(a[kind]["quality"] / 1000.0, rel=1e-7, abs=1e-300)


def test_unitless_quality_is_the_quality_in_the_scenes_own_units():
    """For unit discs of mass 1 whose radius of gyration about p_G is 1, both measures agree."""
    scene = gen.paper_case(3)
    sc = jax.vmap(afc_jax.scales)(afc_jax.pack([afc_jax.parse_scene(scene)]))
    L, m = float(sc.length[0]), float(sc.mass[0])
    assert L != pytest.approx(1.0) and m == pytest.approx(1.0)
    r = afc_jax.check(rescale(scene, 1.0 / L, 1.0 / m, 0.0))
    for kind in ("first_kind", "second_kind"):
        assert r[kind]["quality"] == pytest.approx(r[kind]["quality_unitless"], rel=1e-9)

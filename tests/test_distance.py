"""Distance to AFC (the QP relaxation) and the signed margin: the batched NNLS against scipy's, D = 0
exactly where the LP verdict holds and above a stated tolerance where it fails (oracle-style scenes), unit
and translation invariance, envelope-theorem gradients against finite differences, continuity across the
boundary, and the fields check --json reports."""

import copy
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls as scipy_nnls

import afc_jax
from afc_jax import generate as gen
from afc_jax._afc import analyse_batch_impl, kind_rows
from afc_jax._distance import distance
from conftest import degenerate_family
from test_units import UNITS, rescale

TOL = 1e-9  # D below this: the kind holds (the LP verdict); every failing oracle scene is far above it


def test_nnls_matches_scipy():
    rng = np.random.default_rng(0)
    for R, N in [(3, 4), (7, 10), (12, 40)]:
        G = rng.normal(size=(50, R, N))
        t = rng.normal(size=(50, R))
        x0 = np.maximum(rng.normal(size=(50, N)), 0) * (rng.random((50, N)) < 0.3)
        t[:25] = np.einsum("prn,pn->pr", G[:25], x0[:25])  # half inside the cone
        x, status = jax.jit(afc_jax.nnls)(G, t)
        x = np.asarray(x)
        assert (np.asarray(status) == 0).all() and x.min() >= 0
        ours = np.linalg.norm(np.einsum("prn,pn->pr", G, x) - t, axis=1)
        ref = np.array([scipy_nnls(G[k], t[k], maxiter=20 * N)[1] for k in range(50)])
        assert np.allclose(ours, ref, rtol=1e-9, atol=1e-11)
        assert ours[:25].max() < 1e-10


@pytest.fixture(scope="module")
def oracle_style():
    scenes = gen.random_scenes(160, seed=5) + degenerate_family(np.random.default_rng(9), 20)
    return scenes, afc_jax.analyse(scenes)


def test_distance_is_zero_exactly_where_the_kind_holds(oracle_style):
    scenes, reps = oracle_style
    gap = {"first_kind": [], "second_kind": []}
    for rep in reps:
        for kind in gap:
            part = rep[kind]
            assert 0.0 <= part["distance"] <= 1.0 + 1e-12
            if part["holds"]:
                assert part["distance"] < TOL and part["margin"] == part["quality_unitless"] > 0
            else:
                gap[kind].append(part["distance"])
                assert part["margin"] == -part["distance"]
    for kind, ds in gap.items():
        assert len(ds) > 30 and min(ds) > 1e3 * TOL, (kind, min(ds))


def test_distances_after_an_analysis_that_stops_equal_those_after_every_direction(oracle_style):
    """Without details the analysis stops at each program's first infeasible direction and the distance job
    also solves the directions it skipped; with details every direction is solved first. Same verdicts and
    Q, distances equal to rounding, and the stopping analysis did leave directions unsolved."""
    scenes, reps = oracle_style
    full = afc_jax.analyse(scenes, details=True)
    three = [afc_jax.parse_scene(x) for x in scenes[:60] if x["dim"] == 3]
    with jax.enable_x64(True):
        res = analyse_batch_impl(afc_jax.pack(three), all_directions=False)
    skipped = int(afc_jax.Status.SKIPPED)
    assert (np.asarray(res.status_first) == skipped).any() and (np.asarray(res.status_second) == skipped).any()
    for a, b in zip(reps, full):
        assert a["first_kind"]["per_object"] == b["first_kind"]["per_object"]
        for kind in ("first_kind", "second_kind"):
            assert a[kind]["holds"] == b[kind]["holds"] and a[kind]["quality"] == b[kind]["quality"]
            assert a[kind]["distance"] == pytest.approx(b[kind]["distance"], rel=1e-9, abs=1e-15)
        assert a["first_kind"]["distance_per_object"] == pytest.approx(
            b["first_kind"]["distance_per_object"], rel=1e-9, abs=1e-15
        )


@pytest.mark.parametrize("units", ["inch_pound", "shifted_10_sizes"])
def test_distance_does_not_depend_on_units_or_position(oracle_style, units):
    scenes, base = oracle_style
    s, k, shift = UNITS[units]
    out = afc_jax.analyse([rescale(x, s, k, shift) for x in scenes])
    for a, b in zip(base, out):
        for kind in ("first_kind", "second_kind"):
            assert b[kind]["distance"] == pytest.approx(a[kind]["distance"], rel=1e-6, abs=1e-9)


def _failing_batch(dim, seed):
    rng = np.random.default_rng(seed)
    while True:
        s = gen.random_scene(rng, dim, int(rng.integers(1, 3)), int(rng.integers(2, 5)))
        rep = afc_jax.check(s)
        if not rep["second_kind"]["holds"] and rep["second_kind"]["distance"] > 1e-3:
            return afc_jax.pack([afc_jax.parse_scene(s)])


@pytest.mark.parametrize("dim", [2, 3])
def test_distance_gradient_matches_finite_differences(dim):
    batch = _failing_batch(dim, 3 + dim)

    @eqx.filter_jit
    def D(b):
        return jnp.sum(afc_jax.distance(b).second)

    g = eqx.filter_jit(eqx.filter_grad(D))(batch)
    rng = np.random.default_rng(1)
    for field in ("finger_points", "finger_normals", "contact_points", "positions"):
        base = np.asarray(getattr(batch, field))
        v = rng.normal(size=base.shape)
        eps = 1e-6
        plus = eqx.tree_at(lambda b: getattr(b, field), batch, jnp.asarray(base + eps * v))
        minus = eqx.tree_at(lambda b: getattr(b, field), batch, jnp.asarray(base - eps * v))
        fd = (float(D(plus)) - float(D(minus))) / (2 * eps)
        an = float(np.sum(np.asarray(getattr(g, field)) * v))
        assert an == pytest.approx(fd, rel=1e-4, abs=1e-7), field


def _oracle_distances(scene, norm):
    """Per kind, max over directions of the relative distance, by scipy on numpy matrices (tests/highs_oracle)."""
    from scipy.optimize import linprog

    from highs_oracle import matrices

    M = matrices(scene)
    q, m, W, AV = M["q"], M["m"], M["W"], M["AV"]

    def d(G, t):
        if norm == "l2":
            return scipy_nnls(G, t, maxiter=50 * G.shape[1])[1] / np.linalg.norm(t)
        R, N = G.shape
        c = np.concatenate([np.zeros(N), np.ones(2 * R)])
        r = linprog(c, A_eq=np.hstack([G, np.eye(R), -np.eye(R)]), b_eq=t, bounds=(0, None), method="highs")
        return r.fun / np.abs(t).sum()

    dirs = np.vstack([np.eye(q), -np.eye(q)])
    first = max(
        d(np.vstack([W[q * i : q * i + q], AV]), np.concatenate([M["blocks"][i] @ e, np.zeros(AV.shape[0])]))
        for i in range(m)
        for e in dirs
    )
    second = max(d(W, M["MBDG"] @ e) for e in dirs)
    return first, second


def _in_own_units(scene):
    s = afc_jax.parse_scene(scene)
    w = s.masses
    pG = (w[:, None] * s.positions).sum(0) / w.sum()
    J = s.inertias[:, 0, 0] if s.dim == 2 else np.trace(s.inertias, axis1=1, axis2=2) / 2
    L = np.sqrt(((w * ((s.positions - pG) ** 2).sum(1)).sum() + J.sum()) / w.sum())
    return rescale(s.to_json(), 1 / L, 1 / w.mean(), 0.0)


@pytest.mark.parametrize("norm", ["l1", "l2"])
def test_distances_equal_scipy_on_the_scene_in_its_own_units(norm):
    rng = np.random.default_rng(4)
    for dim in (2, 3):
        scenes = [gen.random_scene(rng, dim, int(rng.integers(1, 3)), int(rng.integers(2, 6))) for _ in range(6)]
        d = jax.jit(lambda b: afc_jax.distance(b, norm))(afc_jax.pack([afc_jax.parse_scene(s) for s in scenes]))
        for b, s in enumerate(scenes):
            ref = _oracle_distances(_in_own_units(s), norm)
            assert float(d.first[b]) == pytest.approx(ref[0], rel=1e-7, abs=1e-9)
            assert float(d.second[b]) == pytest.approx(ref[1], rel=1e-7, abs=1e-9)


def test_the_distance_jumps_where_the_cone_loses_a_direction():
    """D is continuous in the required wrench t, not in the contacts: where moving a finger makes the cone of
    contact wrenches lose a direction, D jumps from 0 to a finite value (here about 0.72, the independent
    scipy computation agrees). Inside, the margin (Q) goes to 0 at the boundary."""
    s0 = gen.line_of_discs(2)
    s0["fingers"] = [gen.finger_on_disc(s0, 0, 200, 0.6), gen.finger_on_disc(s0, 0, 100, 0.6),
                     gen.finger_on_disc(s0, 1, 330, 0.6), gen.finger_on_disc(s0, 1, 60, 0.6)]  # fmt: skip
    reps = []
    for a in (119.9, 120.1):
        s = copy.deepcopy(s0)
        s["fingers"][0] = gen.finger_on_disc(s, 0, a, 0.6)
        reps.append((afc_jax.check(s), _oracle_distances(_in_own_units(s), "l1")))
    (out, ref_out), (inside, _) = reps
    assert not out["first_kind"]["holds"] and inside["first_kind"]["holds"]
    assert out["first_kind"]["distance"] == pytest.approx(ref_out[0], rel=1e-7) and ref_out[0] > 0.5
    assert 0 < inside["first_kind"]["margin"] < 0.01


def test_signed_margin_is_the_reported_margin_and_differentiable():
    scenes = [gen.paper_case(3), gen.paper_case(2), gen.paper_case(1)]
    batch = afc_jax.pack([afc_jax.parse_scene(s) for s in scenes])
    mg = eqx.filter_jit(afc_jax.signed_margin)(batch)
    reps = afc_jax.analyse(scenes)
    for b, r in enumerate(reps):
        assert float(mg.first[b]) == pytest.approx(r["first_kind"]["margin"], rel=1e-9, abs=1e-12)
        assert float(mg.second[b]) == pytest.approx(r["second_kind"]["margin"], rel=1e-9, abs=1e-12)
    g = eqx.filter_jit(eqx.filter_grad(lambda bb: jnp.sum(afc_jax.signed_margin(bb).second)))(batch)
    assert np.all(np.isfinite(np.asarray(g.finger_points)))


def test_check_json_reports_distance_and_margin(capsys):
    from afc_jax.cli import main

    assert main(["check", "--json", "examples/paper_case2.json"]) == 0
    import json

    rec = json.loads(capsys.readouterr().out.splitlines()[0])
    assert rec["first_kind"]["distance"] == 0.0 and rec["first_kind"]["margin"] > 0
    assert rec["second_kind"]["distance"] > 0 and rec["second_kind"]["margin"] == -rec["second_kind"]["distance"]
    scene = copy.deepcopy(gen.paper_case(2))
    assert afc_jax.check(scene, distances=False)["second_kind"].get("distance") is None


def test_reported_distances_equal_the_full_computation(oracle_style):
    """The report solves only the directions the analysis did not find feasible (the others have D_k = 0);
    its distances equal those of every direction solved (``distance`` without ``need``)."""
    scenes, reps = oracle_style
    failing = [k for k, r in enumerate(reps) if not (r["first_kind"]["holds"] and r["second_kind"]["holds"])]
    assert len(failing) > 50
    for dim in (2, 3):
        idx = [k for k in failing if scenes[k]["dim"] == dim][:40]
        parsed = [afc_jax.parse_scene(scenes[k]) for k in idx]
        h = {s.edges_per_contact for s in parsed}
        idx = [k for k, s in zip(idx, parsed) if s.edges_per_contact == min(h)]
        with jax.enable_x64(True):
            d = jax.jit(lambda b: afc_jax.distance(b, differentiable=False))(
                afc_jax.pack([afc_jax.parse_scene(scenes[k]) for k in idx])
            )
        for b, k in enumerate(idx):
            for kind, full in (("first_kind", d.first), ("second_kind", d.second)):
                if not reps[k][kind]["holds"]:
                    assert reps[k][kind]["distance"] == pytest.approx(float(full[b]), rel=1e-9, abs=1e-12), (k, kind)


def test_both_kinds_in_one_lp_call_give_the_same_answers():
    """``split_kinds=False`` (both kinds' programs in one call of the LP engine, padded to the larger row
    count) gives the verdicts, values and distances of the kinds solved apart."""
    rng = np.random.default_rng(23)
    scenes = [afc_jax.parse_scene(gen.random_scene(rng, 3, int(rng.integers(2, 5)), int(rng.integers(3, 10))))
              for _ in range(24)]  # fmt: skip
    batch = afc_jax.pack(scenes)
    R1, R2 = kind_rows(batch)
    assert min(R1, R2) <= 0.75 * max(R1, R2)  # the kinds are solved apart by default
    a, b = (jax.jit(functools.partial(analyse_batch_impl, split_kinds=s))(batch) for s in (True, False))
    for name in ("first_per_object", "first_kind", "second_kind", "status_first", "status_second"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))
    for name in ("z_first", "z_second"):
        np.testing.assert_allclose(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), rtol=1e-9)
    assert np.any(~np.asarray(a.first_kind)) and np.any(np.asarray(a.second_kind))
    da, db = (jax.jit(functools.partial(distance, differentiable=False, split_kinds=s))(batch) for s in (True, False))
    for name in ("first_per_object", "first", "second"):
        np.testing.assert_allclose(np.asarray(getattr(da, name)), np.asarray(getattr(db, name)), rtol=1e-9, atol=1e-12)
    assert np.any(np.asarray(da.first) > 0)

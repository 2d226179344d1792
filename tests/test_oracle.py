"""Agreement with the independent HiGHS oracle on 2,200 random 2D and 3D scenes (m = 1..4)."""

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from conftest import degenerate_family, key_ours, key_ref
from highs_oracle import OracleUnknown, oracle

N_SCENES = 2000


@pytest.fixture(scope="module")
def random_set():
    scenes = gen.random_scenes(N_SCENES, seed=2024)
    rng = np.random.default_rng(7)
    scenes += degenerate_family(rng, 100)
    # chains of discs with end fingers and a few more on the rims: where the first kind holds without the second
    for _ in range(100):
        m = int(rng.integers(2, 5))
        sc = gen.end_fingers(gen.line_of_discs(m, mu=float(rng.uniform(0.4, 1.2))), mu=float(rng.uniform(0.4, 1.2)))
        for _ in range(int(rng.integers(0, 3))):
            sc["fingers"].append(
                gen.finger_on_disc(
                    sc, int(rng.integers(m)), float(rng.uniform(0, 360)), mu=float(rng.uniform(0.4, 1.2))
                )
            )
        scenes.append(sc)
    reports = afc_jax.analyse([afc_jax.parse_scene(s) for s in scenes])
    return scenes, reports


@pytest.mark.slow
def test_verdicts_agree_where_robust(random_set):
    """Every verdict HiGHS decides is compared. Where the two differ, the scene must lie on a verdict's
    boundary: HiGHS's own verdict changes when every mu is scaled by 0.97 or 1.03 (the perturbed oracles run
    only there, so the test costs one oracle run per scene)."""
    scenes, reports = random_set
    compared = agree = 0
    disagreements = []
    counts = {}
    undecided = boundary = 0
    for k, (s, r) in enumerate(zip(scenes, reports)):
        try:
            ref = key_ref(oracle(s))
        except OracleUnknown:  # HiGHS itself could not decide: not a reference
            undecided += 1
            continue
        compared += 1
        counts[(s["dim"], ref[0], ref[2])] = counts.get((s["dim"], ref[0], ref[2]), 0) + 1
        if key_ours(r) == ref:
            agree += 1
            continue
        try:
            stable = ref == key_ref(oracle(s, 0.97)) == key_ref(oracle(s, 1.03))
        except OracleUnknown:
            stable = False
        if stable:
            disagreements.append((k, key_ours(r), ref))
        else:
            boundary += 1
    print(
        f"\ncompared: {compared} of {len(scenes)} ({undecided} left out: HiGHS undecided); agree: {agree}; "
        f"differ on a boundary: {boundary}; by (dim, first, second): {counts}"
    )
    assert disagreements == []
    assert compared >= 0.95 * len(scenes)
    assert boundary <= 0.02 * len(scenes)
    # the set exercises every verdict in both dimensions
    for dim in (2, 3):
        for v in [(True, True), (True, False), (False, False)]:
            assert counts.get((dim,) + v, 0) > 0, (dim, v)


def test_every_verdict_is_decided(random_set):
    _, reports = random_set
    assert all("lp_warning" not in r for r in reports)
    assert all(r["first_kind"]["holds"] is not None and r["second_kind"]["holds"] is not None for r in reports)


def test_optimal_values_agree(random_set):
    scenes, _ = random_set
    sub = scenes[:150]
    reps = afc_jax.analyse([afc_jax.parse_scene(s) for s in sub], details=True)
    for s, r in zip(sub, reps):
        ref = oracle(s, all_values=True)
        ours = np.array(
            [z if z is not None else np.inf for zs in r["z_first"] for z in zs]
            + [z if z is not None else np.inf for z in r["z_second"]]
        )
        theirs = np.array([z for zs in ref["z_first"] for z in zs] + list(ref["z_second"]))
        both = np.isfinite(ours) & np.isfinite(theirs)
        np.testing.assert_allclose(ours[both], theirs[both], rtol=1e-6)


def test_second_kind_implies_first(random_set):
    _, reports = random_set
    for r in reports:
        if r["second_kind"]["holds"]:
            assert r["first_kind"]["holds"]


def test_a_scene_solved_again_carefully_keeps_its_verdicts():
    """Objects of 0.08 g to 2.2 kg touching (a mass ratio of 3e4; found by a random search). In a batch whose
    spare in-call re-solves were used up by other scenes, this scene was solved again with the careful
    settings, and those reported one feasible program of the 2.2 kg object infeasible: its first kind
    flipped. The careful re-solve keeps the ordinary verdicts, and the primal engine's infeasible verdicts
    need a Farkas certificate."""
    import json

    import jax

    from conftest import ROOT

    scene = json.loads((ROOT / "tests" / "data" / "mass_ratio_scene.json").read_text())
    ref = oracle(scene)
    batch = afc_jax.pack([afc_jax.parse_scene(scene)] * 16, M=4, F=10, C=3)
    with jax.enable_x64(True):
        for careful in (False, True):
            r = afc_jax.analyse_batch(batch, careful=careful)
            assert bool(r.first_decided[0]) and bool(r.second_decided[0])
            assert np.asarray(r.first_per_object[0]).tolist() == ref["per_object"] == [True] * 4, careful
            assert bool(r.second_kind[0]) == ref["second_kind"]


def test_stopping_at_the_first_infeasible_direction_changes_no_verdict_and_no_quality():
    """``all_directions=False`` (``check`` without details or distances) solves fewer programs: every
    verdict, decision and Q (in both unit systems) is the same as when every direction is solved."""
    import jax

    from afc_jax._afc import analyse_batch_impl
    from afc_jax._lp import SKIPPED
    from afc_jax._scene import group, pack, parse_scene

    scenes = [parse_scene(s) for s in gen.random_scenes(200, seed=77)]
    same = ("first_per_object", "first_per_object_decided", "first_kind", "first_decided", "second_kind")
    same += ("second_decided", "quality_first_per_object", "quality_first", "quality_second")
    same += ("quality_first_unitless", "quality_second_unitless", "rank_DB", "rank_DO")
    skipped = 0
    run = jax.jit(analyse_batch_impl, static_argnames="all_directions")
    with jax.enable_x64(True):
        for key, idx in group(scenes).items():  # few coarse shapes (fewer than 512 scenes)
            batch = pack([scenes[k] for k in idx], M=key[2], F=key[3], C=key[4], H=key[1])
            full, stop = run(batch), run(batch, all_directions=False)
            for name in same:
                np.testing.assert_array_equal(np.asarray(getattr(stop, name)), np.asarray(getattr(full, name)), name)
            skipped += int((np.asarray(stop.status_first) == SKIPPED).sum())
            assert np.asarray(stop.iterations).sum() <= np.asarray(full.iterations).sum()
    assert skipped > 100


def test_verdicts_only_gives_every_verdict_of_the_full_analysis(random_set):
    """``quality=False`` solves the q + 1 positively spanning directions instead of the 2q: on the 2,200
    scenes whose full verdicts agree with HiGHS above, every verdict, per-object verdict and rank is the same,
    none is undecided, and no quality is given."""
    scenes, reports = random_set
    fast = afc_jax.analyse([afc_jax.parse_scene(s) for s in scenes], quality=False)
    assert [key_ours(r) for r in fast] == [key_ours(r) for r in reports]
    assert [(r["rank_DB"], r["rank_DO"]) for r in fast] == [(r["rank_DB"], r["rank_DO"]) for r in reports]
    assert all("lp_warning" not in r for r in fast)
    for r in fast:
        for kind in ("first_kind", "second_kind"):
            assert r[kind]["quality"] is None and r[kind]["quality_unitless"] is None
            assert "distance" not in r[kind]
        assert r["first_kind"]["quality_per_object"] == [None] * r["m"]


def test_spanning_directions_solve_fewer_programs_for_the_same_verdicts():
    """``analyse_batch_impl(spanning=True)``: q + 1 directions per program, the same verdicts and decisions
    as the 2q, fewer pivots, and NaN (not computed) for every quality."""
    import jax

    from afc_jax._afc import analyse_batch_impl, spanning_directions
    from afc_jax._scene import group, pack, parse_scene

    for q in (3, 6):  # q + 1 unit vectors that span the space and have a strictly positive combination 0
        E = np.asarray(spanning_directions(q))
        assert E.shape == (q + 1, q) and np.allclose(np.linalg.norm(E, axis=1), 1.0)
        assert np.linalg.matrix_rank(E) == q
        np.testing.assert_allclose(np.r_[np.ones(q), np.sqrt(q)] @ E, 0.0, atol=1e-15)
    scenes = [parse_scene(s) for s in gen.random_scenes(200, seed=78)]
    same = ("first_per_object", "first_per_object_decided", "first_kind", "first_decided", "second_kind")
    same += ("second_decided", "rank_DB", "rank_DO")
    run = jax.jit(analyse_batch_impl, static_argnames=("all_directions", "spanning"))
    pivots = [0, 0]
    with jax.enable_x64(True):
        for key, idx in group(scenes).items():
            batch = pack([scenes[k] for k in idx], M=key[2], F=key[3], C=key[4], H=key[1])
            full, span = run(batch, all_directions=False), run(batch, all_directions=False, spanning=True)
            q = 3 if key[0] == 2 else 6
            assert np.asarray(span.status_first).shape[-1] == q + 1 and np.asarray(full.status_first).shape[-1] == 2 * q
            for name in same:
                np.testing.assert_array_equal(np.asarray(getattr(span, name)), np.asarray(getattr(full, name)), name)
            assert np.isnan(np.asarray(span.quality_first)).all() and np.isnan(np.asarray(span.quality_second)).all()
            pivots[0] += int(np.asarray(full.iterations).sum())
            pivots[1] += int(np.asarray(span.iterations).sum())
    assert pivots[1] < 0.85 * pivots[0], pivots


def test_highs_agrees_that_q_plus_1_spanning_directions_decide_a_kind():
    """The model's claim behind ``quality=False``, checked by HiGHS alone: on random and degenerate scenes
    (2D and 3D), the q + 1 spanning directions give HiGHS's verdicts of the 2q, per object and for the group."""
    rng = np.random.default_rng(12)
    scenes = gen.random_scenes(150, seed=31) + degenerate_family(rng, 30)
    differ, counts = [], {True: 0, False: 0}
    for k, s in enumerate(scenes):
        try:
            full, span = oracle(s), oracle(s, spanning=True)
        except OracleUnknown:
            continue
        key = lambda o: (tuple(o["per_object"]), o["second_kind"])  # noqa: E731
        counts[full["second_kind"]] += 1
        if key(full) != key(span):
            differ.append(k)
    assert differ == [] and min(counts.values()) > 10, (differ, counts)

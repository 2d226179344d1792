"""Builders (eqs 1-8, 14) against the independent numpy construction, and their identities."""

import dataclasses

import jax
import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from afc_jax._scene import blank_batch
from highs_oracle import matrices, rank


def batch_of(scenes_json):
    scenes = [afc_jax.parse_scene(s) for s in scenes_json]
    return scenes, afc_jax.pack(scenes)


@pytest.mark.parametrize("dim", [2, 3])
def test_matrices_match_numpy_reference(dim):
    scenes_json = gen.random_scenes(40, seed=10 + dim, dims=(dim,))
    scenes, batch = batch_of(scenes_json)
    mats = afc_jax.grasp_matrices(batch)
    q, c = (3, 2) if dim == 2 else (6, 3)
    for b, (sj, s) in enumerate(zip(scenes_json, scenes)):
        ref = matrices(sj)
        m, n, r = s.m, s.n, s.r
        F = batch.finger_points.shape[1]
        DB = np.asarray(mats.D_B[b])
        # unpadded blocks: finger rows 0..n, contact rows F..F+r
        rows = np.r_[0 : c * n, c * F : c * F + c * r]
        np.testing.assert_allclose(DB[rows][:, : q * m], ref["DB"], atol=1e-12)
        assert np.abs(np.delete(DB, rows, axis=0)).max(initial=0) == 0  # padding rows are zero
        W = np.asarray(mats.D_B[b].T @ mats.V[b])
        h = 2 if dim == 2 else 8
        cols = np.r_[0 : h * n, h * F : h * F + h * r]
        np.testing.assert_allclose(W[: q * m][:, cols], ref["W"], atol=1e-12)
        MB = np.asarray(mats.M_B[b])[: q * m, : q * m]
        np.testing.assert_allclose(MB @ np.asarray(mats.D_G[b])[: q * m], ref["MBDG"], atol=1e-12)
        # D_O D_G = 0: a rigid motion of the group keeps every object contact (why eq 15 drops A V lam = 0)
        np.testing.assert_allclose(np.asarray(mats.D_O[b] @ mats.D_G[b]), 0, atol=1e-12)
        # A = D_O M^-1 D_B^T
        A = np.asarray(mats.A[b])
        Minv = np.linalg.inv(np.asarray(mats.M_B[b]))
        np.testing.assert_allclose(A, np.asarray(mats.D_O[b]) @ Minv @ DB.T, atol=1e-12)


def test_point_jacobian_gives_wrench():
    rng = np.random.default_rng(0)
    for d in (2, 3):
        r, f = rng.normal(size=d), rng.normal(size=d)
        w = np.asarray(afc_jax.point_jacobian(r)).T @ f
        np.testing.assert_allclose(w[:d], f)
        moment = r[0] * f[1] - r[1] * f[0] if d == 2 else np.cross(r, f)
        np.testing.assert_allclose(w[d:], moment, atol=1e-14)


@pytest.mark.parametrize("dim,h", [(2, 2), (3, 4), (3, 8), (3, 16)])
def test_cone_edges_lie_on_the_cone(dim, h):
    rng = np.random.default_rng(h)
    for _ in range(20):
        n = rng.normal(size=dim)
        n /= np.linalg.norm(n)
        mu = rng.uniform(0, 2)
        E = np.asarray(afc_jax.cone_edges(n, mu, h))
        assert E.shape == (dim, h)
        normal_part = n @ E
        tangential = np.linalg.norm(E - np.outer(n, normal_part), axis=0)
        np.testing.assert_allclose(normal_part, 1.0)
        np.testing.assert_allclose(tangential, mu, atol=1e-12)


def test_tangent_convention_switches_at_0_9():
    t1, _ = afc_jax.tangent_basis(np.array([0.95, np.sqrt(1 - 0.95**2), 0.0]))
    np.testing.assert_allclose(np.asarray(t1), [0, 0, 1], atol=1e-12)  # n x e_y, normalised
    t1, _ = afc_jax.tangent_basis(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.asarray(t1), [0, 1, 0], atol=1e-12)  # n x e_x


def test_ranks_match_numpy():
    scenes_json = gen.random_scenes(150, seed=21)
    reps = afc_jax.analyse([afc_jax.parse_scene(s) for s in scenes_json])
    for sj, rep in zip(scenes_json, reps):
        ref = matrices(sj)
        assert rep["rank_DB"] == rank(ref["DB"])
        assert rep["rank_DO"] == rank(ref["DO"])


def test_rank_matches_svd_on_deficient_and_tied_matrices():
    """The elimination's rank (``_linalg.rank``) against numpy's SVD: low-rank products, integer matrices
    whose largest entries tie (the pivot's tie-break), zero matrices, a column scale of 1e6."""
    from afc_jax._linalg import rank as elim_rank

    rng = np.random.default_rng(7)
    mats = []
    for _ in range(200):
        r, c = rng.integers(1, 13, size=2)
        k = rng.integers(0, min(r, c) + 1)
        if rng.random() < 0.5:
            A = rng.normal(size=(r, k)) @ rng.normal(size=(k, c))
        else:
            A = (rng.integers(-2, 3, size=(r, k)) @ rng.integers(-1, 2, size=(k, c))).astype(float)
        if rng.random() < 0.2:
            A = A * np.logspace(0, 6, c)[None, :] / 1e3
        mats.append(np.pad(A, [(0, 12 - r), (0, 12 - c)]))
    with jax.enable_x64(True):
        got = np.asarray(jax.jit(lambda D: elim_rank(D, 1e-9))(np.stack(mats)))
    want = [rank(A) for A in mats]
    assert got.tolist() == want


def test_builders_are_jittable_per_scene_and_vmapped():
    scenes, batch = batch_of(gen.random_scenes(8, seed=3, dims=(2,)))
    DG = jax.jit(jax.vmap(afc_jax.build_DG))(batch)
    assert DG.shape == (8, 3 * batch.masses.shape[1], 3)


@pytest.mark.parametrize("dim", [2, 3])
def test_pack_places_every_scene_in_its_slots_and_pads_like_a_blank_batch(dim):
    scenes = [afc_jax.parse_scene(s) for s in gen.random_scenes(30, seed=40 + dim, dims=(dim,))]
    M, F, C = (max(getattr(s, k) for s in scenes) + 1 for k in ("m", "n", "r"))
    batch = afc_jax.pack(scenes, M=M, F=F, C=C)
    blank = blank_batch(dim, scenes[0].edges_per_contact, len(scenes), M, F, C)
    for b, s in enumerate(scenes):
        assert afc_jax.unpack(batch, s, b) == s
        assert [int(np.sum(batch.object_mask[b])), int(np.sum(batch.finger_mask[b])),
                int(np.sum(batch.contact_mask[b]))] == [s.m, s.n, s.r]  # fmt: skip
    for name in ("positions", "masses", "inertias", "finger_objects", "finger_points", "finger_normals",
                 "finger_mu", "contact_objects", "contact_points", "contact_normals", "contact_mu"):  # fmt: skip
        x, pad = np.asarray(getattr(batch, name)), np.asarray(getattr(blank, name))
        assert x.dtype == pad.dtype, name
        mask = {"positions": "object", "masses": "object", "inertias": "object"}.get(name, name.split("_")[0])
        empty = ~np.asarray(getattr(batch, f"{mask}_mask"))
        np.testing.assert_array_equal(x[empty], pad[empty], err_msg=name)


def test_pack_names_the_scene_larger_than_the_padding():
    scenes = [afc_jax.parse_scene(gen.paper_case(k)) for k in (1, 2, 3)]
    small = min(s.n for s in scenes)
    big = next(b for b, s in enumerate(scenes) if s.n > small)
    s = scenes[big]
    with pytest.raises(ValueError, match=rf"pack: scene {big} has \(m, n, r\) = \({s.m}, {s.n}, {s.r}\)"):
        afc_jax.pack(scenes, F=small)


def test_pyramids_of_several_sizes_in_one_batch_keep_their_own_edges_and_answers():
    """3D scenes with pyramids of 3 to 16 edges packed into one batch of 16-edge pyramids (as the drivers
    pack a group whose scenes differ in ``friction_edges``): each contact's columns after the scene's own
    edges are zero, the others are the independent numpy construction's, and verdicts and values equal
    those of each scene packed alone at its own edges, and HiGHS's verdicts."""
    from afc_jax._afc import analyse_batch_impl
    from highs_oracle import oracle

    rng = np.random.default_rng(11)
    dicts = [gen.random_scene(rng, 3, int(rng.integers(1, 4)), int(rng.integers(3, 9)), friction_edges=h)
             for h in (3, 4, 5, 6, 7, 8, 12, 16) for _ in range(3)]  # fmt: skip
    scenes = [afc_jax.parse_scene(d) for d in dicts]
    M, F, C = (max(getattr(s, k) for s in scenes) for k in ("m", "n", "r"))
    run = jax.jit(analyse_batch_impl)
    with jax.enable_x64(True):
        batch = afc_jax.pack(scenes, M=M, F=F, C=C, H=16)
        assert batch.friction_edges == 16 and np.asarray(batch.edges).tolist() == [s.friction_edges for s in scenes]
        mats = afc_jax.grasp_matrices(batch)
        res = jax.device_get(run(batch))
        for b, (d, s) in enumerate(zip(dicts, scenes)):
            h = s.friction_edges
            W = np.asarray(mats.D_B[b].T @ mats.V[b])[: 6 * s.m].reshape(6 * s.m, F + C, 16)
            assert np.abs(W[:, :, h:]).max(initial=0) == 0  # the padded edges: zero columns
            own = np.concatenate([W[:, : s.n, :h], W[:, F : F + s.r, :h]], axis=1).reshape(6 * s.m, -1)
            np.testing.assert_allclose(own, matrices(d)["W"], atol=1e-12)
            alone = jax.device_get(run(afc_jax.pack([s], M=M, F=F, C=C)))
            for name in ("first_per_object", "first_decided", "second_kind", "second_decided"):
                np.testing.assert_array_equal(getattr(res, name)[b], getattr(alone, name)[0], err_msg=f"{b} {name}")
            for name in ("z_first", "z_second"):
                np.testing.assert_allclose(getattr(res, name)[b], getattr(alone, name)[0], rtol=1e-9, err_msg=name)
            ref = oracle(d)
            assert res.first_per_object[b, : s.m].tolist() == ref["per_object"], b
            assert bool(res.second_kind[b]) == ref["second_kind"], b


def test_pack_names_the_scene_whose_pyramid_is_larger_than_the_padding():
    rng = np.random.default_rng(3)
    scenes = [afc_jax.parse_scene(gen.random_scene(rng, 3, 2, 4, friction_edges=h)) for h in (4, 12, 6)]
    assert afc_jax.pack(scenes).friction_edges == 12
    with pytest.raises(ValueError, match="pack: scene 1 has friction_edges 12, more than the padding H = 8"):
        afc_jax.pack(scenes, H=8)
    with pytest.raises(ValueError, match="pack: all scenes of a batch must share dim"):
        afc_jax.pack(scenes + [afc_jax.parse_scene(gen.paper_case(3))])


def test_a_batch_without_edge_counts_is_one_of_uniform_pyramids():
    """A SceneBatch made without ``edges`` (None: every scene has the batch's ``friction_edges``, as a user
    may build one field by field) gives the cone edges and answers of the packed batch."""
    from afc_jax._afc import analyse_batch_impl
    from afc_jax._grasp import contact_edges

    scenes = [afc_jax.parse_scene(s) for s in gen.random_scenes(6, seed=21, dims=(3,))]
    with jax.enable_x64(True):
        batch = afc_jax.pack(scenes)
        plain = dataclasses.replace(batch, edges=None)
        edges = jax.vmap(contact_edges)
        np.testing.assert_allclose(np.asarray(edges(plain)), np.asarray(edges(batch)), rtol=1e-14, atol=1e-15)
        a, b = jax.device_get(analyse_batch_impl(batch)), jax.device_get(analyse_batch_impl(plain))
    np.testing.assert_array_equal(a.first_per_object, b.first_per_object)
    np.testing.assert_array_equal(a.second_kind, b.second_kind)
    np.testing.assert_allclose(a.z_first, b.z_first, rtol=1e-9)

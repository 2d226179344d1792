"""Verdicts do not depend on the frame, the labels, or the unit of mass."""

import copy

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from conftest import key_ours


def rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def rot3(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def transform(scene, Rm, shift):
    s = copy.deepcopy(scene)
    for o in s["objects"]:
        o["position"] = (Rm @ np.array(o["position"]) + shift).tolist()
        if s["dim"] == 3:
            H = np.asarray(o["inertia"], float)
            H = np.diag(H) if H.ndim == 1 else H
            o["inertia"] = (Rm @ H @ Rm.T).tolist()
    for c in s["fingers"] + s["object_contacts"]:
        c["point"] = (Rm @ np.array(c["point"]) + shift).tolist()
        c["normal"] = (Rm @ np.array(c["normal"])).tolist()
    return s


def analyse_json(scenes):
    return afc_jax.analyse([afc_jax.parse_scene(s) for s in scenes])


def robust_scenes(dim, count, seed, margin):
    """Scenes whose verdicts do not change when mu is scaled by 1 -+ margin (judged by afc_jax itself)."""
    scenes = gen.random_scenes(count, seed=seed, dims=(dim,))
    keys = [
        [key_ours(r) for r in analyse_json([gen.scale_mu(s, f) for s in scenes])] for f in (1 - margin, 1, 1 + margin)
    ]
    return [s for k, s in enumerate(scenes) if keys[0][k] == keys[1][k] == keys[2][k]]


def test_rigid_motion_2d_is_exact():
    rng = np.random.default_rng(0)
    scenes = gen.random_scenes(150, seed=1, dims=(2,))
    base = analyse_json(scenes)
    moved = analyse_json([transform(s, rot2(rng.uniform(0, 2 * np.pi)), rng.normal(size=2) * 5) for s in scenes])
    for a, b in zip(base, moved):
        assert key_ours(a) == key_ours(b)
        # z(e) mixes directions under rotation, so Q changes; holding or not does not
        assert (a["first_kind"]["quality"] > 0) == (b["first_kind"]["quality"] > 0)
        assert a["rank_DB"] == b["rank_DB"] and a["rank_DO"] == b["rank_DO"]


def test_translation_keeps_quality():
    scenes = gen.random_scenes(60, seed=2)
    base = analyse_json(scenes)
    moved = analyse_json([transform(s, np.eye(s["dim"]), np.full(s["dim"], 3.7)) for s in scenes])
    for a, b in zip(base, moved):
        assert key_ours(a) == key_ours(b)
        assert b["first_kind"]["quality"] == pytest.approx(a["first_kind"]["quality"], rel=1e-7)
        assert b["second_kind"]["quality"] == pytest.approx(a["second_kind"]["quality"], rel=1e-7)


def test_rigid_motion_3d_where_robust():
    """In 3D the pyramid's orientation follows the fixed convention of docs/model.md, not the body, so a rotation may
    change a verdict next to the boundary; away from it (robust to mu +-12%) verdicts must not change."""
    rng = np.random.default_rng(3)
    scenes = robust_scenes(3, 150, seed=4, margin=0.12)
    assert len(scenes) > 100
    base = analyse_json(scenes)
    moved = analyse_json([transform(s, rot3(rng), rng.normal(size=3)) for s in scenes])
    for a, b in zip(base, moved):
        assert key_ours(a) == key_ours(b)


def relabel(scene, rng):
    s = copy.deepcopy(scene)
    m = len(s["objects"])
    perm = rng.permutation(m)  # new index of old object i is perm[i]
    objs = [None] * m
    for i, o in enumerate(s["objects"]):
        objs[perm[i]] = o
    s["objects"] = objs
    for f in s["fingers"]:
        f["object"] = int(perm[f["object"]])
    for c in s["object_contacts"]:
        c["objects"] = [int(perm[c["objects"][0]]), int(perm[c["objects"][1]])]
    s["fingers"] = [s["fingers"][k] for k in rng.permutation(len(s["fingers"]))]
    s["object_contacts"] = [s["object_contacts"][k] for k in rng.permutation(len(s["object_contacts"]))]
    # swapping the pair of a contact flips its normal (it then points into the other object)
    for c in s["object_contacts"]:
        if rng.random() < 0.5:
            c["objects"] = c["objects"][::-1]
            c["normal"] = (-np.array(c["normal"])).tolist()
    return s, perm


def test_relabelling_objects_fingers_and_contacts():
    rng = np.random.default_rng(5)
    scenes = gen.random_scenes(150, seed=6)
    relabelled = [relabel(s, rng) for s in scenes]
    base = analyse_json(scenes)
    new = analyse_json([s for s, _ in relabelled])
    for a, b, (_, perm) in zip(base, new, relabelled):
        assert a["first_kind"]["holds"] == b["first_kind"]["holds"]
        assert a["second_kind"]["holds"] == b["second_kind"]["holds"]
        assert [b["first_kind"]["per_object"][perm[i]] for i in range(len(perm))] == a["first_kind"]["per_object"]
        assert b["first_kind"]["quality"] == pytest.approx(a["first_kind"]["quality"], rel=1e-7, abs=1e-12)
        assert b["second_kind"]["quality"] == pytest.approx(a["second_kind"]["quality"], rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("factor", [1e-3, 7.5, 1e4])
def test_mass_scaling(factor):
    """Scaling every mass and inertia by s keeps every verdict and divides Q by s (z scales with M_B)."""
    scenes = gen.random_scenes(100, seed=8)
    scaled = copy.deepcopy(scenes)
    for s in scaled:
        for o in s["objects"]:
            o["mass"] *= factor
            o["inertia"] = (np.asarray(o["inertia"]) * factor).tolist()
    for a, b in zip(analyse_json(scenes), analyse_json(scaled)):
        assert key_ours(a) == key_ours(b)
        assert b["first_kind"]["quality"] == pytest.approx(a["first_kind"]["quality"] / factor, rel=1e-7)
        assert b["second_kind"]["quality"] == pytest.approx(a["second_kind"]["quality"] / factor, rel=1e-7)

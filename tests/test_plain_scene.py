"""The fast paths of validation (``afc_jax._plain_scene``: one scene, and a block of scenes at once as files
are read) make exactly the scene the number-by-number path makes, and let nothing through that that path
refuses."""

import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import afc_jax._scene as scene_module
from afc_jax import SceneError, generate as gen, parse_scene
from afc_jax._plain_scene import plain_fields
from afc_jax._scene import plain_scenes
from afc_jax.io import read_records

ROOT = Path(__file__).resolve().parent.parent


def careful(data):
    """``parse_scene`` without the fast path: the result (a Scene) or the SceneError's text."""
    fast = scene_module.plain_fields
    scene_module.plain_fields = lambda *a: None
    try:
        return parse_scene(data)
    except SceneError as e:
        return f"SceneError: {e}"
    finally:
        scene_module.plain_fields = fast


def either(data):
    try:
        return parse_scene(data)
    except SceneError as e:
        return f"SceneError: {e}"


def same(a, b) -> bool:
    """Bit for bit: every array (values, dtype, shape) and every shape's fields."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray)):
                return False
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                return False
        elif f.name == "shapes" and x is not None and y is not None:
            if len(x) != len(y):
                return False
            for p, q in zip(x, y):
                if (p is None) != (q is None):
                    return False
                fields = ("type", "dim", "kind", "spec", "radius", "measure")
                if p is not None and not (
                    [getattr(p, k) for k in fields] == [getattr(q, k) for k in fields]
                    and type(p.radius) is type(q.radius)
                    and p.centre.tobytes() == q.centre.tobytes()
                ):
                    return False
        elif x != y:
            return False
    return True


def valid_scenes():
    rng = np.random.default_rng(11)
    out = list(gen.random_scenes(120, seed=5))  # numpy floats in places
    out += [json.loads(json.dumps(x, default=float)) for x in out]  # as read from a file
    out += [gen.random_scene(rng, d, m, n) for d in (2, 3) for m in (1, 2, 4) for n in (0, 1, 5)]
    out += [gen.paper_case(k) for k in (1, 2, 3)]
    out += [json.loads(line) for line in (ROOT / "tests" / "data" / "public.jsonl").read_text().splitlines()[:40]]
    for p in sorted((ROOT / "examples").glob("*.json")):
        out.append(json.loads(p.read_text()))
    # integers for floats, names, no radius on one object, no fingers, no contacts
    s = copy.deepcopy(gen.paper_case(3))
    s = s.get("scene", s)
    s["objects"][0]["position"] = [0, 0]
    s["objects"][0]["mass"] = 2
    s["objects"][0]["name"] = "first"
    s["fingers"][0]["normal"] = [3, -4]
    s["fingers"][0]["name"] = "thumb"
    s["name"], s["comment"] = "ints", "x"
    out.append(s)
    t = copy.deepcopy(s)
    for o in t["objects"]:
        o.pop("radius", None)
    t["objects"][1]["radius"] = 1
    out.append(t)
    out.append({**s, "fingers": [], "object_contacts": []})
    return out


def test_fast_path_makes_the_same_scene():
    taken = 0
    for data in valid_scenes():
        d = data.get("scene", data) if isinstance(data, dict) else data
        want, got = careful(data), either(data)
        assert same(got, want), d
        taken += isinstance(d, dict) and d.get("dim") in (2, 3) and plain_fields(d, d["dim"]) is not None
    assert taken >= 280  # the fast path is taken for the plain scenes (not for shapes, meshes, directions)


BAD = [float("nan"), float("inf"), -float("inf"), True, False, None, "1", [], {}, -1, 0, 0.0, -0.0, 1e-120, 1e101,
       10**200, 10**400, 1.5, 2, [0.0, 0.0], [0.0, 0.0, 0.0], [1.0], [1.0, 2.0, 3.0, 4.0], [True, 1.0], [1, 1],
       [0, 1], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], KeyError]  # fmt: skip


def mutations(base):
    """Every field of the base scene set to each value of BAD (or removed), and an unknown key in each item."""
    s = base.get("scene", base)
    paths = [[k] for k in s if k not in ("objects", "fingers", "object_contacts")]
    for part in ("objects", "fingers", "object_contacts"):
        for i, item in enumerate(s.get(part, [])):
            paths += [[part, i, k] for k in item]
            for k, v in item.items():
                if isinstance(v, list):
                    paths += [[part, i, k, j] for j in range(len(v))]
            paths.append([part, i, "colour"])
    for path in paths:
        for value in BAD:
            t = copy.deepcopy(s)
            node = t
            for k in path[:-1]:
                node = node[k]
            if value is KeyError:
                if isinstance(node, dict):
                    node.pop(path[-1], None)
                else:
                    continue
            else:
                node[path[-1]] = value
            yield t


@pytest.mark.parametrize("k", range(4))
def test_fast_path_refuses_what_the_careful_path_refuses(k):
    rng = np.random.default_rng(k)
    bases = [gen.paper_case(3), gen.random_scene(rng, 3, 3, 4), gen.random_scene(rng, 2, 2, 3), GOOD3_DIAG][k : k + 1]
    checked = 0
    for t in (x for b in bases for x in mutations(b)):
        want, got = careful(t), either(t)
        assert same(got, want), (t, want, got)
        checked += 1
    assert checked > 200


GOOD3_DIAG = {
    "dim": 3,
    "friction_edges": 6,
    "objects": [{"position": [0, 0, 0], "mass": 1.0, "inertia": [0.4, 0.5, 0.6], "radius": 1.0},
                {"position": [2.0, 0, 0], "mass": 3, "inertia": [1, 1, 1]}],
    "fingers": [{"object": 0, "point": [-1, 0, 0], "normal": [1, 0, 0], "mu": 0.5},
                {"object": 1, "point": [3, 0, 0], "normal": [-2.0, 0, 0], "mu": 1}],
    "object_contacts": [{"objects": [0, 1], "point": [1, 0, 0], "normal": [1, 0, 0], "mu": 0.3}],
}  # fmt: skip


def test_scene_wide_limits_go_to_the_careful_path():
    """Mass ratios, distances from the origin and sizes near the limits: the same answer either way."""
    for s in near_the_limits():
        assert same(either(s), careful(s))


def near_the_limits() -> list[dict]:
    """GOOD3_DIAG with a second object 1e5 to 1e7 times heavier, and moved 1e8 to 1e11 from the origin."""
    out = []
    for mass in (1e5, 4.9e5, 5.1e5, 9.99e5, 1e6, 1.0000001e6, 1e7):
        s = copy.deepcopy(GOOD3_DIAG)
        s["objects"][1]["mass"] = mass
        out.append(s)
    for shift in (1e8, 1e9, 4e9, 6e9, 1e10, 2e10, 1e11):
        t = copy.deepcopy(GOOD3_DIAG)
        for o in t["objects"]:
            o["position"][0] += shift
        for f in t["fingers"] + t["object_contacts"]:
            f["point"][0] += shift
        out.append(t)
    return out


def in_blocks(datas: list, size: int) -> list:
    """``plain_scenes`` of ``datas`` in blocks of ``size`` (None where a scene is left to ``parse_scene``)."""
    return [x for i in range(0, len(datas), size) for x in plain_scenes(datas[i : i + size])]


def test_block_path_makes_the_same_scenes():
    scenes = valid_scenes()
    want = [careful(d) for d in scenes]
    for size in (1, 7, len(scenes)):
        got = in_blocks(scenes, size)
        assert all(g is None or same(g, w) for g, w in zip(got, want))
        # every scene the one-scene fast path takes (2D and 3D, m = 1..4, with and without radii, int
        # numbers, names, no fingers or contacts), whatever the others in its block
        assert [g is not None for g in got] == [one_fast(d) for d in scenes]


def one_fast(data) -> bool:
    """Whether ``parse_scene`` takes its fast path for this scene."""
    d = data.get("scene", data) if isinstance(data, dict) else data
    if not (isinstance(d, dict) and type(d.get("dim")) is int and d["dim"] in (2, 3)):
        return False
    h = d.get("friction_edges", 8)
    return type(h) is int and 3 <= h <= 64 and plain_fields(d, d["dim"]) is not None


@pytest.mark.parametrize("k", range(4))
def test_block_path_refuses_what_the_careful_path_refuses(k):
    """Each wrong value (or type, or missing field) in a block among good scenes: refused, and only it."""
    rng = np.random.default_rng(k)
    bases = [gen.paper_case(3), gen.random_scene(rng, 3, 3, 4), gen.random_scene(rng, 2, 2, 3), GOOD3_DIAG][k : k + 1]
    good = [s for s in valid_scenes() if one_fast(s)]
    bad = list(x for b in bases for x in mutations(b))
    block = [x for i, t in enumerate(bad) for x in (t, good[i % len(good)])]  # a good scene after each
    got = in_blocks(block, 64)
    refused = 0
    for data, scene in zip(block, got):
        want = careful(data)
        if isinstance(want, str):
            assert scene is None, (data, want)
            refused += 1
        elif scene is not None:
            assert same(scene, want), data
    assert refused > 200
    # the good scenes still went through the block, and every mutated scene the one-scene path takes too
    assert all(g is not None for g in got[1::2])
    assert [g is not None for g in got[0::2]] == [one_fast(t) for t in bad]


def test_scene_wide_limits_in_a_block():
    """The mass ratios and distances of ``test_scene_wide_limits_go_to_the_careful_path`` in one block."""
    datas = near_the_limits()
    got = plain_scenes(datas)
    assert [g is not None for g in got] == [one_fast(d) for d in datas]
    assert 0 < sum(g is not None for g in got) < len(datas)
    assert all(g is None or same(g, careful(d)) for g, d in zip(got, datas))


def test_a_file_read_in_blocks_names_each_bad_scene(tmp_path, monkeypatch):
    """``read_records``: the good scenes of a file are the scenes ``parse_scene`` makes, each bad one gets
    ``parse_scene``'s error; also where the block path fails altogether (a bug there costs speed only)."""
    good = [s for s in valid_scenes() if one_fast(s)][:300]
    lines = [json.dumps(s, default=float) for s in good]
    lines[10] = lines[10].replace('"mass": ', '"mass": -', 1)
    lines[200] = lines[200].replace('"mu": ', '"mu": "', 1).replace(', "', '", "', 1)  # broken JSON or a string
    path = tmp_path / "scenes.jsonl"
    path.write_text("\n".join(lines) + "\n")
    want = [either(json.loads(line)) if _json(line) else None for line in lines]
    for broken in (False, True):
        if broken:
            monkeypatch.setattr(scene_module, "plain_block", lambda *a: 1 / 0)
        records = list(read_records(path))
        assert len(records) == len(lines)
        for k, (rec, w) in enumerate(zip(records, want)):
            if isinstance(w, str):
                assert rec.scene is None and rec.error == f"scene {k}: {w.removeprefix('SceneError: ')}"
            elif w is None:
                assert rec.scene is None and "malformed JSON" in rec.error
            else:
                assert rec.error is None and same(rec.scene, w)
        assert records[10].error is not None and "mass" in records[10].error


def _json(line: str) -> bool:
    try:
        json.loads(line)
        return True
    except json.JSONDecodeError:
        return False

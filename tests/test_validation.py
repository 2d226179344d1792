"""Bad input gets an error that names the scene and the field; the other scenes of a batch are answered."""

import copy
import json

import pytest

import afc_jax
from afc_jax import SceneError, generate as gen
from afc_jax.cli import main
from conftest import ROOT

GOOD2 = gen.paper_case(3)
GOOD3 = {
    "dim": 3,
    "friction_edges": 8,
    "objects": [{"position": [0, 0, 0], "mass": 1.0, "inertia": [[0.4, 0, 0], [0, 0.4, 0], [0, 0, 0.4]]}],
    "fingers": [{"object": 0, "point": [1, 0, 0], "normal": [-1, 0, 0], "mu": 0.5}],
    "object_contacts": [],
}


def broken(base, path, value):
    s = copy.deepcopy(base)
    *head, last = path
    node = s
    for k in head:
        node = node[k]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return s


CASES = [
    (GOOD2, ["fingers", 0, "normal"], [0.0, 0.0], "fingers[0].normal", "zero vector"),
    (GOOD2, ["fingers", 1, "normal"], [float("nan"), 1.0], "fingers[1].normal[0]", "finite"),
    (GOOD2, ["object_contacts", 0, "normal"], [0, 0], "object_contacts[0].normal", "zero vector"),
    (GOOD2, ["fingers", 2, "mu"], -0.1, "fingers[2].mu", ">= 0"),
    (GOOD2, ["object_contacts", 1, "mu"], -1, "object_contacts[1].mu", ">= 0"),
    # the fast path of a vector's check lets none of these through (each component, not just the first)
    (GOOD2, ["fingers", 0, "point"], [0.0, float("nan")], "fingers[0].point[1]", "finite"),
    (GOOD2, ["objects", 1, "position"], [float("inf"), 0.0], "objects[1].position[0]", "finite"),
    (GOOD2, ["object_contacts", 0, "point"], [0.0, -float("inf")], "object_contacts[0].point[1]", "finite"),
    (GOOD2, ["fingers", 0, "point"], [True, 0.0], "fingers[0].point[0]", "number"),
    (GOOD2, ["fingers", 0, "point"], [0.0, 1e101], "fingers[0].point[1]", "magnitude"),
    (GOOD2, ["fingers", 0, "point"], [10**200, 0.0], "fingers[0].point[0]", "magnitude"),
    (GOOD2, ["objects", 0, "position"], [0.0, "1"], "objects[0].position[1]", "number"),
    (GOOD2, ["fingers", 2, "normal"], [0.0, float("nan")], "fingers[2].normal[1]", "finite"),
    (GOOD2, ["fingers", 0, "object"], 3, "fingers[0].object", "out of range"),
    (GOOD2, ["fingers", 0, "object"], -1, "fingers[0].object", "out of range"),
    (GOOD2, ["object_contacts", 0, "objects"], [0, 7], "object_contacts[0].objects[1]", "out of range"),
    (GOOD2, ["object_contacts", 0, "objects"], [1, 1], "object_contacts[0].objects", "two different"),
    (GOOD2, ["fingers", 0, "point"], [1.0, 2.0, 3.0], "fingers[0].point", "2 components"),
    (GOOD2, ["objects", 1, "position"], [0.0], "objects[1].position", "2 components"),
    (GOOD2, ["objects", 0, "mass"], 0.0, "objects[0].mass", "positive"),
    (GOOD2, ["objects", 0, "mass"], 10**400, "objects[0].mass", "finite"),  # an int too large for a float
    (GOOD2, ["objects", 0, "mass"], -2.0, "objects[0].mass", "positive"),
    (GOOD2, ["objects", 2, "inertia"], -0.5, "objects[2].inertia", "positive"),
    (GOOD2, ["objects", 2, "mass"], KeyError, "objects[2].mass", "missing"),
    (GOOD2, ["fingers", 1, "mu"], KeyError, "fingers[1].mu", "missing"),
    (GOOD2, ["objects", 0, "mass"], "heavy", "objects[0].mass", "number"),
    (GOOD2, ["dim"], 4, "dim", "2 or 3"),
    (GOOD2, ["objects"], [], "objects", "at least one"),
    (GOOD3, ["objects", 0, "inertia"], [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "objects[0].inertia", "positive definite"),
    (GOOD3, ["objects", 0, "inertia"], [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "objects[0].inertia", "symmetric"),
    (GOOD3, ["objects", 0, "inertia"], [1.0, 1.0, 0.0], "objects[0].inertia[2]", "positive"),
    (GOOD3, ["objects", 0, "inertia"], 1.0, "objects[0].inertia", "3x3"),
    (GOOD3, ["objects", 0, "inertia"], [1.0, float("nan"), 1.0], "objects[0].inertia[1]", "finite"),
    (GOOD3, ["friction_edges"], 2, "friction_edges", ">= 3"),
    (GOOD3, ["fingers", 0, "normal"], [0, 0], "fingers[0].normal", "3 components"),
]


@pytest.mark.parametrize("base,path,value,field,words", CASES, ids=[c[3] + ":" + c[4] for c in CASES])
def test_errors_name_the_field(base, path, value, field, words):
    with pytest.raises(SceneError) as info:
        afc_jax.parse_scene(broken(base, path, value))
    assert info.value.field == field
    assert words in str(info.value)
    assert str(info.value).startswith(field)


def test_good_scenes_parse():
    assert afc_jax.parse_scene(GOOD2).m == 3
    assert afc_jax.parse_scene(GOOD3).inertias.shape == (1, 3, 3)


def test_batch_reports_bad_scenes_and_answers_the_rest(tmp_path, capsys):
    lines = [
        json.dumps(GOOD2),
        json.dumps(broken(GOOD2, ["fingers", 0, "mu"], -1)),
        "{oops",
        json.dumps(GOOD3),
        "",
        json.dumps([1, 2]),
        json.dumps(broken(GOOD2, ["fingers", 0, "object"], 9)),
    ]
    f = tmp_path / "batch.jsonl"
    f.write_text("\n".join(lines) + "\n")
    rc = main(["check", "--json", str(f)])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 1
    assert [o["index"] for o in out] == [0, 1, 2, 3, 4, 5]  # blank line skipped, input order kept
    assert out[0]["first_kind"]["holds"] is True and out[0]["second_kind"]["holds"] is True
    assert "fingers[0].mu" in out[1]["error"] and out[1]["error"].startswith("scene 1:")
    assert "malformed JSON" in out[2]["error"]
    assert "first_kind" in out[3]
    assert "must be a JSON object" in out[4]["error"]
    assert "fingers[0].object" in out[5]["error"] and "out of range" in out[5]["error"]
    assert all(o["file"] == str(f) for o in out)


@pytest.mark.parametrize("suffix", [".json", ".jsonl"])
def test_null_and_other_values_in_a_file_are_reported_and_the_rest_answered(tmp_path, capsys, suffix):
    """A ``null`` (or a number, string or list) where a scene should be: its record names it, the scenes
    around it are answered (a ``.json`` list's ``null`` crashed the reader before)."""
    items = [GOOD2, None, 3, "scene", [], GOOD3]
    f = tmp_path / f"batch{suffix}"
    f.write_text(json.dumps(items) if suffix == ".json" else "\n".join(map(json.dumps, items)) + "\n")
    rc = main(["check", "--json", "--no-distance", str(f)])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 1 and [o["index"] for o in out] == [0, 1, 2, 3, 4, 5]
    assert "first_kind" in out[0] and "first_kind" in out[5]
    for k, shown in ((1, "None"), (2, "3"), (3, "'scene'"), (4, "[]")):
        assert out[k]["error"].startswith(f"scene {k}: ") and "must be a JSON object" in out[k]["error"], out[k]
        assert shown in out[k]["error"]


def test_unreadable_file_exit_2(tmp_path, capsys):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(GOOD2))
    rc = main(["check", "--json", str(tmp_path / "missing.json"), str(good)])
    captured = capsys.readouterr()
    assert rc == 2
    assert "missing.json" in captured.err
    assert len(captured.out.splitlines()) == 1  # the readable file was still answered
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["check", str(bad)]) == 2


def test_usage_error_exit_2():
    with pytest.raises(SystemExit) as info:
        main(["check"])
    assert info.value.code == 2


def test_scene_without_any_contact_has_no_afc():
    """A scene with objects but no finger and no object contact is valid and has neither kind
    (this used to crash: the padded LPs had no column)."""
    import afc_jax

    for dim, iner in ((2, 0.5), (3, [1, 1, 1])):
        s = {
            "dim": dim,
            "objects": [
                {"position": [0.0] * dim, "mass": 1.0, "inertia": iner},
                {"position": [2.0] + [0.0] * (dim - 1), "mass": 1.0, "inertia": iner},
            ],
        }
        r = afc_jax.check(s)
        assert r["first_kind"]["holds"] is False and r["second_kind"]["holds"] is False
        assert r["first_kind"]["quality"] == 0.0


def test_verdicts_only_refuses_what_needs_quality():
    """``analyse(quality=False)`` has no per-direction values and no distances: asking for them is an error
    that names the argument."""
    scenes = [json.loads((ROOT / "examples" / "paper_case3.json").read_text())]
    with pytest.raises(ValueError, match="details: the per-direction values need quality=True"):
        afc_jax.analyse(scenes, quality=False, details=True)
    with pytest.raises(ValueError, match="distances: the distances to AFC need quality=True"):
        afc_jax.analyse(scenes, quality=False, distances=True)
    (r,) = afc_jax.analyse(scenes, quality=False)
    assert r["first_kind"]["holds"] and r["second_kind"]["holds"] and r["first_kind"]["quality"] is None
    assert afc_jax.check(scenes[0], quality=False)["second_kind"]["holds"]

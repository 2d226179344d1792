"""Section 6 of the paper, the 3D examples, and the sample verdicts of tests/data/public.jsonl."""

import json

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from conftest import ROOT, key_ours, key_ref
from highs_oracle import oracle


def check_file(name):
    return afc_jax.check(json.loads((ROOT / "examples" / name).read_text()), details=True)


def test_case2_first_kind_only():
    r = check_file("paper_case2.json")
    assert r["first_kind"]["holds"] and r["first_kind"]["per_object"] == [True, True, True]
    assert r["second_kind"]["holds"] is False
    # symmetric grasp: the left and right discs are mirror images, so their qualities agree
    q = r["first_kind"]["quality_per_object"]
    assert q[0] == pytest.approx(q[2], rel=1e-9)


def test_case3_second_kind():
    r = check_file("paper_case3.json")
    assert r["first_kind"]["holds"] and r["second_kind"]["holds"]
    assert r["necessary"]["second_kind_fingers"]["holds"] and r["necessary"]["second_kind_rank_DB"]["holds"]


def test_four_discs_two_fingers_first_kind():
    r = check_file("line4_two_fingers.json")
    assert r["first_kind"]["holds"] and r["second_kind"]["holds"] is False


def test_case1_centre_disc_cannot_go_down():
    r = check_file("paper_case1.json")
    assert r["first_kind"]["holds"] is False
    assert r["first_kind"]["per_object"][1] is False
    z_down = r["z_first"][1][3 + 1]  # direction -e_2 (downward) of the centre disc
    assert z_down is None  # infeasible
    assert r["z_first"][1][1] is not None  # but upward is possible


def test_note_example_two_discs():
    r = check_file("two_discs_three_fingers.json")
    assert r["first_kind"]["holds"] and r["second_kind"]["holds"] is False


@pytest.mark.parametrize("name,second", [("spheres2_four_fingers.json", False), ("spheres2_six_fingers.json", True)])
def test_3d_spheres(name, second):
    r = check_file(name)
    sj = json.loads((ROOT / "examples" / name).read_text())
    ref = oracle(sj)
    assert r["first_kind"]["holds"] is True
    assert r["second_kind"]["holds"] is second
    assert key_ours(r) == key_ref(ref)


def test_examples_agree_with_oracle_values():
    for path in sorted((ROOT / "examples").glob("*.json")):
        sj = afc_jax.load_scenes(path)[0].to_json()  # shapes resolved: the oracle reads explicit contacts
        r = afc_jax.check(sj, details=True)
        ref = oracle(sj, all_values=True)
        ours = [z if z is not None else np.inf for zs in r["z_first"] for z in zs] + [
            z if z is not None else np.inf for z in r["z_second"]
        ]
        theirs = [z for zs in ref["z_first"] for z in zs] + list(ref["z_second"])
        np.testing.assert_allclose(ours, theirs, rtol=1e-7, err_msg=path.name)


def test_second_kind_needs_four_fingers_claim_vs_eq20():
    """eq (20) allows 3 fingers for m = 3, r = 2; case 2 plus one finger on the centre disc is one such grasp."""
    s = gen.paper_case(2)
    s["fingers"].append(gen.finger_on_disc(s, 1, 90.0))
    r = afc_jax.check(s)
    assert r["necessary"]["second_kind_fingers"]["holds"]  # the count allows it ...
    assert r["second_kind"]["holds"] is False  # ... but this placement does not have it


def test_three_fingers_suffice_for_second_kind_of_three_discs():
    """Found by the line3 sweep: one finger per disc gives the second kind (eq 20: n >= 3), against the
    paper's statement that four are needed; HiGHS agrees, also with mu scaled by 0.97 and 1.03."""
    sj = json.loads((ROOT / "examples" / "line3_three_fingers_second_kind.json").read_text())
    assert len(sj["fingers"]) == 3
    r = afc_jax.check(sj)
    assert r["second_kind"]["holds"] and r["first_kind"]["holds"]
    for f in (0.97, 1.0, 1.03):
        assert oracle(gen.scale_mu(sj, f))["second_kind"]


def test_public_cases(public_cases):
    scenes = [afc_jax.parse_scene(c["scene"]) for c in public_cases]
    reps = afc_jax.analyse(scenes)
    wrong = [k for k, (c, r) in enumerate(zip(public_cases, reps)) if key_ours(r) != key_ref(c)]
    assert wrong == []
    assert len(public_cases) == 210

"""``sweeps/oracle_campaign.py``: its scenes are valid, keep the oracle's verdicts when moved to other units,
and a small campaign through the CLI agrees with the oracle."""

import json
import sys

import numpy as np
import pytest

import afc_jax
from conftest import ROOT, key_ref
from highs_oracle import oracle

sys.path.insert(0, str(ROOT / "sweeps"))
import oracle_campaign as oc  # noqa: E402


def test_generic_scenes_are_valid_and_moving_them_keeps_the_oracles_verdict():
    rng = np.random.default_rng(11)
    for k in range(24):
        scene = oc.generic_scene(rng, large=k % 3 == 0)
        afc_jax.parse_scene(scene)  # raises on a bad field
        d = scene["dim"]
        R = oc._rotation(rng, d)
        assert np.allclose(R @ R.T, np.eye(d)) and np.isclose(np.linalg.det(R), 1.0)
        turned = oc.moved(rng, scene, R, 1.0, 1.0, np.zeros(d))
        far = oc.moved(rng, scene, R, 1e3, 1e-3, np.full(d, 50.0))
        afc_jax.parse_scene(far)
        if k % 4 == 0:  # the oracle is not unit-free (absolute tolerances): compare mild changes only
            near = oc.moved(rng, scene, R, 2.0, 3.0, np.full(d, 1.0))
            assert key_ref(oracle(turned)) == key_ref(oracle(near))


@pytest.mark.slow
def test_a_small_campaign_agrees_with_the_oracle(tmp_path):
    rc = oc.main(["--scenes", "10", "--large", "3", "--seed", "5", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = summary["rows"]
    assert [r["scenes"] for r in rows] == [10, 3]
    assert all(r["undecided"] == 0 and r["disagree"] == 0 and not r["errors"] for r in rows)
    assert sum(r["robust"] for r in rows) >= 10 and rc == 0
    assert not (tmp_path / "disagreements.jsonl").exists()


def test_judge_tells_agreement_disagreement_and_undecided_reports_apart():
    import copy

    from afc_jax import generate as gen
    from highs_oracle import judge

    scene = gen.paper_case(3)  # both kinds hold, far from a close call
    row = afc_jax.check(scene)
    assert judge(row, scene) == ("agree", (True, (True, True, True), True))
    wrong = copy.deepcopy(row)
    wrong["second_kind"]["holds"] = False
    assert judge(wrong, scene) == ("disagree", (True, (True, True, True), True))
    wrong["first_kind"]["per_object"][1] = None
    assert judge(wrong, scene) == ("undecided", None)

"""``sweeps/shape_campaign.py``: its scenes are valid, moving them moves every derived quantity as the units
say, and a small campaign through the CLI keeps its verdicts in every unit system and agrees with HiGHS."""

import json
import sys

import numpy as np
import pytest

import afc_jax
from conftest import ROOT

sys.path.insert(0, str(ROOT / "sweeps"))
import shape_campaign as sc  # noqa: E402


def test_stacks_are_valid_and_moving_them_scales_what_the_shapes_give():
    rng = np.random.default_rng(4)
    for k in range(8):
        scene = sc.stack_2d(rng) if k % 2 == 0 else sc.stack_3d(rng)
        a = afc_jax.parse_scene(scene)  # raises on a bad field
        d, s, rho, turn = scene["dim"], 37.0, 1e-3, 0.7 if scene["dim"] == 2 else 0.0
        offset = np.arange(1.0, d + 1.0) * 1e3
        b = afc_jax.parse_scene(sc.moved(scene, s, rho, offset, turn))
        R = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]) if d == 2 else np.eye(3)
        np.testing.assert_allclose(b.masses, a.masses * rho * s**d, rtol=1e-9)
        np.testing.assert_allclose(b.positions, a.positions @ R.T * s + offset, rtol=1e-9, atol=1e-9 * s)
        np.testing.assert_allclose(b.finger_points, a.finger_points @ R.T * s + offset, rtol=1e-9, atol=1e-8 * s)
        np.testing.assert_allclose(b.finger_normals, a.finger_normals @ R.T, atol=1e-9)
        assert b.r == a.r


@pytest.mark.slow
def test_a_small_shape_campaign_keeps_its_verdicts_and_agrees_with_the_oracle(tmp_path):
    rc = sc.main(["--scenes", "6", "--seed", "3", "--out", str(tmp_path)])
    row = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert row["scenes"] == 6 and row["dims"] == {"2": 3, "3": 3} and row["object_contacts_found"] >= 6
    assert row["varies"] == row["undecided"] == row["disagree"] == 0 and not row["errors"]
    assert row["robust"] >= 4 and rc == 0
    assert not (tmp_path / "disagreements.jsonl").exists()

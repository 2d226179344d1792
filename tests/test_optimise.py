"""afc-jax optimise: finds a verified grasp, reports when none exists, rejects bad input."""

import json

import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from afc_jax.cli import main
from afc_jax.optimise import optimise


@pytest.fixture
def two_discs(tmp_path):
    """Two touching unit discs (mu = 1), written as a scene file."""
    path = tmp_path / "two.json"
    path.write_text(json.dumps(gen.line_of_discs(2)))
    return path


def test_cli_finds_a_second_kind_grasp_of_two_discs(two_discs, tmp_path, capsys):
    path = two_discs
    out = tmp_path / "out"
    assert (
        main(
            [
                "optimise",
                str(path),
                "--fingers",
                "3",
                "--kind",
                "second",
                "--out",
                str(out),
                "--starts",
                "32",
                "--steps",
                "80",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["successes"] >= 1 and summary["best_second_kind"]
    best = json.loads((out / "best.json").read_text())
    assert len(best["fingers"]) == 3
    rep = afc_jax.check(best)
    assert rep["second_kind"]["holds"]
    assert abs(rep["second_kind"]["quality"] - summary["best_quality"]) < 1e-9
    from highs_oracle import oracle

    assert oracle(best)["second_kind"]
    for f in best["fingers"]:  # on its disc's rim, normal to the centre, outside the other disc
        o = best["objects"][f["object"]]
        u = np.subtract(f["point"], o["position"])
        assert abs(np.linalg.norm(u) - o["radius"]) < 1e-9
        np.testing.assert_allclose(f["normal"], -u / np.linalg.norm(u), atol=1e-12)
        for k, other in enumerate(best["objects"]):
            if k != f["object"]:
                assert np.linalg.norm(np.subtract(f["point"], other["position"])) >= other["radius"] * 1.05 - 1e-9
    result = json.loads((out / "result.json").read_text())
    assert result["convergence"][-1]["step"] == 80 and len(result["smoothed_Q_best_per_step"]) == 80
    assert (out / "convergence.png").stat().st_size > 1000 and (out / "grasp.png").stat().st_size > 1000


def test_reports_when_no_placement_exists(two_discs, tmp_path, capsys):
    """Two fingers cannot give two touching discs the second kind (eq 20: 2n + 2r > 3m needs n >= 3)."""
    path = two_discs
    out = tmp_path / "none"
    assert (
        main(
            [
                "optimise",
                str(path),
                "--fingers",
                "2",
                "--kind",
                "second",
                "--out",
                str(out),
                "--starts",
                "16",
                "--steps",
                "30",
            ]
        )
        == 1
    )
    assert "no placement of 2 finger(s)" in capsys.readouterr().err
    assert not (out / "best.json").exists()
    assert json.loads((out / "result.json").read_text())["successes"] == 0


def test_first_kind_of_case2_from_the_end_fingers_region():
    """The paper's case 2: two fingers give three discs in a line the first kind (a +-7 degree region)."""
    r = optimise(gen.line_of_discs(3), 2, "first", starts=64, steps=200, seed=1)
    assert r.best is not None and afc_jax.check(r.best)["first_kind"]["holds"]
    assert sorted(f["object"] for f in r.best["fingers"]) == [0, 2]


def test_bad_input(tmp_path, capsys):
    s = gen.line_of_discs(2)
    s["objects"][1].pop("radius")
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(s))
    assert main(["optimise", str(path), "--fingers", "3", "--out", str(tmp_path / "o")]) == 2
    assert "radius" in capsys.readouterr().err
    path.write_text(json.dumps(gen.line_of_discs(2)))
    assert main(["optimise", str(path), "--fingers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "fingers" in capsys.readouterr().err
    s = gen.line_of_discs(2)
    s["object_contacts"][0]["mu"] = -1
    path.write_text(json.dumps(s))
    assert main(["optimise", str(path), "--fingers", "3", "--out", str(tmp_path / "o")]) == 2
    assert "object_contacts[0].mu" in capsys.readouterr().err


def test_readme_quality_loss_example_improves_the_grasp():
    import runpy

    from conftest import ROOT

    ns = runpy.run_path(str(ROOT / "examples" / "quality_loss.py"))
    before = float(afc_jax.quality(ns["grasp"](ns["start"])).second[0])
    after = float(afc_jax.quality(ns["grasp"](ns["angles"])).second[0])
    assert after > 1.5 * before > 0


def test_bad_mu_option(two_discs, tmp_path, capsys):
    assert main(["optimise", str(two_discs), "--fingers", "3", "--out", str(tmp_path / "o"), "--mu", "-2"]) == 2
    assert "mu must be" in capsys.readouterr().err


def test_margin_loss_and_the_result_object():
    from afc_jax.optimise import OptimiseResult

    r = optimise(gen.line_of_discs(2), 3, "second", starts=16, steps=60, seed=2, loss="margin")
    assert isinstance(r, OptimiseResult) and r.loss == "margin" and r.successes == round(r.success_rate * 16)
    assert r.to_json()["success_rate"] == r.success_rate and json.dumps(r.to_json())
    if r.best is not None:
        assert afc_jax.check(r.best)["second_kind"]["holds"]
    with pytest.raises(ValueError, match="loss must be 'quality' or 'margin'"):
        optimise(gen.line_of_discs(2), 3, "second", loss="distance")

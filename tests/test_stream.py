"""Streamed analysis (``Analyser(stream=...)``, what ``afc-jax check`` uses): shapes solved while scenes are
still being added give the same rows as one analysis at ``finish``, careful re-runs included."""

import json

import numpy as np

import afc_jax
import afc_jax.analysis as analysis
import afc_jax.cli as cli
from afc_jax import generate as gen
from test_undecided import _fake


def _same(a: list[dict], b: list[dict]) -> None:
    """Verdicts, ranks and counts equal; values equal up to rounding (a streamed shape pads a scene to
    other sizes than the grouped analysis, which changes the order of a few sums)."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for k in x:
            if isinstance(x[k], bool) or k.startswith(("rank", "status", "undecided", "iterations")):
                assert x[k] == y[k], k
            elif "per_object" in k and k.startswith("first"):
                assert x[k] == y[k], k
            else:
                np.testing.assert_allclose(np.asarray(x[k], float), np.asarray(y[k], float), rtol=1e-9, atol=1e-12)


def _rows(scenes, **kw):
    an = analysis.Analyser(threads=2, **kw)
    for s in scenes:
        an.add(s)
    return an, an.finish()


def test_streamed_rows_equal_unstreamed_rows():
    scenes = [afc_jax.parse_scene(s) for s in gen.random_scenes(90, seed=7)]
    streamed, a = _rows(scenes, stream=6)
    _, b = _rows(scenes)
    assert streamed._streamed, "no shape gathered 6 scenes: the test would not stream"
    assert len(streamed._streamed) < len({analysis.exact_key(s) for s in scenes}), "every shape streamed"
    assert not streamed._futures and not streamed._early and streamed._pool is None
    _same(a, b)


def test_streamed_unfinished_program_is_rerun(monkeypatch):
    monkeypatch.setattr(analysis, "_analyse_job", _fake(fail_careful=False))
    case2 = afc_jax.parse_scene(gen.paper_case(2))
    # batches of one scene: the fake job reports each "not finished" (and failing) until the careful pass
    an, rows = _rows([case2] * 3, stream=1, distances=False)
    assert an._streamed
    assert all(r["first_kind"] and r["undecided"] == 0 for r in rows)


def test_check_streams_a_large_file(tmp_path, monkeypatch, capsys):
    path = tmp_path / "scenes.jsonl"
    path.write_text("".join(json.dumps(s) + "\n" for s in gen.random_scenes(40, seed=3)))
    out = []
    for stream in (4, None):
        monkeypatch.setattr(cli, "STREAM_SCENES", stream)
        assert cli.main(["check", "--json", "--quiet", str(path)]) == 0
        out.append(capsys.readouterr().out)
    a, b = ([json.loads(x) for x in o.splitlines()] for o in out)
    assert len(a) == 40
    for x, y in zip(a, b):
        for kind in ("first_kind", "second_kind"):
            assert (x[kind]["holds"], x[kind].get("per_object")) == (y[kind]["holds"], y[kind].get("per_object"))
            np.testing.assert_allclose(x[kind]["quality"], y[kind]["quality"], rtol=1e-9)

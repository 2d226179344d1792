"""Unfinished programs: re-run with careful settings, and reported as undecided if they stay unfinished."""

import numpy as np
import pytest

import afc_jax
import afc_jax.analysis as analysis
from afc_jax import MAX_ITER, generate as gen


def scenes():
    return [afc_jax.parse_scene(gen.paper_case(k)) for k in (1, 2, 3)]


def test_careful_settings_agree():
    batch = afc_jax.pack(scenes())
    a, b = afc_jax.analyse_batch(batch), afc_jax.analyse_batch(batch, careful=True)
    for name in ("first_kind", "second_kind", "first_per_object"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))
    np.testing.assert_allclose(np.asarray(a.quality_second), np.asarray(b.quality_second), rtol=1e-9)


def _fake(fail_careful):
    real = analysis._analyse_job  # the analysis job the host driver calls

    def fake(batch, careful=False, **kw):
        res = real(batch, careful=careful, **kw)
        if careful and not fail_careful:
            return res
        st = np.asarray(res.status_first).copy()
        st[0, 1, 4] = MAX_ITER  # scene 0, object 1, direction -e_2: pretend it did not finish
        first_ok = np.asarray(res.first_per_object_decided).copy()
        first_ok[0, 1] = False
        decided = np.asarray(res.first_decided).copy()
        decided[0] = False
        return type(res)(
            **{
                **{k: getattr(res, k) for k in res.__dataclass_fields__},
                "status_first": st,
                "first_per_object_decided": first_ok,
                "first_decided": decided,
                "first_per_object": np.asarray(res.first_per_object) & False,
                "first_kind": np.asarray(res.first_kind) & False,
            }
        )

    fake.prepare = real.prepare  # compiles the real job's program (the driver calls it first)
    fake.loader = lambda *args, **static: None  # no stored executable of the fake (where a store is on)
    return fake


def test_unfinished_program_is_rerun(monkeypatch):
    monkeypatch.setattr(analysis, "_analyse_job", _fake(fail_careful=False))
    rep = afc_jax.analyse(scenes()[1:2])[0]  # case 2: the careful pass finishes it
    assert rep["first_kind"]["holds"] is True and "lp_warning" not in rep


def test_still_unfinished_is_null_with_warning(monkeypatch):
    monkeypatch.setattr(analysis, "_analyse_job", _fake(fail_careful=True))
    rep = afc_jax.analyse(scenes()[1:2])[0]
    assert rep["first_kind"]["holds"] is None
    assert rep["first_kind"]["per_object"][1] is None
    assert "max_iter" in rep["lp_warning"]
    assert rep["second_kind"]["holds"] is False  # decided programs keep their verdicts


def test_the_driver_keeps_a_careful_answer_only_where_it_is_better():
    import numpy as np

    from afc_jax._driver import CAREFUL, LEVELS, ORDINARY, solve_with_careful_rerun

    calls = []

    def solve(idx, level):  # item 1 finishes carefully; item 3 stays unfinished either way
        careful = level["careful"]
        calls.append((list(idx), careful))
        left = np.array([0, 2, 0, 1, 0])[idx] if not careful else np.array([0, 0, 0, 1, 0])[idx]
        return {"left": left, "value": idx * (10 if careful else 1)}

    assert LEVELS == (ORDINARY, CAREFUL)
    out = solve_with_careful_rerun(solve, 5, lambda r: r["left"])
    assert calls == [([0, 1, 2, 3, 4], False), ([1, 3], True)]
    assert out["value"].tolist() == [0, 10, 2, 3, 4] and out["left"].tolist() == [0, 0, 0, 1, 0]
    rows = solve_with_careful_rerun(lambda idx, c: [{"left": 0 if c["careful"] else 1, "c": c["careful"]} for _ in idx],
                                    2, lambda rows: [r["left"] for r in rows])  # fmt: skip
    assert rows == [{"left": 0, "c": True}] * 2


def test_the_driver_tries_each_level_on_what_the_previous_ones_left():
    """Three levels (``afc-jax check``'s): each later level sees only the items still unfinished, and its
    answer is kept only where it has fewer unfinished programs."""
    import numpy as np

    from afc_jax._driver import CAREFUL, FAST, ORDINARY, solve_with_careful_rerun

    left = {"fast": [0, 3, 1, 2, 0], "ordinary": [0, 0, 1, 1, 0], "careful": [0, 0, 0, 2, 0]}
    name = {id(FAST): "fast", id(ORDINARY): "ordinary", id(CAREFUL): "careful"}
    calls = []

    def solve(idx, level):
        here = name[id(level)]
        calls.append((list(idx), here))
        return {"left": np.array(left[here])[idx], "by": np.array([here] * len(idx), dtype=object)}

    out = solve_with_careful_rerun(solve, 5, lambda r: r["left"], (FAST, ORDINARY, CAREFUL))
    # item 1 finished by the spare re-solve, item 2 only carefully, item 3 kept its ordinary answer (1 left,
    # the careful one had 2)
    assert calls == [([0, 1, 2, 3, 4], "fast"), ([1, 2, 3], "ordinary"), ([2, 3], "careful")]
    assert out["by"].tolist() == ["fast", "ordinary", "careful", "ordinary", "fast"]
    assert out["left"].tolist() == [0, 0, 0, 1, 0]


def test_a_first_pass_without_the_spare_re_solve_gives_the_same_verdicts():
    """``analyse`` without distances or details starts without the in-call spare re-solve (``_driver.FAST``)
    and re-runs what that leaves; with details (every direction solved) it starts with it. The verdicts and
    Q agree, on scenes where the first pass leaves something unfinished too (scene 35 of these: three
    second-kind directions NUMERICAL here)."""
    import jax

    from afc_jax._driver import FAST

    scenes = [afc_jax.parse_scene(s) for s in gen.random_scenes(40, seed=11)]
    an = analysis.Analyser(distances=False)
    for s in scenes:
        an.add(s)
    with jax.enable_x64(True):
        first = an._solve(np.arange(len(scenes)), FAST)
    left = [k for k, row in enumerate(first) if row["undecided"]]
    fast = afc_jax.analyse(scenes, distances=False)
    ordinary = afc_jax.analyse(scenes, distances=False, details=True)
    for a, b in zip(fast, ordinary):
        for kind in ("first_kind", "second_kind"):
            assert a[kind]["holds"] == b[kind]["holds"] is not None
            assert a[kind]["quality"] == pytest.approx(b[kind]["quality"], rel=1e-9, abs=1e-12)
        assert a["first_kind"]["per_object"] == b["first_kind"]["per_object"]
    assert all(None not in r["first_kind"]["per_object"] for r in fast)
    print("left unfinished by the first pass:", left)  # the re-run path is exercised where this is not empty

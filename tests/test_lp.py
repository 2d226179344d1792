"""The batched simplex engine against HiGHS, one program at a time."""

import numpy as np
import pytest
from scipy.optimize import linprog

import afc_jax
from afc_jax import INFEASIBLE, MAX_ITER, NUMERICAL, OPTIMAL, solve_lp


def random_programs(rng, P, R, N):
    G = rng.normal(size=(P, R, N))
    G[::2, R - 3 :] = np.einsum("pij,pjk->pik", rng.normal(size=(G[::2].shape[0], 3, R - 3)), G[::2, : R - 3])
    x = np.abs(rng.normal(size=(P, N))) * (rng.random((P, N)) < 0.5)
    t = np.einsum("prn,pn->pr", G, x)
    t[1::3] = rng.normal(size=t[1::3].shape)  # mostly infeasible
    t[::5, :3] = 0.0  # degenerate right-hand sides
    G[::7, :, -2:] = 0.0  # zero (padding) columns
    G[::11, -1, :] = 0.0  # zero rows
    t[::11, -1] = 0.0
    return G, t


@pytest.mark.parametrize("R,N", [(7, 10), (9, 10), (13, 10), (12, 30)])
def test_against_highs(R, N):
    rng = np.random.default_rng(R * 100 + N)
    G, t = random_programs(rng, 400, R, N)
    res = solve_lp(G, t)
    status, value = np.asarray(res.status), np.asarray(res.value)
    assert set(np.unique(status)) <= {OPTIMAL, INFEASIBLE}
    for p in range(len(G)):
        ref = linprog(np.ones(N), A_eq=G[p], b_eq=t[p], bounds=(0, None), method="highs")
        assert (ref.status == 0) == (status[p] == OPTIMAL), p
        if ref.status == 0:
            assert value[p] == pytest.approx(ref.fun, rel=1e-7, abs=1e-9)
            lam = np.asarray(res.lam[p])
            assert lam.min() >= 0
            np.testing.assert_allclose(G[p] @ lam, t[p], atol=1e-7 * (1 + np.abs(t[p]).max()))
        else:
            assert np.isinf(value[p])


def test_batch_axes_and_trivial_programs():
    G = np.zeros((2, 3, 4, 5))
    t = np.zeros((2, 3, 4))
    t[1, 2, 0] = 1.0  # 0 = 1: infeasible
    res = solve_lp(G, t)
    assert res.status.shape == (2, 3)
    assert res.lam.shape == (2, 3, 5)
    assert int(res.status[1, 2]) == INFEASIBLE
    assert int(res.status[0, 0]) == OPTIMAL and float(res.value[0, 0]) == 0.0


def test_iteration_cap_is_reported_not_a_verdict():
    rng = np.random.default_rng(3)
    G, t = random_programs(rng, 64, 9, 10)
    full = solve_lp(G, t)
    capped = solve_lp(G, t, max_iter=2)
    st = np.asarray(capped.status)
    assert (st == MAX_ITER).any()
    # a program is only called optimal/infeasible when it really finished, and then agrees
    done = st != MAX_ITER
    np.testing.assert_array_equal(st[done], np.asarray(full.status)[done])
    assert np.all(np.isinf(np.asarray(capped.value)[st == MAX_ITER]))


def test_bland_rule_alone_agrees():
    rng = np.random.default_rng(4)
    G, t = random_programs(rng, 200, 9, 10)
    a, b = solve_lp(G, t), solve_lp(G, t, bland_after=0)
    np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status))
    ok = np.asarray(a.status) == OPTIMAL
    np.testing.assert_allclose(np.asarray(a.value)[ok], np.asarray(b.value)[ok], rtol=1e-8)


def test_shape_errors():
    with pytest.raises(ValueError, match="shape"):
        solve_lp(np.zeros((3, 4)), np.zeros(4))
    with pytest.raises(TypeError, match="tolerance"):
        solve_lp(np.zeros((3, 4)), np.zeros(3), tol_bogus=1.0)


def test_float32_programs():
    """float32 is supported for the LP engine; verdicts agree on programs far from the boundary."""
    rng = np.random.default_rng(5)
    G, t = random_programs(rng, 300, 9, 10)
    r64 = solve_lp(G, t)
    r32 = solve_lp(G.astype(np.float32), t.astype(np.float32))
    assert r32.value.dtype == np.float32
    s64, s32 = np.asarray(r64.status), np.asarray(r32.status)
    assert np.mean(s64 == s32) > 0.97
    both = (s64 == OPTIMAL) & (s32 == OPTIMAL)
    np.testing.assert_allclose(np.asarray(r32.value)[both], np.asarray(r64.value)[both], rtol=1e-3, atol=1e-4)
    assert afc_jax.NUMERICAL not in set(np.unique(s64))


def _directions_programs(rng, P, K, R, N):
    """P matrices with K right-hand sides each (random_programs' degeneracies, shared G)."""
    G, _ = random_programs(rng, P, R, N)
    x = np.abs(rng.normal(size=(P, K, N))) * (rng.random((P, K, N)) < 0.5)
    t = np.einsum("prn,pkn->pkr", G, x)
    t[:, 1::3] = rng.normal(size=t[:, 1::3].shape)  # mostly infeasible
    t[::4, :, :2] = 0.0
    t[::5, 2] = 0.0  # a zero right-hand side
    t[::11, :, -1] = 0.0  # (G's zero rows)
    return G, t


@pytest.mark.parametrize("R,N,K", [(7, 10, 6), (9, 10, 6), (12, 30, 12), (18, 64, 12)])
def test_directions_against_highs(R, N, K):
    """The dual simplex over K right-hand sides gives HiGHS's verdicts and values, each certified."""
    import jax

    from afc_jax._lp import simplex_directions

    rng = np.random.default_rng(R * 1000 + N + K)
    G, t = _directions_programs(rng, 60, K, R, N)
    with jax.enable_x64(True):
        res = jax.jit(simplex_directions)(np.asarray(G, np.float64), np.asarray(t, np.float64))
    assert np.asarray(res.status).shape == (60, K)
    _assert_highs_answers(G, t, res)


def _assert_highs_answers(G, t, res):
    """Every answer of ``simplex_directions`` is a verdict, HiGHS's, with HiGHS's value where optimal."""
    status, value = np.asarray(res.status), np.asarray(res.value)
    assert set(np.unique(status)) <= {OPTIMAL, INFEASIBLE}
    for p in range(len(G)):
        for k in range(t.shape[1]):
            ref = linprog(np.ones(G.shape[2]), A_eq=G[p], b_eq=t[p, k], bounds=(0, None), method="highs")
            assert (ref.status == 0) == (status[p, k] == OPTIMAL), (p, k)
            if ref.status == 0:
                assert value[p, k] == pytest.approx(ref.fun, rel=1e-7, abs=1e-9)
            else:
                assert np.isinf(value[p, k])


@pytest.mark.parametrize("R,N,K", [(9, 10, 6), (18, 64, 12)])
def test_directions_by_blands_rule_alone_against_highs(R, N, K):
    """Bland's rule from the first pivot (``bland_after=0``) gives HiGHS's verdicts and values, with no
    program left at the cap: each step picks the leaving row and the entering column of either rule with
    one arg-max (under Bland's rule the key is minus the row's variable index, and every tie the same key,
    so the first enters). The small shape is solved in fixed chunks here (loops kernel by kernel), the large
    one in refilled lanes."""
    import jax

    from afc_jax._lp import fixed_chunks, simplex_directions

    assert fixed_chunks(R, N, K) == (N == 10)  # both loops are exercised
    rng = np.random.default_rng(R * 7 + N + K)
    G, t = _directions_programs(rng, 40, K, R, N)
    with jax.enable_x64(True):
        res = simplex_directions(np.asarray(G, np.float64), np.asarray(t, np.float64), bland_after=0)
        steep = simplex_directions(np.asarray(G, np.float64), np.asarray(t, np.float64))
    np.testing.assert_array_equal(np.asarray(res.status), np.asarray(steep.status))
    assert not np.array_equal(np.asarray(res.iterations), np.asarray(steep.iterations))  # another path
    _assert_highs_answers(G, t, res)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_packed_argmax_is_the_first_largest_candidate(dtype):
    """``_argmax_packed`` (the ratio test's pick, one max-reduce) gives numpy's first arg-max over the
    non-negative keys, 0 where there is none, and counts keys that differ only in their low b bits as equal."""
    import jax

    from afc_jax._lp import _argmax_packed

    rng = np.random.default_rng(11)
    with jax.enable_x64(dtype == "float64"):
        for n, cols in ((1, 5), (7, 40), (64, 40), (152, 40)):
            key = rng.exponential(size=(n, cols)).astype(dtype)
            key[rng.random((n, cols)) < 0.4] = -1.0  # not candidates
            key[:, ::7] = -1.0  # columns without any candidate
            key[n // 2, 1::5] = key[0, 1::5] = 3.0  # exact ties: the first index wins
            key[:, 3::5] = -1.0
            key[-1, 3::5] = -0.0  # the only candidate there: a key of 0 counts, -0.0 too
            want = np.where((key >= 0).any(0), np.argmax(np.where(key >= 0, key, -np.inf), axis=0), 0)
            np.testing.assert_array_equal(np.asarray(_argmax_packed(jax.numpy.asarray(key))), want)
            np.testing.assert_array_equal(np.asarray(_argmax_packed(jax.numpy.asarray(key[:, 2]))), want[2])
        p = 52 if dtype == "float64" else 23
        key = np.array([0.5, 1.0, 0.0, 1.0 * (1 + 2.0 ** (2 - p)), -1.0, 0.2, 0.3, 0.1], dtype)  # b = 3
        assert int(_argmax_packed(jax.numpy.asarray(key))) == 1  # only the low 3 bits differ: equal
        key[3] = 1.0 * (1 + 2.0 ** (3 - p))
        assert int(_argmax_packed(jax.numpy.asarray(key))) == 3


def test_directions_checks_catch_a_wrong_tableau_decision():
    """Tolerances that make the tableau decide wrongly give NUMERICAL (no verdict), never a wrong one:
    a loose feasibility tolerance accepts negative basic values (the residual check fails), a loose pivot
    tolerance ignores admissible entering columns (the Farkas certificate fails)."""
    import jax

    from afc_jax._lp import default_tolerances, simplex_directions

    rng = np.random.default_rng(5)
    G, t = _directions_programs(rng, 40, 6, 9, 10)
    with jax.enable_x64(True):
        exact = simplex_directions(np.asarray(G), np.asarray(t))
        for loose in (dict(tol_feas=0.3), dict(tol_piv=0.3)):
            res = simplex_directions(np.asarray(G), np.asarray(t), tol={**default_tolerances(np.float64), **loose})
            st = np.asarray(res.status)
            decided = st <= INFEASIBLE
            assert (st == NUMERICAL).any(), loose
            np.testing.assert_array_equal(st[decided], np.asarray(exact.status)[decided])


def test_directions_do_not_depend_on_the_lanes():
    """The dual simplex loop pivots ``lanes`` tableaux at once and a lane whose program is done takes the
    next one of the queue: every lane count (1, a few, all programs in one loop) gives the same answers
    as the fixed chunks that small tableaux get by default (``chunk=None`` here on the CPU)."""
    import jax

    from afc_jax._lp import FIXED_CHUNK_ENTRIES, simplex_directions

    rng = np.random.default_rng(11)
    G, t = _directions_programs(rng, 45, 8, 9, 20)
    t[:7] = 0.0  # programs with nothing to solve (a padded object) are never given a lane
    with jax.enable_x64(True):
        runs = [jax.jit(simplex_directions, static_argnames="chunk")(G, t, chunk=c) for c in (None, 1, 3, 16, 45)]
    assert (9 + 1) * (20 + 8 + 9) < FIXED_CHUNK_ENTRIES  # chunk=None: fixed chunks on the CPU
    status = np.asarray(runs[0].status)
    assert (status[:7] == OPTIMAL).all() and (np.asarray(runs[0].value)[:7] == 0).all()
    assert {OPTIMAL, INFEASIBLE} <= set(np.unique(status[7:])) <= {OPTIMAL, INFEASIBLE}
    for r in runs[1:]:
        np.testing.assert_array_equal(np.asarray(r.status), status)
        np.testing.assert_array_equal(np.asarray(r.iterations), np.asarray(runs[0].iterations))
        np.testing.assert_allclose(np.asarray(r.value), np.asarray(runs[0].value), rtol=1e-12)


def test_a_careful_optimum_whose_tableau_values_drifted_is_solved_afresh_from_its_basis():
    """The tableau is never refactorised, so its basic values can drift while the basis stays right: the
    careful re-solve's check then solves them afresh from the basis and keeps the optimum (HiGHS's value),
    where the ordinary check says NUMERICAL; a basis that is not feasible is NUMERICAL either way."""
    import jax

    from afc_jax._lp import _primal_check, simplex

    rng = np.random.default_rng(3)
    R, N = 6, 14
    G = rng.normal(size=(R, N))
    t = G @ (np.abs(rng.normal(size=N)) * (rng.random(N) < 0.5))
    ref = linprog(np.ones(N), A_eq=G, b_eq=t, bounds=(0, None), method="highs")

    def check(xb, basis, refine):
        st, value, _ = _primal_check(G[None], t[None], basis[None], xb[None], np.array([int(OPTIMAL)]),
                                     np.ones((1, N)), 1e-7, refine)  # fmt: skip
        return int(st[0]), float(value[0])

    with jax.enable_x64(True):
        r = simplex(G[None], t[None])
        basis, lam = np.asarray(r.basis[0]), np.asarray(r.lam[0])
        assert int(r.status[0]) == OPTIMAL and (basis >= 0).all()
        for refine in (False, True):
            assert check(lam[basis], basis, refine) == (OPTIMAL, pytest.approx(ref.fun, rel=1e-12))
        drifted = lam[basis] * (1 + 1e-5)
        assert check(drifted, basis, False)[0] == NUMERICAL
        assert check(drifted, basis, True) == (OPTIMAL, pytest.approx(ref.fun, rel=1e-12))
        for j in range(N):  # a wrong basis: one column swapped for another, whose values go negative
            bs = basis.copy()
            bs[0] = j
            if j in basis or np.linalg.solve(G[:, bs], t).min() > -1e-3:
                continue
            assert check(lam[basis], bs, True)[0] == NUMERICAL
            break
        else:
            raise AssertionError("no infeasible basis found")


def test_careful_settings_keep_the_ordinary_answer_where_they_fail():
    """The careful re-solve (Bland's rule from the first pivot, a stricter pivot tolerance) ended these
    three programs (the first kind of a 3D scene with a mesh, found by a random search) on a nearly
    singular basis after 273-616 pivots, NUMERICAL, where the ordinary settings finish in about 25: it
    now keeps the ordinary answer where that has a verdict."""
    import jax

    from afc_jax._lp import simplex_directions
    from conftest import ROOT

    data = np.load(ROOT / "tests" / "data" / "careful_mesh_programs.npz")
    G, t = data["G"], data["t"]  # (2, 30, 192), (2, 12, 30)
    with jax.enable_x64(True):
        res = simplex_directions(G, t, careful=True)
    status, value = np.asarray(res.status), np.asarray(res.value)
    assert (status == OPTIMAL).all()
    for p in range(2):
        for k in range(12):
            ref = linprog(np.ones(G.shape[2]), A_eq=G[p], b_eq=t[p, k], bounds=(0, None), method="highs")
            assert ref.status == 0 and value[p, k] == pytest.approx(ref.fun, rel=1e-7)


def test_an_infeasible_verdict_of_the_primal_engine_needs_its_farkas_certificate():
    """Phase I of this feasible program (the first kind of one object of a 3D scene with a mass ratio of
    3e4, as built under jit) once ended on a basis without artificials whose phase-I objective had drifted
    above the tolerance, and it was reported INFEASIBLE: its certificate y (B^T y = c_B) is then 0. Such a
    verdict is NUMERICAL, the careful settings solve it (HiGHS's value), and an infeasible program with a
    real certificate stays INFEASIBLE."""
    import jax

    from afc_jax._lp import _primal_certificate, simplex
    from conftest import ROOT

    data = np.load(ROOT / "tests" / "data" / "phase1_drift_program.npz")
    G, t = data["G"], data["t"]  # (15, 104), (12, 15): one G, the 12 directions
    K, N = t.shape[0], G.shape[1]
    refs = [linprog(np.ones(N), A_eq=G, b_eq=t[k], bounds=(0, None), method="highs") for k in range(K)]
    assert all(r.status == 0 for r in refs)
    with jax.enable_x64(True):
        Gk = np.repeat(G[None], K, axis=0)
        plain = jax.jit(simplex)(Gk, t)
        careful = jax.jit(lambda G, t: simplex(G, t, careful=True))(Gk, t)
        eye = np.eye(15)[None]  # a basis of structurals only (columns 0..14 of the identity)
        args = (eye, t[:1], np.arange(15)[None], np.array([int(INFEASIBLE)]))
        no_artificial = _primal_certificate(*map(jax.numpy.asarray, args), 1e-7, 1e-9)
        real = simplex(np.array([[[1.0, 1.0]]]), np.array([[-1.0]]))
    assert not (np.asarray(plain.status) == INFEASIBLE).any()
    assert (np.asarray(careful.status) == OPTIMAL).all()
    for k in range(K):
        assert float(careful.value[k]) == pytest.approx(refs[k].fun, rel=1e-7)
    assert np.asarray(no_artificial).tolist() == [NUMERICAL]
    assert int(real.status[0]) == INFEASIBLE


@pytest.mark.parametrize("chunk", [None, 4])  # fixed chunks (small tableaux on the CPU) and refilled lanes
def test_directions_stop_at_the_first_infeasible_one_when_asked(chunk):
    """``stop_at_infeasible``: a program's directions after its first infeasible one are SKIPPED (value +inf);
    the others are solved as without it, so whether all are optimal, and the largest value, do not change.
    (Zero right-hand sides, optimal at 0, are solved first.)"""
    import jax

    from afc_jax._lp import SKIPPED, simplex_directions

    rng = np.random.default_rng(23)
    G, t = _directions_programs(rng, 60, 8, 9, 20)
    t[:5] = 0.0  # nothing to solve
    with jax.enable_x64(True):
        solve = jax.jit(simplex_directions, static_argnames=("chunk", "stop_at_infeasible"))
        full = solve(G, t, chunk=chunk)
        stop = solve(G, t, chunk=chunk, stop_at_infeasible=True)
    fs, ss = np.asarray(full.status), np.asarray(stop.status)
    fv, sv = np.asarray(full.value), np.asarray(stop.value)
    assert set(np.unique(fs)) == {OPTIMAL, INFEASIBLE}
    assert (ss == SKIPPED).sum() > 20  # directions were left out
    assert np.asarray(stop.iterations).sum() < np.asarray(full.iterations).sum()
    solved = ss != SKIPPED
    np.testing.assert_array_equal(ss[solved], fs[solved])
    np.testing.assert_allclose(sv[solved], fv[solved], rtol=1e-12)
    assert np.isinf(sv[~solved]).all()
    # a program skips only after an infeasible direction, and then keeps exactly one of them
    some = (fs == INFEASIBLE).any(axis=1)
    np.testing.assert_array_equal((~solved).any(axis=1) | some, some)
    np.testing.assert_array_equal((ss == INFEASIBLE).sum(axis=1), np.minimum((fs == INFEASIBLE).sum(axis=1), 1))


_ONE_KERNEL = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000"


def test_loops_in_one_kernel_reads_the_processes_xla_flags(monkeypatch):
    from afc_jax._lp import auto_chunk_dual, loops_in_one_kernel
    from afc_jax.cli import _one_kernel_loops

    for flags, on in [
        ("", False),
        (_ONE_KERNEL, True),
        ("--xla_cpu_enable_fast_math=false " + _ONE_KERNEL.replace("=1000000000", "=1000000000,other=1"), True),
        (_ONE_KERNEL.replace("1000000000", "1024"), False),  # XLA's default size: not our loops
        (_ONE_KERNEL.replace("1000000000", "x"), False),
    ]:
        monkeypatch.setenv("XLA_FLAGS", flags)
        assert loops_in_one_kernel() is on, flags
        assert auto_chunk_dual(15, 152, 12) == (4 if on else 8)
    env = {"XLA_FLAGS": "--xla_cpu_enable_fast_math=false"}
    _one_kernel_loops(env)  # the CLI's own process: added to the user's flags
    assert env["XLA_FLAGS"] == "--xla_cpu_enable_fast_math=false " + _ONE_KERNEL
    env = {"XLA_FLAGS": "--xla_backend_extra_options=xla_cpu_something=1"}
    _one_kernel_loops(env)  # the user's own backend options are left as they are
    assert env["XLA_FLAGS"] == "--xla_backend_extra_options=xla_cpu_something=1"
    env = {}
    _one_kernel_loops(env)
    assert env["XLA_FLAGS"] == _ONE_KERNEL


def test_small_tableaux_get_fixed_chunks_only_where_loops_are_compiled_kernel_by_kernel(monkeypatch):
    from afc_jax._lp import FIXED_CHUNK_ENTRIES, fixed_chunks

    small, large = (13, 26, 6), (24, 120, 12)  # six discs' first-kind programs; a 3D shape's
    assert (small[0] + 1) * sum(small) < FIXED_CHUNK_ENTRIES <= (large[0] + 1) * sum(large)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert fixed_chunks(*small) and not fixed_chunks(*large)
    monkeypatch.setenv("XLA_FLAGS", _ONE_KERNEL)  # the afc-jax process: refilled lanes for every size
    assert not fixed_chunks(*small) and not fixed_chunks(*large)


def test_directions_in_one_kernel_loops_give_the_same_answers(tmp_path):
    """In a process whose while loops XLA compiles into single kernels (what ``afc-jax`` asks for), the
    refilled-lane loop of large tableaux becomes one kernel (it has no scatter), with 4 lanes; small and
    large tableaux get the answers, and pivot counts, of a default process."""
    import json
    import os
    import subprocess
    import sys

    import jax

    from afc_jax._lp import simplex_directions

    rng = np.random.default_rng(23)
    small = _directions_programs(rng, 30, 6, 9, 10)
    large = _directions_programs(rng, 30, 12, 15, 80)
    np.savez(tmp_path / "programs.npz", *small, *large)
    with jax.enable_x64(True):
        here = [jax.jit(simplex_directions)(*p) for p in (small, large)]
    script = (
        "import json, sys, numpy as np, jax\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "from afc_jax._lp import simplex_directions, loops_in_one_kernel\n"
        "d = np.load(sys.argv[1]); out = {'on': loops_in_one_kernel()}\n"
        "for name, (G, t) in (('small', (d['arr_0'], d['arr_1'])), ('large', (d['arr_2'], d['arr_3']))):\n"
        "    c = jax.jit(simplex_directions).lower(G, t).compile()\n"
        "    r = c(G, t)\n"
        "    out[name] = dict(one=c.as_text().count('xla_cpu_small_call'), status=np.asarray(r.status).tolist(),\n"
        "                     value=np.asarray(r.value).tolist(), its=np.asarray(r.iterations).tolist())\n"
        "print(json.dumps(out))\n"
    )
    env = {**os.environ, "XLA_FLAGS": _ONE_KERNEL, "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-c", script, str(tmp_path / "programs.npz")]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    got = json.loads(p.stdout.splitlines()[-1])
    assert got["on"]
    assert got["large"]["one"] >= 1  # the refilled-lane loop (and its checks) compiled as single kernels
    for name, ref in zip(("small", "large"), here):
        np.testing.assert_array_equal(np.asarray(got[name]["status"]), np.asarray(ref.status))
        np.testing.assert_array_equal(np.asarray(got[name]["its"]), np.asarray(ref.iterations))
        np.testing.assert_allclose(np.asarray(got[name]["value"]), np.asarray(ref.value), rtol=1e-12)

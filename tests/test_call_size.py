"""Calls of the LP engine sized to the cache (``afc_jax._contacts.call_scenes``): a sweep's chunk is solved in
calls of one size, a file's scenes in chunks that fit, and the answers do not depend on either."""

import numpy as np
import pytest

import afc_jax._chunks as chunks
import afc_jax._contacts as contacts
from afc_jax import analysis as an
from afc_jax import generate as gen
from afc_jax._placement import base_batch
from afc_jax._spec import load_spec
from afc_jax.sweep import run_sweep

SPEC = {
    "scene": gen.paper_case(2),
    "axes": [
        {"name": "a_left", "kind": "finger_angle", "finger": 0, "values": {"start": 150, "stop": 210, "num": 20}},
        {"name": "a_right", "kind": "finger_angle", "finger": 1, "values": {"start": -30, "stop": 30, "num": 19}},
    ],
}


def test_tableau_bytes_counts_both_kinds():
    # three discs in a line, three fingers: q = 3, c = 2, h = 2, N = (3 + 2) 2 = 10; R1 = 7, R2 = 9
    assert contacts.tableau_bytes(2, 2, 3, 3, 2) == 8 * (3 * 8 * (10 + 6 + 7) + 10 * (10 + 6 + 9))
    assert contacts.call_scenes(2, 2, 3, 3, 2) == contacts.CALL_TABLEAU_BYTES // contacts.tableau_bytes(2, 2, 3, 3, 2)
    assert contacts.call_scenes(3, 64, 8, 64, 16) == 16  # a huge scene: the floor


@pytest.mark.parametrize("size", [1, 15, 16, 17, 100, 380, 5000])
def test_calls_share_a_chunk_evenly(size, monkeypatch):
    monkeypatch.setattr(contacts, "CALL_TABLEAU_BYTES", 1)  # every call at the floor of 16 placements
    scene, geo, *_ = load_spec(SPEC)
    call = chunks.call_size(base_batch(scene, geo), size)
    calls = -(-size // call)
    assert calls == -(-size // 16) and call <= 16 if size > 16 else call == size
    assert calls * call >= size > (calls - 1) * call  # every call holds placements, none is a whole padding


def test_a_chunk_in_small_calls_gives_the_answers_of_one_call(tmp_path, monkeypatch):
    one = run_sweep(SPEC, tmp_path / "one", memory_mb=1, samples_out=0)
    seen = []
    solve = chunks._solve

    def spy(base, geo, vals, axes, careful=False):
        seen.append(len(vals))
        return solve(base, geo, vals, axes, careful)

    monkeypatch.setattr(chunks, "_solve", spy)
    monkeypatch.setattr(contacts, "CALL_TABLEAU_BYTES", 1)  # calls of about 16 placements
    many = run_sweep(SPEC, tmp_path / "many", memory_mb=1, samples_out=0)
    assert one["chunk"] == many["chunk"] > 16
    assert set(seen) == {chunks.call_size(base_batch(*load_spec(SPEC)[:2]), many["chunk"])}
    assert len(seen) >= 2 * -(-many["placements"] // many["chunk"])  # several calls per chunk
    a, b = np.load(tmp_path / "one" / "sweep.npz"), np.load(tmp_path / "many" / "sweep.npz")
    for key in ("first_kind", "first_kind_all", "second_kind", "undecided"):
        np.testing.assert_array_equal(a[key], b[key])
    for key in ("quality_first", "quality_second"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12)
    assert a["first_kind_all"].any() and not a["first_kind_all"].all()


def test_a_files_chunks_fit_the_cache():
    rng = np.random.default_rng(0)
    sizes = [an._Sizes(2, 2, 3, 3, 2)] * 3000 + [an._Sizes(3, 8, 4, int(rng.integers(4, 13)), 3) for _ in range(700)]
    plan = an._plan(sizes, 2, an.CHUNK_SCENES)
    assert sorted(j for _, part, _, _ in plan for j in part) == list(range(len(sizes)))
    for key, part, size, _ in plan:
        assert len(part) <= size <= contacts.call_scenes(*key)
    assert len({(key, size) for key, _, size, _ in plan}) == len({key for key, _, _, _ in plan})  # one size a shape

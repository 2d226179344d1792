"""Chunks solved side by side on host threads give exactly the one-thread answers, in float64 even when
the caller's process is float32 (``jax.enable_x64`` is thread-local)."""

import json

import jax
import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from afc_jax._config import map_in_threads
from afc_jax.sweep import SpecError, run_sweep

from conftest import ROOT


def test_map_in_threads_keeps_order_and_the_callers_precision():
    with jax.enable_x64(True):
        got = list(map_in_threads(lambda k: (k, str(jax.numpy.zeros(()).dtype)), range(9), 3))
    assert got == [(k, "float64") for k in range(9)]
    with jax.enable_x64(False):
        assert {d for _, d in map_in_threads(lambda k: (k, str(jax.numpy.zeros(()).dtype)), range(4), 2)} == {"float32"}
    with pytest.raises(ZeroDivisionError):
        list(map_in_threads(lambda k: 1 / (k - 3), range(6), 2))


def test_analyse_with_threads_equals_one_thread():
    scenes = gen.random_scenes(300, seed=4)
    one = afc_jax.analyse(scenes, threads=1, chunk_scenes=64)
    two = afc_jax.analyse(scenes, threads=3, chunk_scenes=64)
    assert one == two
    with pytest.raises(ValueError, match="threads: must be a positive integer, got 0"):
        afc_jax.analyse(scenes[:2], threads=0)


def test_sweep_with_threads_equals_one_thread(tmp_path):
    spec = json.loads((ROOT / "sweeps" / "specs" / "line3_three_fingers.json").read_text())
    for a in spec["axes"]:
        a["values"]["num"] = 20
    s1 = run_sweep(spec, tmp_path / "one", memory_mb=8, samples_out=0, threads=1)
    s2 = run_sweep(spec, tmp_path / "two", memory_mb=8, samples_out=0, threads=2)
    assert s1["chunk"] == s2["chunk"] < 8000 and (s1["threads"], s2["threads"]) == (1, 2)
    a, b = np.load(tmp_path / "one" / "sweep.npz"), np.load(tmp_path / "two" / "sweep.npz")
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    with pytest.raises(SpecError, match="threads: must be a positive integer"):
        run_sweep(spec, tmp_path / "bad", threads=0)


def test_cli_threads_must_be_positive(tmp_path, capsys):
    from afc_jax.cli import main

    assert main(["check", "--threads", "0", str(ROOT / "examples" / "paper_case3.json")]) == 2
    assert "afc-jax check: --threads: must be a positive integer, got 0" in capsys.readouterr().err
    spec = ROOT / "sweeps" / "specs" / "case2_end_fingers.json"
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--threads", "-1"]) == 2
    assert "afc-jax sweep: --threads: must be a positive integer, got -1" in capsys.readouterr().err

"""afc_jax is a guest in its user's process: importing it changes no JAX/XLA setting or environment
variable, and its API still answers in float64 while the user's arrays stay float32."""

import json
import math
import subprocess
import sys

from conftest import ROOT, TESTS

SCRIPT = r"""
import contextlib, io, json, os, sys
env_before = dict(os.environ)
switch_before = sys.getswitchinterval()
import jax, jax.numpy as jnp
snapshot = lambda: {k: repr(v) for k, v in jax.config.values.items()}
before = snapshot()
x = jnp.ones(3)
import afc_jax
from afc_jax import generate as gen
after_import = snapshot()
cases = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
reports = afc_jax.analyse([c["scene"] for c in cases])
one = afc_jax.check(cases[0]["scene"])
# the traceable API in the user's precision (float32): verdicts of the paper's cases
batch = afc_jax.pack([afc_jax.parse_scene(gen.paper_case(k)) for k in (1, 2, 3)], dtype="float32")
res = afc_jax.analyse_batch(batch)
q = afc_jax.quality(batch, 1e-3)
out = {
    "env_same": dict(os.environ) == env_before,
    "settings_same": before == after_import == snapshot(),
    "x64": jax.config.jax_enable_x64,
    "dtypes": [str(x.dtype), str(jnp.zeros(2).dtype), str((x * 2).dtype)],
    "verdicts": [[r["first_kind"]["holds"], r["first_kind"]["per_object"], r["second_kind"]["holds"]] for r in reports],
    "one": [one, reports[0]],
    "f32": [str(res.z_second.dtype), [bool(v) for v in res.first_kind], [bool(v) for v in res.second_kind],
            bool(jnp.all(jnp.isfinite(q.second))), str(q.second.dtype)],
}
# the CLI's main called from a program: it configures JAX (float64, its cache), but not the thread
# switch interval, which only the console script sets for its own process
import afc_jax.cli
with contextlib.redirect_stdout(io.StringIO()):
    afc_jax.cli.main(["check", "--json", "--quiet", "examples/paper_case3.json"])
out["switch_same"] = sys.getswitchinterval() == switch_before
print(json.dumps(out))
"""


def _same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, float) and not isinstance(b, bool):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), (a, b)
    else:
        assert a == b


def test_import_changes_nothing_and_the_api_answers_in_float64():
    cases = TESTS / "data" / "public.jsonl"
    p = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(cases)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
        env={k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"},
    )
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["env_same"] and out["settings_same"] and out["x64"] is False and out["switch_same"]
    assert out["dtypes"] == ["float32"] * 3
    ref = [json.loads(line) for line in cases.read_text().splitlines() if line.strip()]
    assert out["verdicts"] == [[r["first_kind"], r["per_object"], r["second_kind"]] for r in ref]
    # check of one scene (a small padded batch) and analyse of the file (a large one) agree: verdicts
    # exactly, values to rounding (XLA may fuse a batch's arithmetic differently for another batch size)
    _same(*out["one"])
    # float32 in, float32 out: the paper's cases 1-3 (no, first only, both kinds)
    assert out["f32"] == ["float32", [False, True, True], [False, False, True], True, "float32"]


def test_cli_verdicts_equal_the_library_in_a_float32_process(tmp_path):
    cases = TESTS / "data" / "public.jsonl"
    p = subprocess.run(
        [sys.executable, "-m", "afc_jax.cli", "check", "--json", "--quiet", str(cases)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    cli = [json.loads(line) for line in p.stdout.splitlines()]
    ref = [json.loads(line) for line in cases.read_text().splitlines() if line.strip()]
    assert [[r["first_kind"]["holds"], r["first_kind"]["per_object"], r["second_kind"]["holds"]] for r in cli] == [
        [r["first_kind"], r["per_object"], r["second_kind"]] for r in ref
    ]

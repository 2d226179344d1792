"""Every Python code block of README.md and docs/*.md runs as written (from the repository root), and the
README's `afc-jax check` commands run."""

import os
import re
import shlex
import subprocess
import sys

import pytest

from conftest import ROOT, TEST_JAX_CACHE

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PY = [(p.name, k, b) for p in DOCS for k, b in enumerate(re.findall(r"```python\n(.*?)```", p.read_text(), re.S))]
SH = [
    line.split("#")[0].strip()
    for p in DOCS
    for b in re.findall(r"```bash\n(.*?)```", p.read_text(), re.S)
    for line in b.splitlines()
    if line.startswith("afc-jax check")
]


def test_there_are_blocks_to_run():
    assert len(PY) >= 4 and len(SH) >= 3


@pytest.mark.parametrize("name, k, code", PY, ids=[f"{n}:{k}" for n, k, _ in PY])
def test_python_block_runs(name, k, code):
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=TEST_JAX_CACHE)  # the shapes the suite has compiled
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, f"{name} block {k}:\n{p.stderr[-3000:]}"


@pytest.mark.parametrize("cmd", SH)
def test_check_command_runs(cmd):
    import glob

    args = [a for part in shlex.split(cmd)[1:] for a in (sorted(glob.glob(str(ROOT / part))) or [part])]
    p = subprocess.run(
        [sys.executable, "-m", "afc_jax.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert p.returncode in (0, 1), p.stderr[-2000:]  # 1: the batch with bad scenes reports them
    assert "Traceback" not in p.stderr

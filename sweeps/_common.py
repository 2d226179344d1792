"""Shared by the sweep scripts: run a spec with afc_jax's sweep and keep the artefacts worth committing."""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"


def machine() -> str:
    """CPU model, core count, OS and Python: the machine a benchmark ran on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"
    )


def write_campaign(out: str | Path, script: str, argv: list[str] | None, body: dict, bad: list[dict]) -> None:
    """A campaign's ``summary.json`` in ``out`` (the command of ``script`` with ``argv``, the machine, the
    date, then ``body``), and ``disagreements.jsonl`` with the scenes where ``bad`` has any (removed where
    it has none)."""
    summary = {
        "command": " ".join([f"python sweeps/{script}", *(argv if argv is not None else sys.argv[1:])]),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        **body,
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "disagreements.jsonl").unlink(missing_ok=True)
    if bad:
        (out / "disagreements.jsonl").write_text("".join(json.dumps(b) + "\n" for b in bad))


def run_spec(
    spec: dict | str | Path, name: str, *, slices: dict | None = None, samples: int = 100, keep_npz_mb: float = 2.0
) -> dict:
    """Run ``afc-jax sweep`` (the command a user runs) on ``spec`` into a scratch folder and copy into
    ``results/<name>/``: the pictures, sweep.json, samples.jsonl (``samples`` placements) and sweep.npz
    when it is under ``keep_npz_mb``. Returns the sweep summary."""
    if not isinstance(spec, dict):
        spec = json.loads(Path(spec).read_text())
    out = RESULTS / name
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.json"
        path.write_text(json.dumps(spec, indent=1))
        cmd = ["afc-jax", "sweep", str(path), "--out", f"{tmp}/out", "--quiet", "--samples", str(samples)]
        for k, v in (slices or {}).items():
            cmd += ["--slice", f"{k}={v}"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        for f in sorted(Path(tmp, "out").iterdir()):
            if (
                f.suffix in (".png", ".jsonl")
                or f.name == "sweep.json"
                or (f.name == "sweep.npz" and f.stat().st_size < keep_npz_mb * 2**20)
            ):
                shutil.copy(f, out / f.name)
    (out / "spec.json").write_text(json.dumps(spec, indent=1) + "\n")
    return json.loads((out / "sweep.json").read_text())

"""Stress test for hangs: repeat three jobs in fresh processes under a timeout, with every thread's stack
dumped (``faulthandler.dump_traceback_later``) when a run goes past it.

Jobs: ``api`` (the README's Python example: ``afc_jax.analyse`` of 5,000 generated scenes), ``check``
(``afc-jax check`` of a mixed 2D/3D .jsonl file) and ``sweep`` (``afc-jax sweep`` of a 13,824-placement
grid). Writes ``results/stress/stress.json`` (runs, hangs, failures and wall times per job) and, for a
hang, the stack dump in ``results/stress/hang_<job>_<k>.txt``.

    python sweeps/stress.py --runs 50 [--jobs api,check,sweep] [--timeout 150]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "results" / "stress"

PRELUDE = """
import faulthandler, sys
faulthandler.dump_traceback_later({after}, exit=True, file=sys.stderr)
"""

API = (
    PRELUDE
    + """
import afc_jax
from afc_jax import generate
scenes = [afc_jax.parse_scene(s) for s in generate.random_scenes(5000, seed={seed})]
reports = afc_jax.analyse(scenes)
print(sum(r["second_kind"]["holds"] is True for r in reports))
"""
)

CLI = (
    PRELUDE
    + """
from afc_jax.cli import main
sys.exit(main({argv!r}))
"""
)


def mixed_file(path: Path, seed: int) -> None:
    from afc_jax import generate

    with path.open("w") as f:
        for s in generate.random_scenes(3000, seed=seed):
            f.write(json.dumps(s) + "\n")


def sweep_spec(path: Path) -> None:
    from afc_jax import generate

    scene = generate.line_of_discs(3)
    scene["fingers"] = [generate.finger_on_disc(scene, i, a) for i, a in [(0, 180.0), (1, 90.0), (2, 0.0)]]
    axes = [
        {"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 24}}
        for f in range(3)
    ]
    path.write_text(json.dumps({"scene": scene, "axes": axes}))


def run_one(job: str, k: int, work: Path, timeout: float) -> dict:
    after = max(5.0, timeout - 10.0)
    if job == "api":
        code = API.format(after=after, seed=k)
    elif job == "check":
        code = CLI.format(after=after, argv=["check", "--json", "--quiet", str(work / "mixed.jsonl")])
    else:
        out = work / f"sweep_{k}"
        code = CLI.format(
            after=after, argv=["sweep", str(work / "spec.json"), "--out", str(out), "--quiet", "--samples", "0"]
        )
    env = {**os.environ, "AFC_JAX_CACHE_DIR": ""}  # compile afresh every run: the cold path is the one that hung
    t0 = time.perf_counter()
    try:
        p = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT
        )
        wall = time.perf_counter() - t0
        hung = "Timeout (0:" in p.stderr  # faulthandler's header
        return {
            "job": job,
            "k": k,
            "rc": p.returncode,
            "hung": hung,
            "wall_s": round(wall, 2),
            "stderr": p.stderr[-20000:] if (hung or p.returncode) else "",
        }
    except subprocess.TimeoutExpired as e:
        return {
            "job": job,
            "k": k,
            "rc": None,
            "hung": True,
            "wall_s": timeout,
            "stderr": (e.stderr or b"").decode(errors="replace")[-20000:]
            if isinstance(e.stderr, bytes)
            else (e.stderr or ""),
        }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--jobs", default="api,check,sweep")
    p.add_argument("--timeout", type=float, default=150.0)
    p.add_argument("--out", type=Path, default=OUT)
    a = p.parse_args(argv)
    jobs = [j for j in a.jobs.split(",") if j]
    bad = set(jobs) - {"api", "check", "sweep"}
    if bad or a.runs < 1 or a.timeout <= 10:
        p.error(f"--jobs from api,check,sweep (got {sorted(bad)}), --runs >= 1, --timeout > 10")
    a.out.mkdir(parents=True, exist_ok=True)
    summary = {"machine": machine(), "timeout_s": a.timeout, "runs_per_job": a.runs, "jobs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        mixed_file(work / "mixed.jsonl", seed=5)
        sweep_spec(work / "spec.json")
        for job in jobs:
            rows = []
            for k in range(a.runs):
                r = run_one(job, k, work, a.timeout)
                rows.append(r)
                if r["hung"]:
                    (a.out / f"hang_{job}_{k}.txt").write_text(r["stderr"])
                print(f"{job} {k}: rc={r['rc']} hung={r['hung']} {r['wall_s']} s", flush=True)
            walls = [r["wall_s"] for r in rows if not r["hung"]]
            summary["jobs"][job] = {
                "runs": len(rows),
                "hangs": sum(r["hung"] for r in rows),
                "failures": sum((r["rc"] not in (0, None)) and not r["hung"] for r in rows),
                "wall_s_min": min(walls, default=None),
                "wall_s_max": max(walls, default=None),
                "wall_s_median": sorted(walls)[len(walls) // 2] if walls else None,
            }
            (a.out / "stress.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary["jobs"]))
    return 1 if any(v["hangs"] or v["failures"] for v in summary["jobs"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())

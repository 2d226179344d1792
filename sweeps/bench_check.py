"""Throughput of `afc-jax check --json` against the plain per-scene scipy-HiGHS loop, in one run.

Writes results/bench_check.json. Usage (from the repository root, with the test extra installed):
    python sweeps/bench_check.py [--scenes 20000] [--baseline 400]
The JSONL file is 2D, three touching discs (random chain), three fingers at random rim points. The check
runs with ``--no-distance``: verdicts and Q, what the HiGHS loop computes (the distances to AFC cost about
as much again on these mostly failing scenes).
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

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "sweeps"))

from _common import machine  # noqa: E402
from afc_jax import generate as gen  # noqa: E402
from highs_oracle import oracle  # noqa: E402


def run_check(path: Path, cache_dir: str, out: Path) -> float:
    env = dict(os.environ, AFC_JAX_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    with open(out, "w") as f:
        p = subprocess.run(["afc-jax", "check", "--json", "--quiet", "--no-distance", str(path)], stdout=f, env=env)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"afc-jax check failed with exit status {p.returncode}")
    return dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=20000)
    ap.add_argument("--baseline", type=int, default=400, help="scenes timed through the HiGHS loop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_check.json"))
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    scenes = [gen.random_scene(rng, 2, 3, 3, mu=float(rng.uniform(0.3, 1.2))) for _ in range(args.scenes)]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / "scenes.jsonl"
        path.write_text("".join(json.dumps(s) + "\n" for s in scenes))
        cold = run_check(path, str(tmp / "cache"), tmp / "out.jsonl")  # empty compilation cache
        warm = run_check(path, str(tmp / "cache"), tmp / "out.jsonl")  # cache filled by the cold run
        ours = [json.loads(line) for line in (tmp / "out.jsonl").read_text().splitlines()]
        single = ROOT / "examples" / "paper_case3.json"
        env = dict(os.environ, AFC_JAX_CACHE_DIR=str(tmp / "cache1"))
        t0 = time.perf_counter()
        subprocess.run(["afc-jax", "check", str(single)], stdout=subprocess.DEVNULL, env=env, check=True)
        cold_single = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(["afc-jax", "check", str(single)], stdout=subprocess.DEVNULL, env=env, check=True)
        warm_single = time.perf_counter() - t0

    sub = scenes[: args.baseline]
    t0 = time.perf_counter()
    ref = [oracle(s, all_values=True) for s in sub]  # every program, as afc-jax solves every program
    t_highs = time.perf_counter() - t0
    agree = sum(
        (o["first_kind"]["holds"], o["first_kind"]["per_object"], o["second_kind"]["holds"])
        == (r["first_kind"], r["per_object"], r["second_kind"])
        for o, r in zip(ours, ref)
    )
    highs_rate = len(sub) / t_highs
    result = {
        "machine": machine(),
        "scenes": args.scenes,
        "programs_per_scene": 24,
        "afc_jax_check_cold_s": round(cold, 3),
        "afc_jax_check_warm_cache_s": round(warm, 3),
        "afc_jax_scenes_per_s_cold": round(args.scenes / cold, 1),
        "afc_jax_scenes_per_s_warm_cache": round(args.scenes / warm, 1),
        "highs_loop_scenes": len(sub),
        "highs_loop_s": round(t_highs, 3),
        "highs_loop_scenes_per_s": round(highs_rate, 2),
        "ratio_cold": round(args.scenes / cold / highs_rate, 1),
        "ratio_warm_cache": round(args.scenes / warm / highs_rate, 1),
        "verdict_agreement_on_baseline_subsample": f"{agree}/{len(sub)}",
        "first_kind_fraction": round(float(np.mean([o["first_kind"]["holds"] for o in ours])), 3),
        "second_kind_fraction": round(float(np.mean([o["second_kind"]["holds"] for o in ours])), 3),
        "cold_start_single_scene_s": round(cold_single, 3),
        "warm_start_single_scene_s": round(warm_single, 3),
        "command": "afc-jax check --json --quiet scenes.jsonl (wall time of the whole process: import, JSON "
        "parsing, validation, compilation, solve, output)",
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

"""A sweep on one device against the same sweep sharded over two host CPU devices.

    python sweeps/bench_devices.py [--spec sweeps/specs/line3_three_fingers.json] [--repeats 3] [--baseline 200]

Runs `afc-jax sweep SPEC --samples 0` in fresh processes: with one CPU device, and with
XLA_FLAGS=--xla_force_host_platform_device_count=2 (the sweep then shards every chunk over both with
jax.sharding). Checks that sweep.npz is bit-identical, reports placements/s of the solve (the sweep's
own timer) and of the whole process, and the per-scene HiGHS loop on `--baseline` placements in the same
run for the ratio. Writes results/cluster/bench_devices.json.
"""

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
from bench_sweep import scene_at  # noqa: E402
from highs_oracle import oracle  # noqa: E402


def run(spec_path: str, out: Path, devices: int) -> dict:
    env = {**os.environ}
    env.pop("AFC_JAX_MULTI_DEVICE", None)
    flags = env.get("XLA_FLAGS", "")
    if devices > 1:
        env["XLA_FLAGS"] = (flags + f" --xla_force_host_platform_device_count={devices}").strip()
    t0 = time.perf_counter()
    subprocess.run(
        ["afc-jax", "sweep", spec_path, "--out", str(out), "--quiet", "--samples", "0"],
        check=True,
        env=env,
        stdout=subprocess.DEVNULL,
        timeout=1800,
    )
    wall = time.perf_counter() - t0
    s = json.loads((out / "sweep.json").read_text())
    return {
        "wall_s": round(wall, 2),
        "solve_placements_per_s": s["placements_per_s_this_run"],
        "process_placements_per_s": round(s["placements"] / wall, 1),
        "placements": s["placements"],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default=str(ROOT / "sweeps" / "specs" / "line3_three_fingers.json"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=int, default=200)
    ap.add_argument("--out", default=str(ROOT / "results" / "cluster" / "bench_devices.json"))
    args = ap.parse_args()
    spec = json.loads(Path(args.spec).read_text())
    runs = {1: [], 2: []}
    identical = True
    with tempfile.TemporaryDirectory() as tmp:
        ref = None
        for r in range(args.repeats):
            for dev in (1, 2):
                out = Path(tmp) / f"d{dev}_{r}"
                runs[dev].append(run(args.spec, out, dev))
                data = dict(np.load(out / "sweep.npz"))
                if ref is None:
                    ref = data
                identical &= all(np.array_equal(ref[k], data[k]) for k in ref)
                print(f"devices {dev}, run {r}: {runs[dev][-1]}", flush=True)
        axes = [ref[f"axis_{ax['name']}"] for ax in spec["axes"]]
        rng = np.random.default_rng(0)
        picks = [tuple(int(rng.integers(len(a))) for a in axes) for _ in range(args.baseline)]
        t0 = time.perf_counter()
        for idx in picks:
            oracle(scene_at(spec, [a[i] for a, i in zip(axes, idx)]), all_values=True)
        highs = len(picks) / (time.perf_counter() - t0)
    best = {d: max(x["solve_placements_per_s"] for x in v) for d, v in runs.items()}
    best_proc = {d: max(x["process_placements_per_s"] for x in v) for d, v in runs.items()}
    result = {
        "machine": machine(),
        "spec": str(Path(args.spec).relative_to(ROOT)),
        "placements": runs[1][0]["placements"],
        "runs": {f"{d}_device{'s' if d > 1 else ''}": v for d, v in runs.items()},
        "bit_identical": bool(identical),
        "best_solve_placements_per_s": {str(d): v for d, v in best.items()},
        "speedup_2_devices_solve": round(best[2] / best[1], 2),
        "speedup_2_devices_process": round(best_proc[2] / best_proc[1], 2),
        "highs_loop_placements_per_s": round(highs, 2),
        "ratio_vs_highs_solve": {str(d): round(v / highs, 1) for d, v in best.items()},
        "command": "afc-jax sweep SPEC --out DIR --quiet --samples 0, with "
        "XLA_FLAGS=--xla_force_host_platform_device_count=2 for 2 devices",
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

"""Sweep throughput and verdicts against the per-scene HiGHS loop, in one run.

    python sweeps/bench_sweep.py [--spec sweeps/specs/line3_three_fingers.json] [--baseline 300]

Runs `afc-jax sweep` on the spec (fresh output folder, so nothing is resumed), then builds a seeded random
subsample of the grid's placements as full scenes on the host and solves them one program at a time with
tests/highs_oracle.py (all programs of each placement); prints placements/s for both, the ratio and the
verdict agreement on the subsample, also on its robust part (HiGHS verdict unchanged with mu x 0.97, x 1.03).
Writes results/bench_sweep.json.
"""

import argparse
import json
import math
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
from highs_oracle import oracle  # noqa: E402


def scene_at(spec, axis_values):
    """The full scene of one grid placement, built on the host (independently of afc_jax._placement)."""
    s = json.loads(json.dumps(spec["scene"]))
    for ax, v in zip(spec["axes"], axis_values):
        if ax["kind"] == "mu":
            for c in s["fingers"] + s["object_contacts"]:
                c["mu"] = float(v)
        elif ax["kind"] == "finger_angle":
            f = s["fingers"][ax["finger"]]
            o = s["objects"][f["object"]]
            u = [math.cos(math.radians(v)), math.sin(math.radians(v))]
            f["point"] = [o["position"][0] + o["radius"] * u[0], o["position"][1] + o["radius"] * u[1]]
            f["normal"] = [-u[0], -u[1]]
        else:
            raise SystemExit(f"bench_sweep: axis kind {ax['kind']} is not supported by this benchmark")
    return s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default=str(ROOT / "sweeps" / "specs" / "line3_three_fingers.json"))
    ap.add_argument("--baseline", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_sweep.json"))
    args = ap.parse_args()
    spec = json.loads(Path(args.spec).read_text())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run(["afc-jax", "sweep", args.spec, "--out", tmp, "--quiet"], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        data = dict(np.load(Path(tmp) / "sweep.npz"))
        summary = json.loads((Path(tmp) / "sweep.json").read_text())
    axes = [data[f"axis_{ax['name']}"] for ax in spec["axes"]]
    shape = tuple(len(a) for a in axes)
    rng = np.random.default_rng(0)
    picks = [tuple(int(rng.integers(n)) for n in shape) for _ in range(args.baseline)]
    t0 = time.perf_counter()
    refs = [oracle(scene_at(spec, [a[i] for a, i in zip(axes, idx)]), all_values=True) for idx in picks]
    t_highs = time.perf_counter() - t0
    ours = [(bool(data["first_kind_all"][idx]), bool(data["second_kind"][idx])) for idx in picks]
    theirs = [(r["first_kind"], r["second_kind"]) for r in refs]
    agree = sum(a == b for a, b in zip(ours, theirs))
    robust = []  # placements whose HiGHS verdicts survive mu x 0.97 and x 1.03
    for idx, ref in zip(picks, theirs):
        s = scene_at(spec, [a[i] for a, i in zip(axes, idx)])
        robust.append(all((r["first_kind"], r["second_kind"]) == ref for r in (oracle(s, 0.97), oracle(s, 1.03))))
    agree_robust = sum(a == b for a, b, ok in zip(ours, theirs, robust) if ok)
    P = summary["placements"]
    result = {
        "machine": machine(),
        "spec": str(Path(args.spec).relative_to(ROOT)),
        "placements": P,
        "afc_jax_sweep_wall_s": round(wall, 2),
        "afc_jax_placements_per_s_wall": round(P / wall, 1),
        "afc_jax_placements_per_s_solve": summary["placements_per_s_this_run"],
        "highs_loop_placements": len(picks),
        "highs_loop_placements_per_s": round(len(picks) / t_highs, 2),
        "ratio_wall": round(P / wall / (len(picks) / t_highs), 1),
        "verdict_agreement_on_subsample": f"{agree}/{len(picks)}",
        "robust_subsample": sum(robust),
        "verdict_agreement_on_robust_subsample": f"{agree_robust}/{sum(robust)}",
        "first_kind_fraction": round(float(data["first_kind_all"].mean()), 4),
        "second_kind_fraction": round(float(data["second_kind"].mean()), 4),
        "command": "afc-jax sweep SPEC --out DIR --quiet (whole process: import, compile, solve, write)",
    }
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

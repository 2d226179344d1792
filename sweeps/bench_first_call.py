"""What a library user's first call costs: ``afc_jax.analyse`` of a few hundred scenes of varied sizes in a
fresh process with JAX's defaults (no compilation cache: the library never turns one on by itself),
then the same call again in that process, against the per-scene HiGHS loop on the same scenes.

    python sweeps/bench_first_call.py [--scenes 500] [--baseline 100] [--seed 901]

Scenes: 2D and 3D, 1-8 discs or 1-5 spheres, 1-14 fingers, 4-, 6-, 8- or 12-edge pyramids, a quarter of
them degenerate (axis-aligned), in random units (lengths x 10^U(-3, 3), masses x 10^U(-4, 4), shifted up to
100 object sizes). The call is run in a subprocess, with the distances (the default of ``analyse``) and
without. Writes results/first_call.json.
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
from highs_oracle import oracle  # noqa: E402
from test_units import rescale  # noqa: E402

from afc_jax import generate as gen  # noqa: E402

CALL = """
import json, sys, time
t0 = time.perf_counter()
import afc_jax
scenes = [json.loads(x) for x in open(sys.argv[1])]
distances = sys.argv[2] == "1"
t1 = time.perf_counter()
first = afc_jax.analyse(scenes, distances=distances)
t2 = time.perf_counter()
afc_jax.analyse(scenes, distances=distances)
t3 = time.perf_counter()
keys = [(r["first_kind"]["holds"], r["first_kind"]["per_object"], r["second_kind"]["holds"]) for r in first]
print(json.dumps({"import_s": t1 - t0, "first_s": t2 - t1, "again_s": t3 - t2, "keys": keys}))
"""


def scenes(count: int, seed: int) -> tuple[list[dict], list[dict]]:
    """(scenes in SI-like units for the oracle, the same scenes in random units for afc_jax)."""
    rng = np.random.default_rng(seed)
    si, scaled = [], []
    for _ in range(count):
        dim = int(rng.choice([2, 3]))
        m = int(rng.integers(1, 9)) if dim == 2 else int(rng.integers(1, 6))
        s = gen.random_scene(
            rng, dim, m, int(rng.integers(1, 15)), degenerate=bool(rng.random() < 0.25),
            per_contact_mu=bool(rng.random() < 0.3), friction_edges=int(rng.choice([4, 6, 8, 12])),
        )  # fmt: skip
        si.append(s)
        scaled.append(rescale(s, 10 ** rng.uniform(-3, 3), 10 ** rng.uniform(-4, 4), rng.uniform(-100, 100)))
    return si, scaled


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=500)
    ap.add_argument("--baseline", type=int, default=100, help="scenes timed through the HiGHS loop")
    ap.add_argument("--seed", type=int, default=901)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "first_call.json")
    a = ap.parse_args(argv)
    si, scaled = scenes(a.scenes, a.seed)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenes.jsonl"
        path.write_text("".join(json.dumps(s) + "\n" for s in scaled))
        for distances in (True, False):
            env = dict(os.environ, AFC_JAX_CACHE_DIR="")  # nothing cached (the library uses no cache anyway)
            r = subprocess.run([sys.executable, "-c", CALL, str(path), "1" if distances else "0"], check=True,
                               capture_output=True, text=True, env=env)  # fmt: skip
            rows["with_distances" if distances else "without_distances"] = json.loads(r.stdout)
    keys = rows["without_distances"].pop("keys")
    rows["with_distances"].pop("keys")
    t0 = time.perf_counter()
    ref = [oracle(s, all_values=True) for s in si[: a.baseline]]
    highs_s = (time.perf_counter() - t0) / len(ref)
    agree = sum(
        (o["first_kind"], tuple(o["per_object"]), o["second_kind"]) == (k[0], tuple(k[1]), k[2])
        for o, k in zip(ref, keys)
    )
    result = {
        "machine": machine(),
        "command": "python sweeps/bench_first_call.py " + " ".join(argv or sys.argv[1:]),
        "scenes": a.scenes,
        "highs_loop_s_per_scene": round(highs_s, 4),
        "highs_loop_s_for_all": round(highs_s * a.scenes, 1),
        "agreement": f"{agree}/{len(ref)}",
        **{k: {n: round(v, 2) for n, v in row.items()} for k, row in rows.items()},
    }
    a.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

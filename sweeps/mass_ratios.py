"""How far apart the masses of one scene may be: the engine against HiGHS and an exact check.

    python sweeps/mass_ratios.py [--scenes 300] [--spreads 3,4,4.5] [--seeds 21,31]

For each spread a: random touching discs and spheres (``afc_jax.generate.random_scene``: 2D and 3D, 1-6
objects, up to 3m + 3 fingers, a fifth degenerate), every object's mass and inertia multiplied by
10^U(-a, a), so that masses span up to 10^(2a). Each scene's verdicts (first kind per object, second kind)
are compared with the HiGHS oracle (``tests/highs_oracle.py``); where they differ, an exact rational phase
I (``fractions.Fraction``, Bland's rule, on the same float64 matrices) decides which is right. The limit
``afc_jax._scene.MAX_MASS_RATIO`` is lifted for the search, and each row counts what it would refuse.
Writes ``results/mass_ratios.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "sweeps"))

import afc_jax  # noqa: E402
import afc_jax._scene as scene_module  # noqa: E402
from _common import machine  # noqa: E402
from afc_jax import generate as gen  # noqa: E402
from highs_oracle import OracleUnknown, matrices, oracle  # noqa: E402


def exactly_feasible(G: np.ndarray, t: np.ndarray) -> bool:
    """Whether G lam = t, lam >= 0 has a solution, in exact rational arithmetic (phase I, Bland's rule)."""
    R, N = G.shape
    rows = []
    for i in range(R):
        s = -1 if t[i] < 0 else 1
        rows.append([Fraction(float(s * x)) for x in G[i]] + [Fraction(int(k == i)) for k in range(R)]
                    + [Fraction(float(s * t[i]))])  # fmt: skip
    basis, W = [N + i for i in range(R)], N + R
    while True:
        # reduced costs of phase I (cost 1 on the artificials)
        d = [Fraction(int(j >= N)) - sum((r[j] for r, b in zip(rows, basis) if b >= N), Fraction(0)) for j in range(W)]
        enter = next((j for j in range(W) if d[j] < 0), None)
        if enter is None:
            return sum((r[W] for r, b in zip(rows, basis) if b >= N), Fraction(0)) == 0
        _, _, leave = min((r[W] / r[enter], basis[i], i) for i, r in enumerate(rows) if r[enter] > 0)
        p = rows[leave][enter]
        rows[leave] = [x / p for x in rows[leave]]
        for i, r in enumerate(rows):
            if i != leave and r[enter] != 0:
                f = r[enter]
                rows[i] = [a - f * b for a, b in zip(r, rows[leave])]
        basis[leave] = enter


def exact_verdicts(scene: dict, objects: list[int], second: bool) -> tuple[dict, bool | None]:
    """The first kind of ``objects`` and (if ``second``) the second kind, each program decided exactly."""
    mats = matrices(scene)
    q, W, AV = mats["q"], mats["W"], mats["AV"]
    dirs = np.vstack([np.eye(q), -np.eye(q)])
    per = {
        i: all(exactly_feasible(np.vstack([W[q * i : q * i + q], AV]),
                                np.concatenate([mats["blocks"][i] @ e, np.zeros(AV.shape[0])])) for e in dirs)
        for i in objects
    }  # fmt: skip
    return per, (all(exactly_feasible(W, mats["MBDG"] @ e) for e in dirs) if second else None)


def spread_row(a: float, count: int, seed: int, limit: float) -> dict:
    rng = np.random.default_rng(seed)
    scenes, spans = [], []
    for _ in range(count):
        dim, m = int(rng.choice([2, 3])), int(rng.integers(1, 7))
        s = gen.random_scene(rng, dim, m, int(rng.integers(1, 3 * m + 4)), per_contact_mu=bool(rng.random() < 0.5),
                             degenerate=bool(rng.random() < 0.2))  # fmt: skip
        for o in s["objects"]:
            k = 10 ** rng.uniform(-a, a)
            o["mass"] *= k
            o["inertia"] = o["inertia"] * k if dim == 2 else [x * k for x in o["inertia"]]
        masses = [o["mass"] for o in s["objects"]]
        scenes.append(s)
        spans.append(max(masses) / min(masses))
    t0 = time.perf_counter()
    rows = afc_jax.analyse(scenes, distances=False)
    seconds = time.perf_counter() - t0
    wrong, undecided, unknown, highs_wrong = [], [], 0, 0
    for s, r, span in zip(scenes, rows, spans):
        mine = (list(r["first_kind"]["per_object"]), r["second_kind"]["holds"])
        if None in mine[0] or mine[1] is None:
            undecided.append(span)
        try:
            o = oracle(s)
        except OracleUnknown:  # HiGHS undecided: not judged
            unknown += 1
            continue
        ref = (o["per_object"], o["second_kind"])
        if ref == mine:
            continue
        # where the two differ, the exact answer decides (the engine's undecided objects are not wrong)
        objs = [i for i, (x, y) in enumerate(zip(mine[0], ref[0])) if x is not None and x != y]
        per, sec = exact_verdicts(s, objs, mine[1] is not None and mine[1] != ref[1])
        engine_wrong = any(per[i] != mine[0][i] for i in objs) or (sec is not None and sec != mine[1])
        highs_wrong += any(per[i] != ref[0][i] for i in objs) or (sec is not None and sec != ref[1])
        if engine_wrong:
            wrong.append(span)
    refused = sum(span > limit for span in spans)
    return dict(
        spread=a, scenes=count, seed=seed, largest_span=max(spans), wrong=len(wrong), wrong_spans=wrong,
        undecided=len(undecided), undecided_spans=undecided, oracle_unknown=unknown, highs_wrong=highs_wrong,
        refused_by_the_limit=refused, wrong_within_the_limit=sum(x <= limit for x in wrong),
        seconds=round(seconds, 1),
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=300)
    ap.add_argument("--spreads", default="3,4,4.5")
    ap.add_argument("--seeds", default="21,31")
    ap.add_argument("--out", default=str(ROOT / "results" / "mass_ratios.json"))
    args = ap.parse_args()
    limit = scene_module.MAX_MASS_RATIO
    scene_module.MAX_MASS_RATIO = float("inf")  # searched beyond the limit; each row counts what it refuses
    out = []
    for seed in map(int, args.seeds.split(",")):
        for a in map(float, args.spreads.split(",")):
            out.append(spread_row(a, args.scenes, seed, limit))
            print(json.dumps(out[-1]), flush=True)
    scene_module.MAX_MASS_RATIO = limit
    summary = dict(machine=machine(), command="python sweeps/mass_ratios.py " + " ".join(sys.argv[1:]),
                   limit=limit, rows=out)  # fmt: skip
    Path(args.out).write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()

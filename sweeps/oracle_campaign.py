"""Verdicts on scenes unlike the ones the engine was tuned on, against the HiGHS oracle.

    python sweeps/oracle_campaign.py [--scenes 600] [--large 300] [--seed 20261224]

Generic random scenes, made here and not by ``afc_jax.generate``: objects in a random tree, each touching
its parent at a point off the line of centres with a normal tilted from it (no discs or spheres: points
and normals are all the model uses), fingers at random points and tilted normals, full 3x3 inertia
matrices in random frames, masses over three decades (``--large``: six), mu from 0 to 1.5 (a tenth of the
fingers frictionless), 3D pyramids of 3 to 12 edges, a quarter of the scenes snapped to the axes
(collinear chains, antipodal fingers: degenerate programs). ``--scenes`` of them have 1-8 objects (2D) or
1-5 (3D) and 1-14 fingers; ``--large`` have 5-8 discs' worth or 4-5 spheres' worth of objects and m-14
fingers (half of them 14 fingers with mu 0.8-1.5, so that more of them hold). Each scene is then turned
by a random rotation, written in random units (lengths x 10^U(-3, 3), masses x 10^U(-3, 3); ``--large``:
x 10^U(-6, 6)), its normals given random lengths, moved up to a hundred object sizes from the origin,
and checked by ``afc-jax check --json --no-distance`` (the command a user runs, on one .jsonl file). The
oracle (``tests/highs_oracle.py``, one HiGHS call per program) judges the rotated scene in its original
units (3D pyramids turn with their tangent basis, which follows the normal and not the scene, so the
rotation is part of the scene); where its verdict changes with mu x 0.97 or x 1.03 the scene is a close
call and not counted. Writes ``results/oracle_campaign/summary.json`` (and
``disagreements.jsonl`` with the scenes, where there are any).
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "sweeps"))

from _common import write_campaign  # noqa: E402
from highs_oracle import judge, report_key  # noqa: E402

OUT = ROOT / "results" / "oracle_campaign"


def _unit(rng, d, snap):
    if snap:
        v = np.zeros(d)
        v[rng.integers(d)] = rng.choice([-1.0, 1.0])
        return v
    v = rng.normal(size=d)
    return v / np.linalg.norm(v)


def _rotation(rng, d):
    Q, R = np.linalg.qr(rng.normal(size=(d, d)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    return Q


def generic_scene(rng, large: bool) -> dict:
    """One random scene in SI-like units (objects 0.3-2 across), see the module's docstring."""
    dim = int(rng.choice([2, 3]))
    snap = bool(rng.random() < 0.25)
    grip = large and bool(rng.random() < 0.5)  # 14 fingers of high friction: more scenes that hold
    if large:
        m = int(rng.integers(5, 9) if dim == 2 else rng.integers(4, 6))
        n = 14 if grip else int(rng.integers(m, 15))
    else:
        m = int(rng.integers(1, 9 if dim == 2 else 6))
        n = int(rng.integers(1, 15))
    tilt = (lambda s: 0.0) if snap else (lambda s: rng.normal(scale=s, size=dim))  # noqa: E731
    size = rng.uniform(0.3, 2.0, m)
    decades = 6.0 if large else 3.0
    mass = 10.0 ** rng.uniform(-decades / 2, decades / 2, m)
    pos = np.zeros((m, dim))
    contacts = []
    for k in range(1, m):
        p, u = int(rng.integers(k)), _unit(rng, dim, snap)
        pos[k] = pos[p] + (size[p] + size[k]) * u
        point = pos[p] + size[p] * u + tilt(0.2)
        normal = -u + tilt(0.3)
        contacts.append({"objects": [p, k], "point": point.tolist(), "normal": normal.tolist(),
                         "mu": float(rng.uniform(0.0, 1.2))})  # fmt: skip
    fingers = []
    for _ in range(n):
        i, u = int(rng.integers(m)), _unit(rng, dim, snap)
        point = pos[i] + size[i] * u * (1.0 if snap else rng.uniform(0.5, 1.2))
        mu = 0.0 if rng.random() < 0.1 else float(rng.uniform(0.8 if grip else 0.05, 1.5))
        fingers.append({"object": i, "point": point.tolist(), "normal": (-u + tilt(0.4)).tolist(), "mu": mu})
    objects = []
    for i in range(m):
        if dim == 2:
            inertia = float(mass[i] * size[i] ** 2 * rng.uniform(0.2, 0.6))
        else:
            R = _rotation(rng, 3)
            H = R @ np.diag(mass[i] * size[i] ** 2 * rng.uniform(0.1, 0.6, 3)) @ R.T
            inertia = ((H + H.T) / 2).tolist()
        objects.append({"position": pos[i].tolist(), "mass": float(mass[i]), "inertia": inertia})
    scene = {"dim": dim, "objects": objects, "fingers": fingers, "object_contacts": contacts}
    if dim == 3:
        scene["friction_edges"] = int(rng.integers(3, 13))
    return scene


def moved(rng, scene: dict, R, s: float, k: float, offset) -> dict:
    """``scene`` turned by ``R``, lengths x ``s``, masses x ``k``, moved by ``offset``, normals of random lengths."""
    out = copy.deepcopy(scene)
    for o in out["objects"]:
        o["position"] = (R @ np.asarray(o["position"]) * s + offset).tolist()
        H = np.asarray(o["inertia"], float) * k * s * s
        o["inertia"] = (R @ H @ R.T).tolist() if out["dim"] == 3 else float(H)
        o["mass"] *= k
    for f in out["fingers"] + out["object_contacts"]:
        f["point"] = (R @ np.asarray(f["point"]) * s + offset).tolist()
        f["normal"] = (R @ np.asarray(f["normal"]) * rng.uniform(0.1, 10.0)).tolist()
    return out


def campaign(count: int, large: bool, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    judged, checked = [], []
    decades = 6.0 if large else 3.0
    for _ in range(count):
        scene = generic_scene(rng, large)
        d = scene["dim"]
        R, s, k = _rotation(rng, d), 10.0 ** rng.uniform(-decades, decades), 10.0 ** rng.uniform(-decades, decades)
        offset = rng.normal(size=d) * s * 10.0 ** rng.uniform(0.0, 2.0)
        judged.append(moved(rng, scene, R, 1.0, 1.0, np.zeros(d)))
        checked.append(moved(rng, scene, R, s, k, offset))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenes.jsonl"
        path.write_text("".join(json.dumps(sc) + "\n" for sc in checked))
        t0 = time.perf_counter()
        cli = [sys.executable, "-m", "afc_jax.cli"]  # ``afc-jax`` itself, whether or not its script is on PATH
        run = subprocess.run([*cli, "check", "--json", "--quiet", "--no-distance", str(path)],
                             capture_output=True, text=True)  # fmt: skip
        seconds = time.perf_counter() - t0
    if run.returncode not in (0, 1):
        raise RuntimeError(f"afc-jax check failed ({run.returncode}): {run.stderr[-2000:]}")
    rows = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    assert len(rows) == count, (len(rows), count)
    errors, counts, disagree = [], Counter(), []
    for j, (scene, row) in enumerate(zip(judged, rows)):
        if row.get("error"):
            errors.append({"index": j, "error": row["error"]})
            continue
        verdict, ref = judge(row, scene)
        counts[verdict] += 1
        if verdict == "disagree":
            disagree.append({"index": j, "afc_jax": report_key(row), "highs": ref, "scene": checked[j], "in_si": scene})
    held = [r for r in rows if not r.get("error")]
    return {
        "scenes": count,
        "large": large,
        "seed": seed,
        "dims": {"2": sum(sc["dim"] == 2 for sc in judged), "3": sum(sc["dim"] == 3 for sc in judged)},
        "objects_max": max(len(sc["objects"]) for sc in judged),
        "fingers_max": max(len(sc["fingers"]) for sc in judged),
        "check_seconds": round(seconds, 2),
        "errors": errors,
        "undecided": counts["undecided"],
        "close_calls_not_counted": counts["close"],
        "robust": counts["agree"] + counts["disagree"],
        "agree": counts["agree"],
        "disagree": len(disagree),
        "first_kind_holds": sum(r["first_kind"]["holds"] is True for r in held),
        "second_kind_holds": sum(r["second_kind"]["holds"] is True for r in held),
        "objects_first_kind_holds": sum(sum(v is True for v in r["first_kind"]["per_object"]) for r in held),
        "objects": sum(len(r["first_kind"]["per_object"]) for r in held),
        "_disagreements": disagree,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=600)
    ap.add_argument("--large", type=int, default=300)
    ap.add_argument("--seed", type=int, default=20261224)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    rows, bad = [], []
    for count, large, seed in ((args.scenes, False, args.seed), (args.large, True, args.seed + 1)):
        if count:
            row = campaign(count, large, seed)
            bad += row.pop("_disagreements")
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "errors"}), flush=True)
    write_campaign(args.out, "oracle_campaign.py", argv, {"rows": rows}, bad)
    return 1 if bad or any(r["undecided"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())

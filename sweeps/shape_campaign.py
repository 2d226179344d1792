"""Verdicts on scenes of shapes (automatic object contacts, fingers by rays) in any units and place, and
against the HiGHS oracle on the contacts found.

    python sweeps/shape_campaign.py [--scenes 300] [--seed 20261224]

Random stacks made here: in 2D a box on the ground box, then boxes, a disc or a convex quadrilateral, each
on the one below and offset along it; in 3D boxes (half of them turned about the vertical), then a box, a
cylinder or a sphere, with 2-11 fingers given by ray directions, random densities, mu and ``contact_mu``,
3D pyramids of 4-12 edges. Each scene is written four times: as made, and three times in other units
(lengths x 10^U(-3, 3), densities x 10^U(-4, 4)) moved up to a hundred scene sizes from the origin; 2D
ones also turned by a random angle (the 2D friction cone is exact, so a turn changes nothing; a 3D pyramid
turns with its tangent basis, which follows the normal and not the scene, so 3D scenes are not turned). The
four files are checked by ``afc-jax check --json --no-distance`` (the command a user runs): every scene
must get the same verdicts and the same number of object contacts in all four, and the first file's
verdicts must equal HiGHS's (``tests/highs_oracle.py``) on the scene with the contacts it found
(``Scene.to_json``), where those do not change with mu x 0.97 or x 1.03 (a close call is not counted).
Writes ``results/shape_campaign/summary.json`` (and ``disagreements.jsonl`` with the scenes, where there
are any).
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

import afc_jax  # noqa: E402
from _common import write_campaign  # noqa: E402
from highs_oracle import judge, report_key  # noqa: E402

OUT = ROOT / "results" / "shape_campaign"


def _rot_z(a: float) -> list[list[float]]:
    c, s = np.cos(a), np.sin(a)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _fingers(rng, dim: int, m: int) -> list[dict]:
    out = []
    for _ in range(int(rng.integers(2, 12))):
        d = rng.normal(size=dim)
        out.append({"object": int(rng.integers(m)), "direction": (d / np.linalg.norm(d)).tolist(),
                    "mu": float(rng.uniform(0.2, 1.2))})  # fmt: skip
    return out


def stack_2d(rng) -> dict:
    """A box on the ground box, then boxes and a disc or a quadrilateral on top (see the module docstring)."""
    m = int(rng.integers(2, 5))
    below = rng.uniform(1.0, 3.0, 2)
    objects = [{"shape": {"type": "box", "size": below.tolist()}, "position": [0.0, 0.0], "density": 1.0}]
    x, top = 0.0, below[1] / 2
    for i in range(1, m):
        kind = rng.choice(["box", "box", "disc", "polygon"]) if i == m - 1 else "box"
        rho = float(rng.uniform(0.5, 3.0))
        if kind == "box":
            size = rng.uniform(0.4, 1.0, 2) * np.array([below[0], 2.0])
            x += rng.uniform(-0.3, 0.3) * below[0]
            objects.append({"shape": {"type": "box", "size": size.tolist()}, "position": [x, top + size[1] / 2],
                            "density": rho})  # fmt: skip
            top, below = top + size[1], size
        elif kind == "disc":
            r = rng.uniform(0.2, 0.5) * below[0]
            objects.append({"shape": {"type": "disc", "radius": r}, "position": [x, top + r], "density": rho})
        else:
            w, h = rng.uniform(0.3, 0.8) * below[0], rng.uniform(0.3, 1.5)
            v = [[x - w / 2, top], [x + w / 2, top], [x + w / 4, top + h], [x - w / 3, top + 0.8 * h]]
            objects.append({"shape": {"type": "polygon", "vertices": v}, "density": rho})
    return {"dim": 2, "objects": objects, "fingers": _fingers(rng, 2, m), "object_contacts": "auto",
            "contact_mu": float(rng.uniform(0.3, 1.0))}  # fmt: skip


def stack_3d(rng) -> dict:
    """Boxes on the ground box, then a box, a cylinder or a sphere on top (see the module docstring)."""
    m = int(rng.integers(2, 4))
    below = rng.uniform(1.0, 3.0, 3)
    objects = [{"shape": {"type": "box", "size": below.tolist()}, "position": [0.0, 0.0, 0.0], "density": 1.0}]
    x = y = 0.0
    top = below[2] / 2
    for i in range(1, m):
        kind = rng.choice(["box", "box", "cylinder", "sphere"]) if i == m - 1 else "box"
        rho = float(rng.uniform(0.5, 3.0))
        if kind == "box":
            size = rng.uniform(0.5, 1.0, 3) * np.array([below[0], below[1], 2.0])
            dx, dy = rng.uniform(-0.3, 0.3, 2) * below[:2]
            x, y = x + dx, y + dy
            shape = {"type": "box", "size": size.tolist()}
            if rng.random() < 0.5:
                shape["rotation"] = _rot_z(rng.uniform(0.0, np.pi))
            objects.append({"shape": shape, "position": [x, y, top + size[2] / 2], "density": rho})
            top, below = top + size[2], size
        elif kind == "cylinder":
            r, h = rng.uniform(0.2, 0.4) * min(below[:2]), rng.uniform(0.5, 2.0)
            objects.append({"shape": {"type": "cylinder", "radius": r, "height": h}, "position": [x, y, top + h / 2],
                            "density": rho})  # fmt: skip
        else:
            r = rng.uniform(0.2, 0.5) * min(below[:2])
            objects.append({"shape": {"type": "sphere", "radius": r}, "position": [x, y, top + r], "density": rho})
    return {"dim": 3, "friction_edges": int(rng.choice([4, 5, 6, 8, 12])), "objects": objects,
            "fingers": _fingers(rng, 3, m), "object_contacts": "auto",
            "contact_mu": float(rng.uniform(0.3, 1.0))}  # fmt: skip


def moved(scene: dict, s: float, rho: float, offset, angle: float = 0.0) -> dict:
    """``scene`` with lengths x ``s``, densities x ``rho``, turned by ``angle`` (2D only) and moved by ``offset``."""
    out = copy.deepcopy(scene)
    d = out["dim"]
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) if d == 2 else np.eye(3)
    for o in out["objects"]:
        o["density"] *= rho
        shape = o["shape"]
        if "position" in o:
            o["position"] = (R @ np.asarray(o["position"]) * s + offset).tolist()
        if "vertices" in shape:
            shape["vertices"] = (np.asarray(shape["vertices"]) @ R.T * s + offset).tolist()
        if "size" in shape:
            shape["size"] = (np.asarray(shape["size"]) * s).tolist()
            if d == 2:
                shape["angle"] = shape.get("angle", 0.0) + float(np.degrees(angle))
        for key in ("radius", "height"):
            if key in shape:
                shape[key] *= s
    for f in out["fingers"]:
        f["direction"] = (R @ np.asarray(f["direction"])).tolist()
    return out


def _check(scenes: list[dict], tmp: Path, name: str) -> list[dict]:
    path = tmp / f"{name}.jsonl"
    path.write_text("".join(json.dumps(sc) + "\n" for sc in scenes))
    cli = [sys.executable, "-m", "afc_jax.cli"]
    run = subprocess.run([*cli, "check", "--json", "--quiet", "--no-distance", str(path)],
                         capture_output=True, text=True)  # fmt: skip
    if run.returncode not in (0, 1):
        raise RuntimeError(f"afc-jax check failed ({run.returncode}): {run.stderr[-2000:]}")
    rows = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    assert len(rows) == len(scenes), (len(rows), len(scenes))
    return rows


def _found_contacts(scene: dict) -> dict:
    """The scene with the contacts ``afc_jax`` found, written out, and its objects as mass, inertia only."""
    plain = afc_jax.parse_scene(scene).to_json()
    for o in plain["objects"]:
        o.pop("shape", None)
        o.pop("radius", None)
    return plain


def campaign(count: int, seed: int) -> tuple[dict, list[dict]]:
    rng = np.random.default_rng(seed)
    scenes = [stack_2d(rng) if k % 2 == 0 else stack_3d(rng) for k in range(count)]
    variants = []
    for _ in range(3):
        s = 10.0 ** rng.uniform(-3.0, 3.0)
        offset = rng.normal(size=3) * s * 10.0 ** rng.uniform(0.0, 2.0)
        variants.append((s, 10.0 ** rng.uniform(-4.0, 4.0), offset, rng.uniform(0.0, 2 * np.pi)))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        runs = [_check(scenes, Path(tmp), "as_made")]
        for j, (s, rho, offset, angle) in enumerate(variants):
            other = [moved(sc, s, rho, offset[: sc["dim"]], angle if sc["dim"] == 2 else 0.0) for sc in scenes]
            runs.append(_check(other, Path(tmp), f"variant{j}"))
    seconds = time.perf_counter() - t0
    errors, varies, counts, bad = [], 0, Counter(), []
    for j, scene in enumerate(scenes):
        rows = [run[j] for run in runs]
        if any(r.get("error") for r in rows):
            errors.append({"index": j, "errors": [r.get("error") for r in rows]})
            continue
        if len({report_key(r) for r in rows}) > 1 or len({r["r"] for r in rows}) > 1:
            varies += 1
            bad.append({"index": j, "why": "varies", "verdicts": [report_key(r) for r in rows],
                        "contacts": [r["r"] for r in rows], "scene": scene})  # fmt: skip
            continue
        verdict, ref = judge(rows[0], _found_contacts(scene))
        counts[verdict] += 1
        if verdict == "disagree":
            bad.append({"index": j, "why": "oracle", "afc_jax": report_key(rows[0]), "highs": ref, "scene": scene})
    row = {
        "scenes": count,
        "seed": seed,
        "dims": {"2": sum(sc["dim"] == 2 for sc in scenes), "3": sum(sc["dim"] == 3 for sc in scenes)},
        "variants": [{"length_scale": float(s), "density_scale": float(rho), "offset": np.round(off, 6).tolist(),
                      "turn_2d_rad": float(a)} for s, rho, off, a in variants],  # fmt: skip
        "object_contacts_found": sum(r["r"] for r in runs[0] if not r.get("error")),
        "check_seconds_four_files": round(seconds, 2),
        "errors": errors,
        "varies": varies,
        "undecided": counts["undecided"],
        "close_calls_not_counted": counts["close"],
        "robust": counts["agree"] + counts["disagree"],
        "agree": counts["agree"],
        "disagree": sum(b["why"] == "oracle" for b in bad),
        "first_kind_holds": sum(r["first_kind"]["holds"] is True for r in runs[0] if not r.get("error")),
        "second_kind_holds": sum(r["second_kind"]["holds"] is True for r in runs[0] if not r.get("error")),
    }
    return row, bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=20261224)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    row, bad = campaign(args.scenes, args.seed)
    print(json.dumps({k: v for k, v in row.items() if k not in ("errors", "variants")}), flush=True)
    write_campaign(args.out, "shape_campaign.py", argv, {"summary": row}, bad)
    return 1 if bad or row["undecided"] or row["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())

"""Minimum number of fingers for each kind of AFC, found with the optimiser and checked with sweeps.
Writes results/min_fingers/ (table.md, table.json, the best grasp of each configuration as JSON and PNG);
``--configs shapes`` does the box and cylinder configurations into results/min_fingers_shapes/.

    python sweeps/min_fingers.py [--configs discs|shapes] [--starts 128] [--steps 300] [--sweep 20000]

For each configuration and kind, n runs from one below the lower bound of the paper's counting conditions
(first kind: n >= 2 in 2D, n >= 3 in 3D, eqs 16-17; second kind: 2n + 2r > 3m in 2D, 3n + 3r > 6m in 3D,
eqs 19-20) upwards until ``afc-jax optimise`` finds a placement with the kind (exact check). For every n
below the minimum that the counting conditions allow, a seeded random sweep of ``--sweep`` placements
(every finger on a random object at a random ray direction from its mass centre) looks for a
counter-example. Object contacts of the shape configurations are found from the geometry (``"auto"``): r
counts the point contacts (corners of each contact patch).
"""

import argparse
import json
import math
import tempfile

import numpy as np

from _common import RESULTS, machine

from afc_jax import generate as gen
from afc_jax import parse_scene
from afc_jax.optimise import optimise
from afc_jax.plot import draw_scene
from afc_jax.sweep import run_sweep


def spheres(centres, mu=0.8, h=8):
    objs = [{"position": list(map(float, c)), "mass": 1.0, "inertia": [0.4, 0.4, 0.4], "radius": 1.0} for c in centres]
    contacts = []
    for i in range(len(centres)):
        for j in range(i + 1, len(centres)):
            a, b = np.asarray(centres[i], float), np.asarray(centres[j], float)
            if abs(np.linalg.norm(b - a) - 2.0) < 1e-9:
                u = (b - a) / 2.0
                contacts.append({"objects": [i, j], "point": (a + u).tolist(), "normal": (-u).tolist(), "mu": mu})
    return {"dim": 3, "friction_edges": h, "objects": objs, "fingers": [], "object_contacts": contacts}


def triangle():
    s = gen.chain_of_discs([(0.0, 0.0), (2.0, 0.0), (1.0, math.sqrt(3.0))])
    a, b = np.array([0.0, 0.0]), np.array([1.0, math.sqrt(3.0)])
    s["object_contacts"].append(
        {"objects": [0, 2], "point": ((a + b) / 2).tolist(), "normal": (-(b - a) / 2).tolist(), "mu": 1.0}
    )
    return s


CONFIGS = {
    "two discs touching": gen.line_of_discs(2),
    "three discs in a line": gen.line_of_discs(3),
    "three discs in a triangle": triangle(),
    "four discs in a line": gen.line_of_discs(4),
    "two touching spheres": spheres([(-1, 0, 0), (1, 0, 0)]),
    "three spheres in a line": spheres([(-2, 0, 0), (0, 0, 0), (2, 0, 0)]),
}


def box(size, position, **shape):
    return {"shape": {"type": "box", "size": size, **shape}, "position": position, "density": 1.0}


def shapes_scene(dim, objects, mu=0.5):
    scene = {"dim": dim, "objects": objects, "object_contacts": "auto", "contact_mu": mu, "fingers": []}
    if dim == 3:
        scene["friction_edges"] = 8
    return parse_scene(scene).to_json()  # contacts made explicit once


SHAPE_CONFIGS = {
    "two 2D boxes side by side": shapes_scene(2, [box([1, 2], [0, 0]), box([1, 2], [1, 0])]),
    "three 2D boxes in a row": shapes_scene(2, [box([1, 3], [float(x), 0]) for x in range(3)]),
    "a 2D box on two boxes": shapes_scene(2, [box([1, 1], [-0.75, 0]), box([1, 1], [0.75, 0]), box([3, 1], [0, 1])]),
    "two stacked 3D boxes": shapes_scene(3, [box([2, 2, 1], [0, 0, 0]), box([1, 1, 1], [0, 0, 1])]),
    "a cylinder standing on a box": shapes_scene(
        3,
        [box([2, 2, 0.5], [0, 0, 0]),
         {"shape": {"type": "cylinder", "radius": 0.3, "height": 1.0}, "position": [0, 0, 0.75], "density": 1.0}],
    ),  # fmt: skip
}


def bounds(scene):
    m, r, d = len(scene["objects"]), len(scene["object_contacts"]), scene["dim"]
    if d == 2:
        return {"first": 2, "second": max(2, math.floor((3 * m - 2 * r) / 2) + 1)}
    return {"first": 3, "second": max(3, 2 * m - r + 1)}


def sweep_count(scene, n, kind, samples, seed=0):
    """Placements with the kind among ``samples`` random ones of n fingers (each on a random object)."""
    s = json.loads(json.dumps(scene))
    d, m = s["dim"], len(s["objects"])
    mu = s["object_contacts"][0]["mu"] if s["object_contacts"] else (1.0 if d == 2 else 0.8)
    s["fingers"] = [{"object": 0, "direction": np.eye(d)[0].tolist(), "mu": mu} for _ in range(n)]
    axes = []
    for f in range(n):
        axes.append({"name": f"o{f}", "kind": "finger_object", "finger": f, "values": list(range(m))})
        if d == 2:
            axes.append(
                {"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 2}}
            )
        else:
            axes.append(
                {"name": f"az{f}", "kind": "finger_azimuth", "finger": f, "values": {"start": 0, "stop": 360, "num": 2}}
            )
            axes.append(
                {
                    "name": f"el{f}",
                    "kind": "finger_elevation",
                    "finger": f,
                    "values": {"start": -90, "stop": 90, "num": 2},
                }
            )
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_sweep({"scene": s, "axes": axes, "samples": samples, "seed": seed}, tmp, samples_out=0)
    return summary["counts"]["first_kind" if kind == "first" else "second_kind"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=128)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--sweep", type=int, default=20000)
    ap.add_argument("--configs", choices=("discs", "shapes"), default="discs")
    args = ap.parse_args()
    out = RESULTS / ("min_fingers" if args.configs == "discs" else "min_fingers_shapes")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, scene in (CONFIGS if args.configs == "discs" else SHAPE_CONFIGS).items():
        for kind in ("first", "second"):
            low = bounds(scene)[kind]
            tries = []
            found = None
            for n in range(max(1, low - 1), low + 5):
                r = optimise(scene, n, kind, starts=args.starts, steps=args.steps)
                tries.append(
                    {
                        "fingers": n,
                        "success_rate": r.success_rate,
                        "successes": r.successes,
                        "best_quality": r.best_quality or 0.0,
                        "search_s": r.search_s,
                        "total_s": r.total_s,
                    }
                )
                print(name, kind, tries[-1], flush=True)
                if r.best is not None:
                    found = n
                    tag = f"{name.replace(' ', '_')}_{kind}"
                    (out / f"{tag}.json").write_text(json.dumps(r.best, indent=1) + "\n")
                    draw_scene(
                        r.best,
                        out / f"{tag}.png",
                        title=f"{name}: {kind} kind with {n} fingers, Q = {r.best_quality:.3g}",
                    )
                    break
            checks = []
            if found is not None and args.sweep:
                for n in range(low, found):
                    checks.append(
                        {
                            "fingers": n,
                            "placements": args.sweep,
                            "with_the_kind": sweep_count(scene, n, kind, args.sweep),
                        }
                    )
                    print("  sweep", checks[-1], flush=True)
            rows.append(
                {
                    "configuration": name,
                    "dim": scene["dim"],
                    "m": len(scene["objects"]),
                    "r": len(scene["object_contacts"]),
                    "kind": kind,
                    "counting_bound": low,
                    "minimum_found": found,
                    "tries": tries,
                    "sweep_checks_below": checks,
                }
            )
    (out / "table.json").write_text(
        json.dumps({"machine": machine(), "starts": args.starts, "steps": args.steps, "rows": rows}, indent=1) + "\n"
    )
    md = [
        f"Machine: {machine()}; {args.starts} random starts x {args.steps} Adam steps per try. "
        f"Command: `python sweeps/min_fingers.py --configs {args.configs}`.",
        "",
        "| configuration | m | r | kind | eqs 16-20 bound | minimum found | success rate at the minimum | "
        "wall s (search) | below the minimum |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        last = r["tries"][-1]
        below = "; ".join(
            f"n={c['fingers']}: {c['with_the_kind']} of {c['placements']:,} random" for c in r["sweep_checks_below"]
        )
        fails = [t for t in r["tries"] if t["fingers"] != r["minimum_found"]]
        below = "; ".join(
            filter(None, [", ".join(f"n={t['fingers']}: optimiser 0/{args.starts}" for t in fails), below])
        )
        md.append(
            f"| {r['configuration']} | {r['m']} | {r['r']} | {r['kind']} | n >= {r['counting_bound']} | "
            f"{r['minimum_found'] if r['minimum_found'] is not None else 'not found'} | "
            f"{last['success_rate']:.1%} | {last['total_s']:.1f} ({last['search_s']:.1f}) | {below or '-'} |"
        )
    (out / "table.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()

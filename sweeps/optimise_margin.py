"""The optimiser with and without the distance to AFC in its loss (``optimise(..., loss="margin")``), on
the configurations of ``results/min_fingers`` and ``results/min_fingers_shapes`` at their minimum finger
counts: success rate (exact check), best Q and time, same seeds and starts. Writes
results/optimise_margin/ (table.md, table.json).

    python sweeps/optimise_margin.py [--starts 64] [--steps 200] [--dims 2,3]
"""

import argparse
import json
import time

from _common import RESULTS, machine
from min_fingers import CONFIGS, SHAPE_CONFIGS

from afc_jax.optimise import optimise


def minima() -> dict:
    out = {}
    for folder in ("min_fingers", "min_fingers_shapes"):
        for row in json.loads((RESULTS / folder / "table.json").read_text())["rows"]:
            out[(row["configuration"], row["kind"])] = row["minimum_found"]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--dims", default="2,3")
    args = ap.parse_args()
    dims = {int(d) for d in args.dims.split(",")}
    rows = []
    for (name, kind), n in minima().items():
        scene = {**CONFIGS, **SHAPE_CONFIGS}[name]
        if scene["dim"] not in dims or n is None:
            continue
        row = {"configuration": name, "kind": kind, "fingers": n}
        for loss in ("quality", "margin"):
            t0 = time.perf_counter()
            r = optimise(scene, n, kind, starts=args.starts, steps=args.steps, loss=loss)
            row[loss] = {"success_rate": r.success_rate, "best_quality": r.best_quality,
                         "search_s": r.search_s, "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = RESULTS / "optimise_margin"
    out.mkdir(parents=True, exist_ok=True)
    meta = {"machine": machine(), "starts": args.starts, "steps": args.steps}
    (out / "table.json").write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
    q = lambda v: "-" if v is None else f"{v:.4f}"  # noqa: E731
    md = [
        "# The optimiser with the distance to AFC in its loss",
        "",
        f"Machine: {machine()}; {args.starts} starts x {args.steps} Adam steps, seed 0, same starts for both "
        "losses. Command: `python sweeps/optimise_margin.py`. `quality`: -log smoothed Q (+ collisions); "
        "`margin`: the same plus 10 x the kind's distance to AFC (L1 relaxation), which is 0 inside the AFC region.",
        "",
        "| configuration | kind | n | success (quality) | success (margin) | best Q (quality) | best Q (margin) "
        "| search s (quality) | search s (margin) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        a, b = r["quality"], r["margin"]
        md.append(f"| {r['configuration']} | {r['kind']} | {r['fingers']} | {a['success_rate']:.1%} | "
                  f"{b['success_rate']:.1%} | {q(a['best_quality'])} | {q(b['best_quality'])} | {a['search_s']} | "
                  f"{b['search_s']} |")  # fmt: skip
    sa = sum(r["quality"]["success_rate"] for r in rows) / max(len(rows), 1)
    sb = sum(r["margin"]["success_rate"] for r in rows) / max(len(rows), 1)
    ta = sum(r["quality"]["search_s"] for r in rows)
    tb = sum(r["margin"]["search_s"] for r in rows)
    md += ["", f"Mean success rate: quality {sa:.1%}, margin {sb:.1%}; total search time {ta:.0f} s "
           f"against {tb:.0f} s.", ""]  # fmt: skip
    (out / "table.md").write_text("\n".join(md))


if __name__ == "__main__":
    main()

"""Two stacked 3D boxes (a 1 m cube on a 2 x 2 x 1 box, examples/stacked_boxes.json): the fraction of random
grasps with each kind of AFC against the number of fingers. Each finger is on a random box at a random ray
direction from its mass centre (azimuth uniform in [0, 360), elevation uniform in [-90, 90] degrees).
Writes results/stacked_boxes_fingers/ (table.md, table.json, fraction.png).

    python sweeps/stacked_boxes_fingers.py [--samples 20000] [--max-fingers 8]
"""

import argparse
import json
import math
import tempfile
import time

from _common import RESULTS, ROOT, machine

from afc_jax.sweep import run_sweep


def spec(n: int, samples: int, seed: int) -> dict:
    scene = json.loads((ROOT / "examples" / "stacked_boxes.json").read_text())
    scene["fingers"] = [{"object": 0, "direction": [1, 0, 0], "mu": 0.5} for _ in range(n)]
    axes = []
    for f in range(n):
        axes += [
            {"name": f"o{f}", "kind": "finger_object", "finger": f, "values": [0, 1]},
            {"name": f"az{f}", "kind": "finger_azimuth", "finger": f, "values": {"start": 0, "stop": 360, "num": 2}},
            {"name": f"el{f}", "kind": "finger_elevation", "finger": f, "values": {"start": -90, "stop": 90, "num": 2}},
        ]
    return {"scene": scene, "axes": axes, "samples": samples, "seed": seed}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--max-fingers", type=int, default=8)
    args = ap.parse_args()
    rows = []
    for n in range(2, args.max_fingers + 1):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = run_sweep(spec(n, args.samples, seed=n), tmp, samples_out=0)
            wall = time.perf_counter() - t0
        N = s["placements"]
        row = {"fingers": n, "placements": N, "wall_s": round(wall, 1)}
        for kind in ("first_kind", "second_kind"):
            k = s["counts"][kind]
            p = k / N
            row[kind] = k
            row[kind + "_fraction"] = p
            row[kind + "_ci95"] = 1.96 * math.sqrt(max(p * (1 - p), 1.0 / N) / N)
        row["undecided"] = s["counts"]["undecided"]
        rows.append(row)
        print(row, flush=True)
    out = RESULTS / "stacked_boxes_fingers"
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python sweeps/stacked_boxes_fingers.py" + (f" --samples {args.samples}" if args.samples != 20000 else "")
    (out / "table.json").write_text(json.dumps({"machine": machine(), "command": cmd, "rows": rows}, indent=1) + "\n")
    md = [
        "# Two stacked boxes: random grasps with each kind of AFC, by number of fingers",
        "",
        f"Machine: {machine()}. Command: `{cmd}`. Each finger on a random box at a random ray direction "
        "(azimuth uniform, elevation uniform in angle); mu = 0.5 everywhere, 8-edge friction pyramids; the boxes' "
        "contact is the cube's bottom face (4 corner contacts, found automatically).",
        "",
        "| fingers | placements | first kind | second kind | undecided | wall s |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['fingers']} | {r['placements']:,} | {r['first_kind_fraction']:.2%} +- {r['first_kind_ci95']:.2%} | "
            f"{r['second_kind_fraction']:.2%} +- {r['second_kind_ci95']:.2%} | {r['undecided']} | {r['wall_s']} |"
        )
    md += ["", "+- is the 95% normal-approximation interval of the fraction.", ""]
    (out / "table.md").write_text("\n".join(md))
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    ns = [r["fingers"] for r in rows]
    for kind, label in (("first_kind", "first kind"), ("second_kind", "second kind")):
        ax.errorbar(ns, [100 * r[kind + "_fraction"] for r in rows], yerr=[100 * r[kind + "_ci95"] for r in rows],
                    marker="o", capsize=3, label=label)  # fmt: skip
    ax.set_xlabel("fingers")
    ax.set_ylabel("random grasps with AFC (%)")
    ax.set_title("two stacked boxes")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fraction.png", dpi=110)
    print("\n".join(md))


if __name__ == "__main__":
    main()

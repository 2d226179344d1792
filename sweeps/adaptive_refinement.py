"""Adaptive refinement against the full grid: case 2 with 1440 end-finger angles per axis (0.25 degree)
and three discs with one finger each with 144 angles per axis (2.5 degrees). Writes results/adaptive/
(summary.json, README.md).

    python sweeps/adaptive_refinement.py [--work DIR]

Each case runs ``afc-jax sweep SPEC --out DIR`` (the full grid) and ``afc-jax sweep SPEC --out DIR
--adaptive`` in DIR (default a temporary folder; given and already filled, the sweeps found there are
compared without running them again) and compares the verdict arrays cell by cell.
"""

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, machine

CASES = {"case2_1440": ("case2_end_fingers.json", 1440), "line3_144": ("line3_three_fingers.json", 144)}


def run(spec: Path, out: Path, adaptive: bool) -> float:
    if (out / "sweep.json").exists():
        return json.loads((out / "sweep.json").read_text())["seconds_this_run"]
    cmd = ["afc-jax", "sweep", str(spec), "--out", str(out), "--quiet", "--samples", "0", "--yes"]
    t0 = time.perf_counter()
    subprocess.run(cmd + (["--adaptive"] if adaptive else []), check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=None)
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp())
    rows = []
    for name, (file, num) in CASES.items():
        spec = json.loads((ROOT / "sweeps" / "specs" / file).read_text())
        for a in spec["axes"]:
            a["values"]["num"] = num
        path = work / f"{name}.json"
        path.write_text(json.dumps(spec))
        full_dir, ad_dir = work / f"full_{name}", work / f"adapt_{name}"
        t_full, t_ad = run(path, full_dir, False), run(path, ad_dir, True)
        a, b = np.load(ad_dir / "sweep.npz"), np.load(full_dir / "sweep.npz")
        summary = json.loads((ad_dir / "sweep.json").read_text())
        ev = a["evaluated"]
        rows.append({
            "case": name, "placements": int(ev.size), "coarse_step": summary["adaptive"]["coarse_step"],
            "evaluated": int(ev.sum()), "evaluated_fraction": round(float(ev.mean()), 5),
            "first_kind_all_agreement": float((a["first_kind_all"] == b["first_kind_all"]).mean()),
            "second_kind_agreement": float((a["second_kind"] == b["second_kind"]).mean()),
            "per_object_first_kind_agreement": float((a["first_kind"] == b["first_kind"]).all(-1).mean()),
            "q_equal_where_solved": bool(np.array_equal(a["quality_first"][ev], b["quality_first"][ev])),
            "full_s": round(t_full, 1), "adaptive_s": round(t_ad, 1),
        })  # fmt: skip
        print(rows[-1], flush=True)
    out = RESULTS / "adaptive"
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1) + "\n")
    md = [
        "# Adaptive refinement against the full grid",
        "",
        f"Machine: {machine()}. Command: `python sweeps/adaptive_refinement.py`.",
        "",
        "| case | placements | coarse step | solved | first kind (all) agree | second kind agree | "
        "per-object first kind agree | full grid s | adaptive s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['case']} | {r['placements']:,} | {r['coarse_step']} | {r['evaluated']:,} "
            f"({r['evaluated_fraction']:.2%}) | {r['first_kind_all_agreement']:.5%} | {r['second_kind_agreement']:.5%} "
            f"| {r['per_object_first_kind_agreement']:.5%} | {r['full_s']} | {r['adaptive_s']} |"
        )
    md += [
        "",
        "A coarse cell whose corners agree is filled from its lower corner; what lies strictly inside such a "
        "cell, touching none of its corners (narrower than the coarse step on some axis), is missed. Solved "
        "placements have exactly the full grid's Q.",
        "",
    ]
    (out / "README.md").write_text("\n".join(md))


if __name__ == "__main__":
    main()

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
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, machine

# name: (spec, values per axis, polish rounds)
CASES = {
    "case2_1440": ("case2_end_fingers.json", 1440, 0),
    "line3_144": ("line3_three_fingers.json", 144, 0),
    "line3_144_polish2": ("line3_three_fingers.json", 144, 2),
}


def run(spec: Path, out: Path, adaptive: bool, polish: int = 0) -> float:
    """Run the sweep unless ``out`` holds it already; returns its solving time (sweep.json's
    ``seconds_this_run``: in the process, without start-up and compilation)."""
    if not (out / "sweep.json").exists():
        cmd = ["afc-jax", "sweep", str(spec), "--out", str(out), "--quiet", "--samples", "0", "--yes"]
        extra = ["--adaptive", "--adaptive-polish", str(polish)] if adaptive else []
        subprocess.run(cmd + extra, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "sweep.json").read_text())["seconds_this_run"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=None)
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp())
    rows = []
    for name, (file, num, polish) in CASES.items():
        spec = json.loads((ROOT / "sweeps" / "specs" / file).read_text())
        for a in spec["axes"]:
            a["values"]["num"] = num
        grid = f"{file.split('_')[0]}_{num}"
        path = work / f"{grid}.json"
        path.write_text(json.dumps(spec))
        full_dir, ad_dir = work / f"full_{grid}", work / f"adapt_{name}"
        t_full, t_ad = run(path, full_dir, False), run(path, ad_dir, True, polish)
        a, b = np.load(ad_dir / "sweep.npz"), np.load(full_dir / "sweep.npz")
        summary = json.loads((ad_dir / "sweep.json").read_text())
        ev = a["evaluated"]
        rows.append({
            "case": name, "placements": int(ev.size), "coarse_step": summary["adaptive"]["coarse_step"],
            "polish_rounds": polish,
            "evaluated": int(ev.sum()), "evaluated_fraction": round(float(ev.mean()), 5),
            "first_kind_all_agreement": float((a["first_kind_all"] == b["first_kind_all"]).mean()),
            "second_kind_agreement": float((a["second_kind"] == b["second_kind"]).mean()),
            "per_object_first_kind_agreement": float((a["first_kind"] == b["first_kind"]).all(-1).mean()),
            "q_max_abs_diff_where_solved": float(max(np.abs(a[f"quality_{k}"][ev] - b[f"quality_{k}"][ev]).max()
                                                     for k in ("first", "second"))),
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
        "| case | placements | coarse step | polish rounds | solved | first kind (all) agree | second kind agree | "
        "per-object first kind agree | full grid s | adaptive s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['case']} | {r['placements']:,} | {r['coarse_step']} | {r['polish_rounds']} | {r['evaluated']:,} "
            f"({r['evaluated_fraction']:.2%}) | {r['first_kind_all_agreement']:.5%} | {r['second_kind_agreement']:.5%} "
            f"| {r['per_object_first_kind_agreement']:.5%} | {r['full_s']} | {r['adaptive_s']} |"
        )
    md += [
        "",
        "Each level halves the lattice spacing; a new point is solved only when the lattice points around it "
        "(the ends of its edge, the corners of its face or cell) disagree, else it is filled from the lower one. "
        "What it can miss: a region narrower than two steps where the boundary around it was filled (polish "
        "rounds solve every filled placement next to the boundary, which brackets it), or one lying strictly "
        "between the coarse lattice points (narrower than the coarse step). Solved placements have the "
        "full grid's Q up to rounding (the largest difference is in summary.json: a placement's position in "
        "its batch changes the last bits).",
        "",
    ]
    (out / "README.md").write_text("\n".join(md))


if __name__ == "__main__":
    main()

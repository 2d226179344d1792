"""The paper's Section 7 experiment in MuJoCo: writes results/experiment/.

Runs eq (21) on the second-kind grasp and on the first-kind grasp, for the paper's path (the mass
centre 0.02 m to the left in 13 s and back in 13 s) and for the same path across the line of centres
(upwards). Writes trajectory.csv (second-kind grasp, paper's path), trajectory_<grasp>_<path>.csv for
every run, fig7.png, contrast.png, frames_<grasp>_<path>.png and summary.json; and an ablation, eq (21)
without the controller's shape term and tip hold, on the second-kind grasp across the line.

    python sweeps/experiment.py [--duration 26]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))  # the paper_experiment application
from _common import RESULTS, machine  # noqa: E402

import numpy as np  # noqa: E402

import paper_experiment as am  # noqa: E402
from paper_experiment.draw import fig7, frame_strip  # noqa: E402

PATHS = {"left": (-1.0, 0.0), "across": (0.0, 1.0)}
COLUMNS = "t,pG_x,pG_y,pGd_x,pGd_y,theta_1,theta_2"


def write_csv(path: Path, traj: np.ndarray) -> None:
    np.savetxt(path, traj[:, :7], delimiter=",", header=COLUMNS, comments="", fmt="%.6g")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2 * am.HALF_PERIOD)
    ap.add_argument("--out", default=str(RESULTS / "experiment"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grasps = am.paper_grasps()
    runs, summary = {}, {"machine": machine(), "runs": {}}
    for gname, grasp in (("second_kind", grasps["second_kind"]), ("first_kind", grasps["first_kind"])):
        for pname, direction in PATHS.items():
            res = am.run_experiment(grasp, duration=args.duration, half_period=args.duration / 2, direction=direction)
            key = f"{gname}_{pname}"
            runs[key] = res
            s = res["summary"]
            summary["runs"][key] = s
            write_csv(out / f"trajectory_{key}.csv", res["trajectory"])
            frame_strip(
                res,
                out / f"frames_{key}.png",
                times=tuple(np.linspace(0, args.duration, 5)),
                label=f"{gname.replace('_', ' ')} grasp, path {pname} (+ mass centre, x desired)",
            )
            print(
                f"{key}: AFC at t=0 first={s['afc_at_t0']['first_kind']} second={s['afc_at_t0']['second_kind']}; "
                f"max |p_G - p_Gd| {s['max_tracking_error_mm']:.3f} mm, max |theta_1 - theta_2| "
                f"{s['max_relative_rotation_deg']:.3f} deg, fingers off {s['samples_with_finger_off']}, "
                f"cylinders apart {s['samples_with_cylinders_apart']}/{s['samples']}, "
                f"wall {s['sim_wall_s']:.1f} s",
                flush=True,
            )
    # ablation: eq (21) alone (no shape term, no tip hold) on the second-kind grasp across the line
    res = am.run_experiment(
        grasps["second_kind"],
        duration=args.duration,
        half_period=args.duration / 2,
        direction=PATHS["across"],
        controller_kw=dict(shape_stiffness=0.0, tip_stiffness=0.0),
    )
    runs["second_kind_across_eq21_alone"] = res
    summary["runs"]["second_kind_across_eq21_alone"] = res["summary"]
    write_csv(out / "trajectory_second_kind_across_eq21_alone.csv", res["trajectory"])
    s = res["summary"]
    print(
        f"second_kind_across_eq21_alone: max |p_G - p_Gd| {s['max_tracking_error_mm']:.3f} mm, max |theta_1 - theta_2| "
        f"{s['max_relative_rotation_deg']:.3f} deg, cylinders apart {s['samples_with_cylinders_apart']}/{s['samples']}",
        flush=True,
    )
    write_csv(out / "trajectory.csv", runs["second_kind_left"]["trajectory"])
    fig7(
        {"second-kind grasp": runs["second_kind_left"], "first-kind grasp": runs["first_kind_left"]},
        out / "fig7.png",
        title="Paper's path: mass centre 20 mm left in 13 s and back (eq 21)",
    )
    fig7(
        {
            "second-kind grasp": runs["second_kind_across"],
            "first-kind grasp": runs["first_kind_across"],
            "second-kind grasp, eq 21 alone": runs["second_kind_across_eq21_alone"],
        },
        out / "contrast.png",
        title="Same path across the line of centres (upwards)",
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Writes the bundled example scenes (run from the repository root: python examples/make_examples.py)."""

import json
from pathlib import Path

import numpy as np

from afc_jax import generate as g

HERE = Path(__file__).parent


def spheres(dirs_per_object, mu=0.8, h=8):
    """Unit spheres in a line along x, touching; fingers at the given directions from each centre."""
    m = len(dirs_per_object)
    objs = [
        {"position": [2.0 * i - (m - 1), 0.0, 0.0], "mass": 1.0, "inertia": [0.4, 0.4, 0.4], "radius": 1.0}
        for i in range(m)
    ]
    contacts = [
        {"objects": [i, i + 1], "point": [2.0 * i - (m - 1) + 1.0, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0], "mu": mu}
        for i in range(m - 1)
    ]
    fingers = []
    for i, dirs in enumerate(dirs_per_object):
        c = np.array(objs[i]["position"])
        for d in dirs:
            u = np.array(d, float) / np.linalg.norm(d)
            fingers.append({"object": i, "point": (c + u).tolist(), "normal": (-u).tolist(), "mu": mu})
    return {"dim": 3, "friction_edges": h, "objects": objs, "fingers": fingers, "object_contacts": contacts}


NOTE_EXAMPLE = {
    "dim": 2,
    "friction_edges": 8,
    "objects": [
        {"position": [0, 0], "mass": 1.0, "inertia": 0.5, "radius": 1.0},
        {"position": [2, 0], "mass": 1.0, "inertia": 0.5, "radius": 1.0},
    ],
    "fingers": [
        {"object": 0, "point": [-1, 0], "normal": [1, 0], "mu": 1.0},
        {"object": 1, "point": [3, 0], "normal": [-1, 0], "mu": 1.0},
        {"object": 0, "point": [0, -1], "normal": [0, 1], "mu": 1.0},
    ],
    "object_contacts": [{"objects": [0, 1], "point": [1, 0], "normal": [-1, 0], "mu": 1.0}],
}


def line3_three_fingers():
    """Three unit discs in a line, one finger per disc (found by sweeps/specs/line3_three_fingers.json):
    the second kind holds with three fingers, as eq (20) allows and unlike the paper's "four"."""
    scene = g.line_of_discs(3)
    scene["fingers"] = [
        g.finger_on_disc(scene, 0, 232.5),
        g.finger_on_disc(scene, 1, 90.0),
        g.finger_on_disc(scene, 2, 307.5),
    ]
    return scene


EXAMPLES = {
    "paper_case1.json": g.paper_case(1),
    "paper_case2.json": g.paper_case(2),
    "paper_case3.json": g.paper_case(3),
    "line4_two_fingers.json": g.end_fingers(g.line_of_discs(4)),
    "two_discs_three_fingers.json": NOTE_EXAMPLE,
    "line3_three_fingers_second_kind.json": line3_three_fingers(),
    "spheres2_four_fingers.json": spheres([[(-1, 0, 0), (0, 1, 0)], [(1, 0, 0), (0, -1, 0)]]),
    "spheres2_six_fingers.json": spheres([[(-1, 0, 0), (0, 1, 0), (0, -1, 0)], [(1, 0, 0), (0, 0, 1), (0, 0, -1)]]),
}


def main():
    for name, scene in EXAMPLES.items():
        (HERE / name).write_text(json.dumps(scene, indent=1) + "\n")
    # a small batch file: the examples, plus two bad scenes that are reported while the others are answered
    bad_normal = json.loads(json.dumps(EXAMPLES["paper_case2.json"]))
    bad_normal["fingers"][0]["normal"] = [0.0, 0.0]
    bad_mu = json.loads(json.dumps(EXAMPLES["paper_case3.json"]))
    bad_mu["object_contacts"][1]["mu"] = -0.5
    lines = [json.dumps(s) for s in EXAMPLES.values()] + [json.dumps(bad_normal), json.dumps(bad_mu), "{not json"]
    (HERE / "batch_with_errors.jsonl").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

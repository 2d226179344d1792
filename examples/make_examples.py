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


def books_on_a_shelf():
    """Three books (2D boxes 1 x 3) standing in a row, held by a finger on each outer cover and one on the
    middle book's top; object contacts found from the shapes."""
    return {
        "dim": 2,
        "name": "three books on a shelf",
        "objects": [{"shape": {"type": "box", "size": [1, 3]}, "position": [float(x), 0.0], "density": 1.0}
                    for x in range(3)],  # fmt: skip
        "object_contacts": "auto",
        "contact_mu": 0.5,
        "fingers": [
            {"object": 0, "direction": [-1, 0.3], "mu": 0.5},
            {"object": 2, "direction": [1, -0.3], "mu": 0.5},
            {"object": 1, "direction": [0, 1], "mu": 0.5},
        ],
    }


def stacked_boxes():
    """A 1 m cube on a 2 x 2 x 1 box (3D), two fingers on the lower box's sides, one under it, one on the top."""
    return {
        "dim": 3,
        "friction_edges": 8,
        "name": "two stacked boxes",
        "objects": [
            {"shape": {"type": "box", "size": [2, 2, 1]}, "position": [0, 0, 0], "density": 1.0},
            {"shape": {"type": "box", "size": [1, 1, 1]}, "position": [0, 0, 1.0], "density": 1.0},
        ],
        "object_contacts": "auto",
        "contact_mu": 0.5,
        "fingers": [
            {"object": 0, "direction": [1, 0, -0.3], "mu": 0.5},
            {"object": 0, "direction": [-1, 0, -0.3], "mu": 0.5},
            {"object": 0, "direction": [0, 0, -1], "mu": 0.5},
            {"object": 1, "direction": [0, 0, 1], "mu": 0.5},
        ],
    }


def on_a_box(name: str, top: dict, box_height: float = 0.5) -> dict:
    """``top`` (an object) resting on a 2 x 2 x ``box_height`` box: two fingers on the box's sides, one
    under it, one on top of ``top``."""
    return {
        "dim": 3,
        "friction_edges": 8,
        "name": name,
        "objects": [{"shape": {"type": "box", "size": [2, 2, box_height]}, "position": [0, 0, 0], "density": 1.0}, top],
        "object_contacts": "auto",
        "contact_mu": 0.5,
        "fingers": [
            {"object": 0, "direction": [1, 0, -0.2], "mu": 0.5},
            {"object": 0, "direction": [-1, 0, -0.2], "mu": 0.5},
            {"object": 0, "direction": [0, 0, -1], "mu": 0.5},
            {"object": 1, "direction": [0, 0, 1], "mu": 0.5},
        ],
    }


def cylinder_on_box():
    """A can (cylinder r 0.3, h 1) standing on a 2 x 2 x 0.5 box."""
    can = {"shape": {"type": "cylinder", "radius": 0.3, "height": 1.0}, "position": [0, 0, 0.75], "density": 1.0}
    return on_a_box("a cylinder standing on a box", can)


def nut_on_box():
    """A hexagonal nut (the triangle mesh meshes/hex_nut.obj) lying on a box."""
    nut = {"shape": {"type": "mesh", "file": "meshes/hex_nut.obj"}, "density": 1.0}
    return on_a_box("a mesh object (hexagonal prism) on a box", nut)


def write_nut_mesh(path: Path) -> None:
    """The hexagonal prism (circumradius 0.3, height 0.4) standing on z = 0.25, as an OBJ (trimesh)."""
    import trimesh

    nut = trimesh.creation.cylinder(radius=0.3, height=0.4, sections=6)
    nut.apply_translation([0.0, 0.0, 0.45])
    path.parent.mkdir(exist_ok=True)
    nut.export(str(path))


EXAMPLES = {
    "paper_case1.json": g.paper_case(1),
    "paper_case2.json": g.paper_case(2),
    "paper_case3.json": g.paper_case(3),
    "line4_two_fingers.json": g.end_fingers(g.line_of_discs(4)),
    "two_discs_three_fingers.json": NOTE_EXAMPLE,
    "line3_three_fingers_second_kind.json": line3_three_fingers(),
    "spheres2_four_fingers.json": spheres([[(-1, 0, 0), (0, 1, 0)], [(1, 0, 0), (0, -1, 0)]]),
    "spheres2_six_fingers.json": spheres([[(-1, 0, 0), (0, 1, 0), (0, -1, 0)], [(1, 0, 0), (0, 0, 1), (0, 0, -1)]]),
    "books_on_a_shelf.json": books_on_a_shelf(),
    "stacked_boxes.json": stacked_boxes(),
    "cylinder_on_box.json": cylinder_on_box(),
    "hex_nut_on_box.json": nut_on_box(),
}


def main():
    write_nut_mesh(HERE / "meshes" / "hex_nut.obj")
    for name, scene in EXAMPLES.items():
        (HERE / name).write_text(json.dumps(scene, indent=1) + "\n")
    # a small batch file: the examples, plus two bad scenes that are reported while the others are answered
    bad_normal = json.loads(json.dumps(EXAMPLES["paper_case2.json"]))
    bad_normal["fingers"][0]["normal"] = [0.0, 0.0]
    bad_mu = json.loads(json.dumps(EXAMPLES["paper_case3.json"]))
    bad_mu["object_contacts"][1]["mu"] = -0.5
    discs_and_spheres = [s for s in EXAMPLES.values() if "shape" not in json.dumps(s)]
    lines = [json.dumps(s) for s in discs_and_spheres] + [json.dumps(bad_normal), json.dumps(bad_mu), "{not json"]
    (HERE / "batch_with_errors.jsonl").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

"""Shapes: placement on every shape against analytic geometry, mass properties against closed forms,
automatic contacts against hand-written ones, the HiGHS oracle on shape scenes, rigid motion, bad shapes."""

import copy
import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afc_jax
from afc_jax import _surface
from afc_jax._shapes import parse_shape, surfaces
from conftest import ROOT, key_ours, key_ref
from highs_oracle import oracle

SHAPES = [
    (2, {"type": "disc", "radius": 0.7}, [0.3, -0.2]),
    (2, {"type": "box", "size": [2.0, 0.6], "angle": 25.0}, [1.0, 2.0]),
    (2, {"type": "polygon", "vertices": [[0, 0], [3, 0], [3.5, 1], [1, 2]]}, None),
    (3, {"type": "sphere", "radius": 1.3}, [0.0, 1.0, 2.0]),
    (3, {"type": "box", "size": [1.0, 2.0, 0.5], "rotation": [[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]]}, [1, 0, 0]),
    (3, {"type": "cylinder", "radius": 0.4, "height": 1.5, "axis": [1, 1, 0]}, [0.0, 0.0, 0.0]),
    (
        3,
        {
            "type": "mesh",
            "vertices": [[0, 0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 1.5]],
            "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        },
        None,
    ),
]


def _shape(dim, spec, pos):
    return parse_shape(spec, dim, pos, "objects[0].shape")


@pytest.mark.parametrize("dim,spec,pos", SHAPES, ids=[s[1]["type"] + str(s[0]) for s in SHAPES])
def test_rays_land_on_the_surface_with_inward_unit_normals(dim, spec, pos):
    s = _shape(dim, spec, pos)
    rng = np.random.default_rng(0)
    surf = jax.tree_util.tree_map(jnp.asarray, surfaces([s], dim))
    for _ in range(40):
        u = rng.normal(size=dim)
        u /= np.linalg.norm(u)
        p, n = s.ray(s.centre, u, "f")
        assert abs(s.inside_depth(p)) < 1e-9 * s.size  # on the surface
        assert abs(np.linalg.norm(n) - 1) < 1e-12
        assert s.inside_depth(p + 1e-4 * s.size * n) > 0  # the normal points inside
        w = p - s.centre  # along the ray
        assert np.allclose(w - (w @ u) * u, 0, atol=1e-9) and w @ u > 0
        pd, nd = _surface.ray_exit(surf, 0, jnp.asarray(s.centre), jnp.asarray(u))  # device = host
        assert np.allclose(pd, p, atol=1e-12) and np.allclose(nd, n, atol=1e-12)


def test_rays_on_boxes_and_cylinders_against_closed_forms():
    box = _shape(2, {"type": "box", "size": [4.0, 2.0]}, [1.0, 1.0])
    p, n = box.ray([1.0, 1.0], [1.0, 0.2], "f")
    assert np.allclose(p, [3.0, 1.4]) and np.allclose(n, [-1, 0])
    p, n = box.ray([1.0, 1.0], [0.5, 1.0], "f")
    assert np.allclose(p, [1.5, 2.0]) and np.allclose(n, [0, -1])
    cyl = _shape(3, {"type": "cylinder", "radius": 1.0, "height": 2.0}, [0, 0, 0])
    p, n = cyl.ray([0, 0, 0], [1.0, 0.0, 0.5], "f")
    assert np.allclose(p, [1.0, 0.0, 0.5]) and np.allclose(n, [-1, 0, 0])
    p, n = cyl.ray([0, 0, 0], [0.2, 0.0, 1.0], "f")
    assert np.allclose(p, [0.2, 0.0, 1.0]) and np.allclose(n, [0, 0, -1])


def test_perimeter_and_sites_lie_on_the_surface():
    poly = _shape(2, {"type": "polygon", "vertices": [[0, 0], [3, 0], [3.5, 1], [1, 2]]}, None)
    surf = surfaces([poly], 2)
    p0, n0 = _surface.perimeter_point(surf, 0, 0.0, xp=np)
    assert np.allclose(p0, [0, 0]) and np.allclose(n0, [0, 1])  # first vertex, first edge's inward normal
    L = surf.perimeter_cum[0, -1]
    p, n = _surface.perimeter_point(surf, 0, 4.0 / L, xp=np)  # 3 along the first edge, 1 up the second
    e = np.array([0.5, 1.0]) / math.hypot(0.5, 1.0)
    assert np.allclose(p, np.array([3, 0]) + e) and np.allclose(n, [-e[1], e[0]])
    disc = _shape(2, {"type": "disc", "radius": 2.0}, [1.0, 0.0])
    p, n = _surface.perimeter_point(surfaces([disc], 2), 0, 0.25, xp=np)
    assert np.allclose(p, [1.0, 2.0]) and np.allclose(n, [0, -1])
    for dim, spec, pos in SHAPES:
        s = _shape(dim, spec, pos)
        pts, nrm = s.sites(64, seed=1)
        assert pts.shape == (64, dim)
        assert max(abs(s.inside_depth(x)) for x in pts) < 1e-9 * s.size
        assert all(s.inside_depth(x + 1e-4 * s.size * v) > 0 for x, v in zip(pts, nrm))


def test_mass_properties_against_closed_forms_and_a_mesh_of_the_same_box():
    m, c, I = _shape(2, {"type": "box", "size": [2.0, 0.5], "angle": 40}, [1, 1]).mass_properties(3.0)
    assert np.isclose(m, 3.0) and np.allclose(c, [1, 1]) and np.isclose(I[0, 0], 3.0 * (4 + 0.25) / 12)
    square = _shape(2, {"type": "polygon", "vertices": [[0, 0], [2, 0], [2, 0.5], [0, 0.5]]}, None)
    m2, c2, I2 = square.mass_properties(3.0)
    assert np.isclose(m2, m) and np.allclose(c2, [1, 0.25]) and np.isclose(I2[0, 0], I[0, 0])
    R = [[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]]
    box = _shape(3, {"type": "box", "size": [1.0, 2.0, 3.0], "rotation": R}, [1, 2, 3])
    m, c, I = box.mass_properties(2.0)
    body = np.diag([4 + 9, 1 + 9, 1 + 4]) * 12.0 / 12
    assert np.isclose(m, 12.0) and np.allclose(I, np.asarray(R) @ body @ np.asarray(R).T)
    mesh = _shape(3, {"type": "mesh", "vertices": box.vertices.tolist(), "faces": box.faces.tolist()}, None)
    mm, cm, Im = mesh.mass_properties(2.0)
    assert np.isclose(mm, m) and np.allclose(cm, [1, 2, 3]) and np.allclose(Im, I)
    cyl = _shape(3, {"type": "cylinder", "radius": 0.5, "height": 2.0, "axis": [0, 0, 1]}, [0, 0, 0])
    m, _, I = cyl.mass_properties(1.0)
    assert np.isclose(m, math.pi * 0.5) and np.allclose(np.diag(I), [m * (0.75 + 4) / 12] * 2 + [m * 0.125])
    disc = afc_jax.parse_scene({"dim": 2, "objects": [{"position": [0, 0], "radius": 2.0, "density": 0.5}]})
    assert np.isclose(disc.masses[0], 2 * math.pi) and np.isclose(disc.inertias[0, 0, 0], 2 * math.pi * 2)


def _books(mu=0.5, contacts="auto"):
    return json.loads((ROOT / "examples" / "books_on_a_shelf.json").read_text()) | (
        {} if contacts == "auto" else {"object_contacts": contacts}
    )


def test_automatic_contacts_equal_the_hand_written_ones():
    hand = [
        {"objects": [0, 1], "point": [0.5, 1.5], "normal": [-1, 0], "mu": 0.5},
        {"objects": [0, 1], "point": [0.5, -1.5], "normal": [-1, 0], "mu": 0.5},
        {"objects": [1, 2], "point": [1.5, 1.5], "normal": [-1, 0], "mu": 0.5},
        {"objects": [1, 2], "point": [1.5, -1.5], "normal": [-1, 0], "mu": 0.5},
    ]
    auto = afc_jax.parse_scene(_books())
    manual = _books(contacts=hand)
    manual.pop("contact_mu")
    manual = afc_jax.parse_scene(manual)
    got = sorted(map(tuple, np.round(np.c_[auto.contact_objects, auto.contact_points, auto.contact_normals], 9)))
    want = sorted(map(tuple, np.round(np.c_[manual.contact_objects, manual.contact_points, manual.contact_normals], 9)))
    assert got == want
    assert afc_jax.check(auto) == afc_jax.check(manual)
    # 3D: the stacked boxes' face patch is the upper box's bottom face (4 corners)
    stacked = json.loads((ROOT / "examples" / "stacked_boxes.json").read_text())
    s = afc_jax.parse_scene(stacked)
    corners = sorted(map(tuple, np.round(s.contact_points, 9)))
    assert corners == sorted((x, y, 0.5) for x in (-0.5, 0.5) for y in (-0.5, 0.5))
    assert np.allclose(s.contact_normals, [0, 0, -1]) and (s.contact_objects == [0, 1]).all()
    hand3 = copy.deepcopy(stacked)
    hand3.pop("contact_mu")
    hand3["object_contacts"] = [{"objects": [0, 1], "point": list(p), "normal": [0, 0, -1], "mu": 0.5} for p in corners]
    assert key_ours(afc_jax.check(hand3)) == key_ours(afc_jax.check(stacked))


def test_a_hexagonal_mesh_face_gives_the_six_corners_and_a_cylinder_one_patch():
    nut = afc_jax.io.load_scenes(ROOT / "examples" / "hex_nut_on_box.json")[0]
    assert nut.r == 6 and np.allclose(np.linalg.norm(nut.contact_points[:, :2], axis=1), 0.3, atol=1e-9)
    cyl = afc_jax.parse_scene(json.loads((ROOT / "examples" / "cylinder_on_box.json").read_text()))
    assert cyl.r >= 3 and np.allclose(cyl.contact_points[:, 2], 0.25)
    assert np.allclose(np.linalg.norm(cyl.contact_points[:, :2], axis=1), 0.3, atol=1e-9)


def _rot2(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def random_box_row(rng, m: int, n: int) -> dict:
    """m 2D boxes of random sizes side by side on a line (bottoms level), n fingers by random rays."""
    widths, heights = rng.uniform(0.5, 2.0, m), rng.uniform(0.5, 3.0, m)
    x = np.concatenate([[0.0], np.cumsum(widths)])
    objs = [
        {
            "shape": {"type": "box", "size": [float(widths[i]), float(heights[i])]},
            "position": [float(x[i] + widths[i] / 2), float(heights[i] / 2)],
            "density": 1.0,
        }
        for i in range(m)
    ]
    mu = float(rng.choice([0.2, 0.5, 1.0]))
    fingers = [{"object": int(rng.integers(m)), "direction": rng.normal(size=2).tolist(), "mu": mu} for _ in range(n)]
    return {"dim": 2, "objects": objs, "object_contacts": "auto", "contact_mu": mu, "fingers": fingers}


def random_stack(rng, m: int, n: int) -> dict:
    """m 3D boxes (or a cylinder on top) stacked with random sizes and offsets, n fingers by random rays."""
    objs, z = [], 0.0
    for i in range(m):
        a, b, c = rng.uniform(0.6, 1.5, 3)
        off = rng.uniform(-0.2, 0.2, 2) if i else np.zeros(2)
        if i == m - 1 and rng.random() < 0.4:
            shape = {"type": "cylinder", "radius": float(min(a, b) / 2), "height": float(c)}
        else:
            shape = {"type": "box", "size": [float(a), float(b), float(c)]}
        objs.append({"shape": shape, "position": [float(off[0]), float(off[1]), z + c / 2], "density": 1.0})
        z += c
    mu = float(rng.choice([0.3, 0.6, 1.0]))
    fingers = [{"object": int(rng.integers(m)), "direction": rng.normal(size=3).tolist(), "mu": mu} for _ in range(n)]
    return {
        "dim": 3,
        "friction_edges": 6,
        "objects": objs,
        "object_contacts": "auto",
        "contact_mu": mu,
        "fingers": fingers,
    }


@pytest.mark.slow
def test_shape_scenes_agree_with_the_highs_oracle():
    rng = np.random.default_rng(7)
    scenes = [random_box_row(rng, int(rng.integers(1, 4)), int(rng.integers(2, 7))) for _ in range(60)]
    scenes += [random_stack(rng, int(rng.integers(1, 3)), int(rng.integers(3, 9))) for _ in range(40)]
    parsed = [afc_jax.parse_scene(s) for s in scenes]
    reps = afc_jax.analyse(parsed)
    holds = 0
    for s, rep in zip(parsed, reps):
        ref = oracle(s.to_json())
        assert key_ours(rep) == key_ref(ref), s.to_json()
        holds += ref["first_kind"] + ref["second_kind"]
    assert holds >= 20  # the family is not trivially all-fail


def test_a_rotated_and_moved_box_scene_keeps_its_verdicts():
    rng = np.random.default_rng(3)
    base = _books()
    a, shift = 0.7, np.array([5.0, -3.0])
    R = _rot2(a)
    moved = copy.deepcopy(base)
    for o in moved["objects"]:
        o["position"] = (R @ o["position"] + shift).tolist()
        o["shape"]["angle"] = math.degrees(a)
    for f in moved["fingers"]:
        f["direction"] = (R @ f["direction"]).tolist()
    r0, r1 = afc_jax.check(base), afc_jax.check(moved)
    assert key_ours(r0) == key_ours(r1)  # Q uses the frame's axes (docs/model.md): only verdicts are compared
    shifted = copy.deepcopy(base)
    for o in shifted["objects"]:
        o["position"] = (np.asarray(o["position"]) + shift).tolist()
    r2 = afc_jax.check(shifted)  # a translation changes nothing, Q included (to rounding)
    assert key_ours(r2) == key_ours(r0)
    for kind in ("first_kind", "second_kind"):
        assert r2[kind]["quality"] == pytest.approx(r0[kind]["quality"], rel=1e-9)
    stack = random_stack(rng, 2, 6)
    Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    Q = Q if np.linalg.det(Q) > 0 else -Q
    moved = copy.deepcopy(stack)
    for o in moved["objects"]:
        o["position"] = (Q @ o["position"] + 1.0).tolist()
        if o["shape"]["type"] == "box":
            o["shape"]["rotation"] = Q.tolist()
        else:
            o["shape"]["axis"] = (Q @ [0, 0, 1]).tolist()
    for f in moved["fingers"]:
        f["direction"] = (Q @ f["direction"]).tolist()
    r0, r1 = afc_jax.check(stack), afc_jax.check(moved)
    assert key_ours(r0) == key_ours(r1)


OVERHANG = {  # a cylinder standing on a box, overhanging two of its edges (found by a random search)
    "dim": 3, "friction_edges": 6, "object_contacts": "auto", "contact_mu": 1.0,
    "objects": [
        {"shape": {"type": "box", "size": [0.9015557629485442, 0.701979871231052, 1.0137396142393484]},
         "position": [0.0, 0.0, 0.5068698071196742], "density": 1.0},
        {"shape": {"type": "cylinder", "radius": 0.3606019760080116, "height": 1.4350335053162007},
         "position": [-0.14729605573764754, 0.12847900674686125, 1.7312563668974488], "density": 1.0},
    ],
    "fingers": [{"object": o, "direction": d, "mu": 1.0} for o, d in [
        (1, [0.129, 1.539, 1.853]), (0, [1.202, 1.536, 1.250]), (0, [-1.267, -0.514, 0.237]),
        (0, [0.391, 1.347, -1.848]), (0, [0.270, -0.677, -0.137]), (1, [1.010, 0.472, -0.121]),
        (0, [-0.118, 0.949, -0.094]),
    ]],
}  # fmt: skip


def _move(scene, s, k, shift, Q):
    """``scene`` in other units (lengths x s, masses x k), turned by Q and moved by shift."""
    out = copy.deepcopy(scene)
    for o in out["objects"]:
        o["position"] = (s * Q @ o["position"] + shift).tolist()
        o["density"] *= k / s**3
        sh = o["shape"]
        if sh["type"] == "box":
            sh["size"] = [s * v for v in sh["size"]]
            sh["rotation"] = Q.tolist()
        else:
            sh["radius"], sh["height"], sh["axis"] = s * sh["radius"], s * sh["height"], (Q @ [0, 0, 1]).tolist()
    for f in out["fingers"]:
        f["direction"] = (Q @ f["direction"]).tolist()
    return out


def test_a_cylinder_on_a_face_gets_the_same_patch_in_any_units_place_and_frame():
    """The rim points of a standing cylinder are turned by the scene's geometry: MuJoCo's own (an inscribed
    square) turned with the units and the position, and this scene's verdicts with them (in 0.114 m and
    0.77 kg units, moved by 2.3 m, every verdict changed)."""
    base = afc_jax.parse_scene(OVERHANG)
    r0 = afc_jax.check(base)
    assert base.r == 8  # the octagon clipped by two box edges
    assert key_ours(r0) == key_ref(oracle(base.to_json())) == (True, (True, True), True)
    Q = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    Q = Q if np.linalg.det(Q) > 0 else -Q
    for s, k, shift, R in [(0.11352800927855458, 0.7718652309893792, [2.3] * 3, np.eye(3)), (1000.0, 1000.0,
                           [3000.0, -2000.0, 500.0], np.eye(3)), (0.0254, 0.4536, [0.1, 0.2, 0.3], Q)]:  # fmt: skip
        moved = afc_jax.parse_scene(_move(OVERHANG, s, k, np.asarray(shift), R))
        back = (moved.contact_points - shift) @ R / s
        gap = np.linalg.norm(back[:, None] - base.contact_points[None], axis=2)  # the same points, any order
        assert moved.r == base.r and gap.min(0).max() < 1e-9 and gap.min(1).max() < 1e-9
        r1 = afc_jax.check(moved)
        if R is Q:  # turned, the 6-edge pyramids keep the frame's convention (docs/model.md): the oracle judges
            assert key_ours(r1) == key_ref(oracle(moved.to_json()))
            continue
        assert key_ours(r1) == key_ours(r0)
        for kind in ("first_kind", "second_kind"):
            assert r1[kind]["quality_unitless"] == pytest.approx(r0[kind]["quality_unitless"], rel=1e-6)


def test_a_ray_through_a_corner_takes_the_same_face_in_any_units_and_place():
    """At a corner the first face is taken when the two hits agree to 1e-9 (relative), at a cylinder's rim
    the cap: before, rounding chose, and a 0.2 m square moved by 0.3 m put a finger through its top-left
    corner on the left face (a cylinder there, every rim finger on its side)."""

    def normals(s, shift, angle):
        box = {"shape": {"type": "box", "size": [2 * s, 2 * s], "angle": angle}, "position": [shift, shift]}
        R = np.array([[math.cos(math.radians(angle)), -math.sin(math.radians(angle))],
                      [math.sin(math.radians(angle)), math.cos(math.radians(angle))]])  # fmt: skip
        corners = ([1, 1], [-1, 1], [-1, -1], [1, -1])
        fingers = [{"object": 0, "direction": (R @ d).tolist(), "mu": 0.5} for d in corners]
        scene = afc_jax.parse_scene({"dim": 2, "objects": [dict(box, density=1.0)], "fingers": fingers})
        return np.round(scene.finger_normals @ R, 9).tolist()

    ref = normals(1.0, 0.0, 0.0)
    for s, shift, angle in [(0.1, 0.3, 0.0), (1e-3, 10.0, 0.0), (0.0254, -3.0, 0.0), (7.0, 1.0, 0.0), (1.0, 0.0, 30.0)]:
        assert normals(s, shift, angle) == ref, (s, shift, angle)
    for s, shift in [(1.0, 0.0), (0.1, 0.3), (1e-3, 10.0), (13.0, -5.0)]:  # through a cylinder's rim: the cap
        cyl = {"shape": {"type": "cylinder", "radius": 0.6 * s, "height": 1.6 * s}, "position": [shift, -shift, shift]}
        rim = ([0.6, 0, 0.8], [0, 0.6, -0.8], [-0.6, 0, 0.8], [0.3, 0.3 * 3**0.5, 0.8])
        fingers = [{"object": 0, "direction": d, "mu": 0.5} for d in rim]
        scene = afc_jax.parse_scene({"dim": 3, "objects": [dict(cyl, density=1.0)], "fingers": fingers})
        assert np.allclose(scene.finger_normals, [[0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, -1]]), (s, shift)


TURNED_STACK = {  # two boxes face to face; turned by TURN in 437 m units, MuJoCo found one contact, not four
    "dim": 3, "friction_edges": 6, "object_contacts": "auto", "contact_mu": 0.6,
    "objects": [
        {"shape": {"type": "box", "size": [1.0647, 1.0662, 1.1019]}, "position": [0.0, 0.0, 0.55095], "density": 1.0},
        {"shape": {"type": "box", "size": [1.3293, 1.2821, 0.7107]}, "position": [-0.1532, 0.0496, 1.45725],
         "density": 1.0},
    ],
    "fingers": [{"object": o, "direction": d, "mu": 0.6} for o, d in [
        (0, [-0.753, 0.998, -0.368]), (0, [0.730, 0.401, -0.037]), (0, [0.821, 0.473, 1.443]),
        (0, [1.013, 0.398, 0.327]), (1, [-1.544, 0.007, 0.388]),
    ]],
}  # fmt: skip
TURN = [[-0.8913809336790608, 0.3939289726171368, -0.2241874117925736],
        [-0.3840201282178708, -0.39363446638299354, 0.8352128159929697],
        [0.24076663431002204, 0.8305852583619476, 0.5021549127458985]]  # fmt: skip


def test_mujoco_sees_the_shapes_in_the_scenes_own_units():
    """MuJoCo's collision tolerances are absolute: the shapes go to it moved to their mean centre and scaled
    by a power of two near the scene's size, so a face contact keeps its four corners in any units."""
    Q = np.asarray(TURN)
    base = afc_jax.parse_scene(_move(TURNED_STACK, 1.0, 1.0, np.zeros(3), Q))
    assert base.r == 4
    r0 = afc_jax.check(base)
    for s, k, shift in [(437.32, 23.4, [-3.4, 5.5, 10.6]), (1000.0, 1.0, [0.0, 0.0, 0.0]), (1e-3, 1e-3, [2.0, 0, 0])]:
        moved = afc_jax.parse_scene(_move(TURNED_STACK, s, k, np.asarray(shift), Q))
        assert moved.r == 4, s
        got = sorted(map(tuple, np.round((moved.contact_points - shift) / s, 6)))
        assert got == sorted(map(tuple, np.round(base.contact_points, 6)))
        assert key_ours(afc_jax.check(moved)) == key_ours(r0)


def test_a_turned_mesh_on_a_box_keeps_its_four_corners():
    """A convex mesh resting on a box face, turned: MuJoCo's contact normal was 1.3 mrad off the face's, so
    the patch's far corners left the contact plane and only MuJoCo's 3 points were kept. The normal is now
    the face's own (found by a random search of turned mesh scenes in other units)."""
    data = json.loads((ROOT / "tests" / "data" / "mesh_on_box_turned.json").read_text())
    scene, Q = data["scene"], np.asarray(data["turn"])
    base = afc_jax.parse_scene(scene)
    assert base.r == 4
    ref = sorted(map(tuple, np.round(base.contact_points, 6)))
    for s, shift in [(1.0, np.zeros(3)), (731.3, np.array([-14.4, -13.6, -9.4]))]:
        moved = copy.deepcopy(scene)
        for o in moved["objects"]:
            sh = o["shape"]
            if sh["type"] == "mesh":
                sh["vertices"] = (s * np.asarray(sh["vertices"]) @ Q.T + shift).tolist()
            else:
                o["position"] = (s * Q @ o["position"] + shift).tolist()
                sh["size"], sh["rotation"] = [s * v for v in sh["size"]], Q.tolist()
        for f in moved["fingers"]:
            f["direction"] = (Q @ f["direction"]).tolist()
        m = afc_jax.parse_scene(moved)
        assert m.r == 4, s
        assert sorted(map(tuple, np.round(((m.contact_points - shift) / s) @ Q, 6))) == ref
        assert np.allclose(m.contact_normals @ Q, base.contact_normals[0], atol=1e-9)


BAD = [
    ({"type": "polygon", "vertices": [[0, 0], [0, 1], [1, 0]]}, "objects[0].shape.vertices", "clockwise"),
    (
        {"type": "polygon", "vertices": [[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]},
        "objects[0].shape.vertices",
        "not convex",
    ),
    ({"type": "polygon", "vertices": [[0, 0], [1, 0], [2, 0]]}, "objects[0].shape.vertices", "area is zero"),
    ({"type": "box", "size": [1, 0]}, "objects[0].shape.size[1]", "positive"),
    ({"type": "box", "size": [1, 2, 3]}, "objects[0].shape.size", "2 components"),
    ({"type": "sphere", "radius": 1}, "objects[0].shape.type", "disc, box, polygon"),
    ({"type": "disc", "radius": -1}, "objects[0].shape.radius", "positive"),
    ({"type": "disc", "radius": 1, "size": 2}, "objects[0].shape.size", "unknown field"),
]


@pytest.mark.parametrize("shape,field,text", BAD, ids=[b[2] for b in BAD])
def test_bad_2d_shapes_are_refused_naming_the_field(shape, field, text):
    scene = {"dim": 2, "objects": [{"position": [0.5, 0.5], "shape": shape, "density": 1}]}
    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene(scene)
    assert e.value.field == field and text in e.value.message


def test_bad_3d_shapes_and_fingers_are_refused_naming_the_field():
    def err(scene):
        with pytest.raises(afc_jax.SceneError) as e:
            afc_jax.parse_scene(scene)
        return e.value.field, e.value.message

    open_mesh = {
        "type": "mesh",
        "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2]],
    }
    f, msg = err({"dim": 3, "objects": [{"shape": open_mesh, "density": 1}]})
    assert f == "objects[0].shape" and "closed" in msg
    f, msg = err(
        {
            "dim": 3,
            "objects": [
                {
                    "shape": {"type": "box", "size": [1, 1, 1], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]},
                    "position": [0, 0, 0],
                    "density": 1,
                }
            ],
        }
    )
    assert f == "objects[0].shape.rotation" and "rotation" in msg
    f, msg = err(
        {
            "dim": 3,
            "objects": [
                {
                    "shape": {"type": "cylinder", "radius": 1, "height": 1, "axis": [0, 0, 0]},
                    "position": [0, 0, 0],
                    "density": 1,
                }
            ],
        }
    )
    assert f == "objects[0].shape.axis"
    box = {"shape": {"type": "box", "size": [1, 1, 1]}, "position": [0, 0, 0]}
    f, msg = err({"dim": 3, "objects": [{**box, "density": 1, "mass": 1}]})
    assert f == "objects[0].mass" and "either density" in msg
    f, msg = err({"dim": 3, "objects": [{**box, "radius": 1, "density": 1}]})
    assert f == "objects[0].radius"
    f, msg = err({"dim": 3, "objects": [{"shape": {"type": "box", "size": [1, 1, 1]}, "density": 1}]})
    assert f == "objects[0].position"
    # a mass centre outside the shape: rays from it cannot be cast
    f, msg = err(
        {"dim": 3, "objects": [{"shape": SHAPES[-1][1], "position": [2, 0, 0], "mass": 1, "inertia": [1, 1, 1]}]}
    )
    assert f == "objects[0].position" and "not inside" in msg
    scene = {"dim": 3, "objects": [{**box, "density": 1}], "fingers": [{"object": 0, "direction": [0, 0, 0], "mu": 1}]}
    f, msg = err(scene)
    assert f == "fingers[0].direction" and "zero" in msg
    scene["fingers"][0] = {"object": 0, "direction": [1, 0, 0], "point": [0.5, 0, 0], "mu": 1}
    assert err(scene)[0] == "fingers[0].point"
    scene = {
        "dim": 3,
        "objects": [{"position": [0, 0, 0], "mass": 1, "inertia": [1, 1, 1]}],
        "fingers": [{"object": 0, "direction": [1, 0, 0], "mu": 1}],
    }
    f, msg = err(scene)
    assert f == "fingers[0].direction" and "no shape" in msg


def test_a_ray_that_leaves_a_non_star_shaped_mesh_twice_is_refused():
    # a U-shaped prism (non-convex); its mass centre lies in the gap's mouth region of the U
    pts2 = [[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]]
    cap = [(0, 1, 4), (0, 4, 5), (1, 2, 3), (1, 3, 4), (0, 5, 6), (0, 6, 7)]  # counter-clockwise
    verts = [[x, y, 0.0] for x, y in pts2] + [[x, y, 1.0] for x, y in pts2]
    faces = [[a + 8, b + 8, c + 8] for a, b, c in cap] + [[a, c, b] for a, b, c in cap]
    for i in range(8):
        j = (i + 1) % 8
        faces += [[i, j, j + 8], [i, j + 8, i + 8]]
    scene = {
        "dim": 3,
        "objects": [
            {
                "shape": {"type": "mesh", "vertices": verts, "faces": faces},
                "position": [1.5, 0.5, 0.5],
                "mass": 1,
                "inertia": [1, 1, 1],
            }
        ],
        "fingers": [{"object": 0, "direction": [0.6, 1, 0], "mu": 1}],
    }
    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene(scene)
    assert e.value.field == "fingers[0].direction" and "star-shaped" in e.value.message


def test_automatic_contacts_refuse_overlaps_and_corner_to_corner_touches():
    def box(x, y, s=1.0):
        return {"shape": {"type": "box", "size": [s, s]}, "position": [x, y], "density": 1}

    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene({"dim": 2, "objects": [box(0, 0), box(0.9, 0)], "object_contacts": "auto"})
    assert e.value.field == "object_contacts" and "overlap" in e.value.message
    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene({"dim": 2, "objects": [box(0, 0), box(1, 1)], "object_contacts": "auto"})
    assert "corner to corner" in e.value.message
    s = afc_jax.parse_scene({"dim": 2, "objects": [box(0, 0), box(1 + 1e-3, 0)], "object_contacts": "auto"})
    assert s.r == 0  # a visible gap: no contact
    s = afc_jax.parse_scene(
        {"dim": 2, "objects": [box(0, 0), box(1 + 1e-3, 0)], "object_contacts": "auto", "contact_tolerance": 1e-3}
    )
    assert s.r == 2
    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene({"dim": 2, "objects": [box(0, 0)], "contact_mu": 0.3})
    assert e.value.field == "contact_mu"
    with pytest.raises(afc_jax.SceneError) as e:
        afc_jax.parse_scene(
            {"dim": 2, "objects": [box(0, 0), {"position": [2, 0], "mass": 1, "inertia": 1}], "object_contacts": "auto"}
        )
    assert e.value.field == "objects[1].shape"


def test_a_disc_on_a_box_and_discs_touching_get_one_contact_each():
    scene = {
        "dim": 2,
        "objects": [
            {"shape": {"type": "box", "size": [2, 1]}, "position": [0, 0], "density": 1},
            {"position": [0.3, 1.0], "radius": 0.5, "density": 1},
            {"position": [1.3, 1.0], "radius": 0.5, "density": 1},
        ],
        "object_contacts": "auto",
    }
    s = afc_jax.parse_scene(scene)
    got = {
        tuple(p): (tuple(o), tuple(np.round(n, 12)))
        for o, p, n in zip(s.contact_objects.tolist(), np.round(s.contact_points, 12).tolist(), s.contact_normals)
    }
    assert got[(0.3, 0.5)] == ((0, 1), (0.0, -1.0)) and got[(0.8, 1.0)] == ((1, 2), (-1.0, 0.0))
    assert s.r == 2  # disc 2 clears the box's corner (1, 0.5) by 0.083
    corner = {
        "dim": 2,
        "objects": [scene["objects"][0], {"position": [1.3, 0.9], "radius": 0.5, "density": 1}],
        "object_contacts": "auto",
    }
    s = afc_jax.parse_scene(corner)  # a disc resting on the box's corner: the normal is along the centre line
    assert s.r == 1 and np.allclose(s.contact_points[0], [1.0, 0.5]) and np.allclose(s.contact_normals[0], [-0.6, -0.8])


def test_a_disc_on_a_box_gets_its_contact_in_a_fresh_process():
    """In a process where nothing had imported shapely.ops, a disc touching a polygon raised AttributeError
    (the suite's other tests had imported it)."""
    scene = {
        "dim": 2,
        "objects": [
            {"shape": {"type": "box", "size": [2, 1]}, "position": [0, 0], "density": 1},
            {"position": [0.3, 1.0], "radius": 0.5, "density": 1},
        ],
        "object_contacts": "auto",
    }
    code = "import json, sys, afc_jax; print(afc_jax.parse_scene(json.loads(sys.argv[1])).contact_points.tolist())"
    p = subprocess.run([sys.executable, "-c", code, json.dumps(scene)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert np.allclose(json.loads(p.stdout), [[0.3, 0.5]])


def test_a_turned_box_or_polygon_far_from_the_origin_keeps_its_centre():
    """A 2D box's centre is its given position, and a polygon's centroid is summed about its own vertices: a
    2 mm box turned 37 degrees, 20 m from the origin, was refused (its corners' centroid differed from the
    position by more than 1e-9 of its size)."""
    c = np.array([19.045025135875, 4.303207084241])
    box = {"shape": {"type": "box", "size": [0.002, 0.001], "angle": 37.0}, "position": c.tolist(), "density": 1}
    s = afc_jax.parse_scene({"dim": 2, "objects": [box]})
    assert s.positions[0].tolist() == c.tolist()
    a = math.radians(37.0)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    corners = c + (np.array([[-2, -1], [2, -1], [2, 1], [-2, 1]]) * 0.0005) @ R.T
    poly = parse_shape({"type": "polygon", "vertices": corners.tolist()}, 2, None, "objects[0].shape")
    assert np.linalg.norm(poly.centre - c) < 1e-12 * 0.002
    assert poly.measure == pytest.approx(2e-6, rel=1e-9)
    s = afc_jax.parse_scene({"dim": 2, "objects": [dict(box, shape=poly.spec)]})  # the centroid as position
    assert np.linalg.norm(s.positions[0] - c) < 1e-12 * 0.002


def test_scene_to_json_round_trips_shapes():
    for name in ("books_on_a_shelf", "stacked_boxes", "cylinder_on_box", "hex_nut_on_box"):
        s = afc_jax.io.load_scenes(ROOT / "examples" / f"{name}.json")[0]
        again = afc_jax.parse_scene(json.loads(json.dumps(s.to_json())))
        assert again == s
        assert again.shapes is not None and [x.type for x in again.shapes] == [x.type for x in s.shapes]


def test_check_reads_mesh_files_relative_to_the_scene_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    from afc_jax.cli import main

    assert main(["check", str(ROOT / "examples" / "hex_nut_on_box.json")]) == 0
    assert "yes" in capsys.readouterr().out

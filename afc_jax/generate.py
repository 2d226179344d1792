"""Scene generators (JSON dicts in the scene format): the paper's Section 6 cases, lines of discs,
and random chains/trees of touching discs (2D) or spheres (3D) with random fingers.

Geometry: an object contact ``{"objects": [i, l]}`` has its normal pointing into object i; a finger's
normal points into its object (towards the centre for discs and spheres).
"""

from __future__ import annotations

import math

import numpy as np

UNIT_DISC = {"mass": 1.0, "inertia": 0.5, "radius": 1.0}  # the paper's unit discs (uniform: I = m r^2 / 2)


def rim(centre, radius, angle_deg: float) -> tuple[list[float], list[float]]:
    """Point on a disc's rim at ``angle_deg`` (counter-clockwise from +x) and the inward normal."""
    a = math.radians(angle_deg)
    u = [math.cos(a), math.sin(a)]
    return [centre[0] + radius * u[0], centre[1] + radius * u[1]], [-u[0], -u[1]]


def finger_on_disc(scene: dict, obj: int, angle_deg: float, mu: float = 1.0) -> dict:
    o = scene["objects"][obj]
    p, n = rim(o["position"], o["radius"], angle_deg)
    return {"object": obj, "point": p, "normal": n, "mu": mu}


def chain_of_discs(centres, mu: float = 1.0, disc: dict = UNIT_DISC) -> dict:
    """Discs at the given centres, consecutive ones touching (object contacts between neighbours)."""
    objs = [{"position": [float(c[0]), float(c[1])], **disc} for c in centres]
    contacts = []
    for i in range(len(objs) - 1):
        a, b = np.array(objs[i]["position"]), np.array(objs[i + 1]["position"])
        u = (b - a) / np.linalg.norm(b - a)
        p = a + objs[i]["radius"] * u
        contacts.append({"objects": [i, i + 1], "point": p.tolist(), "normal": (-u).tolist(), "mu": mu})
    return {"dim": 2, "objects": objs, "fingers": [], "object_contacts": contacts}


def line_of_discs(m: int, mu: float = 1.0) -> dict:
    """m unit discs in a line along x, centres 2 apart, starting at x = 0."""
    return chain_of_discs([(2.0 * i, 0.0) for i in range(m)], mu=mu)


def end_fingers(scene: dict, mu: float = 1.0) -> dict:
    """Two fingers at the ends of a chain, on the line of the end discs' centres, pushing inward."""
    objs = scene["objects"]
    first = np.array(objs[0]["position"]) - np.array(objs[1]["position"])
    last = np.array(objs[-1]["position"]) - np.array(objs[-2]["position"])
    a0 = math.degrees(math.atan2(first[1], first[0]))
    a1 = math.degrees(math.atan2(last[1], last[0]))
    scene["fingers"] = [finger_on_disc(scene, 0, a0, mu), finger_on_disc(scene, len(objs) - 1, a1, mu)]
    return scene


def paper_case(k: int) -> dict:
    """The paper's Section 6 examples (unit discs, mass 1, friction angle pi/4 i.e. mu = 1).

    1: our reconstruction of case 1: the chain of case 2 bent so that each outer disc sits 60 degrees
       below the centre disc; the two contact cones on the centre disc then hold no downward force.
    2: three discs in a line, two fingers at the ends pushing inward (first kind only).
    3: case 2 plus two fingers on the centre disc, top and bottom (Fig. 8: second kind).
    """
    if k == 1:
        s = math.sin(math.radians(60.0))
        c = math.cos(math.radians(60.0))
        return end_fingers(chain_of_discs([(-2 * c, -2 * s), (0.0, 0.0), (2 * c, -2 * s)]))
    if k == 2:
        return end_fingers(line_of_discs(3))
    if k == 3:
        scene = end_fingers(line_of_discs(3))
        scene["fingers"] += [finger_on_disc(scene, 1, 90.0), finger_on_disc(scene, 1, 270.0)]
        return scene
    raise ValueError(f"paper_case: k must be 1, 2 or 3, got {k}")


def _unit(rng, d):
    v = rng.normal(size=d)
    return v / np.linalg.norm(v)


def random_scene(
    rng: np.random.Generator,
    dim: int,
    m: int,
    n: int,
    *,
    mu: float | None = None,
    per_contact_mu: bool = False,
    friction_edges: int = 8,
    degenerate: bool = False,
) -> dict:
    """Random touching discs/spheres (a random tree: each new object touches an earlier one) and n fingers
    at random points of the rims, normals inward. ``degenerate`` snaps directions to the axes (collinear
    chains, antipodal and repeated fingers), which makes many programs degenerate or rank-deficient."""
    radius = rng.uniform(0.5, 1.5, size=m)
    mass = rng.uniform(0.5, 2.0, size=m)
    pos = np.zeros((m, dim))
    base_mu = float(rng.uniform(0.2, 1.2)) if mu is None else mu

    def direction():
        if degenerate:
            v = np.zeros(dim)
            v[rng.integers(dim)] = rng.choice([-1.0, 1.0])
            return v
        return _unit(rng, dim)

    def mu_value():
        return float(rng.uniform(0.1, 1.3)) if per_contact_mu else base_mu

    contacts = []
    for k in range(1, m):
        p = int(rng.integers(k))
        u = direction()
        pos[k] = pos[p] + (radius[p] + radius[k]) * u
        contacts.append(
            {"objects": [p, k], "point": (pos[p] + radius[p] * u).tolist(), "normal": (-u).tolist(), "mu": mu_value()}
        )
    fingers = []
    for _ in range(n):
        i = int(rng.integers(m))
        if degenerate and fingers and rng.random() < 0.3:
            f = dict(fingers[int(rng.integers(len(fingers)))])  # a repeated or antipodal finger
            if rng.random() < 0.5:
                i = f["object"]
                u = -np.asarray(f["normal"])
                u = -u if rng.random() < 0.5 else u
                f = {"object": i, "point": (pos[i] + radius[i] * u).tolist(), "normal": (-u).tolist(), "mu": f["mu"]}
            fingers.append(f)
            continue
        u = direction()
        fingers.append(
            {"object": i, "point": (pos[i] + radius[i] * u).tolist(), "normal": (-u).tolist(), "mu": mu_value()}
        )
    objs = []
    for i in range(m):
        if dim == 2:
            inertia = 0.5 * mass[i] * radius[i] ** 2
        else:
            inertia = [0.4 * mass[i] * radius[i] ** 2] * 3
        objs.append(
            {"position": pos[i].tolist(), "mass": float(mass[i]), "inertia": inertia, "radius": float(radius[i])}
        )
    scene = {"dim": dim, "objects": objs, "fingers": fingers, "object_contacts": contacts}
    if dim == 3:
        scene["friction_edges"] = friction_edges
    return scene


def random_scenes(
    count: int,
    seed: int = 0,
    *,
    dims=(2, 3),
    m_range=(1, 4),
    degenerate_fraction: float = 0.2,
    per_contact_mu_fraction: float = 0.3,
) -> list[dict]:
    """A reproducible mix of random scenes: m uniform in ``m_range``, n uniform in 1..3m+2 (2D), 1..3m+3 (3D)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        dim = int(rng.choice(dims))
        m = int(rng.integers(m_range[0], m_range[1] + 1))
        n = int(rng.integers(1, (3 * m + 3 if dim == 2 else 3 * m + 4)))
        out.append(
            random_scene(
                rng,
                dim,
                m,
                n,
                degenerate=bool(rng.random() < degenerate_fraction),
                per_contact_mu=bool(rng.random() < per_contact_mu_fraction),
            )
        )
    return out


def scale_mu(scene: dict, factor: float) -> dict:
    """A copy of a scene with every mu multiplied by ``factor``."""
    out = dict(scene)
    out["fingers"] = [{**f, "mu": f["mu"] * factor} for f in scene.get("fingers", [])]
    out["object_contacts"] = [{**c, "mu": c["mu"] * factor} for c in scene.get("object_contacts", [])]
    return out

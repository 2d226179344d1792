"""``"object_contacts": "auto"``: object-object contacts from the shapes (host side).

Objects whose surfaces are within ``tolerance`` of each other touch. A contact patch becomes point contacts
at its corners: two points for a shared 2D edge, the corners MuJoCo's collision reports for 3D faces (the
overlap polygon's vertices for box faces), eight rim points for a cylinder standing on a face (an inscribed
octagon turned by the scene's own geometry), one point for curved contacts. 2D uses shapely, 3D MuJoCo's
collision (meshes by their convex hulls; the shapes moved and scaled into the scene's own units first, as
MuJoCo's tolerances are absolute); both come with ``pip install 'afc-jax[shapes]'``. Overlaps deeper than
the tolerance are errors.

Each contact is ``(a, b, point, normal)`` with a < b and the normal pointing into object a.
"""

from __future__ import annotations

import numpy as np

from ._shapes import FACETS, ROUND, Shape
from ._validate import SceneError

FIELD = "object_contacts"


def scene_size(shapes) -> float:
    """Diagonal of the box around every shape."""
    pts = []
    for s in shapes:
        if s.vertices is not None:
            pts.append(s.vertices)
        pts.append(np.stack([s.centre - s.radius - s.half_height, s.centre + s.radius + s.half_height]))
    pts = np.concatenate(pts)
    return float(np.linalg.norm(pts.max(0) - pts.min(0)))


def auto_contacts(shapes: list[Shape], dim: int, tolerance: float) -> list[tuple]:
    """Contacts of every touching pair (see the module's docstring); ``tolerance`` is a length."""
    return _contacts_2d(shapes, tolerance) if dim == 2 else _contacts_3d(shapes, tolerance)


def _overlap(a: int, b: int, depth: float) -> SceneError:
    return SceneError(
        FIELD,
        f"objects {a} and {b} overlap (by about {depth:.3g}): with automatic contacts the shapes must touch "
        "without penetrating; move them apart or raise contact_tolerance",
    )


# -------------------------------------------------------------------------------------------- 2D


def _contacts_2d(shapes, tol) -> list[tuple]:
    try:
        from shapely.geometry import Point, Polygon
        from shapely.ops import nearest_points
    except ImportError:
        raise SceneError(FIELD, "automatic contacts in 2D need shapely: pip install 'afc-jax[shapes]'") from None
    geoms = [None if s.kind == ROUND else Polygon(s.vertices) for s in shapes]
    out = []
    for a in range(len(shapes)):
        for b in range(a + 1, len(shapes)):
            A, B = shapes[a], shapes[b]
            if A.kind == ROUND and B.kind == ROUND:
                v = B.centre - A.centre
                gap = float(np.linalg.norm(v)) - A.radius - B.radius
                if gap < -tol:
                    raise _overlap(a, b, -gap)
                if gap <= tol:
                    u = v / np.linalg.norm(v)
                    out.append((a, b, A.centre + (A.radius + gap / 2) * u, -u))
                continue
            if A.kind == ROUND or B.kind == ROUND:
                disc, poly, P = (A, B, geoms[b]) if A.kind == ROUND else (B, A, geoms[a])
                c = Point(disc.centre)
                inside = P.contains(c)
                gap = (-1 if inside else 1) * P.exterior.distance(c) - disc.radius
                if gap < -tol:
                    raise _overlap(a, b, -gap)
                if gap <= tol:
                    q = np.array(nearest_points(P.exterior, c)[0].coords[0])
                    towards_disc = (disc.centre - q) / np.linalg.norm(disc.centre - q)
                    out.append((a, b, q, towards_disc if A is disc else -towards_disc))
                continue
            PA, PB = geoms[a], geoms[b]
            if PA.distance(PB) > tol:
                continue
            depth = PA.intersection(PB).area / max(PA.length, PB.length)
            if depth > tol:
                raise _overlap(a, b, depth)
            near_b = PB.exterior.intersection(PA.buffer(tol))
            near_a = PA.exterior.intersection(PB.buffer(tol))
            pts = np.array([xy for g in (near_a, near_b) for xy in _coords(g)])
            q = pts.mean(0)
            n = _edge_normal(A, q, tol)
            if n is not None:
                n = -n
            else:
                n = _edge_normal(B, q, tol)
            if n is None:
                raise SceneError(
                    FIELD,
                    f"objects {a} and {b} touch corner to corner, where the contact normal is undefined: "
                    "list the object contacts by hand",
                )
            t = np.array([-n[1], n[0]])
            lo = max(min(_coords(g) @ t) for g in (near_a, near_b))
            hi = min(max(_coords(g) @ t) for g in (near_a, near_b))
            base = q - (q @ t) * t
            ends = [lo, hi] if hi - lo > 2 * tol else [(lo + hi) / 2]
            out.extend((a, b, base + s * t, n) for s in ends)
    return out


def _coords(g) -> np.ndarray:
    """All vertex coordinates of a shapely geometry (any type) as (k, 2)."""
    import shapely

    return np.asarray(shapely.get_coordinates(g), float).reshape(-1, 2)


def _edge_normal(s: Shape, q, tol) -> np.ndarray | None:
    """Outward unit normal of the polygon's edge that passes within ``tol`` of ``q`` away from its ends."""
    v = s.vertices
    for k in range(len(v)):
        p0, p1 = v[k], v[(k + 1) % len(v)]
        e = p1 - p0
        L = float(np.linalg.norm(e))
        along = float((q - p0) @ e) / L
        off = abs(float(e[0] * (q - p0)[1] - e[1] * (q - p0)[0])) / L
        if off <= tol and tol < along < L - tol:
            return np.array([e[1], -e[0]]) / L
    return None


# -------------------------------------------------------------------------------------------- 3D


def _frame_of(shapes) -> tuple[np.ndarray, float]:
    """Origin and length unit (a power of two near the scene's size) in which MuJoCo sees the shapes, so
    that its collision, whose tolerances are absolute, finds the same contacts in any units and place."""
    origin = np.mean([s.centre for s in shapes], axis=0)
    return origin, 2.0 ** round(np.log2(max(scene_size(shapes), 1e-300)))


def _mjcf(shapes, tol, origin, unit) -> str:
    """MJCF of the shapes in the frame (origin, unit) of ``_frame_of``; ``tol`` in the scene's units."""
    assets, bodies = [], []
    for i, s in enumerate(shapes):
        common = f'margin="{2 * tol / unit!r}"'
        if s.type == "box":
            half = 0.5 * np.asarray(s.spec["size"], float) / unit
            q = _quat_of(np.asarray(s.spec["rotation"], float))
            geom = f'<geom type="box" size="{_fmt(half)}" quat="{_fmt(q)}" {common}/>'
        elif s.type == "sphere":
            geom = f'<geom type="sphere" size="{s.radius / unit!r}" {common}/>'
        elif s.type == "cylinder":
            q = _quat_z_to(s.axis)
            size = f"{s.radius / unit!r} {s.half_height / unit!r}"
            geom = f'<geom type="cylinder" size="{size}" quat="{_fmt(q)}" {common}/>'
        else:
            verts = (s.vertices - s.centre) / unit
            faces = s.faces
            assets.append(f'<mesh name="m{i}" vertex="{_fmt(verts.ravel())}" face="{_fmt(faces.ravel())}"/>')
            geom = f'<geom type="mesh" mesh="m{i}" {common}/>'
        bodies.append(f'<body pos="{_fmt((s.centre - origin) / unit)}"><freejoint/>{geom}</body>')
    return (
        '<mujoco><option><flag multiccd="enable" gravity="disable"/></option>'
        f"<asset>{''.join(assets)}</asset><worldbody>{''.join(bodies)}</worldbody></mujoco>"
    )


def _fmt(x) -> str:
    return " ".join(repr(float(v)) if not isinstance(v, (int, np.integer)) else str(int(v)) for v in np.ravel(x))


def _quat_of(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).ravel())
    return q


def _quat_z_to(a) -> np.ndarray:
    """Unit quaternion (w, x, y, z) turning +z onto the unit vector ``a``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ a)
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, a)
    q = np.array([1 + c, *axis])
    return q / np.linalg.norm(q)


def _contacts_3d(shapes, tol) -> list[tuple]:
    try:
        import mujoco
    except ImportError:
        raise SceneError(FIELD, "automatic contacts in 3D need mujoco: pip install 'afc-jax[shapes]'") from None
    origin, unit = _frame_of(shapes)
    try:
        model = mujoco.MjModel.from_xml_string(_mjcf(shapes, tol, origin, unit))
    except ValueError as e:
        raise SceneError(FIELD, f"MuJoCo could not build the shapes' collision model: {e}") from None
    model.opt.ccd_tolerance = min(model.opt.ccd_tolerance, 1e-3 * tol / unit)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs: dict[tuple[int, int], list] = {}
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        dist = float(c.dist) * unit
        if dist < -tol:
            raise _overlap(min(g1, g2), max(g1, g2), -dist)
        if dist > tol:
            continue
        n12 = np.array(c.frame[:3], float)  # from geom 1 towards geom 2
        a, b, n = (g1, g2, -n12) if g1 < g2 else (g2, g1, n12)
        pairs.setdefault((a, b), []).append((origin + unit * np.array(c.pos, float), n / np.linalg.norm(n)))
    out = []
    for (a, b), found in pairs.items():
        n = np.mean([x[1] for x in found], axis=0)
        n = _face_normal(shapes[a], shapes[b], n / np.linalg.norm(n), np.mean([x[0] for x in found], axis=0), tol)
        flat = len(found) > 1 or any(_end_on(shapes[k], n, found[0][0], tol) for k in (a, b))
        pts = _patch(shapes[a], shapes[b], np.array([x[0] for x in found]), n, tol) if flat else None
        if pts is None:
            pts, normals = [x[0] for x in found], [x[1] for x in found]
        else:
            normals = [n] * len(pts)
        for p, nn in zip(pts, normals):
            if not any(x[0] == a and x[1] == b and np.linalg.norm(x[2] - p) <= tol for x in out):
                out.append((a, b, np.asarray(p, float), nn))
    return out


def _face_normal(A: Shape, B: Shape, n: np.ndarray, c: np.ndarray, tol: float) -> np.ndarray:
    """The exact normal (into A) of a face of A or B that lies in the contact plane (through ``c``, within
    ``tol``, and within 14 mrad of MuJoCo's normal ``n``), else ``n``. MuJoCo's normal of a turned mesh on
    a box was 1.3 mrad off, enough that the patch's far corners left the plane (3 contacts, not 4)."""
    best, cos = n, 1 - 1e-4
    for X, sign in ((A, -1.0), (B, 1.0)):  # A's outward normal there is -n, B's is n
        for row in X.planes():
            m = sign * row[:-1]
            if float(m @ n) > cos and abs(float(row[:-1] @ c - row[-1])) <= tol:
                best, cos = m / np.linalg.norm(m), float(m @ n)
    return best


def _patch(A: Shape, B: Shape, pts: np.ndarray, n: np.ndarray, tol: float):
    """The corners of a flat contact patch (a face or an edge on a face): the intersection, in the contact
    plane, of the two objects' features within ``tol`` of that plane (polyhedra: their vertices there;
    a cylinder's end disc in that plane: its rim octagon, ``_rim``; otherwise MuJoCo's points). None where
    the patch is not flat or the intersection fails."""
    from shapely.geometry import MultiPoint

    c = pts.mean(0)
    e1 = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    if np.any(np.abs((pts - c) @ n) > tol):
        return None
    hulls = []
    for X, Y in ((A, B), (B, A)):
        if X.kind == FACETS:
            near = X.vertices[np.abs((X.vertices - c) @ n) <= tol]
            if not len(near):
                return None
        elif _end_on(X, n, c, tol):
            near = _rim(X, Y, n, c, tol, e1)
        else:
            near = pts
        hulls.append(MultiPoint([tuple(x) for x in np.stack([(near - c) @ e1, (near - c) @ e2], 1)]).convex_hull)
    inter = hulls[0].intersection(hulls[1])
    if inter.is_empty:
        return None
    xy = _coords(inter.convex_hull.exterior if inter.geom_type == "Polygon" else inter)
    keep = []
    for x in xy:
        if all(np.linalg.norm(x - k) > tol for k in keep):
            keep.append(x)
    return [c + x * e1 + y * e2 for x, y in keep]


RIM_POINTS = 8  # a cylinder's end disc in a flat contact: an inscribed regular octagon (90% of its area)


def _end_centre(X: Shape, c: np.ndarray) -> np.ndarray:
    """The centre of cylinder ``X``'s end disc on the side of the point ``c``."""
    return X.centre + X.axis * X.half_height * np.sign(float(X.axis @ (c - X.centre)))


def _end_on(X: Shape, n: np.ndarray, c: np.ndarray, tol: float) -> bool:
    """Whether ``X`` is a cylinder whose end disc lies in the contact plane through ``c`` with normal ``n``."""
    if X.type != "cylinder" or abs(float(X.axis @ n)) < 1 - 1e-9:
        return False
    return abs(float((_end_centre(X, c) - c) @ n)) <= tol


def _rim(X: Shape, Y: Shape, n: np.ndarray, c: np.ndarray, tol: float, e1: np.ndarray) -> np.ndarray:
    """``RIM_POINTS`` points on the rim of cylinder ``X``'s end disc in the contact plane, turned by the
    scene's own geometry (so that they move with the scene, whatever its units, position or frame): the
    first of the longest edges of ``Y``'s face there (in ``Y``'s vertex order), else the direction
    between the two objects' centres. MuJoCo's own rim points turned with the world frame and the
    units, and with them the verdicts. Coaxial cylinders give no direction: ``e1`` (the contact plane's
    axis from the frame's) is used."""
    ref = None
    if Y.kind == FACETS:
        idx = [int(i) for i in np.flatnonzero(np.abs((Y.vertices - c) @ n) <= tol)]
        edges = [(i, j) for i in idx for j in idx if i < j and _is_edge(Y.vertices, i, j, idx, n)]
        if edges:
            length = [float(np.linalg.norm(Y.vertices[j] - Y.vertices[i])) for i, j in edges]
            i, j = edges[next(k for k, v in enumerate(length) if v >= max(length) * (1 - 1e-6))]
            ref = Y.vertices[j] - Y.vertices[i]
    if ref is None:
        ref = Y.centre - X.centre
    ref = ref - (ref @ n) * n
    u = ref / np.linalg.norm(ref) if np.linalg.norm(ref) > 1e-9 * max(X.radius, tol) else e1
    v = np.cross(n, u)
    t = 2 * np.pi * np.arange(RIM_POINTS) / RIM_POINTS
    return _end_centre(X, c) + X.radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)


def _is_edge(V: np.ndarray, i: int, j: int, face: list[int], n: np.ndarray) -> bool:
    """Whether vertices i and j (of the vertices ``face`` of one planar face with normal ``n``) bound that
    face: no vertex of it lies off the line through them on both sides."""
    d = np.cross(n, V[j] - V[i])
    side = (V[face] - V[i]) @ d
    scale = float(np.linalg.norm(d)) * max(float(np.max(np.linalg.norm(V[face] - V[i], axis=1))), 1e-300)
    return not (np.any(side > 1e-9 * scale) and np.any(side < -1e-9 * scale))

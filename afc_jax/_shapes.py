"""Object shapes (``objects[i].shape``, see ``docs/model.md``): validation, mass properties from a density,
the point where a ray from the mass centre leaves the surface, 2D perimeter points, surface samples and the
padded arrays of :class:`afc_jax._surface.Surfaces`. Host side (numpy); triangle meshes need trimesh
(``pip install 'afc-jax[shapes]'``).

2D: ``disc`` (radius), ``box`` (size [w, h], angle in degrees, centred on ``position``), ``polygon``
(convex, counter-clockwise vertices, world frame). 3D: ``sphere``, ``box`` (size [a, b, c], rotation 3x3),
``cylinder`` (radius, height, axis), ``mesh`` (OBJ/STL ``file`` or ``vertices`` + ``faces``, world frame).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, dataclass, field, fields
from functools import cached_property
from pathlib import Path

import numpy as np

from . import _surface
from ._surface import CYLINDER, FACETS, ROUND
from ._validate import SceneError, _check_keys, _get, _list, _number, _show, _vector

SHAPE_KEYS = {
    2: {"disc": ("type", "radius"), "box": ("type", "size", "angle"), "polygon": ("type", "vertices")},
    3: {
        "sphere": ("type", "radius"),
        "box": ("type", "size", "rotation"),
        "cylinder": ("type", "radius", "height", "axis"),
        "mesh": ("type", "file", "vertices", "faces"),
    },
}
CENTRED = ("disc", "sphere", "box", "cylinder")  # placed by the object's position


@dataclass(frozen=True, eq=False)
class Shape:
    """One object's solid, world frame. ``kind``: ROUND, FACETS or CYLINDER (``afc_jax._surface``)."""

    type: str
    dim: int
    kind: int
    centre: np.ndarray  # centre of the disc/sphere/box/cylinder; centroid of a polygon or mesh
    spec: dict = field(repr=False)  # the shape as written back by Scene.to_json
    radius: float = 0.0
    axis: np.ndarray | None = None  # cylinder: unit axis
    half_height: float = 0.0
    vertices: np.ndarray | None = None  # polygon (V, 2) counter-clockwise; polyhedron (V, 3)
    faces: np.ndarray | None = None  # polyhedron (T, 3), outward
    measure: float = 0.0  # area (2D) or volume (3D)
    inertia_unit: np.ndarray | None = field(default=None, repr=False)  # about the centroid, density 1

    # --------------------------------------------------------------------------------- geometry
    @property
    def size(self) -> float:
        """A characteristic length: the radius of the disc/sphere of the same area/volume."""
        return (self.measure / math.pi) ** 0.5 if self.dim == 2 else (3 * self.measure / (4 * math.pi)) ** (1 / 3)

    def facets(self) -> np.ndarray:
        """Edges (T, 2, 2) counter-clockwise or outward triangles (T, 3, 3); empty for round and cylinder."""
        if self.kind != FACETS:
            return np.zeros((0, self.dim, self.dim))
        if self.dim == 2:
            return np.stack([self.vertices, np.roll(self.vertices, -1, axis=0)], axis=1)
        return self.vertices[self.faces]

    def planes(self) -> np.ndarray:
        """Half-planes ``n . x <= b`` (K, d + 1) of the convex hull (outward unit n)."""
        if self.kind != FACETS:
            return np.zeros((0, self.dim + 1))
        if self.dim == 2:
            e = np.roll(self.vertices, -1, axis=0) - self.vertices
            n = np.stack([e[:, 1], -e[:, 0]], axis=1)
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            return np.concatenate([n, (n * self.vertices).sum(1, keepdims=True)], axis=1)
        from scipy.spatial import ConvexHull

        eq = ConvexHull(self.vertices).equations  # n . x + c <= 0
        return np.unique(np.round(np.concatenate([eq[:, :3], -eq[:, 3:]], axis=1), 12), axis=0)

    def perimeter(self) -> tuple[np.ndarray, np.ndarray]:
        """2D polygons: closed vertex list (V + 1, 2) and cumulative arc length (V + 1,)."""
        if self.kind != FACETS or self.dim != 2:
            return np.zeros((2, self.dim)), np.array([0.0, 1.0])
        v = np.concatenate([self.vertices, self.vertices[:1]], axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(v, axis=0), axis=1))])
        return v, cum

    @cached_property
    def surface(self) -> _surface.Surfaces:
        """This shape alone as :class:`~afc_jax._surface.Surfaces` (numpy)."""
        return surfaces([self], self.dim)

    def inside_depth(self, p) -> float:
        """How far ``p`` lies inside (> 0) or outside (< 0) the solid (convex hull for meshes)."""
        return float(_surface.depth(self.surface, 0, np.asarray(p, float), xp=np))

    def ray(self, origin, direction, where: str) -> tuple[np.ndarray, np.ndarray]:
        """Where the ray from ``origin`` along ``direction`` leaves the surface, and the inward unit normal;
        SceneError (naming ``where``) when it misses or leaves more than once (not star-shaped)."""
        o = np.asarray(origin, float)
        u = np.asarray(direction, float)
        u = u / np.linalg.norm(u)
        if self.inside_depth(o) <= 0:
            raise SceneError(where, f"the ray starts at the mass centre {o.tolist()}, which is not inside the shape")
        if self.kind == FACETS:
            t, normals = _surface.ray_facets(self.facets(), np.ones(len(self.facets()), bool), o, u, xp=np)
            hits = np.sort(t[np.isfinite(t)])
            if not len(hits):
                raise SceneError(where, "the ray from the mass centre does not meet the object's surface")
            if hits[-1] - hits[0] > 1e-9 * self.size:
                raise SceneError(
                    where,
                    f"the ray from the mass centre along {u.round(6).tolist()} leaves the surface "
                    f"{_count(hits, self.size)} times (not star-shaped about its mass centre): give point and normal",
                )
            k = int(_surface.first_hit(t, xp=np))
            return o + t[k] * u, normals[k]
        return tuple(np.asarray(x) for x in _surface.ray_exit(self.surface, 0, o, u, xp=np))

    def sites(self, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``count`` surface samples spread by area (stratified, seeded): points (S, d), inward normals (S, d)."""
        rng = np.random.default_rng(seed)
        strata = (np.arange(count) + rng.random(count)) / count
        if self.dim == 2:
            pts = [_surface.perimeter_point(self.surface, 0, s, xp=np) for s in (np.arange(count) + 0.5) / count]
            return np.array([p for p, _ in pts]).reshape(-1, 2), np.array([n for _, n in pts]).reshape(-1, 2)
        if self.kind == ROUND:  # Fibonacci sphere
            k = np.arange(count) + 0.5
            z = 1 - 2 * k / count
            a = math.pi * (1 + 5**0.5) * k
            u = np.stack([np.sqrt(1 - z * z) * np.cos(a), np.sqrt(1 - z * z) * np.sin(a), z], axis=1)
            return self.centre + self.radius * u, -u
        if self.kind == CYLINDER:
            return _cylinder_sites(self, strata, rng)
        tri = self.facets()
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        cum = np.cumsum(area) / area.sum()
        f = np.minimum(np.searchsorted(cum, strata), len(tri) - 1)
        a, b = rng.random(count), rng.random(count)
        flip = a + b > 1
        a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
        t = tri[f]
        pts = t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])
        n = -np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        return pts, n / np.linalg.norm(n, axis=1, keepdims=True)

    def moved(self, shift) -> Shape:
        """The same shape translated by ``shift``."""
        shift = np.asarray(shift, float)
        spec = dict(self.spec)
        if self.type == "polygon":
            spec["vertices"] = (self.vertices + shift).tolist()
        elif self.type == "mesh":
            spec = {"type": "mesh", "vertices": (self.vertices + shift).tolist(), "faces": self.faces.tolist()}
        return Shape(
            self.type, self.dim, self.kind, self.centre + shift, spec, self.radius, self.axis, self.half_height,
            None if self.vertices is None else self.vertices + shift, self.faces, self.measure, self.inertia_unit,
        )  # fmt: skip

    def triangles(self, sections: int = 32) -> np.ndarray:
        """3D drawing: the surface as triangles (T, 3, 3) (round and cylinder tessellated)."""
        if self.kind == FACETS:
            return self.facets()
        a = np.linspace(0, 2 * np.pi, sections, endpoint=False)
        if self.kind == ROUND:
            el = np.linspace(-np.pi / 2, np.pi / 2, sections // 2 + 1)
            g = lambda i, j: self.centre + self.radius * np.array(  # noqa: E731
                [np.cos(el[j]) * np.cos(a[i % sections]), np.cos(el[j]) * np.sin(a[i % sections]), np.sin(el[j])]
            )
            quads = [
                (g(i, j), g(i + 1, j), g(i + 1, j + 1), g(i, j + 1))
                for i in range(sections)
                for j in range(len(el) - 1)
            ]
        else:
            e1, e2 = _frame(self.axis)
            ring = lambda s, i: self.centre + s * self.half_height * self.axis + self.radius * (  # noqa: E731
                np.cos(a[i % sections]) * e1 + np.sin(a[i % sections]) * e2
            )
            quads = [(ring(-1, i), ring(-1, i + 1), ring(1, i + 1), ring(1, i)) for i in range(sections)]
            for s in (-1, 1):
                c = self.centre + s * self.half_height * self.axis
                quads += [(c, ring(s, i), ring(s, i + 1), c) for i in range(sections)]
        return np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])

    def mass_properties(self, density: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Mass, centroid and inertia about the centroid (world frame, (1, 1) in 2D) of the uniform solid."""
        unit = self.inertia_unit
        if unit is None:  # disc / sphere
            r2 = self.radius * self.radius
            unit = self.measure * (np.array([[r2 / 2]]) if self.dim == 2 else np.eye(3) * 0.4 * r2)
        return density * self.measure, self.centre.copy(), density * unit


def _count(hits, size) -> int:
    return 1 + int(np.sum(np.diff(hits) > 1e-9 * size))


def _frame(axis) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to a right-handed orthonormal frame."""
    a = np.asarray(axis, float)
    t = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, t)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def _cylinder_sites(s: Shape, strata, rng):
    r, hh, a = s.radius, s.half_height, s.axis
    e1, e2 = _frame(a)
    side, cap = 2 * math.pi * r * 2 * hh, math.pi * r * r
    total = side + 2 * cap
    pts, nrm = [], []
    for x in strata:
        phi = 2 * math.pi * rng.random()
        if x < side / total:
            z = (2 * x * total / side - 1) * hh
            radial = math.cos(phi) * e1 + math.sin(phi) * e2
            pts.append(s.centre + z * a + r * radial)
            nrm.append(-radial)
        else:
            sign = 1.0 if x < (side + cap) / total else -1.0
            rho = r * math.sqrt(rng.random())
            pts.append(s.centre + sign * hh * a + rho * (math.cos(phi) * e1 + math.sin(phi) * e2))
            nrm.append(-sign * a)
    return np.array(pts), np.array(nrm)


# ------------------------------------------------------------------------------------------ parsing


def _polygon_props(v: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Area, centroid and polar second moment about the centroid (density 1) of a simple polygon (summed
    about the vertices' mean, so that a polygon far from the origin loses no digits)."""
    o = v.mean(0)
    v = v - o
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = cr.sum() / 2
    if area == 0:
        return 0.0, o, 0.0
    c = np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * area)
    w = v - c
    x, y = w[:, 0], w[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    J = (cr * (x * x + x * xn + xn * xn + y * y + y * yn + yn * yn)).sum() / 12
    return float(area), o + c, float(J)


def _polygon(v: np.ndarray, where: str, spec: dict, type_: str) -> Shape:
    if len(v) < 3:
        raise SceneError(where, f"a polygon needs at least 3 vertices, got {len(v)}")
    scale = float(np.max(np.abs(v - v.mean(0))))
    e = np.roll(v, -1, axis=0) - v
    if np.any(np.linalg.norm(e, axis=1) <= 1e-12 * max(scale, 1e-300)):
        k = int(np.argmin(np.linalg.norm(e, axis=1)))
        raise SceneError(where, f"vertices {k} and {(k + 1) % len(v)} coincide")
    area, c, J = _polygon_props(v)
    if not abs(area) > 1e-12 * scale * scale:
        raise SceneError(where, "is degenerate: its area is zero")
    if area < 0:
        raise SceneError(where, "the vertices run clockwise; list them counter-clockwise")
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    winding = np.sum(np.arctan2(turn, (e * np.roll(e, -1, 0)).sum(1)))
    if np.any(turn < -1e-12 * scale * scale) or abs(winding) > 2 * np.pi + 1e-6:
        k = int(np.argmin(turn))
        raise SceneError(where, f"the polygon is not convex (at vertex {(k + 1) % len(v)})")
    return Shape(type_, 2, FACETS, c, spec, vertices=v, measure=area, inertia_unit=np.array([[J]]))


def _rotation(x, where: str) -> np.ndarray:
    rows = _list(x, where)
    if len(rows) != 3:
        raise SceneError(where, f"must be a 3x3 rotation matrix, got {len(rows)} rows")
    R = np.array([_vector(r, 3, f"{where}[{k}]") for k, r in enumerate(rows)], float)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise SceneError(where, "must be a rotation matrix (orthonormal, determinant +1)")
    return R


def _box3(centre, size, R, spec) -> Shape:
    a, b, c = size
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    verts = centre + (signs * np.array(size) / 2) @ R.T
    faces = []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        for side in (-1, 1):
            quad = sorted(np.flatnonzero(signs[:, axis] == side), key=lambda k: math.atan2(signs[k, v], signs[k, u]))
            if side * np.cross(signs[quad[1]] - signs[quad[0]], signs[quad[2]] - signs[quad[0]])[axis] < 0:
                quad = quad[::-1]  # outward
            faces += [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
    I = np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * (a * b * c) / 12
    return Shape("box", 3, FACETS, np.asarray(centre, float), spec, vertices=verts, faces=np.array(faces),
                 measure=a * b * c, inertia_unit=R @ I @ R.T)  # fmt: skip


def _mesh(spec: dict, where: str, base_dir: Path | None) -> Shape:
    try:
        import trimesh
    except ImportError:
        raise SceneError(where, "mesh shapes need trimesh: pip install 'afc-jax[shapes]'") from None
    if "file" in spec:
        if "vertices" in spec or "faces" in spec:
            raise SceneError(where, "give either file or vertices and faces, not both")
        name = spec["file"]
        if not isinstance(name, str) or not name:
            raise SceneError(f"{where}.file", f"must be a file name, got {_show(name)}")
        path = Path(name) if Path(name).is_absolute() or base_dir is None else Path(base_dir) / name
        try:
            mesh = trimesh.load(str(path), force="mesh")
        except Exception as e:  # noqa: BLE001 (trimesh raises many kinds)
            raise SceneError(f"{where}.file", f"cannot read mesh {str(path)!r}: {e}") from None
    else:
        v = _list(_get(spec, "vertices", where), f"{where}.vertices")
        f = _list(_get(spec, "faces", where), f"{where}.faces")
        verts = np.array([_vector(p, 3, f"{where}.vertices[{k}]") for k, p in enumerate(v)], float).reshape(-1, 3)
        faces = []
        for k, tri in enumerate(f):
            tri = _list(tri, f"{where}.faces[{k}]")
            if len(tri) != 3 or not all(type(i) is int and 0 <= i < len(verts) for i in tri):
                n = len(verts) - 1
                raise SceneError(f"{where}.faces[{k}]", f"must be 3 vertex indices 0..{n}, got {_show(tri)}")
            faces.append(tri)
        mesh = trimesh.Trimesh(verts, np.array(faces, int).reshape(-1, 3), process=True)
    if len(mesh.faces) < 4 or not mesh.is_watertight:
        raise SceneError(where, "the mesh is not a closed surface (watertight): it has no inside")
    if not mesh.is_winding_consistent:
        raise SceneError(where, "the mesh's faces are not consistently oriented")
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.volume > 0:
        raise SceneError(where, "the mesh encloses no volume")
    verts, faces = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)
    out = {"type": "mesh", "vertices": verts.tolist(), "faces": faces.tolist()}
    unit = np.asarray(mesh.moment_inertia, float) / mesh.mass * mesh.volume  # density 1
    return Shape("mesh", 3, FACETS, np.asarray(mesh.center_mass, float), out, vertices=verts, faces=faces,
                 measure=float(mesh.volume), inertia_unit=unit)  # fmt: skip


def parse_shape(x, dim: int, position, where: str, base_dir: Path | None = None) -> Shape:
    """Validate ``objects[i].shape``; ``position`` (or None) centres the disc/sphere/box/cylinder."""
    if not isinstance(x, dict):
        raise SceneError(where, f"must be a JSON object with a type, got {_show(x)}")
    kinds = SHAPE_KEYS[dim]
    t = _get(x, "type", where)
    if t not in kinds:
        raise SceneError(f"{where}.type", f"must be one of {', '.join(kinds)} in {dim}D, got {_show(t)}")
    _check_keys(x, kinds[t], where)
    if t in CENTRED and position is None:
        raise SceneError(where.rsplit(".", 1)[0] + ".position", f"missing required field (a {t} is centred on it)")
    c = None if position is None else np.asarray(position, float)
    if t in ("disc", "sphere"):
        r = _number(_get(x, "radius", where), where, ".radius", positive=True)
        measure = math.pi * r * r if dim == 2 else 4 / 3 * math.pi * r**3
        I = np.array([[r * r / 2]]) if dim == 2 else np.eye(3) * 0.4 * r * r
        return Shape(t, dim, ROUND, c, {"type": t, "radius": r}, radius=r, measure=measure, inertia_unit=I * measure)
    if t == "polygon":
        v = _list(_get(x, "vertices", where), f"{where}.vertices")
        verts = np.array([_vector(p, 2, f"{where}.vertices[{k}]") for k, p in enumerate(v)], float).reshape(-1, 2)
        return _polygon(verts, f"{where}.vertices", {"type": "polygon", "vertices": verts.tolist()}, "polygon")
    if t == "box":
        size = _vector(_get(x, "size", where), dim, where, ".size")
        for k, s in enumerate(size):
            if not s > 0:
                raise SceneError(f"{where}.size[{k}]", f"a box's edge lengths must be positive, got {s}")
        if dim == 2:
            ang = _number(x.get("angle", 0.0), where, ".angle")
            a = math.radians(ang)
            R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            w, h = size
            corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
            spec = {"type": "box", "size": list(size), "angle": ang}
            box = _polygon(c + corners @ R.T, where, spec, "box")
            return dataclasses.replace(box, centre=c)  # the given centre exactly (the corners' centroid: to rounding)
        R = _rotation(x["rotation"], f"{where}.rotation") if "rotation" in x else np.eye(3)
        spec = {"type": "box", "size": list(size), "rotation": R.tolist()}
        return _box3(c, size, R, spec)
    if t == "cylinder":
        r = _number(_get(x, "radius", where), where, ".radius", positive=True)
        h = _number(_get(x, "height", where), where, ".height", positive=True)
        a = np.array(_vector(x.get("axis", [0.0, 0.0, 1.0]), 3, where, ".axis"))
        if not np.linalg.norm(a) > 0:
            raise SceneError(f"{where}.axis", "is a zero vector")
        a = a / np.linalg.norm(a)
        vol = math.pi * r * r * h
        Ip, Ia = vol * (3 * r * r + h * h) / 12, vol * r * r / 2
        spec = {"type": "cylinder", "radius": r, "height": h, "axis": a.tolist()}
        return Shape("cylinder", 3, CYLINDER, c, spec, radius=r, axis=a, half_height=h / 2, measure=vol,
                     inertia_unit=Ip * np.eye(3) + (Ia - Ip) * np.outer(a, a))  # fmt: skip
    return _mesh(x, where, base_dir)


def object_mass(o: dict, centre, shape: Shape | None, dim: int, where: str, parse_inertia):
    """(position, mass, inertia) of ``objects[i]`` (``centre``: its parsed position or None): given, or from
    ``density`` and the shape."""
    if "density" not in o:
        if shape is None and centre is None:
            raise SceneError(f"{where}.position", "missing required field")
        pos = centre if centre is not None else shape.centre.tolist()
        mass = _number(_get(o, "mass", where), where, ".mass", positive=True)
        return pos, mass, parse_inertia(_get(o, "inertia", where), dim, where + ".inertia")
    if shape is None:
        raise SceneError(f"{where}.density", "needs a shape (or a radius) to give the mass from")
    for k in ("mass", "inertia"):
        if k in o:
            raise SceneError(f"{where}.{k}", "give either density or mass and inertia, not both")
    rho = _number(o["density"], where, ".density", positive=True)
    mass, centroid, inertia = shape.mass_properties(rho)
    if centre is not None:
        p = np.asarray(centre, float)
        if np.linalg.norm(p - centroid) > 1e-9 * shape.size:
            raise SceneError(
                f"{where}.position",
                f"with a density the mass centre is the shape's centroid {centroid.round(9).tolist()}, "
                f"not {p.tolist()}: leave position out, or give mass and inertia",
            )
    if not (mass > 0 and np.all(np.isfinite(inertia))):
        raise SceneError(f"{where}.density", f"gives no usable mass ({mass:.3g})")
    return centroid.tolist(), float(mass), (float(inertia[0, 0]) if dim == 2 else inertia)


def surfaces(shapes, dim: int, sites: int = 1, seed: int = 0) -> _surface.Surfaces:
    """Padded :class:`~afc_jax._surface.Surfaces` of a list of shapes (numpy arrays)."""
    M = len(shapes)
    f = [s.facets() for s in shapes]
    p = [s.planes() for s in shapes]
    per = [s.perimeter() for s in shapes]
    T, K, V = max(1, *(len(x) for x in f)), max(1, *(len(x) for x in p)), max(2, *(len(v) for v, _ in per))
    facets = np.zeros((M, T, dim, dim))
    fmask = np.zeros((M, T), bool)
    planes = np.zeros((M, K, dim + 1))
    pmask = np.zeros((M, K), bool)
    perim = np.zeros((M, V, dim))
    cum = np.zeros((M, V))
    axis = np.zeros((M, dim))
    axis[:, -1] = 1
    for i, s in enumerate(shapes):
        facets[i, : len(f[i])], fmask[i, : len(f[i])] = f[i], True
        planes[i, : len(p[i])], pmask[i, : len(p[i])] = p[i], True
        v, c = per[i]
        perim[i, : len(v)], perim[i, len(v) :] = v, v[-1]
        cum[i, : len(c)], cum[i, len(c) :] = c, c[-1]
        if s.axis is not None:
            axis[i] = s.axis
    surf = _surface.Surfaces(
        kind=np.array([s.kind for s in shapes], np.int32),
        centre=np.array([s.centre for s in shapes], float).reshape(M, dim),
        radius=np.array([s.radius for s in shapes], float),
        axis=axis,
        half_height=np.array([s.half_height for s in shapes], float),
        facets=facets,
        facet_mask=fmask,
        planes=planes,
        plane_mask=pmask,
        perimeter=perim,
        perimeter_cum=cum,
        size=np.array([s.size for s in shapes], float),
        sites=np.zeros((M, 1, dim)),
        site_normals=np.zeros((M, 1, dim)),
    )
    if sites > 1:
        pts = [s.sites(sites, seed) for s in shapes]
        surf = dataclasses.replace(
            surf, sites=np.stack([a for a, _ in pts]), site_normals=np.stack([b for _, b in pts])
        )
    return surf


def round_shape(dim: int, centre, radius: float) -> Shape:
    """The disc/sphere of the ``radius`` shorthand (no validation: the caller has checked both)."""
    t = "disc" if dim == 2 else "sphere"
    measure = math.pi * radius * radius if dim == 2 else 4 / 3 * math.pi * radius**3
    # made without the frozen dataclass's __init__, which sets each of its 12 fields through
    # object.__setattr__ (3.8 us; a file of 20,000 scenes of three discs makes 60,000 of them)
    shape = object.__new__(Shape)
    shape.__dict__.update(_DEFAULTS, type=t, dim=dim, kind=ROUND, centre=np.array(centre, float),
                          spec={"type": t, "radius": radius}, radius=radius, measure=measure)  # fmt: skip
    return shape


_DEFAULTS = {f.name: f.default for f in fields(Shape) if f.default is not MISSING}
_ROUND = {d: {**_DEFAULTS, "type": t, "dim": d, "kind": ROUND} for d, t in ((2, "disc"), (3, "sphere"))}


def round_shapes(dim: int, centres: np.ndarray, radii: list[float]) -> list[Shape]:
    """:func:`round_shape` of each row of ``centres`` (a float array, not copied: each shape's centre is a
    view of it) with its radius: the same shapes, twice as fast."""
    template, kind = _ROUND[dim], _ROUND[dim]["type"]
    new, set_ = object.__new__, object.__setattr__
    out = []
    for centre, radius in zip(centres, radii):
        attrs = template.copy()
        attrs["centre"], attrs["spec"], attrs["radius"] = centre, {"type": kind, "radius": radius}, radius
        attrs["measure"] = math.pi * radius * radius if dim == 2 else 4 / 3 * math.pi * radius**3
        shape = new(Shape)
        set_(shape, "__dict__", attrs)
        out.append(shape)
    return out


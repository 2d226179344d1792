"""AFC scenes from MuJoCo contact states: ``scene_from_mujoco``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._scene import Scene, SceneError, parse_scene


def _geoms_of(model, name: str, where: str) -> list[int]:
    """Geom ids named by ``name``: a geom of that name, or every geom of a body of that name."""
    import mujoco

    if not isinstance(name, str):
        raise SceneError(where, f"must be a geom or body name (str), got {name!r}")
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if g >= 0:
        return [g]
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if b >= 0:
        geoms = [i for i in range(model.ngeom) if model.geom_bodyid[i] == b]
        if not geoms:
            raise SceneError(where, f"body {name!r} has no geoms, so it cannot touch anything")
        return geoms
    raise SceneError(where, f"no geom or body named {name!r} in the model")


def _body(model, name: str, where: str) -> int:
    import mujoco

    if not isinstance(name, str):
        raise SceneError(where, f"must be a body name (str), got {name!r}")
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if b < 0:
        raise SceneError(where, f"no body named {name!r} in the model")
    if model.body_mass[b] <= 0:
        raise SceneError(where, f"body {name!r} has mass {model.body_mass[b]:g}; an object needs a positive mass")
    return b


def scene_from_mujoco(
    model,
    data,
    objects: Sequence[str],
    fingers: Sequence[str],
    *,
    dim: int = 3,
    friction_edges: int = 8,
    max_distance: float = 0.0,
    plane_tolerance: float = 1e-3,
) -> Scene:
    """The AFC scene of a MuJoCo state: every active contact between a finger and an object, and between
    two objects, as point contacts with Coulomb friction (the scene format, world frame).

    - ``objects``: body names; object i is body ``objects[i]`` with its own mass, mass centre
      (``data.xipos``) and inertia about it rotated to the world frame (``R diag(I) R^T``).
    - ``fingers``: geom names, or body names standing for all of their geoms. Each contact of one of
      them with an object becomes a finger (a geom touching two objects gives two fingers).
    - A contact is active when it is not excluded and its distance is at most ``max_distance`` (0:
      touching or penetrating). Its point is MuJoCo's contact position, its normal (MuJoCo's frame
      axis, from geom 1 to geom 2) is turned to point into the object that receives the force, and
      ``mu`` is the contact's sliding friction (0 for frictionless, ``condim`` 1, contacts).
    - Contacts of objects with anything else (a table, the world) are not fingers and are left out.
    - ``dim=2``: planar scene in the x-y plane (points and normals projected, inertia I_zz). A normal
      with a z component above ``plane_tolerance`` is an error: the state is not planar.
    Raises :class:`afc_jax.SceneError` naming the argument that is wrong.
    """
    if dim not in (2, 3):
        raise SceneError("dim", f"must be 2 or 3, got {dim!r}")
    if isinstance(objects, str) or isinstance(fingers, str):
        raise SceneError(
            "objects" if isinstance(objects, str) else "fingers", "must be a list of names, not one string"
        )
    if not objects:
        raise SceneError("objects", "name at least one object body")
    bodies = [_body(model, name, f"objects[{i}]") for i, name in enumerate(objects)]
    if len(set(bodies)) != len(bodies):
        raise SceneError("objects", "a body is named twice")
    obj_of_body = {b: i for i, b in enumerate(bodies)}
    finger_geoms: dict[int, str] = {}
    for k, name in enumerate(fingers):
        for g in _geoms_of(model, name, f"fingers[{k}]"):
            if model.geom_bodyid[g] in obj_of_body:
                raise SceneError(
                    f"fingers[{k}]", f"{name!r} belongs to object body {objects[obj_of_body[model.geom_bodyid[g]]]!r}"
                )
            finger_geoms[g] = name

    if not np.any(np.asarray(data.ximat[bodies]) != 0):
        raise SceneError(
            "data",
            "holds no kinematics yet (a fresh MjData): call mujoco.mj_forward(model, data) "
            "(or take a step) before scene_from_mujoco",
        )
    d = dim
    out_objects = []
    for i, b in enumerate(bodies):
        R = np.asarray(data.ximat[b]).reshape(3, 3)
        I = R @ np.diag(model.body_inertia[b]) @ R.T
        pos = np.asarray(data.xipos[b], float)
        o = {
            "position": pos[:d].tolist(),
            "mass": float(model.body_mass[b]),
            "inertia": float(I[2, 2]) if d == 2 else I.tolist(),
        }
        g0 = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
        if g0 and int(model.geom_type[g0[0]]) in (2, 5):  # sphere, cylinder: a radius for drawing
            o["radius"] = float(model.geom_size[g0[0]][0])
        out_objects.append(o)
    if not all("radius" in o for o in out_objects):
        for o in out_objects:
            o.pop("radius", None)

    fing, conts = [], []
    for c in range(data.ncon):
        con = data.contact[c]
        if con.exclude != 0 or con.dist > max_distance:
            continue
        g1, g2 = int(con.geom[0]), int(con.geom[1])
        b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
        kept = (
            (b1 in obj_of_body and b2 in obj_of_body)
            or (b2 in obj_of_body and g1 in finger_geoms)
            or (b1 in obj_of_body and g2 in finger_geoms)
        )
        if not kept:  # a contact with a table, the world or an unnamed body: left out, so never judged
            continue
        n12 = np.asarray(con.frame[:3], float)  # from geom 1 to geom 2
        p = np.asarray(con.pos, float)
        mu = float(con.friction[0]) if con.dim > 1 else 0.0
        if d == 2:
            if abs(n12[2]) > plane_tolerance:
                raise SceneError(
                    "dim",
                    f"contact {c} (geoms {g1}, {g2}) has normal {n12.round(4).tolist()}, "
                    f"out of the x-y plane; use dim=3",
                )
            n12 = n12[:2] / np.linalg.norm(n12[:2])
            p = p[:2]
        if b1 in obj_of_body and b2 in obj_of_body:
            # object l = body of geom 1 pushes object i = body of geom 2: normal into i is n12
            conts.append(
                {"objects": [obj_of_body[b2], obj_of_body[b1]], "point": p.tolist(), "normal": n12.tolist(), "mu": mu}
            )
        elif b2 in obj_of_body and g1 in finger_geoms:
            fing.append({"object": obj_of_body[b2], "point": p.tolist(), "normal": n12.tolist(), "mu": mu})
        elif b1 in obj_of_body and g2 in finger_geoms:
            fing.append({"object": obj_of_body[b1], "point": p.tolist(), "normal": (-n12).tolist(), "mu": mu})
    scene = {"dim": d, "objects": out_objects, "fingers": fing, "object_contacts": conts}
    if d == 3:
        scene["friction_edges"] = friction_edges
    return parse_scene(scene)

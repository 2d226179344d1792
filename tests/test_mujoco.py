"""afc_jax.mujoco: scenes from MuJoCo contact states; and the paper's experiment (the ``paper_experiment/``
application, short runs)."""

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import afc_jax
import afc_jax.mujoco as am
import paper_experiment as ex
from afc_jax.generate import chain_of_discs, finger_on_disc

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PEN = 1e-4  # each geom is this much larger than the scene's object, so contacts exist


def mjcf_of_scene(scene: dict, finger_radius: float = 0.1) -> str:
    """A MuJoCo model whose contacts reproduce ``scene`` (discs as cylinders about z, or spheres):
    free objects, fixed spherical fingers just touching at the scene's finger points."""
    d = scene["dim"]
    out = ['<mujoco><option gravity="0 0 0" ccd_tolerance="1e-10" ccd_iterations="200"/><worldbody>']
    mu = scene["object_contacts"][0]["mu"] if scene["object_contacts"] else 1
    for i, o in enumerate(scene["objects"]):
        p = list(o["position"]) + [0.0] * (3 - d)
        iner = [o["inertia"]] * 3 if d == 2 else o["inertia"]
        shape = (
            f'type="cylinder" size="{o["radius"] + PEN} 0.5"' if d == 2 else f'type="sphere" size="{o["radius"] + PEN}"'
        )
        out.append(
            f'<body name="obj{i}" pos="{p[0]} {p[1]} {p[2]}"><freejoint/>'
            f'<inertial pos="0 0 0" mass="{o["mass"]}" diaginertia="{iner[0]} {iner[1]} {iner[2]}"/>'
            f'<geom name="obj{i}" {shape} friction="{mu}"/></body>'
        )
    for j, f in enumerate(scene["fingers"]):
        p = np.array(list(f["point"]) + [0.0] * (3 - d)) - (finger_radius - PEN) * np.array(
            list(f["normal"]) + [0.0] * (3 - d)
        )
        out.append(
            f'<body name="finger{j}" pos="{p[0]} {p[1]} {p[2]}"><geom name="tip{j}" type="sphere" '
            f'size="{finger_radius}" friction="{f["mu"]}"/></body>'
        )
    out.append("</worldbody></mujoco>")
    return "".join(out)


def load(scene):
    model = mujoco.MjModel.from_xml_string(mjcf_of_scene(scene))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def two_discs(fingers, mu=1.0):
    s = chain_of_discs([(0.0, 0.0), (2.0, 0.0)], mu=mu)
    s["fingers"] = [finger_on_disc(s, o, a, mu) for o, a in fingers]
    return s


REFERENCE = {
    "discs_pinch": two_discs([(0, 180), (1, 90), (1, -90)]),  # both kinds
    "discs_end_fingers": two_discs([(0, 180), (1, 0)]),  # first kind only (n = 2: eq 20 excludes the second)
    "spheres_six": json.loads((EXAMPLES / "spheres2_six_fingers.json").read_text()),  # both kinds
    "spheres_four": json.loads((EXAMPLES / "spheres2_four_fingers.json").read_text()),  # first kind only
}


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_scene_from_mujoco_reproduces_a_known_scene(name):
    ref = REFERENCE[name]
    model, data = load(ref)
    m = len(ref["objects"])
    scene = am.scene_from_mujoco(
        model,
        data,
        objects=[f"obj{i}" for i in range(m)],
        fingers=[f"finger{j}" for j in range(len(ref["fingers"]))],
        dim=ref["dim"],
    )
    want = afc_jax.parse_scene(ref)
    assert (scene.n, scene.r, scene.m) == (want.n, want.r, want.m)
    np.testing.assert_allclose(scene.positions, want.positions, atol=1e-12)
    np.testing.assert_allclose(scene.masses, want.masses)
    np.testing.assert_allclose(scene.inertias, want.inertias, atol=1e-12)
    # fingers come in contact order: match them to the reference by point
    for j in range(want.n):
        k = int(np.argmin(np.linalg.norm(scene.finger_points - want.finger_points[j], axis=1)))
        assert np.linalg.norm(scene.finger_points[k] - want.finger_points[j]) < 2 * PEN
        np.testing.assert_allclose(scene.finger_normals[k], want.finger_normals[j], atol=1e-4)  # MuJoCo ccd
        assert scene.finger_objects[k] == want.finger_objects[j]
        assert scene.finger_mu[k] == pytest.approx(want.finger_mu[j])
    # the object contact: force of l on i with the normal into i, whichever order MuJoCo reports
    i, l = scene.contact_objects[0]
    n_into_i = want.contact_normals[0] if (i, l) == tuple(want.contact_objects[0]) else -want.contact_normals[0]
    np.testing.assert_allclose(scene.contact_normals[0], n_into_i, atol=1e-4)
    got, exp = afc_jax.analyse([scene])[0], afc_jax.analyse([want])[0]
    assert got["first_kind"]["holds"] == exp["first_kind"]["holds"]
    assert got["second_kind"]["holds"] == exp["second_kind"]["holds"]
    assert got["first_kind"]["quality"] == pytest.approx(exp["first_kind"]["quality"], rel=1e-2)


def test_known_scenes_have_the_verdicts_the_test_relies_on():
    v = {k: afc_jax.check(s) for k, s in REFERENCE.items()}
    assert [v[k]["second_kind"]["holds"] for k in sorted(v)] == [False, True, False, True]
    assert all(v[k]["first_kind"]["holds"] for k in v)


def test_scene_from_mujoco_errors_name_the_argument():
    model, data = load(REFERENCE["discs_pinch"])
    kw = dict(objects=["obj0", "obj1"], fingers=["finger0"], dim=2)
    with pytest.raises(afc_jax.SceneError, match=r"objects\[1\].*no body named 'nope'"):
        am.scene_from_mujoco(model, data, **{**kw, "objects": ["obj0", "nope"]})
    with pytest.raises(afc_jax.SceneError, match=r"fingers\[1\].*no geom or body named 'ghost'"):
        am.scene_from_mujoco(model, data, **{**kw, "fingers": ["finger0", "ghost"]})
    with pytest.raises(afc_jax.SceneError, match=r"fingers\[0\].*belongs to object body"):
        am.scene_from_mujoco(model, data, **{**kw, "fingers": ["obj1"]})
    with pytest.raises(afc_jax.SceneError, match=r"^dim"):
        am.scene_from_mujoco(model, data, **{**kw, "dim": 4})
    with pytest.raises(afc_jax.SceneError, match=r"^objects: a body is named twice"):
        am.scene_from_mujoco(model, data, **{**kw, "objects": ["obj0", "obj0"]})
    # a finger geom that touches nothing gives no finger; only the named fingers count
    s = am.scene_from_mujoco(model, data, **kw)
    assert s.n == 1 and s.r == 1


def test_scene_from_mujoco_rejects_a_non_planar_state_in_2d():
    ref = REFERENCE["spheres_six"]
    model, data = load(ref)
    objs = ["obj0", "obj1"]
    fingers = [f"finger{j}" for j in range(len(ref["fingers"]))]
    assert am.scene_from_mujoco(model, data, objs, fingers).dim == 3
    with pytest.raises(afc_jax.SceneError, match="out of the x-y plane"):
        am.scene_from_mujoco(model, data, objs, fingers, dim=2)


def test_internal_force_is_internal_and_inside_the_cones():
    g = ex.paper_grasps()["second_kind"]
    ctl_geo = ex.control.nominal_geometry(g)
    cfg = g.config
    scene = ex.planar_scene(
        ctl_geo["positions"],
        np.full(2, cfg.cylinder_mass),
        np.full(2, cfg.cylinder_inertia),
        np.array([f.object for f in g.fingers], np.int32),
        ctl_geo["points"],
        ctl_geo["normals"],
        np.full(3, cfg.finger_mu),
        ctl_geo["contact_objects"],
        ctl_geo["contact_points"],
        ctl_geo["contact_normals"],
        np.full(1, cfg.object_mu),
    )
    f, loaded = ex.internal_force(scene)
    assert loaded.all()
    wrench = np.asarray(afc_jax.build_DB(scene)).T @ f.reshape(-1)
    assert np.abs(wrench).max() < 1e-9 * np.abs(f).max()
    normals = np.concatenate([ctl_geo["normals"], ctl_geo["contact_normals"]])
    mu = np.array([cfg.finger_mu] * 3 + [cfg.object_mu])
    fn = np.einsum("kd,kd->k", f, normals)
    ft = np.einsum("kd,kd->k", f, np.stack([-normals[:, 1], normals[:, 0]], 1))
    assert (fn > 0).all() and (np.abs(ft) < mu * fn).all()


def test_gain_conversion():
    assert 20 * ex.MNM_PER_DEG == pytest.approx(20e-3 * 180 / math.pi)


def test_model_matches_the_paper_geometry():
    g = ex.paper_grasps()["second_kind"]
    model, data = ex.make_model(g)
    lay = ex.layout(g)
    for j in range(3):
        tip = data.geom(f"finger{j}_tip").xpos[:2]
        np.testing.assert_allclose(tip, ex.finger_tip(lay["bases"][j], lay["q0"][j]), atol=1e-9)
        for k, L in enumerate(ex.LINKS[1:], start=2):
            np.testing.assert_allclose(np.linalg.norm(model.body(f"finger{j}_link{k}").pos), ex.LINKS[k - 2], rtol=1e-9)
    assert model.geom("object0").size[0] == pytest.approx(0.01)
    assert model.nu == 9


@pytest.fixture(scope="module")
def short_runs():
    g = ex.paper_grasps()
    out = {}
    for gname in ("second_kind", "first_kind"):
        for pname, direction in (("left", (-1.0, 0.0)), ("across", (0.0, 1.0))):
            out[gname, pname] = ex.run_experiment(
                g[gname], duration=1.0, half_period=0.5, stroke=0.005, direction=direction
            )["summary"]
    # the contrast needs the whole 20 mm stroke (here in 2 s, 13x faster than the paper's)
    out["first_kind", "across_20mm"] = ex.run_experiment(
        g["first_kind"], duration=2.0, half_period=1.0, direction=(0.0, 1.0)
    )["summary"]
    return out


def test_experiment_grasp_has_the_second_kind_at_t0(short_runs):
    s = short_runs["second_kind", "left"]["afc_at_t0"]
    assert s["second_kind"] is True and s["first_kind"] is True
    assert s["fingers_touching"] == [True, True, True] and s["cylinders_touching"]
    f = short_runs["first_kind", "left"]["afc_at_t0"]
    assert f["first_kind"] is True and f["second_kind"] is False


def test_second_kind_grasp_tracks_and_keeps_the_objects_together(short_runs):
    for path in ("left", "across"):
        s = short_runs["second_kind", path]
        assert s["samples_with_cylinders_apart"] == 0 and s["samples_with_finger_off"] == [0, 0, 0]
        assert s["max_tracking_error_mm"] < 2.0
        assert s["max_relative_rotation_deg"] < 2.0


def test_first_kind_grasp_loses_the_objects_across_the_line_of_centres(short_runs):
    s = short_runs["first_kind", "across_20mm"]
    assert s["samples_with_cylinders_apart"] > 0 and s["max_tracking_error_mm"] > 5.0
    assert s["max_relative_rotation_deg"] > 20.0
    # along the line of centres (pushing), the end-finger grasp does track
    left = short_runs["first_kind", "left"]
    assert left["samples_with_cylinders_apart"] == 0 and left["max_tracking_error_mm"] < 2.0


def test_rigid_fit_recovers_a_rigid_motion_of_the_fingertips():
    g = ex.paper_grasps()["second_kind"]
    model, data = ex.make_model(g)
    ctl = ex.Eq21Controller(model, data, g)
    th, tr = 0.3, np.array([0.004, -0.002])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])

    class Moved:  # only what rigid_fit reads
        geom_xpos = data.geom_xpos.copy()

    for j, gid in enumerate(ctl.tips):
        Moved.geom_xpos[gid, :2] = R @ ctl.tips0[j] + tr
    th_fit, tr_fit = ctl.rigid_fit(Moved)
    assert th_fit == pytest.approx(th, abs=1e-12)
    np.testing.assert_allclose(tr_fit, tr, atol=1e-12)


def test_a_planar_grasp_on_a_table_is_judged_in_2d_and_checked_directly():
    """The table's contacts (normals along z) are left out before the planarity test; the Scene that
    scene_from_mujoco returns goes straight into afc_jax.check."""
    ref = REFERENCE["discs_pinch"]
    xml = mjcf_of_scene(ref).replace(
        "<worldbody>", '<worldbody><geom name="table" type="plane" size="5 5 0.1" pos="0 0 -0.5"/>'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert any({int(model.geom_bodyid[data.contact[c].geom[k]]) for k in (0, 1)} & {0} for c in range(data.ncon))
    fingers = [f"finger{j}" for j in range(len(ref["fingers"]))]
    scene = am.scene_from_mujoco(model, data, ["obj0", "obj1"], fingers, dim=2)
    assert scene.n == 3 and scene.r == 1
    rep = afc_jax.check(scene)
    assert rep["first_kind"]["holds"] is True and rep["second_kind"]["holds"] is True


def test_a_fresh_mjdata_says_to_call_mj_forward():
    model = mujoco.MjModel.from_xml_string(mjcf_of_scene(REFERENCE["discs_pinch"]))
    with pytest.raises(afc_jax.SceneError, match="mj_forward"):
        am.scene_from_mujoco(model, mujoco.MjData(model), ["obj0", "obj1"], ["finger0"], dim=2)

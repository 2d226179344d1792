"""The paper's Section 7 experiment in MuJoCo: two touching cylinders moved as one body by eq (21)."""

from __future__ import annotations

import math
import time

import numpy as np

from afc_jax import analyse
from afc_jax.mujoco import scene_from_mujoco

from .control import MNM_PER_DEG, Eq21Controller
from .model import CYLINDER_RADIUS, ExperimentConfig, FingerPlacement, Grasp, layout, make_model

STROKE = 0.02  # m, to the left
HALF_PERIOD = 13.0  # s out, 13 s back


def paper_grasps(config: ExperimentConfig | None = None) -> dict[str, Grasp]:
    """The two grasps compared, both two cylinders touching along x, centred on the origin.

    - ``second_kind``: finger 0 pushes the left cylinder along the line of centres; fingers 1 and 2
      pinch the right cylinder from above and below (the construction of the paper's Fig. 8: the
      pinched cylinder and its fingers act as one finger for the other).
    - ``first_kind``: the same hand, finger 1 moved to the right end: fingers 0 and 1 push the two
      cylinders together along the line of centres (the paper's case 2 for two objects) and finger 2 is
      parked just below the right cylinder without touching it. Two fingers cannot give two objects in
      contact the second kind (eq 20: n > (3m - 2r)/2 = 2), so this verdict does not hinge on the
      exact geometry. (With finger 2 touching, the grasp is first-kind-only only on a set of measure
      zero: after MuJoCo's contacts settle it had a marginal second kind, Q_second ~ 0.03 against 12.)
    """
    cfg = config or ExperimentConfig()
    x = CYLINDER_RADIUS - cfg.preload_depth / 2  # touching, with the same small preload as the fingertips
    c = ((-x, 0.0), (x, 0.0))
    second = Grasp(
        "second_kind",
        c,
        (
            FingerPlacement(0, 180.0, elbow_deg=-60),
            FingerPlacement(1, 60.0, elbow_deg=60),
            FingerPlacement(1, -60.0, elbow_deg=-60),
        ),
        cfg,
    )
    first = Grasp(
        "first_kind",
        c,
        (
            FingerPlacement(0, 180.0, elbow_deg=-60),
            FingerPlacement(1, 0.0, elbow_deg=60),
            FingerPlacement(1, -90.0, elbow_deg=-60, touching=False),
        ),
        cfg,
    )
    return {"second_kind": second, "first_kind": first}


def desired_offset(t: float | np.ndarray, stroke: float = STROKE, half_period: float = HALF_PERIOD):
    """Desired mass-centre displacement along x: smoothly 0 -> -stroke in ``half_period`` s and back
    (a cosine profile, zero velocity at both ends)."""
    t = np.clip(np.asarray(t, float), 0.0, 2 * half_period)
    return -stroke * (1 - np.cos(math.pi * t / half_period)) / 2


def contacts_in_state(model, data, grasp: Grasp) -> dict:
    """Which fingertips touch their cylinder, and whether the cylinders touch (MuJoCo's contacts)."""
    tips = {model.geom(f"finger{j}_tip").id: j for j in range(len(grasp.fingers)) if grasp.fingers[j].touching}
    objs = {model.geom(f"object{i}").id: i for i in range(len(grasp.centres))}
    fingers = np.zeros(len(grasp.fingers), bool)  # parked fingers stay False
    objects = False
    for c in range(data.ncon):
        con = data.contact[c]
        if con.dist > 0:
            continue
        g1, g2 = int(con.geom[0]), int(con.geom[1])
        if g1 in objs and g2 in objs:
            objects = True
        for a, b in ((g1, g2), (g2, g1)):
            if a in tips and b in objs and grasp.fingers[tips[a]].object == objs[b]:
                fingers[tips[a]] = True
    return {"fingers": fingers, "objects": objects}


def grasp_scene(model, data, grasp: Grasp, dim: int = 2):
    """The AFC scene of the current MuJoCo state (through :func:`scene_from_mujoco`)."""
    return scene_from_mujoco(
        model,
        data,
        objects=[f"object{i}" for i in range(len(grasp.centres))],
        fingers=[f"finger{j}_tip" for j in range(len(grasp.fingers))],
        dim=dim,
    )


def run_experiment(
    grasp: Grasp,
    *,
    duration: float = 2 * HALF_PERIOD,
    settle: float = 0.3,
    record_hz: float = 100.0,
    control_every: int = 1,
    stroke: float = STROKE,
    half_period: float = HALF_PERIOD,
    direction: tuple = (-1.0, 0.0),
    controller_kw: dict | None = None,
) -> dict:
    """Simulate the experiment; return the recorded trajectory and a summary.

    The hand first squeezes for ``settle`` s holding the initial mass centre (the contacts settle into
    MuJoCo's soft-contact penetration); t = 0 is the end of that phase, when the AFC verdicts of the
    MuJoCo contact state are checked. Angles are relative to t = 0. ``duration`` = 26 s is the paper's;
    ``direction`` is the unit direction of the stroke (the paper's: to the left, (-1, 0)).
    """
    import mujoco

    model, data = make_model(grasp)
    ctl = Eq21Controller(model, data, grasp, **(controller_kw or {}))
    dt = model.opt.timestep
    p0 = ctl.mass_centre(ctl.geometry(data))  # the desired mass centre, as the controller sees it
    wall0 = time.perf_counter()
    for k in range(int(round(settle / dt))):
        if k % control_every == 0:
            ctl.apply(data, p0)
        mujoco.mj_step(model, data)
    pG0_ctl = ctl.mass_centre(ctl.geometry(data))  # the desired path starts where the controller sees p_G
    geo = ctl.geometry(data, "state")
    pG0 = ctl.mass_centre(geo)
    theta_start = geo["theta"].copy()
    scene0 = grasp_scene(model, data, grasp)
    verdict0 = analyse([scene0])[0]
    contacts0 = contacts_in_state(model, data, grasp)

    unit = np.asarray(direction, float) / np.linalg.norm(direction)
    n_steps = int(round(duration / dt))
    every = max(1, int(round(1.0 / (record_hz * dt))))
    rows, frames = [], []
    lost_fingers = np.zeros(len(grasp.fingers), int)
    touching = np.array([f.touching for f in grasp.fingers])
    objects_apart = 0
    sim0 = time.perf_counter()
    for k in range(n_steps + 1):
        t = k * dt
        off = -float(desired_offset(t, stroke, half_period)) * unit
        pGd = pG0 + off
        if k % every == 0:
            geo = ctl.geometry(data, "state")
            pG = ctl.mass_centre(geo)
            th = np.degrees(geo["theta"] - theta_start)
            d = geo["positions"][1:] - geo["positions"][:-1]
            rows.append([t, pG[0], pG[1], pGd[0], pGd[1], *th, math.degrees(math.atan2(d[0, 1], d[0, 0]))])
            frames.append(
                {
                    "t": t,
                    "positions": geo["positions"].tolist(),
                    "theta": geo["theta"].tolist(),
                    "q": data.qpos[np.ravel(ctl.all_qadr)].tolist(),
                }
            )
            cs = contacts_in_state(model, data, grasp)
            lost_fingers += ~cs["fingers"] & touching
            objects_apart += not cs["objects"]
        if k == n_steps:
            break
        if k % control_every == 0:
            ctl.apply(data, pG0_ctl + off)
        mujoco.mj_step(model, data)
    sim_wall = time.perf_counter() - sim0
    traj = np.array(rows)
    err = np.hypot(traj[:, 1] - traj[:, 3], traj[:, 2] - traj[:, 4])
    rel = np.abs(traj[:, 5] - traj[:, 6])
    line = traj[:, 7] - traj[0, 7]
    summary = {
        "grasp": grasp.name,
        "afc_at_t0": {
            "first_kind": verdict0["first_kind"]["holds"],
            "second_kind": verdict0["second_kind"]["holds"],
            "quality_first": verdict0["first_kind"]["quality"],
            "quality_second": verdict0["second_kind"]["quality"],
            "fingers_touching": contacts0["fingers"].tolist(),
            "cylinders_touching": contacts0["objects"],
        },
        "max_tracking_error_mm": float(err.max() * 1e3),
        "rms_tracking_error_mm": float(np.sqrt((err**2).mean()) * 1e3),
        "final_tracking_error_mm": float(err[-1] * 1e3),
        "max_relative_rotation_deg": float(rel.max()),
        "final_relative_rotation_deg": float(rel[-1]),
        "max_group_rotation_deg": float(np.abs(traj[:, 5:7]).max()),
        "max_line_of_centres_rotation_deg": float(np.abs(line).max()),
        "samples_with_finger_off": lost_fingers.tolist(),
        "samples_with_cylinders_apart": int(objects_apart),
        "samples": int(len(traj)),
        "duration_s": duration,
        "stroke_m": stroke,
        "direction": unit.tolist(),
        "timestep_s": dt,
        "sim_wall_s": sim_wall,
        "total_wall_s": time.perf_counter() - wall0,
        "controller": {
            "gain_mnm_per_deg": ctl.k_joint / MNM_PER_DEG,
            "gain_nm_per_rad": ctl.k_joint,
            "cartesian_stiffness_n_per_m": (ctl.k_joint / ctl.l2).tolist(),
            "l2_m2": ctl.l2.tolist(),
            "bias_normal_tangent_n": ctl.bias_local.tolist(),
            "internal_force_loaded": ctl.loaded.tolist(),
            "squeeze_n": ctl.squeeze,
            "tip_stiffness_nm_per_rad": ctl.tip_stiffness,
            "tip_damping_nms_per_rad": ctl.tip_damping,
            "shape_stiffness": ctl.shape_stiffness,
            "feedback": ctl.feedback,
        },
    }
    return {
        "trajectory": traj,
        "frames": frames,
        "summary": summary,
        "scene_t0": scene0,
        "layout": layout(grasp),
        "grasp": grasp,
    }

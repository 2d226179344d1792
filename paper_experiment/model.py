"""The paper's experiment as an MJCF model: a planar hand of three-link fingers and touching cylinders.

Everything moves in the horizontal x-y plane. Each cylinder has two slide joints and one hinge (a
frictionless table: its normal force balances gravity and it exerts no friction); each finger is a chain
of three hinges about z with the paper's link lengths (0.025, 0.025, 0.0125 m) ending in a spherical
fingertip, driven by joint torques. Only fingertips and cylinders collide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LINKS = (0.025, 0.025, 0.0125)  # m, Hiroshima hand (paper, Section 7)
CYLINDER_RADIUS = 0.01  # m (paper)
PARK_GAP = 0.006  # m, gap between a parked fingertip and its cylinder


@dataclass(frozen=True)
class ExperimentConfig:
    """Physical parameters of the simulated experiment (SI units).

    The paper gives the link lengths, the cylinder radius and the gain; the rest are this project's
    choices, stated here: light aluminium-like cylinders, light links, rubber-like fingertips.
    """

    cylinder_mass: float = 0.02  # kg
    cylinder_height: float = 0.02  # m (only drawn and used for the 3D inertia)
    link_masses: tuple = (0.01, 0.01, 0.005)  # kg
    link_radius: float = 0.003  # m, capsules (drawn, not colliding)
    tip_radius: float = 0.003  # m, spherical fingertip at the end of link 3
    finger_mu: float = 1.0  # fingertip-cylinder friction (the paper's friction angle pi/4)
    object_mu: float = 0.5  # cylinder-cylinder friction
    joint_damping: float = 0.002  # N m s / rad (gear and motor losses of a real hand)
    joint_frictionloss: float = 0.0  # N m, dry friction of each finger joint
    rolling_friction: float = 0.002  # m, rolling resistance of every contact (0: point contacts, condim 3)
    armature: float = 1e-6  # kg m^2, rotor inertia seen at each joint
    timestep: float = 0.0005  # s
    contact_timeconst: float = 0.004  # s, MuJoCo solref (stiff, critically damped contacts)
    preload_depth: float = 5e-5  # m, initial fingertip penetration so the contacts exist at once
    noslip_iterations: int = 0  # MuJoCo's no-slip solver passes (0: off): removes the soft-friction creep

    @property
    def cylinder_inertia(self) -> float:
        """Moment of inertia of a uniform cylinder about its axis, m r^2 / 2."""
        return self.cylinder_mass * CYLINDER_RADIUS**2 / 2


@dataclass(frozen=True)
class FingerPlacement:
    """Finger j touches cylinder ``object`` at polar angle ``angle_deg`` (CCW from +x, about its centre).

    ``elbow_deg`` turns the finger's base about the wrist (the base sits at ``reach`` from the wrist in
    direction (outward normal rotated by elbow_deg)); link 3 points along the inward normal at t = 0.
    """

    object: int
    angle_deg: float
    elbow_deg: float = 60.0
    reach: float = 0.032
    touching: bool = True  # False: the finger is parked ``PARK_GAP`` off the surface and held still


@dataclass(frozen=True)
class Grasp:
    """Touching cylinders (centres in the plane) and the finger placements of one experiment."""

    name: str
    centres: tuple  # ((x, y), ...), consecutive cylinders touch
    fingers: tuple  # (FingerPlacement, ...)
    config: ExperimentConfig = field(default_factory=ExperimentConfig)


def _rot(v, deg):
    a = math.radians(deg)
    return np.array([math.cos(a) * v[0] - math.sin(a) * v[1], math.sin(a) * v[0] + math.cos(a) * v[1]])


def finger_ik(base, tip, link3_angle, links=LINKS, elbow_up=True) -> np.ndarray:
    """Joint angles (rad) of a planar 3R finger whose tip centre is at ``tip`` with link 3 at
    world angle ``link3_angle`` (rad); joint 1's angle is measured from the world x axis."""
    l1, l2, l3 = links
    base, tip = np.asarray(base, float), np.asarray(tip, float)
    wrist = tip - l3 * np.array([math.cos(link3_angle), math.sin(link3_angle)])
    d = wrist - base
    r2 = float(d @ d)
    c2 = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise ValueError(
            f"finger_ik: wrist {wrist.tolist()} is {math.sqrt(r2):.4f} m from the base, "
            f"out of reach ({abs(l1 - l2):.4f}..{l1 + l2:.4f} m)"
        )
    q2 = math.acos(c2) * (1 if elbow_up else -1)
    q1 = math.atan2(d[1], d[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q3 = link3_angle - q1 - q2
    return np.array([q1, q2, q3])


def finger_tip(base, q, links=LINKS) -> np.ndarray:
    """Forward kinematics: tip centre of a planar 3R finger."""
    a, p = 0.0, np.asarray(base, float).copy()
    for qi, li in zip(q, links):
        a += qi
        p = p + li * np.array([math.cos(a), math.sin(a)])
    return p


def layout(grasp: Grasp) -> dict:
    """Initial geometry: finger bases, joint angles, and the elbow sign of each finger (host side)."""
    cfg = grasp.config
    centres = np.asarray(grasp.centres, float)
    bases, qs = [], []
    for j, f in enumerate(grasp.fingers):
        if not 0 <= f.object < len(centres):
            raise ValueError(f"fingers[{j}].object: {f.object} is not a cylinder index (0..{len(centres) - 1})")
        u = _rot((1.0, 0.0), f.angle_deg)  # outward normal at the contact
        gap = -cfg.preload_depth if f.touching else PARK_GAP
        tip = centres[f.object] + (CYLINDER_RADIUS + cfg.tip_radius + gap) * u
        wrist = tip + LINKS[2] * u
        base = wrist + f.reach * _rot(u, f.elbow_deg)
        link3 = math.atan2(-u[1], -u[0])
        q = finger_ik(base, tip, link3, elbow_up=f.elbow_deg < 0)
        bases.append(base)
        qs.append(q)
    return {"bases": np.array(bases), "q0": np.array(qs), "centres": centres}


def build_mjcf(grasp: Grasp) -> str:
    """The MJCF text of the experiment (see the module docstring)."""
    cfg = grasp.config
    geo = layout(grasp)
    h = cfg.cylinder_height
    I_zz = cfg.cylinder_inertia
    I_xx = cfg.cylinder_mass * (3 * CYLINDER_RADIUS**2 + h**2) / 12
    tc = cfg.contact_timeconst
    condim = 6 if cfg.rolling_friction > 0 else 3
    fr = f"0.005 {cfg.rolling_friction}"
    out = [
        f'<mujoco model="afc_{grasp.name}">',
        f'  <option timestep="{cfg.timestep}" integrator="implicitfast" cone="elliptic" impratio="10"'
        f' ccd_tolerance="1e-10" ccd_iterations="200" noslip_iterations="{cfg.noslip_iterations}"'
        ' gravity="0 0 -9.81"/>',
        f'  <default><geom solref="{tc} 1" condim="{condim}"/>'
        f'<joint damping="{cfg.joint_damping}" armature="{cfg.armature}"'
        f' frictionloss="{cfg.joint_frictionloss}"/></default>',
        "  <worldbody>",
    ]
    for i, c in enumerate(geo["centres"]):
        out += [
            f'    <body name="object{i}" pos="{c[0]:.9g} {c[1]:.9g} 0">',
            f'      <joint name="object{i}_x" type="slide" axis="1 0 0" damping="0" armature="0" frictionloss="0"/>',
            f'      <joint name="object{i}_y" type="slide" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>',
            f'      <joint name="object{i}_rot" type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>',
            f'      <inertial pos="0 0 0" mass="{cfg.cylinder_mass}" diaginertia="{I_xx:.9g} {I_xx:.9g} {I_zz:.9g}"/>',
            f'      <geom name="object{i}" type="cylinder" size="{CYLINDER_RADIUS} {h / 2}"'
            f' friction="{cfg.object_mu} {fr}" contype="1" conaffinity="1"/>',
            "    </body>",
        ]
    for j, (b, q) in enumerate(zip(geo["bases"], geo["q0"])):
        indent = "    "
        out.append(f'{indent}<body name="finger{j}_base" pos="{b[0]:.9g} {b[1]:.9g} 0">')
        for k, (L, mass) in enumerate(zip(LINKS, cfg.link_masses)):
            ind = indent + "  " * (k + 1)
            pos = "0 0 0" if k == 0 else f"{LINKS[k - 1]} 0 0"
            out += [
                f'{ind}<body name="finger{j}_link{k + 1}" pos="{pos}">',
                f'{ind}  <joint name="finger{j}_q{k + 1}" type="hinge" axis="0 0 1" ref="0"/>',
                f'{ind}  <inertial pos="{L / 2} 0 0" mass="{mass}"'
                f' diaginertia="1e-9 {mass * L * L / 12:.6g} {mass * L * L / 12:.6g}"/>',
                f'{ind}  <geom type="capsule" fromto="0 0 0 {L} 0 0" size="{cfg.link_radius}"'
                ' contype="0" conaffinity="0"/>',
            ]
        ind = indent + "  " * 4
        out.append(
            f'{ind}<geom name="finger{j}_tip" type="sphere" pos="{LINKS[2]} 0 0" size="{cfg.tip_radius}"'
            f' friction="{cfg.finger_mu} {fr}" contype="1" conaffinity="1"/>'
        )
        for k in range(3, 0, -1):
            out.append(indent + "  " * k + "</body>")
        out.append(f"{indent}</body>")
    out.append("  </worldbody>")
    out.append("  <actuator>")
    for j in range(len(grasp.fingers)):
        for k in range(3):
            out.append(f'    <motor name="finger{j}_tau{k + 1}" joint="finger{j}_q{k + 1}" gear="1"/>')
    out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out)


def make_model(grasp: Grasp):
    """(MjModel, MjData) at the initial pose: cylinders touching, fingertips on their contacts."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(build_mjcf(grasp))
    data = mujoco.MjData(model)
    geo = layout(grasp)
    for j, q in enumerate(geo["q0"]):
        for k in range(3):
            data.joint(f"finger{j}_q{k + 1}").qpos[0] = q[k]
    mujoco.mj_forward(model, data)
    return model, data

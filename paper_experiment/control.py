"""The controller of eq (21) for the planar experiment, with D_B and D_G from afc_jax's builders and the
bias torque from afc_jax's LP engine.

    tau = K D_C^T D_CB D_G [p_Gd - p_G; -theta_G] + tau_bias                            (21)

D_CB D_G maps a small rigid displacement of the group (at its mass centre) to the displacements of the
finger contact points (eqs 3, 14); D_C^T turns contact forces into joint torques. The paper writes
``D_B``; only its finger rows D_CB meet D_C^T, so those are the rows used.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from afc_jax import OPTIMAL, SceneBatch, build_DB, build_DCB, build_DG, build_V, solve_lp

from .model import CYLINDER_RADIUS, Grasp

MNM_PER_DEG = 1e-3 * 180.0 / math.pi  # 1 mNm/deg = 0.0573 Nm/rad


def planar_scene(
    positions,
    masses,
    inertias,
    finger_objects,
    finger_points,
    finger_normals,
    finger_mu,
    contact_objects,
    contact_points,
    contact_normals,
    contact_mu,
) -> SceneBatch:
    """An unbatched 2D :class:`SceneBatch` from arrays (no padding), for the builders."""
    M, F, C = positions.shape[0], finger_points.shape[0], contact_points.shape[0]
    return SceneBatch(
        positions=positions,
        masses=masses,
        inertias=inertias.reshape(M, 1, 1),
        object_mask=jnp.ones(M, bool),
        finger_objects=finger_objects,
        finger_points=finger_points,
        finger_normals=finger_normals,
        finger_mu=finger_mu,
        finger_mask=jnp.ones(F, bool),
        contact_objects=contact_objects,
        contact_points=contact_points,
        contact_normals=contact_normals,
        contact_mu=contact_mu,
        contact_mask=jnp.ones(C, bool),
        dim=2,
        friction_edges=2,
    )


@jax.jit
def group_to_contacts(scene: SceneBatch):
    """D_CB D_G (2n x 3): finger contact displacement per group displacement (a_x, a_y, alpha)."""
    return build_DCB(scene) @ build_DG(scene)


def internal_force(scene: SceneBatch) -> tuple[np.ndarray, np.ndarray]:
    """A squeezing internal force: contact forces in the friction cones with zero net wrench on every
    object (D_B^T f_C = 0, f_C = V lam, lam >= 0), loading every edge that any internal force can load.

    One LP per cone edge e (solved together by :func:`afc_jax.solve_lp`): min 1^T lam with
    D_B^T V lam = 0 and lam_e = 1. The sum of the feasible solutions is an internal force in the
    relative interior of the cone of internal forces. Returns (f_C (K, 2) world-frame forces of the
    fingers then the object contacts, loaded (K,) bool: contact carries force).
    """
    V = build_V(scene)
    G0 = build_DB(scene).T @ V  # (qm, K h)
    N = G0.shape[1]
    G = jnp.concatenate([jnp.broadcast_to(G0, (N,) + G0.shape), jnp.eye(N)[:, None, :]], axis=1)
    t = jnp.concatenate([jnp.zeros((N, G0.shape[0])), jnp.ones((N, 1))], axis=1)
    res = solve_lp(G, t)
    ok = np.asarray(res.status) == OPTIMAL
    lam = np.asarray(res.lam)[ok].sum(axis=0) if ok.any() else np.zeros(N)
    f = (np.asarray(V) @ lam).reshape(-1, 2)
    loaded = np.linalg.norm(f, axis=1) > 1e-9 * max(1.0, float(np.abs(f).max(initial=0.0)))
    return f, loaded


class Eq21Controller:
    """Joint torques of eq (21) for a model built by :func:`afc_jax.mujoco.make_model`.

    - Gain: the paper's K = diag(20, 20, 20) mNm/deg per finger is a joint stiffness,
      k = 20 mNm/deg = 1.146 Nm/rad. Eq (21) applies it through D_C^T to a contact displacement (m), so
      its units need a squared length: we use k / l_j^2 with l_j^2 = trace(D_Cj D_Cj^T) / 2 at t = 0 (the
      mean squared singular value of finger j's contact Jacobian, so D_Cj^T / l_j^2 is close to the
      pseudo-inverse that maps a contact displacement to the joint displacement k acts on).
    - Bias: tau_bias = D_C^T f_int, with f_int the internal force of :func:`internal_force` for the
      grasp as specified (:func:`nominal_geometry`) with every friction coefficient scaled by
      ``bias_mu_scale`` (so the squeeze stays strictly inside the true cones; the coefficients are cut
      further, to 2%, 10% or 30% of that, where the same contacts can still be loaded, so the squeeze
      leans on friction as little as the grasp allows), scaled so that the mean
      normal force of the loaded fingers is ``squeeze`` (N), and kept in each contact's (normal,
      tangent) frame as the grasp moves.
    - Shape term (``shape_stiffness``, default 1; 0 gives eq (21) alone): eq (21) is stiff only in the
      group's rigid motion; in every other motion of the fingertips the fingers are pure force sources,
      and round fingertips squeezing round objects under force control are unstable (the grasp's
      geometric stiffness is negative, in proportion to the squeeze). Measured here: with eq (21) alone
      the second-kind grasp loses the cylinders after 8 s (squeeze 1 N), 13-17 s (0.5 N) or 17 s
      (0.25 N) of the 26 s run across the line of centres. The shape term adds, per finger,
      shape_stiffness * (k / l_j^2) * J_cj^T r_j, with r_j the fingertip centre's residual from the
      rigid motion fitted to all fingertips (:meth:`rigid_fit`) and J_cj the tip centre's Jacobian: a
      spring on the grasp's shape, acting on nothing that eq (21) acts on (the residual of a rigid
      motion is zero).
    - Tip orientation (``tip_stiffness`` N m / rad, ``tip_damping`` N m s / rad): each finger has three
      joints for a two-component contact force; :meth:`tip_hold_torque` holds link 3's world angle with
      a pure moment on link 3 (no force on the tip's centre).
    - Feedback (``feedback="kinematic"``, default): p_G and theta_G are those of the rigid motion that
      best maps the fingertip centres at the start to the current ones (:meth:`rigid_fit`), as the paper
      computed them from the hand's kinematics; ``"state"`` uses the cylinders' true poses instead
      (theta_G = mean of their rotations). Contact points are on each cylinder's rim towards its
      fingertip's centre.
    - Parked fingers (``FingerPlacement.touching=False``) take no part; their joints hold their start
      angles with stiffness k.
    """

    def __init__(
        self,
        model,
        data,
        grasp: Grasp,
        *,
        gain_mnm_per_deg: float = 20.0,
        squeeze: float = 0.5,
        tip_stiffness: float = 0.005,
        tip_damping: float = 0.0,
        shape_stiffness: float = 1.0,
        bias_mu_scale: float = 0.9,
        feedback: str = "kinematic",
    ):
        import mujoco

        if feedback not in ("kinematic", "state"):
            raise ValueError(f"feedback: must be 'kinematic' or 'state', got {feedback!r}")
        self.mujoco = mujoco
        self.model, self.grasp = model, grasp
        cfg = grasp.config
        m = len(grasp.centres)
        self.obj_bodies = [model.body(f"object{i}").id for i in range(m)]
        self.obj_rot = [model.joint(f"object{i}_rot").qposadr[0] for i in range(m)]
        self.active = [j for j, f in enumerate(grasp.fingers) if f.touching]
        self.parked = [j for j, f in enumerate(grasp.fingers) if not f.touching]
        if not self.active:
            raise ValueError(f"grasp {grasp.name!r}: no finger touches a cylinder")
        self.tips = [model.geom(f"finger{j}_tip").id for j in self.active]
        self.tip_bodies = [model.geom_bodyid[g] for g in self.tips]
        nf = len(grasp.fingers)
        self.dofs = [[model.joint(f"finger{j}_q{k + 1}").dofadr[0] for k in range(3)] for j in self.active]
        self.qadr = [[model.joint(f"finger{j}_q{k + 1}").qposadr[0] for k in range(3)] for j in self.active]
        self.act = [[model.actuator(f"finger{j}_tau{k + 1}").id for k in range(3)] for j in self.active]
        self.all_qadr = [[model.joint(f"finger{j}_q{k + 1}").qposadr[0] for k in range(3)] for j in range(nf)]
        self.parked_qadr = [[model.joint(f"finger{j}_q{k + 1}").qposadr[0] for k in range(3)] for j in self.parked]
        self.parked_act = [[model.actuator(f"finger{j}_tau{k + 1}").id for k in range(3)] for j in self.parked]
        self.parked_q0 = [np.array([data.qpos[a] for a in adr]) for adr in self.parked_qadr]
        self.finger_objects = np.array([grasp.fingers[j].object for j in self.active], np.int32)
        self.masses = np.full(m, cfg.cylinder_mass)
        self.inertias = np.full(m, cfg.cylinder_inertia)
        self.k_joint = gain_mnm_per_deg * MNM_PER_DEG
        self.tip_stiffness, self.tip_damping = tip_stiffness, tip_damping
        self.shape_stiffness = shape_stiffness
        self.phi0 = [sum(data.qpos[a] for a in adr) for adr in self.qadr]
        self.squeeze = squeeze
        self.theta0 = np.array([data.qpos[a] for a in self.obj_rot])
        self.feedback = feedback
        self.tips0 = self._tips(data)
        self.positions0 = np.array([data.xipos[b][:2] for b in self.obj_bodies])
        geo = self.geometry(data)
        DC = self.contact_jacobians(data, geo["points"])
        self.l2 = np.array([np.trace(J @ J.T) / 2 for J in DC])
        nominal = nominal_geometry(grasp)
        f, loaded = internal_force(self.scene(nominal, mu_scale=bias_mu_scale))
        for frac in (0.02, 0.1, 0.3):  # the squeeze closest to the cone axes that loads the same contacts
            f2, loaded2 = internal_force(self.scene(nominal, mu_scale=frac * bias_mu_scale))
            if (loaded2 == loaded).all():
                f, loaded = f2, loaded2
                break
        n = len(self.active)
        fn = np.einsum("kd,kd->k", f[:n], nominal["normals"])
        scale = squeeze / fn[loaded[:n]].mean() if loaded[:n].any() else 0.0
        f = f * scale
        self.bias_local = np.stack([fn * scale, np.einsum("kd,kd->k", f[:n], _perp(nominal["normals"]))], axis=1)
        self.internal = f
        self.loaded = loaded

    # ------------------------------------------------------------------------------------- geometry
    def _tips(self, data) -> np.ndarray:
        return np.array([data.geom_xpos[g][:2] for g in self.tips])

    def rigid_fit(self, data) -> tuple[float, np.ndarray]:
        """(theta, translation) of the rigid motion that best maps the fingertip centres at the start to
        the current ones (least squares, 2D Procrustes): the group's pose from the hand's kinematics."""
        a, b = self.tips0, self._tips(data)
        ca, cb = a.mean(0), b.mean(0)
        H = (a - ca).T @ (b - cb)
        theta = math.atan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
        return theta, cb - _rotation(theta) @ ca

    def geometry(self, data, feedback: str | None = None, fit: tuple | None = None) -> dict:
        """Object positions and rotations, contact points and normals, fingertip centres. ``feedback="state"``:
        the cylinders' true poses (MuJoCo's state); ``"kinematic"``: the poses implied by the fingertips
        (:meth:`rigid_fit` applied to the start poses, or ``fit`` when given), which is all a hand
        without object sensing knows and how the paper computed the mass centre."""
        feedback = feedback or self.feedback
        tips = self._tips(data)
        m = len(self.obj_bodies)
        if feedback == "state":
            pos = np.array([data.xipos[b][:2] for b in self.obj_bodies])
            theta = np.array([data.qpos[a] for a in self.obj_rot]) - self.theta0
        else:
            th, tr = fit if fit is not None else self.rigid_fit(data)
            pos = self.positions0 @ _rotation(th).T + tr
            theta = np.full(m, th)
        u = tips - pos[self.finger_objects]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        pts = pos[self.finger_objects] + CYLINDER_RADIUS * u
        v = pos[1:] - pos[:-1]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        cpts = pos[:-1] + CYLINDER_RADIUS * v
        return {
            "positions": pos,
            "points": pts,
            "normals": -u,
            "contact_points": cpts,
            "contact_normals": -v,
            "contact_objects": np.stack([np.arange(m - 1), np.arange(1, m)], axis=1).astype(np.int32),
            "theta": theta,
            "tips": tips,
        }

    def scene(self, geo, mu_scale: float = 1.0) -> SceneBatch:
        cfg = self.grasp.config
        n, r = len(self.finger_objects), len(geo["contact_points"])
        return planar_scene(
            jnp.asarray(geo["positions"]),
            jnp.asarray(self.masses),
            jnp.asarray(self.inertias),
            jnp.asarray(self.finger_objects),
            jnp.asarray(geo["points"]),
            jnp.asarray(geo["normals"]),
            jnp.full(n, cfg.finger_mu * mu_scale),
            jnp.asarray(geo["contact_objects"]),
            jnp.asarray(geo["contact_points"]),
            jnp.asarray(geo["contact_normals"]),
            jnp.full(r, cfg.object_mu * mu_scale),
        )

    def contact_jacobians(self, data, points) -> list[np.ndarray]:
        """D_Cj (2 x 3): contact point velocity of finger j per joint velocity."""
        out = []
        jacp = np.zeros((3, self.model.nv))
        for j, (b, p) in enumerate(zip(self.tip_bodies, points)):
            self.mujoco.mj_jac(self.model, data, jacp, None, np.array([p[0], p[1], 0.0]), b)
            out.append(jacp[:2, self.dofs[j]].copy())
        return out

    def mass_centre(self, geo) -> np.ndarray:
        return (self.masses[:, None] * geo["positions"]).sum(0) / self.masses.sum()

    # ------------------------------------------------------------------------------------ eq (21)
    def torques(self, data, p_Gd) -> np.ndarray:
        """Joint torques (n_fingers, 3): eq (21), the shape term and the tip-orientation hold."""
        fit = self.rigid_fit(data)
        geo = self.geometry(data, fit=fit)
        DCB_DG = np.asarray(group_to_contacts(self.scene(geo)))
        p_G = self.mass_centre(geo)
        theta_G = float(geo["theta"].mean())
        err = np.array([p_Gd[0] - p_G[0], p_Gd[1] - p_G[1], -theta_G])
        dx = (DCB_DG @ err).reshape(-1, 2)
        DC = self.contact_jacobians(data, geo["points"])
        nrm = geo["normals"]
        if self.shape_stiffness:  # each fingertip's residual from the fitted rigid motion
            resid = self.tips0 @ _rotation(fit[0]).T + fit[1] - geo["tips"]
            jacp = np.zeros((3, self.model.nv))
        tau = np.zeros((len(DC), 3))
        for j, J in enumerate(DC):
            f_bias = self.bias_local[j, 0] * nrm[j] + self.bias_local[j, 1] * _perp(nrm[j])
            tau[j] = (self.k_joint / self.l2[j]) * (J.T @ dx[j]) + J.T @ f_bias
            tau[j] += self.tip_hold_torque(data, j)
            if self.shape_stiffness:
                self.mujoco.mj_jac(self.model, data, jacp, None, data.geom_xpos[self.tips[j]], self.tip_bodies[j])
                Jc = jacp[:2, self.dofs[j]]
                tau[j] += self.shape_stiffness * (self.k_joint / self.l2[j]) * (Jc.T @ resid[j])
        return tau

    def tip_hold_torque(self, data, j: int) -> np.ndarray:
        """Finger j's third degree of freedom: eq (21) sets the force at the contact (two components)
        but a finger has three joints, so the turning of its tip about the tip's centre (which rolls the
        spherical tip along the cylinder without moving the tip's centre) is left to this term: a
        spring-damper on link 3's world angle phi = q1 + q2 + q3. It is a pure moment on link 3 (equal
        torques on the three joints, all about z), so it puts no force on the tip's centre."""
        phi = sum(data.qpos[a] for a in self.qadr[j])
        omega = sum(data.qvel[a] for a in self.dofs[j])
        return np.full(3, self.tip_stiffness * (self.phi0[j] - phi) - self.tip_damping * omega)

    def apply(self, data, p_Gd) -> None:
        tau = self.torques(data, p_Gd)
        for j, ids in enumerate(self.act):
            data.ctrl[ids] = tau[j]
        for ids, adr, q0 in zip(self.parked_act, self.parked_qadr, self.parked_q0):  # parked: hold still
            data.ctrl[ids] = self.k_joint * (q0 - data.qpos[adr])


def nominal_geometry(grasp: Grasp) -> dict:
    """The grasp as specified: cylinders at their centres, contacts at the fingers' polar angles."""
    pos = np.asarray(grasp.centres, float)
    m = len(pos)
    touching = [f for f in grasp.fingers if f.touching]
    ang = np.radians([f.angle_deg for f in touching])
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    obj = np.array([f.object for f in touching])
    v = pos[1:] - pos[:-1]
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return {
        "positions": pos,
        "points": pos[obj] + CYLINDER_RADIUS * u,
        "normals": -u,
        "contact_points": (pos[:-1] + pos[1:]) / 2,
        "contact_normals": -v,
        "contact_objects": np.stack([np.arange(m - 1), np.arange(1, m)], axis=1).astype(np.int32),
        "theta": np.zeros(m),
    }


def _rotation(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def _perp(v):
    v = np.asarray(v)
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)

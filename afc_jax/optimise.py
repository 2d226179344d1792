"""Grasp search: finger placements on the objects' rims (discs) or surfaces (spheres) that maximise the
AFC quality of one kind, from many random starts in one jitted computation (``afc-jax optimise``).

Each start draws which object every finger touches (uniformly; kept fixed) and its direction from the
object's centre; the directions (unconstrained vectors, normalised to unit length) are moved by Adam on

    loss = -log Q_tau(kind)  +  w_collision * sum (penetration of a finger point into another object)^2,

with the smoothed quality of ``afc_jax.quality``; tau and the soft maximum's softness are annealed
geometrically (``tau0`` -> ``tau1``, ``soft0`` -> ``soft1``).
After the last step every start's placement is checked exactly (``analyse_batch``, with the careful
re-run): a start succeeds when the chosen kind holds exactly and no finger is inside another object (at a
distance below ``(1 + clearance) r`` from its centre). The best success (largest exact Q) is reported.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._afc import analyse_batch_impl
from ._quality import quality
from ._scene import SceneBatch, SceneError, pack, parse_scene


def _template(scene: dict, fingers: int, mu: float | None):
    """The scene with ``fingers`` placeholder fingers (its own fingers dropped); returns (Scene, mu used)."""
    s = dict(scene)
    if mu is None:
        mus = [f["mu"] for f in scene.get("fingers", [])] or [c["mu"] for c in scene.get("object_contacts", [])]
        mu = float(np.mean(mus)) if mus else 1.0
    d = int(scene.get("dim", 2))
    o = scene["objects"][0]
    p = list(np.asarray(o["position"], float) + float(o.get("radius", 1.0)) * np.eye(d)[0])
    s["fingers"] = [{"object": 0, "point": p, "normal": list(-np.eye(d)[0]), "mu": mu} for _ in range(fingers)]
    parsed = parse_scene(s)
    if parsed.radii is None:
        raise SceneError("objects[*].radius", "is needed to place fingers on the objects")
    return parsed, mu


def place_fingers(base: SceneBatch, radii, objs, u_raw) -> SceneBatch:
    """Unbatched ``base`` with finger f on object ``objs[f]`` at direction ``u_raw[f]`` (any length) from
    its centre, normal pointing to the centre."""
    norm = jnp.linalg.norm(u_raw, axis=-1, keepdims=True)
    u = u_raw / jnp.maximum(norm, 1e-12)
    points = base.positions[objs] + radii[objs][:, None] * u
    return SceneBatch(base.positions, base.masses, base.inertias, base.object_mask, objs, points, -u, base.finger_mu,
                      base.finger_mask, base.contact_objects, base.contact_points, base.contact_normals,
                      base.contact_mu, base.contact_mask, dim=base.dim, friction_edges=base.friction_edges)


def _penetration(base, radii, objs, points, clearance):
    """(F,) squared depth of each finger point inside any object other than its own (with clearance)."""
    dist = jnp.linalg.norm(points[:, None, :] - base.positions[None, :, :], axis=-1)  # (F, M)
    depth = jnp.maximum(radii[None, :] * (1.0 + clearance) - dist, 0.0)
    other = (objs[:, None] != jnp.arange(radii.shape[0])[None, :]) & base.object_mask[None, :]
    return jnp.sum(jnp.where(other, depth, 0.0) ** 2, axis=1)


@functools.partial(jax.jit, static_argnames=("kind", "steps", "every"))
def _search(base, radii, objs, u0, taus, softs, lr, clearance, w_collision, *, kind, steps, every):
    """All starts at once: (final directions (B, F, d), smoothed Q per step (steps, B), snapshots)."""
    opt = optax.adam(lr)
    place = jax.vmap(place_fingers, in_axes=(None, None, 0, 0))

    def loss(u, tau, soft):
        batch = place(base, radii, objs, u)
        Q = getattr(quality(batch, tau, soft), kind)
        pen = jax.vmap(_penetration, in_axes=(None, None, 0, 0, None))(base, radii, objs, batch.finger_points,
                                                                         clearance)
        per = -jnp.log(Q) + w_collision * jnp.sum(pen, axis=1)
        return jnp.sum(per), Q

    def step(carry, ts):
        u, state = carry
        (_, Q), g = jax.value_and_grad(loss, has_aux=True)(u, *ts)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = opt.update(g, state, u)
        u = optax.apply_updates(u, upd)
        u = u / jnp.linalg.norm(u, axis=-1, keepdims=True)  # stay on the unit sphere: steps keep their size
        return (u, state), (Q, u)

    (u, _), (Qs, us) = jax.lax.scan(step, (u0, opt.init(u0)), (taus, softs))
    return u, Qs, us[every - 1::every]


@functools.partial(jax.jit, static_argnames=("careful",))
def _exact(base, radii, objs, u, clearance, careful=False):
    batch = jax.vmap(place_fingers, in_axes=(None, None, 0, 0))(base, radii, objs, u)
    res = analyse_batch_impl(batch, careful=careful)
    pen = jax.vmap(_penetration, in_axes=(None, None, 0, 0, None))(base, radii, objs, batch.finger_points, clearance)
    return res, jnp.all(pen == 0.0, axis=1), batch


def optimise(scene: dict, fingers: int, kind: str = "second", *, starts: int = 128, steps: int = 300,
             seed: int = 0, lr: float = 0.05, tau0: float = 0.03, tau1: float = 1e-4, soft0: float = 0.5,
             soft1: float = 0.02, mu: float | None = None,
             clearance: float = 0.05, w_collision: float = 100.0, every: int = 10) -> dict:
    """Search ``fingers`` finger placements maximising Q of ``kind`` ("first" or "second").

    Returns a dict: ``best`` (the best successful scene in the note's format, or None), its exact
    ``verdicts``, the ``success_rate`` over the starts, per-snapshot convergence (``steps``, best exact Q,
    fraction of starts that succeed), the smoothed Q history and the wall time of the jitted search.
    """
    if kind not in ("first", "second"):
        raise ValueError(f"optimise: kind must be 'first' or 'second', got {kind!r}")
    if not isinstance(fingers, int) or fingers < 1:
        raise ValueError(f"optimise: fingers must be a positive integer, got {fingers!r}")
    template, mu = _template(scene, fingers, mu)
    base = jax.tree_util.tree_map(lambda x: x[0], pack([template]))
    radii = jnp.asarray(template.radii)
    rng = np.random.default_rng(seed)
    objs = jnp.asarray(rng.integers(0, template.m, size=(starts, fingers)), jnp.int32)
    u0 = rng.normal(size=(starts, fingers, template.dim))
    u0 = jnp.asarray(u0 / np.linalg.norm(u0, axis=-1, keepdims=True))
    taus = jnp.asarray(np.geomspace(tau0, tau1, steps))
    softs = jnp.asarray(np.geomspace(soft0, soft1, steps))
    every = max(1, min(every, steps))
    t0 = time.perf_counter()
    u, Qs, snaps = _search(base, radii, objs, u0, taus, softs, lr, clearance, w_collision, kind=kind, steps=steps,
                           every=every)
    u = jax.block_until_ready(u)
    search_s = time.perf_counter() - t0

    def verdicts(uu):
        res, free, batch = _exact(base, radii, objs, uu, clearance)
        undecided = ~(res.first_decided & res.second_decided)
        if bool(jnp.any(undecided)):
            res2, _, _ = _exact(base, radii, objs, uu, clearance, careful=True)
            res = jax.tree_util.tree_map(
                lambda a, b: jnp.where(undecided.reshape((-1,) + (1,) * (a.ndim - 1)), b, a), res, res2)
        holds = res.first_kind if kind == "first" else res.second_kind
        decided = res.first_decided if kind == "first" else res.second_decided
        Q = res.quality_first if kind == "first" else res.quality_second
        ok = holds & decided & free
        return res, np.asarray(ok), np.asarray(jnp.where(ok, Q, 0.0)), batch

    conv = []
    for k in range(snaps.shape[0]):
        _, ok, Q, _ = verdicts(snaps[k])
        conv.append({"step": (k + 1) * every, "best_Q": float(Q.max()), "success_rate": float(ok.mean())})
    res, ok, Q, batch = verdicts(u)
    total_s = time.perf_counter() - t0
    best = None
    out = {"kind": kind, "fingers": fingers, "starts": starts, "steps": steps, "seed": seed, "mu": mu,
           "success_rate": float(ok.mean()), "successes": int(ok.sum()), "search_s": round(search_s, 3),
           "total_s": round(total_s, 3), "convergence": conv,
           "smoothed_Q_best_per_step": np.asarray(Qs).max(axis=1).round(6).tolist(),
           "first_kind_rate": float(np.asarray(res.first_kind).mean()),
           "second_kind_rate": float(np.asarray(res.second_kind).mean())}
    if ok.any():
        b = int(np.argmax(Q))
        s = template.to_json()
        for j, f in enumerate(s["fingers"]):
            f.update(object=int(batch.finger_objects[b, j]), point=np.asarray(batch.finger_points[b, j]).tolist(),
                     normal=np.asarray(batch.finger_normals[b, j]).tolist(), mu=mu)
        best = s
        out.update(best_start=b, best_quality=float(Q[b]),
                   best_first_kind=bool(res.first_kind[b]), best_second_kind=bool(res.second_kind[b]),
                   best_quality_first=float(res.quality_first[b]), best_quality_second=float(res.quality_second[b]))
    out["best"] = best
    return out

"""Grasp search: finger placements on the objects' surfaces (discs, spheres, boxes, polygons, cylinders,
meshes) that maximise the AFC quality of one kind, from many random starts in one jitted computation
(``afc-jax optimise``).

Each start takes one assignment of fingers to objects (the distinct assignments in turn, see
``assignments``; kept fixed) and start directions of the fingers from their objects' centres: random, or
in a quarter of the starts (``structured``) opposite one of the object's contacts (see
``initial_directions``); the directions (unconstrained vectors, normalised to unit length) are moved by
Adam on

    loss = -log Q_tau(kind)  +  w_collision * sum (penetration of a finger point into another object)^2,

with the smoothed quality of ``afc_jax.quality``; tau and the soft maximum's softness are annealed
geometrically (``tau0`` -> ``tau1``, ``soft0`` -> ``soft1``). Half the starts explore with these settings,
the other half refine (steps 5x smaller, tau 30x and softness 5x smaller), which keeps narrow AFC regions
(such as the +-1 degree one of four discs in a line held by two end fingers) from being stepped over.
After the last step every start's placement is checked exactly (``analyse_batch``, with the careful
re-run): a start succeeds when the chosen kind holds exactly and no finger is inside another object or
within ``clearance`` times that object's size of its surface (size: the radius of the disc or sphere of the
same area or volume). The best success (largest exact Q) is reported.

A finger at direction u from its object's mass centre sits where that ray leaves the object's surface,
with the surface's inward normal (``afc_jax._surface.ray_exit``).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._afc import analyse_batch_impl
from ._config import float64
from ._distance import distance
from ._driver import solve_with_careful_rerun
from ._quality import quality
from ._scene import Scene, SceneBatch, SceneError, pack, parse_scene, unpack
from ._shapes import surfaces
from ._surface import Surfaces, depth, ray_exit


def _template(scene: dict, fingers: int, mu: float | None):
    """The scene with ``fingers`` placeholder fingers (its own fingers dropped); returns (Scene, mu used)."""
    s = dict(scene)
    if mu is not None and not (np.isfinite(mu) and mu >= 0):
        raise ValueError(f"mu must be a finite number >= 0, got {mu!r}")
    if mu is None:
        mus = [f["mu"] for f in scene.get("fingers", [])] or [c["mu"] for c in scene.get("object_contacts", [])]
        mu = float(np.mean(mus)) if mus else 1.0
    objects_only = parse_scene({**s, "fingers": []})
    if objects_only.shapes is None or any(x is None for x in objects_only.shapes):
        i = 0 if objects_only.shapes is None else [x is None for x in objects_only.shapes].index(True)
        raise SceneError(f"objects[{i}]", 'needs a "shape" or a "radius" to place fingers on')
    d = objects_only.dim
    s["fingers"] = [{"object": 0, "direction": list(np.eye(d)[0]), "mu": mu} for _ in range(fingers)]
    if s.get("object_contacts") == "auto":  # found once: the template keeps them
        s["object_contacts"] = objects_only.to_json()["object_contacts"]
        s.pop("contact_mu", None), s.pop("contact_tolerance", None)
    return parse_scene(s), mu


def assignments(m: int, fingers: int, starts: int, rng) -> np.ndarray:
    """Which object each finger touches, per start (starts, fingers): the distinct assignments up to
    relabelling the fingers (multisets of objects) taken in turn, so that every one gets about the same
    number of starts; a random choice of them when there are more multisets than starts."""
    combos = list(itertools.islice(itertools.combinations_with_replacement(range(m), fingers), 4 * starts + 1))
    if len(combos) > starts:
        return rng.integers(0, m, size=(starts, fingers))
    return np.array([combos[k % len(combos)] for k in range(starts)])


def initial_directions(template, objs: np.ndarray, structured: float, rng) -> np.ndarray:
    """Start directions (starts, fingers, d): random unit vectors, except that in a fraction ``structured``
    of the starts each finger starts (with 2 degrees of noise) opposite one of its object's contacts, i.e.
    pushing along a contact normal through the centre, where chains of objects are held best."""
    starts, fingers = objs.shape
    d = template.dim
    u = rng.normal(size=(starts, fingers, d))
    away = {i: [] for i in range(template.m)}
    for (a, b), p in zip(template.contact_objects, template.contact_points):
        for o in (int(a), int(b)):
            v = np.asarray(template.positions[o]) - np.asarray(p)
            if np.linalg.norm(v) > 0:
                away[o].append(v / np.linalg.norm(v))
    for k in np.flatnonzero(rng.random(starts) < structured):
        for f in range(fingers):
            cands = away[int(objs[k, f])]
            if cands:
                u[k, f] = cands[rng.integers(len(cands))] + np.radians(2.0) * rng.normal(size=d)
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def place_fingers(base: SceneBatch, surf: Surfaces, objs, u_raw) -> SceneBatch:
    """Unbatched ``base`` with finger f on object ``objs[f]`` where the ray from its mass centre along
    ``u_raw[f]`` (any length) leaves its surface, normal the surface's inward normal there."""
    norm = jnp.linalg.norm(u_raw, axis=-1, keepdims=True)
    u = u_raw / jnp.maximum(norm, 1e-12)
    ray = jax.vmap(lambda o, uu: ray_exit(surf, o, base.positions[o], uu))
    points, normals = ray(objs, u)
    return dataclasses.replace(base, finger_objects=objs, finger_points=points, finger_normals=normals)


def _penetration(base, surf: Surfaces, objs, points, clearance):
    """(F,) squared depth of each finger point inside any object other than its own (with clearance)."""
    M = surf.radius.shape[0]
    inside = jax.vmap(lambda p: jax.vmap(lambda j: depth(surf, j, p))(jnp.arange(M)))(points)  # (F, M)
    d = jnp.maximum(inside + clearance * surf.size[None, :], 0.0)
    other = (objs[:, None] != jnp.arange(M)[None, :]) & base.object_mask[None, :]
    return jnp.sum(jnp.where(other, d, 0.0) ** 2, axis=1)


_penetrations = jax.vmap(_penetration, in_axes=(None, None, 0, 0, None))  # (B, F) over starts


@functools.partial(jax.jit, static_argnames=("kind", "steps", "every", "with_distance"))
def _search(base, surf, objs, u0, taus, softs, lr, clearance, w_collision, w_distance, *, kind, steps, every,
            with_distance):  # fmt: skip
    """All starts at once: (final directions (B, F, d), smoothed Q per step (steps, B), snapshots).
    ``taus``, ``softs``: (steps, B) schedules; ``lr``: (B,) step sizes (per start)."""
    opt = optax.scale_by_adam()  # Adam directions; each start's step size lr[b] is applied below
    place = jax.vmap(place_fingers, in_axes=(None, None, 0, 0))

    def loss(u, tau, soft):
        batch = place(base, surf, objs, u)
        Q = getattr(quality(batch, tau, soft), kind)
        pen = _penetrations(base, surf, objs, batch.finger_points, clearance)
        per = -jnp.log(Q) + w_collision * jnp.sum(pen, axis=1)
        if with_distance:  # the distance to AFC (0 inside the region): pulls the starts outside it in
            per = per + w_distance * getattr(distance(batch), kind)
        return jnp.sum(per), Q

    def step(carry, ts):
        u, state = carry
        (_, Q), g = jax.value_and_grad(loss, has_aux=True)(u, *ts)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = opt.update(g, state, u)
        u = u - lr[:, None, None] * upd
        u = u / jnp.linalg.norm(u, axis=-1, keepdims=True)  # stay on the unit sphere: steps keep their size
        return (u, state), (Q, u)

    (u, _), (Qs, us) = jax.lax.scan(step, (u0, opt.init(u0)), (taus, softs))
    return u, Qs, us[every - 1 :: every]


@dataclasses.dataclass(frozen=True)
class OptimiseResult:
    """What :func:`optimise` found. ``best`` is the best successful placement as a scene in the scene format
    (None when no start succeeded), with its exact verdicts in the ``best_*`` fields; ``convergence`` has,
    every ``every`` steps, the best exact Q and the fraction of starts that succeed; ``search_s`` is the
    wall time of the jitted search, ``total_s`` with the exact checks."""

    kind: str
    fingers: int
    starts: int
    steps: int
    seed: int
    mu: float
    loss: str
    success_rate: float
    successes: int
    search_s: float
    total_s: float
    convergence: list
    smoothed_Q_best_per_step: list
    first_kind_rate: float
    second_kind_rate: float
    best: dict | None = None
    best_start: int | None = None
    best_quality: float | None = None
    best_first_kind: bool | None = None
    best_second_kind: bool | None = None
    best_quality_first: float | None = None
    best_quality_second: float | None = None

    def to_json(self) -> dict:
        """A dict of JSON values (``best`` included)."""
        return dataclasses.asdict(self)


_place_starts = jax.jit(jax.vmap(place_fingers, in_axes=(None, None, 0, 0)))


@functools.partial(jax.jit, static_argnames=("careful",))
def _exact(base, surf, objs, u, clearance, careful=False):
    batch = jax.vmap(place_fingers, in_axes=(None, None, 0, 0))(base, surf, objs, u)
    res = analyse_batch_impl(batch, careful=careful)
    pen = _penetrations(base, surf, objs, batch.finger_points, clearance)
    return res, jnp.all(pen == 0.0, axis=1)


def _verdicts(base, surf, objs, u, clearance, kind: str):
    """The exact check of every start's placement (with the careful re-run, ``afc_jax._driver``): a dict
    of numpy arrays (the :class:`AFCResult` fields, ``free``: no finger inside another object, ``ok``: the
    kind holds, decided, free; ``Q``: its quality where ok, else 0)."""

    def solve(idx, level):  # the in-call spare re-solve, then the careful settings (``_driver.LEVELS``)
        res, free = jax.device_get(_exact(base, surf, objs, u, clearance, careful=level["careful"]))
        out = {f.name: np.asarray(getattr(res, f.name)) for f in dataclasses.fields(res)}
        out["free"] = np.asarray(free)
        return {key: v[idx] for key, v in out.items()}

    r = solve_with_careful_rerun(solve, len(objs), lambda r: (~(r["first_decided"] & r["second_decided"])).astype(int))
    r["ok"] = r[f"{kind}_kind"] & r[f"{kind}_decided"] & r["free"]
    r["Q"] = np.where(r["ok"], r[f"quality_{kind}"], 0.0)
    return r


@float64
def optimise(
    scene: dict | Scene,
    fingers: int,
    kind: str = "second",
    *,
    starts: int = 128,
    steps: int = 300,
    seed: int = 0,
    lr: float = 0.05,
    tau0: float = 0.03,
    tau1: float = 1e-4,
    soft0: float = 0.5,
    soft1: float = 0.02,
    structured: float = 0.25,
    mu: float | None = None,
    clearance: float = 0.05,
    w_collision: float = 100.0,
    every: int = 10,
    loss: str = "quality",
    w_distance: float = 10.0,
) -> OptimiseResult:
    """Search ``fingers`` finger placements maximising Q of ``kind`` ("first" or "second").

    ``loss``: ``"quality"`` (-log of the smoothed Q, the default) or ``"margin"``, which adds
    ``w_distance`` times the kind's distance to AFC (``afc_jax.distance``, the L1 relaxation: 0 inside the
    AFC region, so it only acts on the starts outside it; each step then solves the distance LPs too).

    Returns an :class:`OptimiseResult`. Bad arguments raise ``ValueError`` (a bad scene
    :class:`SceneError`) naming the argument.
    """
    if isinstance(scene, Scene):
        scene = scene.to_json()
    if kind not in ("first", "second"):
        raise ValueError(f"kind must be 'first' or 'second', got {kind!r}")
    if loss not in ("quality", "margin"):
        raise ValueError(f"loss must be 'quality' or 'margin', got {loss!r}")
    if not isinstance(fingers, int) or fingers < 1:
        raise ValueError(f"fingers must be a positive integer, got {fingers!r}")
    template, mu = _template(scene, fingers, mu)
    base = jax.tree_util.tree_map(lambda x: x[0], pack([template]))
    surf = jax.tree_util.tree_map(jnp.asarray, surfaces(list(template.shapes), template.dim))
    rng = np.random.default_rng(seed)
    objs = jnp.asarray(assignments(template.m, fingers, starts, rng), jnp.int32)
    u0 = jnp.asarray(initial_directions(template, np.asarray(objs), structured, rng))
    # two groups of starts in the same computation: "explore" (the given schedule) and "refine" (steps 5x
    # smaller, tau 30x and softness 5x smaller from the start), which holds narrow AFC regions
    refine = np.arange(starts) % 2 == 1
    lrs = jnp.asarray(np.where(refine, lr / 5, lr))
    taus = jnp.asarray(
        np.where(refine, np.geomspace(tau0 / 30, tau1 / 10, steps)[:, None], np.geomspace(tau0, tau1, steps)[:, None])
    )
    softs = jnp.asarray(
        np.where(refine, np.geomspace(soft0 / 5, soft1 / 2, steps)[:, None], np.geomspace(soft0, soft1, steps)[:, None])
    )
    every = max(1, min(every, steps))
    t0 = time.perf_counter()
    u, Qs, snaps = _search(
        base, surf, objs, u0, taus, softs, lrs, clearance, w_collision, w_distance,
        kind=kind, steps=steps, every=every, with_distance=loss == "margin",
    )  # fmt: skip
    u = jax.block_until_ready(u)
    search_s = time.perf_counter() - t0

    conv = []
    for k in range(snaps.shape[0]):
        r = _verdicts(base, surf, objs, snaps[k], clearance, kind)
        conv.append({"step": (k + 1) * every, "best_Q": float(r["Q"].max()), "success_rate": float(r["ok"].mean())})
    res = _verdicts(base, surf, objs, u, clearance, kind)
    ok, Q = res["ok"], res["Q"]
    total_s = time.perf_counter() - t0
    out = {
        "kind": kind,
        "fingers": fingers,
        "starts": starts,
        "steps": steps,
        "seed": seed,
        "mu": mu,
        "loss": loss,
        "success_rate": float(ok.mean()),
        "successes": int(ok.sum()),
        "search_s": round(search_s, 3),
        "total_s": round(total_s, 3),
        "convergence": conv,
        "smoothed_Q_best_per_step": np.asarray(Qs).max(axis=1).round(6).tolist(),
        "first_kind_rate": float(res["first_kind"].mean()),
        "second_kind_rate": float(res["second_kind"].mean()),
    }
    if ok.any():
        b = int(np.argmax(Q))
        out.update(
            best=unpack(jax.device_get(_place_starts(base, surf, objs, u)), template, b).to_json(),
            best_start=b,
            best_quality=float(Q[b]),
            best_first_kind=bool(res["first_kind"][b]),
            best_second_kind=bool(res["second_kind"][b]),
            best_quality_first=float(res["quality_first"][b]),
            best_quality_second=float(res["quality_second"][b]),
        )
    return OptimiseResult(**out)

"""Gradients of the AFC quality: against central finite differences, reverse = forward mode, the smoothed
quality tends to the exact one, and no NaN/inf gradient on degenerate scenes."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen
from afc_jax import quality, quality_and_grad

FIELDS = (
    "positions",
    "masses",
    "inertias",
    "finger_points",
    "finger_normals",
    "finger_mu",
    "contact_points",
    "contact_normals",
    "contact_mu",
)


def scenes_for(dim, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        m = int(rng.integers(1, 4))
        n = int(rng.integers(2 * m + 1, 3 * m + 3))
        out.append(gen.random_scene(rng, dim, m, n, per_contact_mu=bool(rng.random() < 0.5)))
    return out


def random_direction(batch, seed):
    """A random perturbation of every float field of the real (unpadded) entries; symmetric for inertias."""
    rng = np.random.default_rng(seed)
    masks = {
        "positions": batch.object_mask,
        "masses": batch.object_mask,
        "inertias": batch.object_mask,
        "finger_points": batch.finger_mask,
        "finger_normals": batch.finger_mask,
        "finger_mu": batch.finger_mask,
        "contact_points": batch.contact_mask,
        "contact_normals": batch.contact_mask,
        "contact_mu": batch.contact_mask,
    }
    v = {}
    for f in FIELDS:
        x = np.asarray(getattr(batch, f))
        d = rng.normal(size=x.shape)
        if f == "inertias":
            d = 0.5 * (d + np.swapaxes(d, -1, -2))
        mask = np.asarray(masks[f]).reshape(masks[f].shape + (1,) * (x.ndim - 2))
        v[f] = d * mask
    return v


def moved(batch, v, h):
    return eqx.tree_at(
        lambda b: [getattr(b, f) for f in FIELDS], batch, [jnp.asarray(getattr(batch, f)) + h * v[f] for f in FIELDS]
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_gradients_match_finite_differences(dim):
    scenes = scenes_for(dim, 160, seed=40 + dim)
    batch = afc_jax.pack([afc_jax.parse_scene(s) for s in scenes])
    v = random_direction(batch, seed=dim)
    checked = {}
    for kind in ("first", "second"):
        g = jax.jit(lambda h: getattr(quality(moved(batch, v, h)), kind))
        Q0, jvp = jax.jvp(g, (0.0,), (1.0,))
        fd6 = (g(1e-6) - g(-1e-6)) / 2e-6
        fd5 = (g(1e-5) - g(-1e-5)) / 2e-5
        Q0, jvp, fd6, fd5 = map(np.asarray, (Q0, jvp, fd6, fd5))
        scale = np.maximum(np.abs(fd6), 1e-3 * Q0)
        smooth = (Q0 > 0) & (np.abs(fd6 - fd5) <= 1e-7 * scale)  # same optimal bases over +-1e-5: unique optimum
        rel = np.abs(jvp - fd6)[smooth] / scale[smooth]
        assert np.all(np.isfinite(jvp))
        assert rel.max() < 1e-5, (kind, rel.max())
        assert np.all(jvp[Q0 == 0] == 0)  # the kind fails: Q is 0 around the scene
        checked[kind] = (int(smooth.sum()), float(f"{rel.max():.2e}"))
        # reverse mode gives the same directional derivative
        Qr, gr = quality_and_grad(batch, kind)
        dot = sum(np.sum(np.asarray(getattr(gr, f)) * v[f], axis=tuple(range(1, v[f].ndim))) for f in FIELDS)
        np.testing.assert_allclose(dot, jvp, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Qr, Q0, rtol=1e-12)
    print(f"{dim}D: (scenes checked, max relative error) by kind: {checked}, of {len(scenes)} scenes")
    assert checked["first"][0] >= 50 and checked["second"][0] >= 50


def test_exact_quality_equals_the_verdict_path():
    scenes = gen.random_scenes(120, seed=7, degenerate_fraction=0.0)
    for dim in (2, 3):
        sub = [afc_jax.parse_scene(s) for s in scenes if s["dim"] == dim]
        batch = afc_jax.pack(sub)
        Q = quality(batch)
        res = afc_jax.analyse_batch(batch)
        np.testing.assert_allclose(Q.first, res.quality_first, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(Q.second, res.quality_second, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(Q.first_per_object, res.quality_first_per_object, rtol=1e-9, atol=1e-14)


def test_smoothed_quality_tends_to_exact():
    scenes = [afc_jax.parse_scene(s) for s in scenes_for(2, 60, seed=3)]
    batch = afc_jax.pack(scenes)
    exact = quality(batch)
    errs = []
    for tau in (1e-1, 1e-2, 1e-3, 1e-4):
        Qt = quality(batch, tau)
        errs.append(
            max(float(jnp.max(jnp.abs(Qt.first - exact.first))), float(jnp.max(jnp.abs(Qt.second - exact.second))))
        )
        assert jnp.all(jnp.isfinite(Qt.first)) and jnp.all(Qt.second > 0)
    assert errs[-1] < 1e-3 * max(float(exact.second.max()), 1e-3) + 1e-6
    assert errs == sorted(errs, reverse=True)
    # where the kind fails, the smoothed gradient is not zero (an optimiser can walk in)
    fails = np.asarray(exact.second) == 0
    _, g = quality_and_grad(batch, "second", tau=0.1)
    gnorm = np.linalg.norm(np.asarray(g.finger_points).reshape(len(scenes), -1), axis=1)
    assert fails.any() and np.all(gnorm[fails] > 0)


def test_no_nan_gradients_on_degenerate_scenes():
    """Infeasible, rank-deficient, mu = 0, repeated fingers, a finger at the object contact, padding."""
    scenes = gen.random_scenes(80, seed=9, degenerate_fraction=1.0)
    s = gen.paper_case(2)
    s["fingers"].append({"object": 0, "point": [1.0, 0.0], "normal": [-1.0, 0.0], "mu": 0.0})
    scenes += [s, gen.scale_mu(gen.paper_case(3), 0.0)]
    for dim in (2, 3):
        sub = [afc_jax.parse_scene(x) for x in scenes if x["dim"] == dim]
        batch = afc_jax.pack(sub, M=5, F=18, C=5)  # extra padding everywhere
        # each kind exact and smoothed, once in each dimension (each pair compiles a gradient program)
        pairs = (("first", None), ("second", 0.05)) if dim == 2 else (("second", None), ("first", 0.05))
        for kind, tau in pairs:
            Q, g = quality_and_grad(batch, kind, tau)
            assert np.all(np.isfinite(Q))
            for f in FIELDS:
                assert np.all(np.isfinite(np.asarray(getattr(g, f)))), (dim, kind, tau, f)

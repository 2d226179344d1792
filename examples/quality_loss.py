"""Q as a loss term in a user's own JAX optimisation (the README's example): run python examples/quality_loss.py."""

import dataclasses

import jax
import jax.numpy as jnp
import optax

import afc_jax
from afc_jax import generate as gen

scene = gen.line_of_discs(3)  # three unit discs in a line, mu = 1
scene["fingers"] = [gen.finger_on_disc(scene, i, a) for i, a in [(0, 200.0), (1, 80.0), (2, 320.0)]]
batch = afc_jax.pack([afc_jax.parse_scene(scene)])  # a batch of one scene
centres = jnp.asarray(batch.positions[0, batch.finger_objects[0]])
start = jnp.deg2rad(jnp.array([200.0, 80.0, 320.0]))


def grasp(angles):  # finger f at angles[f] on its unit disc
    u = jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)
    return dataclasses.replace(batch, finger_points=(centres + u)[None], finger_normals=(-u)[None])


def loss(angles, tau):
    Q = afc_jax.quality(grasp(angles), tau).second[0]  # smoothed Q_second, differentiable
    return -jnp.log(Q) + 0.5 * jnp.sum((angles - start) ** 2)  # plus the user's own term


opt = optax.adam(0.02)


@jax.jit
def run(angles):
    def step(carry, tau):
        angles, state = carry
        g = jax.grad(loss)(angles, tau)
        upd, state = opt.update(g, state)
        return (optax.apply_updates(angles, upd), state), None

    (angles, _), _ = jax.lax.scan(step, (angles, opt.init(angles)), jnp.geomspace(1e-2, 1e-4, 200))
    return angles


angles = run(start)
print(
    "before:",
    afc_jax.quality(grasp(start)).second,
    "after:",
    afc_jax.quality(grasp(angles)).second,
    "angles:",
    jnp.rad2deg(angles),
)

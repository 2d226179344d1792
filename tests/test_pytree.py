"""afc_jax's pytree classes (``afc_jax._pytree``): leaves and static fields, immutability, rebuilt without
``__init__``, and usable with equinox's tree_at and filters though afc_jax does not import equinox."""

import dataclasses
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afc_jax
from afc_jax import generate as gen


@pytest.fixture(scope="module")
def batch():
    return afc_jax.pack([afc_jax.parse_scene(gen.random_scenes(1, seed=3)[0])])


def test_arrays_are_leaves_and_sizes_are_static(batch):
    leaves, tree = jax.tree.flatten(batch)
    assert len(leaves) == 15 and all(isinstance(x, np.ndarray) for x in leaves)  # with each scene's edges
    other = dataclasses.replace(batch, friction_edges=batch.friction_edges + 1)
    assert jax.tree.structure(other) != tree  # a size is part of the structure: another compiled shape
    back = jax.tree.unflatten(tree, leaves)
    assert type(back) is afc_jax.SceneBatch and back.dim == batch.dim and back.positions is batch.positions
    paths = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(batch)[0]]
    assert paths[0] == ".positions"


def test_frozen_and_rebuilt_with_any_leaves(batch):
    with pytest.raises(dataclasses.FrozenInstanceError):
        batch.masses = batch.masses * 2
    tree = jax.tree.structure(batch)
    odd = jax.tree.unflatten(tree, [None] * tree.num_leaves)  # as jax.grad and .lower() rebuild it
    assert odd.positions is None and odd.dim == batch.dim


def test_replace_jit_and_equinox_tree_at_agree(batch):
    shifted = dataclasses.replace(batch, positions=batch.positions + 1.0)
    also = eqx.tree_at(lambda b: b.positions, batch, batch.positions + 1.0)
    assert type(also) is afc_jax.SceneBatch
    np.testing.assert_array_equal(also.positions, shifted.positions)
    total = jax.jit(lambda b: jnp.sum(b.positions))(shifted)
    assert float(total) == pytest.approx(float(np.sum(batch.positions + 1.0)))
    g = eqx.filter_grad(lambda b: jnp.sum(b.masses**2))(batch)  # non-float leaves get no gradient
    assert g.finger_objects is None
    np.testing.assert_allclose(g.masses, 2 * batch.masses)


def test_importing_afc_jax_does_not_import_equinox():
    code = "import sys, afc_jax, afc_jax.cli; print('equinox' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"

"""Immutable pytree classes: frozen dataclasses registered with JAX, sizes as static fields.

The equinox ``Module`` pattern with JAX's own pytree registry: array fields are the
pytree's leaves (traced under ``jax.jit``), fields made with :func:`static` are part of its structure
(hashable Python values: sizes, flags). Equinox itself took about 0.2 s of every ``import afc_jax`` and
CLI start (a third as much again as afc_jax and numpy together) for these classes alone. The classes work
with equinox's filters and ``tree_at`` where a user has equinox, as with any pytree.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

T = TypeVar("T")


def static(**kw: Any) -> Any:
    """A static field of a :func:`pytree` class (``dataclasses.field`` keyword arguments)."""
    return dataclasses.field(metadata={"static": True}, **kw)


def pytree(cls: type[T]) -> type[T]:
    """``cls`` as a frozen dataclass (identity equality, like equinox modules: fields may be arrays),
    registered as a pytree whose leaves are its non-static fields. Unflattening does not call
    ``__init__`` (JAX rebuilds pytrees with placeholders, ``None`` or abstract values as leaves, which a
    runtime type checker such as jaxtyping's import hook would reject), as in equinox."""
    cls = dataclasses.dataclass(frozen=True, eq=False)(cls)
    fields = dataclasses.fields(cls)
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    keys = tuple(jax.tree_util.GetAttrKey(name) for name in data)

    def flatten(obj):
        return [getattr(obj, name) for name in data], tuple(getattr(obj, name) for name in meta)

    def flatten_with_keys(obj):
        return [(k, getattr(obj, name)) for k, name in zip(keys, data)], tuple(getattr(obj, name) for name in meta)

    def unflatten(aux, children):
        obj = object.__new__(cls)
        for name, value in zip(data, children):
            object.__setattr__(obj, name, value)
        for name, value in zip(meta, aux):
            object.__setattr__(obj, name, value)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


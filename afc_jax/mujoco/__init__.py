"""MuJoCo side of afc-jax (optional extra: ``pip install -e '.[mujoco]'``).

:func:`scene_from_mujoco`: the AFC scene of any MuJoCo contact state, to check a simulated grasp. (The
paper's Section 7 experiment, built on it, is an application in the repository's ``paper_experiment/`` folder.)
"""

try:
    import mujoco as _mujoco  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("afc_jax.mujoco needs the 'mujoco' package: pip install -e '.[mujoco]'") from e

from ._scene import scene_from_mujoco  # noqa: E402

__all__ = ["scene_from_mujoco"]

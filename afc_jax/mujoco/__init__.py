"""MuJoCo side of afc-jax (optional extra: ``pip install -e '.[mujoco]'``).

- :func:`scene_from_mujoco`: the AFC scene of any MuJoCo contact state, to check a simulated grasp.
- The paper's Section 7 experiment: :func:`paper_grasps`, :func:`make_model` (MJCF built from Python),
  :class:`Eq21Controller` (eq 21) and :func:`run_experiment`.
"""

try:
    import mujoco as _mujoco  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("afc_jax.mujoco needs the 'mujoco' package: pip install -e '.[mujoco]'") from e

from ._control import MNM_PER_DEG, Eq21Controller, group_to_contacts, internal_force, planar_scene  # noqa: E402
from ._experiment import (  # noqa: E402
    HALF_PERIOD,
    STROKE,
    contacts_in_state,
    desired_offset,
    grasp_scene,
    paper_grasps,
    run_experiment,
)
from ._model import (  # noqa: E402
    CYLINDER_RADIUS,
    LINKS,
    ExperimentConfig,
    FingerPlacement,
    Grasp,
    build_mjcf,
    finger_ik,
    finger_tip,
    layout,
    make_model,
)
from ._scene import scene_from_mujoco  # noqa: E402

__all__ = [
    "scene_from_mujoco",
    "Eq21Controller",
    "group_to_contacts",
    "internal_force",
    "planar_scene",
    "MNM_PER_DEG",
    "HALF_PERIOD",
    "STROKE",
    "contacts_in_state",
    "desired_offset",
    "grasp_scene",
    "paper_grasps",
    "run_experiment",
    "CYLINDER_RADIUS",
    "LINKS",
    "ExperimentConfig",
    "FingerPlacement",
    "Grasp",
    "build_mjcf",
    "finger_ik",
    "finger_tip",
    "layout",
    "make_model",
]

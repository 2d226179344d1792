"""The paper's Section 7 experiment as an application of afc-jax (Harada & Kaneko 2002): a planar hand of
three-link fingers moving two touching cylinders as one body with the controller of eq (21), simulated in
MuJoCo, with the AFC verdicts of every contact state checked by ``afc_jax.mujoco.scene_from_mujoco`` and
``afc_jax.analyse``. Not part of the installed library: run it from the repository root
(``python sweeps/experiment.py``; needs ``pip install -e '.[mujoco]'``).

- :func:`paper_grasps`, :func:`make_model` (MJCF built from Python), :class:`Eq21Controller` (eq 21) and
  :func:`run_experiment`; pictures in ``paper_experiment.draw``.
"""

from .control import MNM_PER_DEG, Eq21Controller, group_to_contacts, internal_force, planar_scene
from .model import (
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
from .run import HALF_PERIOD, STROKE, contacts_in_state, desired_offset, grasp_scene, paper_grasps, run_experiment

__all__ = [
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

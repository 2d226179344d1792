"""afc-jax: batched active force closure (AFC) of multiple objects (Harada & Kaneko 2002).

Importing afc_jax enables float64 in JAX (``jax_enable_x64``): verdicts are computed in float64 by
default. Set the environment variable ``AFC_JAX_NO_X64=1`` before import to leave JAX's setting alone.
"""

import os as _os

import jax as _jax

if not _os.environ.get("AFC_JAX_NO_X64"):
    _jax.config.update("jax_enable_x64", True)

from ._afc import AFCResult, analyse_batch, directions, lp_programs  # noqa: E402
from ._contacts import cone_edges, point_jacobian, tangent_basis  # noqa: E402
from ._grasp import (  # noqa: E402
    GraspMatrices, build_A, build_DB, build_DCB, build_DG, build_DO, build_MB, build_V, grasp_matrices, mass_centre)
from ._lp import INFEASIBLE, MAX_ITER, NUMERICAL, OPTIMAL, LPResult, solve_lp  # noqa: E402
from ._scene import Scene, SceneBatch, SceneError, bucket_size, group, pack, parse_scene  # noqa: E402
from .analysis import analyse, check, necessary_conditions  # noqa: E402
from .io import load_scenes, read_records  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "AFCResult", "analyse_batch", "directions", "lp_programs", "cone_edges", "point_jacobian", "tangent_basis",
    "GraspMatrices", "build_A", "build_DB", "build_DCB", "build_DG", "build_DO", "build_MB", "build_V",
    "grasp_matrices", "mass_centre", "INFEASIBLE", "MAX_ITER", "NUMERICAL", "OPTIMAL", "LPResult", "solve_lp",
    "Scene", "SceneBatch", "SceneError", "bucket_size", "group", "pack", "parse_scene", "analyse", "check",
    "necessary_conditions", "load_scenes", "read_records", "__version__",
]

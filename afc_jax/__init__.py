"""afc-jax: batched active force closure (AFC) of multiple objects (Harada & Kaneko 2002).

Importing afc_jax changes three JAX settings, unless the environment variable
``AFC_JAX_KEEP_JAX_CONFIG=1`` is set before import:
- ``jax_enable_x64``: verdicts are computed in float64;
- ``jax_cpu_enable_async_dispatch = False`` and, if JAX's CPU backend has not started yet,
  ``--xla_cpu_multi_thread_eigen=false`` in ``XLA_FLAGS``: with the jaxlib used here (0.10.2) the
  simplex loops hung intermittently in ``block_until_ready`` at 0% CPU without them (a known class of
  XLA CPU runtime hangs; both settings are the documented workarounds).
"""

import os as _os

if not _os.environ.get("AFC_JAX_KEEP_JAX_CONFIG"):
    _flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in _flags:
        _os.environ["XLA_FLAGS"] = (_flags + " --xla_cpu_multi_thread_eigen=false").strip()

import jax as _jax  # noqa: E402

if not _os.environ.get("AFC_JAX_KEEP_JAX_CONFIG"):
    _jax.config.update("jax_enable_x64", True)
    _jax.config.update("jax_cpu_enable_async_dispatch", False)

from ._afc import AFCResult, analyse_batch, directions, lp_programs  # noqa: E402
from ._contacts import cone_edges, point_jacobian, tangent_basis  # noqa: E402
from ._grasp import (  # noqa: E402
    GraspMatrices, build_A, build_DB, build_DCB, build_DG, build_DO, build_MB, build_V, grasp_matrices, mass_centre)
from ._lp import INFEASIBLE, MAX_ITER, NUMERICAL, OPTIMAL, LPResult, solve_lp  # noqa: E402
from ._quality import Quality, lp_values, quality, quality_and_grad  # noqa: E402
from ._scene import Scene, SceneBatch, SceneError, bucket_size, group, pack, parse_scene  # noqa: E402
from .analysis import analyse, check, necessary_conditions  # noqa: E402
from .io import load_scenes, read_records  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "AFCResult", "analyse_batch", "directions", "lp_programs", "cone_edges", "point_jacobian", "tangent_basis",
    "GraspMatrices", "build_A", "build_DB", "build_DCB", "build_DG", "build_DO", "build_MB", "build_V",
    "grasp_matrices", "mass_centre", "INFEASIBLE", "MAX_ITER", "NUMERICAL", "OPTIMAL", "LPResult", "solve_lp",
    "Scene", "SceneBatch", "SceneError", "bucket_size", "group", "pack", "parse_scene", "analyse", "check",
    "necessary_conditions", "load_scenes", "read_records", "Quality", "lp_values", "quality", "quality_and_grad",
    "__version__",
]

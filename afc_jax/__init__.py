"""afc-jax: batched active force closure (AFC) of multiple objects (Harada & Kaneko 2002).

Importing afc_jax changes no JAX or XLA setting and no environment variable. The host-side entry points
(:func:`check`, :func:`analyse`, :func:`run_sweep`, :func:`optimise`) compute in float64 inside their own
calls (``jax.enable_x64`` as a context, which does not leak out); the traceable functions
(:func:`analyse_batch`, :func:`quality`, :func:`solve_lp`, the builders) compute in the precision of the
arrays they are given.
"""

from ._afc import AFCResult, analyse_batch, directions, lp_programs
from ._contacts import cone_edges, point_jacobian, tangent_basis
from ._grasp import (
    GraspMatrices,
    Scales,
    build_A,
    build_DB,
    build_DCB,
    build_DG,
    build_DO,
    build_MB,
    build_V,
    grasp_matrices,
    mass_centre,
    normalise,
    scales,
)
from ._distance import Distance, Margin, distance, nnls, signed_margin
from ._lp import INFEASIBLE, MAX_ITER, NUMERICAL, OPTIMAL, LPResult, Status, solve_lp
from ._quality import Quality, lp_values, quality, quality_and_grad
from ._scene import Scene, SceneBatch, SceneError, bucket_size, group, pack, parse_scene, unpack
from ._shapes import Shape
from ._config import enable_compilation_cache as enable_caches
from .analysis import analyse, check, necessary_conditions
from .io import load_scenes, read_records

__version__ = "0.1.0"

__all__ = [
    "AFCResult",
    "analyse_batch",
    "enable_caches",
    "directions",
    "lp_programs",
    "cone_edges",
    "point_jacobian",
    "tangent_basis",
    "GraspMatrices",
    "build_A",
    "build_DB",
    "build_DCB",
    "build_DG",
    "build_DO",
    "build_MB",
    "build_V",
    "grasp_matrices",
    "mass_centre",
    "Scales",
    "normalise",
    "scales",
    "INFEASIBLE",
    "MAX_ITER",
    "NUMERICAL",
    "OPTIMAL",
    "LPResult",
    "Status",
    "solve_lp",
    "Scene",
    "SceneBatch",
    "SceneError",
    "bucket_size",
    "group",
    "pack",
    "parse_scene",
    "unpack",
    "Shape",
    "analyse",
    "check",
    "necessary_conditions",
    "load_scenes",
    "read_records",
    "Distance",
    "Margin",
    "distance",
    "nnls",
    "signed_margin",
    "Quality",
    "lp_values",
    "quality",
    "quality_and_grad",
    "__version__",
]

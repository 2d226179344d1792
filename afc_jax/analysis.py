"""Host-side driver: analyse a list of scenes of any sizes in a few jitted calls, and report.

Scenes are grouped by bucketed shape (``_scene.group``), padded, and sent through
:func:`afc_jax.analyse_batch` in fixed-size chunks (so each shape compiles once).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import jax
import numpy as np

from ._afc import AFCResult, analyse_batch
from ._lp import STATUS_NAMES
from ._scene import Scene, group, pack

CHUNK_SCENES = 4096


def _chunk_size(n: int, chunk_scenes: int) -> int:
    """Batch size for a group of n scenes: a power of two up to ``chunk_scenes`` (few shapes, little padding)."""
    b = 16
    while b < n and b < chunk_scenes:
        b *= 2
    return min(b, chunk_scenes)


def analyse_arrays(scenes: Sequence[Scene], *, chunk_scenes: int = CHUNK_SCENES,
                   progress: Callable[[int], None] | None = None) -> list[dict]:
    """Analyse scenes; return, per scene, a dict of numpy arrays (the fields of :class:`AFCResult`,
    unpadded). ``progress(k)`` is called with the number of scenes finished in each chunk."""
    out: list[dict | None] = [None] * len(scenes)
    for (dim, h, M, F, C), idx in group(scenes).items():
        bs = _chunk_size(len(idx), chunk_scenes)
        for start in range(0, len(idx), bs):
            part = idx[start:start + bs]
            chunk = [scenes[k] for k in part]
            chunk += [chunk[0]] * (bs - len(chunk))  # pad the batch with copies: same shape every call
            res: AFCResult = jax.device_get(analyse_batch(pack(chunk, M=M, F=F, C=C)))
            for b, k in enumerate(part):
                m = scenes[k].m
                row = {name: np.asarray(getattr(res, name))[b] for name in res.__dataclass_fields__}
                for name in ("first_per_object", "first_per_object_decided", "quality_first_per_object",
                             "z_first", "status_first"):
                    row[name] = row[name][:m]
                out[k] = row
            if progress is not None:
                progress(len(part))
    return out  # type: ignore[return-value]


def _verdict(holds, decided):
    return bool(holds) if bool(decided) else None


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def necessary_conditions(scene: Scene, rank_DB: int, rank_DO: int) -> dict:
    """The paper's counting conditions, eqs (16)-(20), and the uniqueness condition (9)."""
    m, n, r = scene.m, scene.n, scene.r
    q, c = (3, 2) if scene.dim == 2 else (6, 3)
    if scene.dim == 2:
        fk = {"bound": "n >= 2 (eq 17)", "holds": n >= 2}
        sk = {"bound": f"n > (3m - 2r)/2 = {(3 * m - 2 * r) / 2:g} (eq 20)", "holds": 2 * n > 3 * m - 2 * r}
    else:
        fk = {"bound": "n >= 3 (eq 16)", "holds": n >= 3}
        sk = {"bound": f"n > 2m - r = {2 * m - r} (eq 19)", "holds": n > 2 * m - r}
    return {
        "first_kind_fingers": fk,
        "second_kind_rank_DB": {"bound": f"rank D_B = qm = {q * m} (eq 18)", "holds": rank_DB == q * m},
        "second_kind_fingers": sk,
        "unique_object_forces": {"bound": f"rank D_O = cr = {c * r} (eq 9)", "holds": rank_DO == c * r},
    }


def report(scene: Scene, row: dict, *, details: bool = False) -> dict:
    """JSON-ready verdicts for one scene (the ``afc-jax check --json`` record, without file/index)."""
    per_obj = [_verdict(h, d) for h, d in zip(row["first_per_object"], row["first_per_object_decided"])]
    first = {"holds": _verdict(row["first_kind"], row["first_decided"]), "per_object": per_obj,
             "quality": float(row["quality_first"]),
             "quality_per_object": [float(x) for x in row["quality_first_per_object"]]}
    second = {"holds": _verdict(row["second_kind"], row["second_decided"]), "quality": float(row["quality_second"])}
    rank_DB, rank_DO = int(row["rank_DB"]), int(row["rank_DO"])
    out = {"dim": scene.dim, "m": scene.m, "n": scene.n, "r": scene.r,
           "first_kind": first, "second_kind": second, "rank_DB": rank_DB, "rank_DO": rank_DO,
           "necessary": necessary_conditions(scene, rank_DB, rank_DO)}
    bad = sorted({STATUS_NAMES[int(s)] for s in np.concatenate([row["status_first"].ravel(), row["status_second"]])
                  if int(s) not in (0, 1)})
    if bad:
        out["lp_warning"] = ("some linear programs did not converge (" + ", ".join(bad)
                             + "); verdicts that depend on them are null")
    if details:
        out["z_first"] = [[_finite(v) for v in zs] for zs in row["z_first"]]
        out["z_second"] = [_finite(v) for v in row["z_second"]]
        out["lp_iterations"] = int(row["iterations"])
    return out


def analyse(scenes: Sequence[Scene], *, details: bool = False, chunk_scenes: int = CHUNK_SCENES,
            progress: Callable[[int], None] | None = None) -> list[dict]:
    """Verdicts for a list of validated scenes, as JSON-ready dicts (see :func:`report`)."""
    rows = analyse_arrays(scenes, chunk_scenes=chunk_scenes, progress=progress)
    return [report(s, r, details=details) for s, r in zip(scenes, rows)]


def check(scene_json: dict, **kw) -> dict:
    """Validate and analyse one scene given as a JSON dict (the note's format)."""
    from ._scene import parse_scene

    return analyse([parse_scene(scene_json)], **kw)[0]

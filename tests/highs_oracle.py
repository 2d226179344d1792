"""An independent reference for eqs (13) and (15): plain numpy matrices built contact by contact from the
JSON scene, and every linear program solved on its own by scipy's HiGHS (``scipy.optimize.linprog``).

It shares no code with afc_jax (not even the scene parser), so agreement tests both the builders and the
batched LP engine. It is also the "plain per-scene HiGHS loop" the benchmarks compare against.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog


def _jac(r):
    if len(r) == 2:
        return np.array([[1.0, 0.0, -r[1]], [0.0, 1.0, r[0]]])
    x, y, z = r
    skew = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.hstack([np.eye(3), -skew])


def _edges(n, mu, h):
    n = np.asarray(n, float) / np.linalg.norm(n)
    if len(n) == 2:
        t = np.array([-n[1], n[0]])
        return np.stack([n + mu * t, n - mu * t], axis=1)
    a = np.array([0.0, 1.0, 0.0]) if abs(n[0]) >= 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return np.stack(
        [n + mu * (np.cos(2 * np.pi * k / h) * t1 + np.sin(2 * np.pi * k / h) * t2) for k in range(h)], axis=1
    )


def matrices(scene: dict, mu_scale: float = 1.0) -> dict:
    """W = D_B^T V, A V, the mass blocks and M_B D_G, built independently with numpy."""
    if "scene" in scene and "objects" not in scene:
        scene = scene["scene"]
    d = scene["dim"]
    q, c = (3, 2) if d == 2 else (6, 3)
    h = 2 if d == 2 else scene.get("friction_edges", 8)
    objs = scene["objects"]
    m = len(objs)
    P = np.array([o["position"] for o in objs], float)
    mass = np.array([o["mass"] for o in objs], float)
    blocks = []
    for o in objs:
        Mi = np.zeros((q, q))
        Mi[:d, :d] = o["mass"] * np.eye(d)
        H = o["inertia"]
        if d == 2:
            Mi[2, 2] = H
        else:
            H = np.asarray(H, float)
            Mi[3:, 3:] = np.diag(H) if H.ndim == 1 else H
        blocks.append(Mi)
    MB = np.zeros((q * m, q * m))
    for i, Mi in enumerate(blocks):
        MB[q * i : q * i + q, q * i : q * i + q] = Mi
    fingers = scene.get("fingers", [])
    contacts = scene.get("object_contacts", [])
    K = len(fingers) + len(contacts)
    DB = np.zeros((c * K, q * m))
    V = np.zeros((c * K, h * K))
    DO = np.zeros((c * len(contacts), q * m))
    for j, f in enumerate(fingers):
        i = f["object"]
        DB[c * j : c * j + c, q * i : q * i + q] = _jac(np.asarray(f["point"], float) - P[i])
        V[c * j : c * j + c, h * j : h * j + h] = _edges(f["normal"], f["mu"] * mu_scale, h)
    for t, ct in enumerate(contacts):
        i, l = ct["objects"]
        p = np.asarray(ct["point"], float)
        row = slice(c * t, c * t + c)
        DO[row, q * i : q * i + q] += _jac(p - P[i])
        DO[row, q * l : q * l + q] -= _jac(p - P[l])
        k = len(fingers) + t
        DB[c * k : c * k + c] = DO[row]
        V[c * k : c * k + c, h * k : h * k + h] = _edges(ct["normal"], ct["mu"] * mu_scale, h)
    W = DB.T @ V
    AV = DO @ np.linalg.inv(MB) @ W
    pG = (mass[:, None] * P).sum(0) / mass.sum()
    DG = np.zeros((q * m, q))
    for i in range(m):
        DG[q * i : q * i + d] = _jac(P[i] - pG)
        DG[q * i + d : q * i + q, d:] = np.eye(q - d)
    return dict(q=q, m=m, W=W, AV=AV, blocks=blocks, MBDG=MB @ DG, DB=DB, DO=DO)


class OracleUnknown(RuntimeError):
    """HiGHS could not decide a program with any of its methods."""


def _lp(G, t):
    """Optimal value of min 1^T lam s.t. G lam = t, lam >= 0 (inf if infeasible)."""
    if G.shape[1] == 0:
        return 0.0 if np.allclose(t, 0) else np.inf
    messages = []
    for method in ("highs", "highs-ds", "highs-ipm"):
        r = linprog(np.ones(G.shape[1]), A_eq=G, b_eq=t, bounds=(0, None), method=method)
        if r.status == 0:
            return float(r.fun)
        if r.status == 2:
            return np.inf
        messages.append(f"{method}: {r.message}")
    raise OracleUnknown("; ".join(messages))


def oracle(scene: dict, mu_scale: float = 1.0, *, all_values: bool = False, spanning: bool = False) -> dict:
    """Verdicts by HiGHS. With ``all_values=False`` a kind stops at its first infeasible direction.
    ``spanning``: the q + 1 directions e_1..e_q, -(e_1 + .. + e_q)/sqrt(q) instead of the 2q (verdicts only:
    ``afc-jax check --verdicts-only``; the z values are then those directions')."""
    mats = matrices(scene, mu_scale)
    q, m, W, AV = mats["q"], mats["m"], mats["W"], mats["AV"]
    dirs = np.vstack([np.eye(q), -np.ones((1, q)) / np.sqrt(q)]) if spanning else np.vstack([np.eye(q), -np.eye(q)])
    z_first, per_object = [], []
    for i in range(m):
        G = np.vstack([W[q * i : q * i + q], AV])
        zs = []
        for e in dirs:
            t = np.concatenate([mats["blocks"][i] @ e, np.zeros(AV.shape[0])])
            zs.append(_lp(G, t))
            if not all_values and not np.isfinite(zs[-1]):
                break
        z_first.append(zs)
        per_object.append(bool(len(zs) == len(dirs) and np.all(np.isfinite(zs))))
    z_second = []
    for e in dirs:
        z_second.append(_lp(W, mats["MBDG"] @ e))
        if not all_values and not np.isfinite(z_second[-1]):
            break
    second = bool(len(z_second) == len(dirs) and np.all(np.isfinite(z_second)))
    return dict(
        first_kind=all(per_object), per_object=per_object, second_kind=second, z_first=z_first, z_second=z_second
    )


def report_key(row: dict) -> tuple:
    """``(first kind, per object, second kind)`` of an afc_jax report (``afc-jax check --json``'s record)."""
    return (row["first_kind"]["holds"], tuple(row["first_kind"]["per_object"]), row["second_kind"]["holds"])


def robust_key(scene: dict) -> tuple | None:
    """``(first kind, per object, second kind)`` by HiGHS, or None for a close call: an answer that changes
    with mu x 0.97 or x 1.03, or that HiGHS could not give (the campaigns do not count those)."""
    try:
        keys = [oracle(scene, f) for f in (1.0, 0.97, 1.03)]
    except OracleUnknown:
        return None
    ref, lo, hi = ((o["first_kind"], tuple(o["per_object"]), o["second_kind"]) for o in keys)
    return ref if ref == lo == hi else None


def judge(row: dict, scene: dict) -> tuple[str, tuple | None]:
    """How an afc_jax report of ``scene`` compares with HiGHS on it: ``("undecided", None)`` where a verdict
    of the report is null, ``("close", None)`` for a close call (:func:`robust_key`), else ``("agree", ref)``
    or ``("disagree", ref)`` with HiGHS's ``(first kind, per object, second kind)``."""
    ours = report_key(row)
    if None in (ours[0], ours[2], *ours[1]):
        return "undecided", None
    ref = robust_key(scene)
    if ref is None:
        return "close", None
    return ("agree" if ours == ref else "disagree"), ref


def rank(M: np.ndarray, rtol: float = 1e-9) -> int:
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * s.max())) if s.max() > 0 else 0

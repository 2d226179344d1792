"""Host-side pictures of sweeps (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def heatmap(npz_path: str | Path, kind: str, out_png: str | Path) -> None:
    """Quality of one kind ("first" or "second") over the first two axes of a grid sweep, with the AFC
    boundary drawn. Axes beyond the first two are reduced by the maximum (the best value of the others)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(npz_path)
    names = [k[5:] for k in data.files if k.startswith("axis_")]
    Q = data[f"quality_{kind}"]
    if Q.ndim < 2:
        raise ValueError("heatmap: needs a grid sweep with at least two axes")
    Q = Q.reshape(Q.shape[:2] + (-1,)).max(axis=2)
    x, y = data[f"axis_{names[0]}"], data[f"axis_{names[1]}"]
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    im = ax.pcolormesh(x, y, Q.T, shading="nearest", cmap="viridis")
    if (Q > 0).any() and (Q == 0).any():
        ax.contour(x, y, (Q.T > 0).astype(float), levels=[0.5], colors="w", linewidths=1.0)
    fig.colorbar(im, ax=ax, label=f"Q_{kind}")
    ax.set_xlabel(f"{names[0]} (deg)" if "angle" in names[0] or names[0].startswith("a") else names[0])
    ax.set_ylabel(f"{names[1]} (deg)" if "angle" in names[1] or names[1].startswith("a") else names[1])
    ax.set_title(f"{kind} kind AFC: quality Q (white: boundary)")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def draw_scene(scene: dict, out_png: str | Path, *, title: str = "") -> None:
    """Draw a scene in the note's format: objects (discs; spheres seen from +z), contact points, the
    friction-cone edges of every contact (2D exact edges; 3D: the cone's outline in the xy-plane) and the
    fingers as arrows along their normals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for i, o in enumerate(scene["objects"]):
        x, y = o["position"][:2]
        r = o.get("radius", 0.5)
        ax.add_patch(plt.Circle((x, y), r, fill=False, lw=1.5, color="0.3"))
        ax.annotate(str(i), (x, y), ha="center", va="center", color="0.3")
    size = max(o.get("radius", 0.5) for o in scene["objects"])

    def cone(p, n, mu, color):
        n = np.asarray(n[:2], float)
        if np.linalg.norm(n) < 1e-12:
            return
        n = n / np.linalg.norm(n)
        t = np.array([-n[1], n[0]])
        for s in (1.0, -1.0):
            e = (n + s * mu * t) / np.hypot(1.0, mu)
            ax.plot([p[0], p[0] - 0.45 * size * e[0]], [p[1], p[1] - 0.45 * size * e[1]], color=color, lw=0.8)

    for c in scene.get("object_contacts", []):
        p = c["point"][:2]
        ax.plot(*p, "o", color="tab:blue", ms=4)
        cone(p, [-v for v in c["normal"]], c["mu"], "tab:blue")  # drawn outside object i, like a finger's
    for j, f in enumerate(scene.get("fingers", [])):
        p, n = np.asarray(f["point"][:2], float), np.asarray(f["normal"][:2], float)
        ax.annotate("", xy=p, xytext=p - 0.6 * size * n, arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.5))
        cone(p, f["normal"], f["mu"], "tab:red")
        ax.annotate(f"f{j}", p - 0.7 * size * n, color="tab:red", ha="center", va="center", fontsize=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.15)
    ax.set_title(title or "scene: objects, contacts (blue), fingers (red) and friction cones")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)

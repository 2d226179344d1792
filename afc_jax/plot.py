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

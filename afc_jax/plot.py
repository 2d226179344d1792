"""Host-side pictures of sweeps and scenes (matplotlib's object API: no pyplot, so the caller's backend is
never switched and no window opens)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np


UNITS = {
    "finger_angle": "deg",
    "finger_azimuth": "deg",
    "finger_elevation": "deg",
    "finger_perimeter": "fraction of the perimeter",
    "finger_site": "surface sample",
    "object_position": "length",
    "finger_object": "object index",
    "mu": "",
}


def _axes(data) -> list[dict]:
    """Axis names and kinds of a sweep.npz, in grid order."""
    if "axes_json" in data.files:
        return json.loads(str(data["axes_json"]))
    return [{"name": k[5:], "kind": "", "index": -1} for k in data.files if k.startswith("axis_")]


def _label(ax: dict) -> str:
    unit = UNITS.get(ax["kind"], "")
    return f"{ax['name']} ({unit})" if unit else ax["name"]


_VERDICTS = {"first": "first_kind_all", "second": "second_kind"}


def reduce_grid(data, kind: str, at: dict | None = None, field: str = "quality"):
    """Q (or another ``field``: ``margin``, or ``verdict``: 1 where the kind holds, 0 where not) of one kind
    on the first two axes of a grid sweep. Other axes are fixed where ``at`` names them (``{axis name:
    value}``, the nearest grid value: a slice) and reduced by the maximum otherwise (a marginal: the best
    over the other axes). Returns (values (n0, n1), axes, description of the reduction)."""
    axes = _axes(data)
    Q = data[_VERDICTS[kind]].astype(float) if field == "verdict" else data[f"{field}_{kind}"]
    if Q.ndim < 2:
        raise ValueError("heatmap: needs a grid sweep with at least two axes")
    at = at or {}
    unknown = set(at) - {a["name"] for a in axes}
    if unknown:
        raise ValueError(f"heatmap: no axis named {sorted(unknown)}")
    how = []
    for k in range(Q.ndim - 1, 1, -1):
        name = axes[k]["name"]
        if name in at:
            vals = data[f"axis_{name}"]
            i = int(np.argmin(np.abs(vals - at[name])))
            Q = np.take(Q, i, axis=k)
            how.append(f"{name} = {vals[i]:g}")
        else:
            Q = Q.max(axis=k)
            how.append(f"max over {name}")
    return Q, axes, ", ".join(reversed(how))


def _grid_map(npz_path, kind, at, field, draw, colour_label: str, title: str, out_png):
    """The frame shared by the grid pictures: ``field`` of one kind reduced to the first two axes
    (``reduce_grid``), ``draw(ax, x, y, values)`` returning the colour mesh, labels, title, file."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    data = np.load(npz_path)
    values, axes, how = reduce_grid(data, kind, at, field=field)
    x, y = data[f"axis_{axes[0]['name']}"], data[f"axis_{axes[1]['name']}"]
    W, H = 5.5, 4.7
    fig = Figure(figsize=(W, H))
    ax = fig.subplots()
    # margins in inches, not tight_layout (a third of a picture's time); room for tick labels of six
    # characters, a two-line title, and the colour bar's ticks and label (``tests/test_sweep.py`` checks
    # that no text leaves the picture)
    right = 0.2 + 0.17 * colour_label.count("\n")
    fig.subplots_adjust(left=0.8 / W, right=1 - right / W, bottom=0.6 / H, top=1 - (0.55 if how else 0.38) / H)
    im = draw(ax, x, y, values)
    fig.colorbar(im, ax=ax, label=colour_label)
    ax.set_xlabel(_label(axes[0]))
    ax.set_ylabel(_label(axes[1]))
    ax.set_title(title + (f"\n({how})" if how else ""), fontsize=10)
    if out_png is not None:
        fig.savefig(out_png, dpi=110)
    return fig


def heatmap(npz_path: str | Path, kind: str, out_png: str | Path | None = None, *, at: dict | None = None):
    """Quality of one kind ("first" or "second") over the first two axes of a grid sweep, with the AFC
    boundary (Q = 0 against Q > 0) drawn in white. Axes beyond the first two are sliced or maximised, see
    ``reduce_grid``; the title says which. A kind that holds nowhere is said so on the picture. A sweep of
    verdicts only (no Q stored) gets where the kind holds and where not, in two colours. Writes
    ``out_png`` when given; returns the matplotlib Figure (displayable in a notebook)."""
    with np.load(npz_path) as data:  # its table of contents only
        verdicts = f"quality_{kind}" not in data.files

    def draw(ax, x, y, Q):
        top = float(Q.max()) if Q.max() > 0 else 1.0  # Q >= 0; a kind that holds nowhere gets the colour of 0
        im = ax.pcolormesh(x, y, Q.T, shading="nearest", cmap="viridis", vmin=0.0, vmax=top)
        if (Q > 0).any() and (Q == 0).any():
            ax.contour(x, y, (Q.T > 0).astype(float), levels=[0.5], colors="w", linewidths=1.0)
        elif not (Q > 0).any():
            ax.text(0.5, 0.5, f"the {kind} kind holds nowhere\nin this sweep", transform=ax.transAxes,
                    ha="center", va="center", color="w", fontsize=12,
                    bbox=dict(facecolor="0.2", alpha=0.7, edgecolor="none"))  # fmt: skip
        return im

    if verdicts:
        label = f"1: the {kind} kind holds, 0: not"
        title = f"{kind} kind of AFC (verdicts only), white line = boundary"
        return _grid_map(npz_path, kind, at, "verdict", draw, label, title, out_png)
    label = f"Q_{kind}  (0: the {kind} kind does not hold)"
    title = f"{kind} kind of AFC: quality, white line = boundary"
    return _grid_map(npz_path, kind, at, "quality", draw, label, title, out_png)


def margin_map(npz_path: str | Path, kind: str, out_png: str | Path | None = None, *, at: dict | None = None):
    """The signed margin of one kind over the first two axes of a grid sweep (``afc_jax._distance``: the
    unit-free Q where the kind holds, minus the distance to AFC where it fails), in a diverging colour map
    centred on 0, the AFC boundary (margin 0) drawn in black. Returns the Figure."""
    from matplotlib.colors import TwoSlopeNorm

    def draw(ax, x, y, Mg):
        lo, hi = min(float(Mg.min()), -1e-12), max(float(Mg.max()), 1e-12)
        im = ax.pcolormesh(x, y, Mg.T, shading="nearest", cmap="RdBu", norm=TwoSlopeNorm(0.0, lo, hi))
        if (Mg > 0).any() and (Mg <= 0).any():
            ax.contour(x, y, (Mg.T > 0).astype(float), levels=[0.5], colors="k", linewidths=1.0)
        return im

    label = f"margin_{kind}: unit-free Q (> 0)\nor minus the distance to AFC (< 0)"
    title = f"{kind} kind: signed margin, black line = AFC boundary"
    return _grid_map(npz_path, kind, at, "margin", draw, label, title, out_png)


def tolerance_map(npz_path: str | Path, kind: str, out_png: str | Path | None = None, *, at: dict | None = None):
    """Placement tolerance of one kind (degrees: the largest change of every finger angle that keeps the
    kind, ``afc_jax._tolerance``) over the first two axes of a grid sweep, the most tolerant placement
    marked. Returns the Figure."""

    def draw(ax, x, y, T):
        im = ax.pcolormesh(x, y, T.T, shading="nearest", cmap="magma", vmin=0.0, vmax=max(float(T.max()), 1e-12))
        if T.max() > 0:
            i, j = np.unravel_index(int(np.argmax(T)), T.shape)
            ax.plot(x[i], y[j], "c*", ms=12, label=f"most tolerant: +-{T.max():g} deg")
            ax.legend(loc="upper right", fontsize=8)
        return im

    label = f"tolerance of the {kind} kind (deg; 0: it fails)"
    return _grid_map(npz_path, kind, at, "tolerance", draw, label, f"{kind} kind: placement tolerance", out_png)


def sample_marginals(summary: dict, out_png: str | Path):
    """A random-sample sweep's per-axis marginals (``sweep.json``'s ``estimates``): for every axis, the
    fraction of the samples in each bin that have each kind, with the overall fraction and its 95%
    interval in the title. Returns the Figure."""
    from matplotlib.figure import Figure

    est = summary["estimates"]
    names = list(est["first"]["marginals"])
    cols = min(4, len(names))
    rows = -(-len(names) // cols)
    W, H = 3.2 * cols, 2.4 * rows + 0.6
    fig = Figure(figsize=(W, H))
    axs = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    # margins in inches, not tight_layout (0.35-0.39 s for twelve panels, a third of the picture's time)
    fig.subplots_adjust(left=0.45 / W, right=1 - 0.15 / W, bottom=0.35 / H, top=1 - 0.85 / H, wspace=0.25,
                        hspace=0.5)  # fmt: skip
    for ax, name in zip(axs, names):
        for kind, color in (("first", "tab:blue"), ("second", "tab:orange")):
            m = est[kind]["marginals"][name]
            e = np.asarray(m["bin_edges"])
            if len(e) > 1:
                ax.step(e[:-1], m["fraction"], where="post", color=color, label=f"{kind} kind")
        ax.set_title(name, fontsize=9)
        ax.set_ylim(bottom=0)
    for ax in axs[len(names) :]:
        ax.set_visible(False)
    axs[0].legend(fontsize=7)
    f, s2 = est["first"], est["second"]
    fig.suptitle(
        f"fraction with the first kind {f['fraction']:.3%} [{f['ci95'][0]:.3%}, {f['ci95'][1]:.3%}], second "
        f"{s2['fraction']:.3%} [{s2['ci95'][0]:.3%}, {s2['ci95'][1]:.3%}] (95%)",
        fontsize=9,
    )
    fig.savefig(out_png, dpi=110)
    return fig


def marginals(npz_path: str | Path, out_png: str | Path):
    """For each axis of a grid sweep: the fraction of placements with each kind of AFC at each value of
    that axis (all other axes free), one panel per axis. Returns the Figure."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    data = np.load(npz_path)
    axes = _axes(data)
    first, second = data["first_kind_all"], data["second_kind"]
    W, H = 3.6 * len(axes), 3.2
    fig = Figure(figsize=(W, H))
    panels = fig.subplots(1, len(axes), squeeze=False)
    # margins in inches, not tight_layout (see _grid_map)
    fig.subplots_adjust(left=0.75 / W, right=1 - 0.15 / W, bottom=0.6 / H, top=1 - 0.15 / H, wspace=0.3)
    for k, (ax, panel) in enumerate(zip(axes, panels[0])):
        other = tuple(i for i in range(first.ndim) if i != k)
        x = data[f"axis_{ax['name']}"]
        panel.plot(x, first.mean(axis=other), "-", color="tab:blue", label="first kind")
        panel.plot(x, second.mean(axis=other), "-", color="tab:orange", label="second kind")
        panel.set_xlabel(_label(ax))
        panel.set_ylim(bottom=0)
        panel.grid(alpha=0.3)
    panels[0][0].set_ylabel("fraction of placements with AFC")
    panels[0][0].legend(fontsize=8)
    fig.savefig(out_png, dpi=110)
    return fig


def convergence(result: dict, out_png: str | Path) -> None:
    """Convergence of ``afc-jax optimise``: the best smoothed Q over the starts at every step, and at every
    snapshot the best exact Q and the fraction of starts whose placement has the kind exactly."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    fig = Figure(figsize=(9, 3.4))
    (a, b) = fig.subplots(1, 2)
    sm = result["smoothed_Q_best_per_step"]
    a.semilogy(range(1, len(sm) + 1), sm, color="0.5", label="best smoothed Q_tau")
    conv = result["convergence"]
    steps = [c["step"] for c in conv]
    best = [c["best_Q"] for c in conv]
    if any(v > 0 for v in best):
        a.semilogy(steps, [v if v > 0 else float("nan") for v in best], "o-", ms=3, label="best exact Q")
    a.set_xlabel("step")
    a.set_ylabel("quality")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(steps, [c["success_rate"] for c in conv], "o-", ms=3)
    b.set_xlabel("step")
    b.set_ylabel(f"starts with the {result['kind']} kind")
    b.set_ylim(0, 1)
    b.grid(alpha=0.3)
    fig.suptitle(f"{result['fingers']} fingers, {result['kind']} kind, {result['starts']} starts", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


def draw_scene(scene, out_png: str | Path | io.IOBase, *, title: str = "") -> None:
    """Draw a scene (a dict in the scene format or a :class:`~afc_jax.Scene`): the objects' shapes (2D in
    the plane, 3D in perspective), contact points, the friction-cone edges of every contact and the fingers
    as arrows along their normals. ``out_png``: a path, or a binary file the PNG is written to."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    from ._scene import parse_scene

    sc = parse_scene(scene)
    fig = Figure(figsize=(6, 4.5))
    if sc.dim == 3:
        _draw_3d(fig, sc)
    else:
        _draw_2d(fig.subplots(), sc)
    fig.axes[0].set_title(title or "scene: objects, contacts (blue), fingers (red) and friction cones")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


def _object_size(sc) -> float:
    sizes = [s.size for s in sc.shapes if s is not None] if sc.shapes is not None else []
    return max(sizes) if sizes else 0.5


def _draw_2d(ax, sc) -> None:
    from matplotlib.patches import Circle, Polygon

    for i in range(sc.m):
        shape = sc.shapes[i] if sc.shapes is not None else None
        x, y = sc.positions[i]
        if shape is None:
            ax.plot(x, y, "s", color="0.3", ms=6)
        elif shape.vertices is None:
            ax.add_patch(Circle(shape.centre, shape.radius, fill=False, lw=1.5, color="0.3"))
        else:
            ax.add_patch(Polygon(shape.vertices, closed=True, fill=False, lw=1.5, color="0.3"))
        ax.annotate(str(i), (x, y), ha="center", va="center", color="0.3")
    size = _object_size(sc)

    def cone(p, n, mu, color):
        t = np.array([-n[1], n[0]])
        for s in (1.0, -1.0):
            e = (n + s * mu * t) / np.hypot(1.0, mu)
            ax.plot([p[0], p[0] - 0.45 * size * e[0]], [p[1], p[1] - 0.45 * size * e[1]], color=color, lw=0.8)

    for p, n, mu in zip(sc.contact_points, sc.contact_normals, sc.contact_mu):
        ax.plot(*p, "o", color="tab:blue", ms=4)
        cone(p, -n, mu, "tab:blue")  # drawn outside object i, like a finger's
    for j, (p, n, mu) in enumerate(zip(sc.finger_points, sc.finger_normals, sc.finger_mu)):
        ax.annotate("", xy=p, xytext=p - 0.6 * size * n, arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.5))
        cone(p, n, mu, "tab:red")
        ax.annotate(f"f{j}", p - 0.7 * size * n, color="tab:red", ha="center", va="center", fontsize=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.15)


def _draw_3d(fig, sc) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax = fig.add_subplot(projection="3d")
    pts = [sc.positions, sc.finger_points, sc.contact_points]
    for i in range(sc.m):
        shape = sc.shapes[i] if sc.shapes is not None else None
        if shape is None:
            ax.scatter(*sc.positions[i], color="0.3", marker="s")
            continue
        tri = shape.triangles(24)
        ax.add_collection3d(Poly3DCollection(tri, facecolor=(0.6, 0.6, 0.65, 0.25), edgecolor=(0.3, 0.3, 0.3, 0.15),
                                             lw=0.3))  # fmt: skip
        pts.append(tri.reshape(-1, 3))
        ax.text(*sc.positions[i], str(i), color="0.2")
    size = _object_size(sc)
    if sc.r:
        ax.scatter(*sc.contact_points.T, color="tab:blue", s=8)
    for j, (p, n) in enumerate(zip(sc.finger_points, sc.finger_normals)):
        ax.quiver(*(p - 0.7 * size * n), *(0.7 * size * n), color="tab:red", lw=1.5)
        ax.text(*(p - 0.8 * size * n), f"f{j}", color="tab:red", fontsize=8)
    allp = np.concatenate([np.reshape(x, (-1, 3)) for x in pts if len(x)])
    lo, hi = allp.min(0), allp.max(0)
    c, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-12) * 1.15
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))

"""Matplotlib pictures of the experiment (host side): frames of the hand and Fig. 7-style plots."""

from __future__ import annotations

import math

import numpy as np

from .model import CYLINDER_RADIUS, LINKS


def draw_frame(ax, result: dict, k: int, *, title: str | None = None) -> None:
    """Draw recorded frame ``k`` of a :func:`run_experiment` result: cylinders (with a radius line that
    shows each one's rotation), finger links and tips, the mass centre and its desired position."""
    from matplotlib.patches import Circle

    fr = result["frames"][k]
    grasp, lay = result["grasp"], result["layout"]
    cfg = grasp.config
    for i, (p, th) in enumerate(zip(fr["positions"], fr["theta"])):
        ax.add_patch(Circle(p, CYLINDER_RADIUS, fc=("#9ecae1", "#fdae6b")[i % 2], ec="k", lw=0.8))
        ax.plot(
            [p[0], p[0] + CYLINDER_RADIUS * math.cos(th)], [p[1], p[1] + CYLINDER_RADIUS * math.sin(th)], "k-", lw=1
        )
    q = np.asarray(fr["q"]).reshape(-1, 3)
    for j, (b, qj) in enumerate(zip(lay["bases"], q)):
        pts, a, pnt = [np.asarray(b)], 0.0, np.asarray(b, float)
        for qi, li in zip(qj, LINKS):
            a += qi
            pnt = pnt + li * np.array([math.cos(a), math.sin(a)])
            pts.append(pnt)
        pts = np.array(pts)
        parked = not grasp.fingers[j].touching
        ax.plot(pts[:, 0], pts[:, 1], "-", color="0.6" if parked else "0.25", lw=3, solid_capstyle="round")
        ax.plot(pts[:-1, 0], pts[:-1, 1], "o", color="0.1", ms=3)
        ax.add_patch(Circle(pts[-1], cfg.tip_radius, fc="0.6" if parked else "#e34a33", ec="k", lw=0.5))
    row = result["trajectory"][k]
    ax.plot(row[1], row[2], "k+", ms=8)
    ax.plot(row[3], row[4], "x", color="#31a354", ms=6)
    ax.set_aspect("equal")
    ax.set_xlim(-0.085, 0.075)
    ax.set_ylim(-0.065, 0.065)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title if title is not None else f"t = {row[0]:.1f} s", fontsize=9)


def frame_strip(result: dict, path, times=(0.0, 6.5, 13.0, 19.5, 26.0), label: str = "") -> None:
    """A strip of frames at the given times (s), saved to ``path``."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    t = result["trajectory"][:, 0]
    fig = Figure(figsize=(2.3 * len(times), 2.4))
    axes = fig.subplots(1, len(times))
    for ax, tt in zip(axes, times):
        k = int(np.argmin(np.abs(t - tt)))
        draw_frame(ax, result, k)
    if label:
        fig.suptitle(label, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def fig7(results: dict, path, title: str = "") -> None:
    """The paper's Fig. 7 for each run: mass centre against the desired one (x and y, mm) and both
    cylinders' rotation angles (deg). ``results``: {label: run_experiment result}."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is never touched

    fig = Figure(figsize=(10, 2.8 * len(results)))
    axes = fig.subplots(len(results), 2, squeeze=False)
    for row, (label, res) in zip(axes, results.items()):
        tr = res["trajectory"]
        t = tr[:, 0]
        x0, y0 = tr[0, 3], tr[0, 4]
        row[0].plot(t, (tr[:, 3] - x0) * 1e3, "--", color="#31a354", label="desired x")
        row[0].plot(t, (tr[:, 1] - x0) * 1e3, "-", color="#3182bd", label="p_G x")
        row[0].plot(t, (tr[:, 4] - y0) * 1e3, "--", color="#fd8d3c", label="desired y")
        row[0].plot(t, (tr[:, 2] - y0) * 1e3, "-", color="#e6550d", label="p_G y")
        row[0].set_ylabel("mass centre [mm]")
        row[0].set_title(
            f"{label}: mass centre, max error {res['summary']['max_tracking_error_mm']:.3g} mm", fontsize=8
        )
        row[0].legend(fontsize=7, ncol=2)
        row[1].plot(t, tr[:, 5], "-", color="#3182bd", label="theta_1 (left)")
        row[1].plot(t, tr[:, 6], "--", color="#e6550d", label="theta_2 (right)")
        row[1].set_ylabel("rotation [deg]")
        row[1].set_title(
            f"{label}: angles, max |theta_1 - theta_2| {res['summary']['max_relative_rotation_deg']:.3g} deg",
            fontsize=8,
        )
        row[1].legend(fontsize=7)
        lim = max(5.0, float(np.abs(tr[:, 5:7]).max()) * 1.1)
        row[1].set_ylim(-lim, lim) if lim < 200 else row[1].set_yscale("symlog")
        for ax in row:
            ax.set_xlabel("t [s]")
            ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)

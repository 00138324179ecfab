"""Figures (Matplotlib, non-interactive): they read plain data, never solver objects."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["relative_distances", "trajectories_3d"]


def trajectories_3d(path: "str | Path", rows: np.ndarray, landing_points=None, center=(0.0, 0.0),
                    area_radius: float | None = None, title: str = "") -> None:
    """3-D trajectories from trajectory rows (columns ``t, id, x, y, h, ...``) to a PNG.

    Parameters
    ----------
    path : output PNG path.
    rows : (R, >=5) array with columns t, id, x, y, h.
    landing_points : (M, 2) array, optional; drawn on the ground.
    center, area_radius : landing-area circle, optional.
    """
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    ids = np.unique(rows[:, 1]).astype(int)
    cmap = plt.get_cmap("tab10")
    for k, i in enumerate(ids):
        r = rows[rows[:, 1] == i]
        c = cmap(k % 10)
        ax.plot(r[:, 2], r[:, 3], r[:, 4], color=c, lw=1.2, label=f"parafoil {i}")
        ax.scatter(r[0, 2], r[0, 3], r[0, 4], color=c, marker="o", s=18)
        ax.scatter(r[-1, 2], r[-1, 3], r[-1, 4], color=c, marker="x", s=30)
    if landing_points is not None and len(landing_points):
        lp = np.asarray(landing_points)
        ax.scatter(lp[:, 0], lp[:, 1], np.zeros(len(lp)), color="k", marker="^", s=30, label="landing points")
    if area_radius:
        a = np.linspace(0, 2 * np.pi, 181)
        ax.plot(center[0] + area_radius * np.cos(a), center[1] + area_radius * np.sin(a), 0 * a, "k--", lw=0.8,
                label="landing area")
    ax.set_xlabel("x (m, along wind)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("h (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def relative_distances(path: "str | Path", t: np.ndarray, pairs, distance: np.ndarray, d_s: float,
                       title: str = "", highlight: int = 6) -> None:
    """Distance of every pair over time with ``d_s`` marked (the paper's Fig. 8b/9b).

    Parameters
    ----------
    t : (T,) clock times, s.
    pairs : list of (i, j), 0-based.
    distance : (P, T) distances, m (NaN where the pair is not both airborne).
    d_s : safety distance, m.
    highlight : the closest pairs drawn in colour and labelled; the rest in grey.
    """
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if len(pairs):
        closest = np.argsort(np.nanmin(np.where(np.isnan(distance), np.inf, distance), axis=1))[:highlight]
        for p in range(len(pairs)):
            if p not in closest:
                ax.plot(t, distance[p], color="0.8", lw=0.6)
        for p in closest:
            i, j = pairs[p]
            ax.plot(t, distance[p], lw=1.2, label=f"{i + 1}-{j + 1}")
        ax.legend(fontsize=8, ncol=2, loc="upper right")
    ax.axhline(d_s, color="r", ls="--", lw=1.2)
    ax.text(t[0] if len(t) else 0.0, d_s, f" d_s = {d_s:g} m", color="r", va="bottom", fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("relative distance [m]")
    top = np.nanmax(distance) if np.any(np.isfinite(distance)) else 4 * d_s
    ax.set_ylim(0, min(top, 8 * d_s) * 1.05)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

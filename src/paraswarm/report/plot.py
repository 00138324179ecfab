"""Axes helpers shared by the report's figures (Matplotlib, non-interactive).

Everything here draws plain arrays onto given axes; nothing reads solver objects.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["agent_color", "axes3d", "circle", "landing_area", "paths3d"]


def agent_color(k: int):
    """The colour of series ``k`` (0-based): the ``tab10`` cycle.

    Parameters
    ----------
    k : int
        Series index, e.g. a 0-based parafoil id.

    Returns
    -------
    tuple
        RGBA colour.
    """
    return plt.get_cmap("tab10")(k % 10)


def axes3d(fig, pos=111):
    """Add a 3-D axes with the position axes labelled ``x (m)``, ``y (m)``, ``h (m)``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    pos : int or tuple
        Subplot position, as for :meth:`~matplotlib.figure.Figure.add_subplot`.

    Returns
    -------
    mpl_toolkits.mplot3d.axes3d.Axes3D
    """
    ax = fig.add_subplot(pos, projection="3d")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("h (m)")
    return ax


def circle(center: Sequence[float], radius: float, n: int = 181) -> tuple[np.ndarray, np.ndarray]:
    """Points of a circle.

    Parameters
    ----------
    center : (2,) x, y, m.
    radius : float
        Radius, m.
    n : int
        Number of points (the first and last coincide).

    Returns
    -------
    (ndarray, ndarray)
        x and y, each (n,).
    """
    a = np.linspace(0, 2 * np.pi, n)
    return center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)


def landing_area(ax, landing_points: np.ndarray, center: Sequence[float], area_radius: float) -> None:
    """Draw the landing points (black triangles) and the landing-area circle (dashed) at h = 0.

    Parameters
    ----------
    ax : Axes3D
    landing_points : (M, 2) x, y of the landing points, m.
    center : (2,) centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.
    """
    lp = np.asarray(landing_points)
    ax.scatter(lp[:, 0], lp[:, 1], np.zeros(len(lp)), color="k", marker="^", s=30, label="landing points")
    x, y = circle(center, area_radius)
    ax.plot(x, y, np.zeros_like(x), "k--", lw=0.8, label="landing area")


def paths3d(ax, paths: Sequence[np.ndarray], style: str = "-", label: str = "", alpha: float = 1.0) -> None:
    """Draw 3-D paths, path ``i`` in :func:`agent_color` ``(i)``.

    Parameters
    ----------
    ax : Axes3D
    paths : sequence of (T_i, 3) arrays
        x, y, h of each path, m; path ``i`` belongs to parafoil ``i + 1``.
    style : str
        Matplotlib line format, e.g. ``":"``.
    label : str
        Legend label prefix: path ``i`` is labelled ``f"{label}{i + 1}"``; no labels if empty.
    alpha : float
        Line opacity.
    """
    for i, p in enumerate(paths):
        ax.plot(p[:, 0], p[:, 1], p[:, 2], style, color=agent_color(i), lw=1.1, alpha=alpha,
                label=f"{label}{i + 1}" if label else None)

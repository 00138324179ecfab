"""Figures (Matplotlib, non-interactive): they read plain data, never solver objects.

Two kinds:

- :func:`trajectories_3d` and :func:`relative_distances` write a PNG of trajectory
  rows or pair distances (``paraswarm simulate`` and ``paraswarm plan``);
- ``fig04_initial`` ... ``fig16_wind_profile`` draw the seed paper's Fig. 4-14 (and
  Fig. 15-16, beyond the paper) of a coordinated run, each from the arrays it plots, and
  return the :class:`~matplotlib.figure.Figure` (pyplot-managed: the caller closes it).
  :data:`RUN_FIGURES` says which file each becomes, when it can be drawn and how its
  arrays are read from a run; :func:`run_figures` writes them.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from .plot import agent_color, axes3d, circle, landing_area, paths3d

__all__ = ["RUN_FIGURES", "SOLVE_SERIES", "RunData", "RunFigure", "fig04_initial", "fig05_wind", "fig06_pricing",
           "fig07_pricing_time", "fig08_replanning", "fig09_centralized", "fig10_correction", "fig11_dispersion",
           "advisory_spans", "fig12_closed_loop", "fig13_solve_times", "fig14_distances", "fig15_wind_observer",
           "fig16_wind_profile",
           "relative_distances", "run_figures", "trajectories_3d"]


def trajectories_3d(path: str | Path, rows: np.ndarray, landing_points=None, center=(0.0, 0.0),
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


def relative_distances(path: str | Path, t: np.ndarray, pairs, distance: np.ndarray, d_s: float,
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


# ---------------------------------------------------------------------- a coordinated run
def fig04_initial(positions: np.ndarray, landing_points: np.ndarray, center: Sequence[float],
                  area_radius: float) -> Figure:
    """Fig. 4 of the seed paper: the parafoils' initial positions and the landing points.

    Parameters
    ----------
    positions : (N, 3) array
        x, y, h of each parafoil at release, m; row ``i`` is parafoil ``i + 1``.
    landing_points : (M, 2) array
        x, y of the landing points, m.
    center : (2,) array_like
        Centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.

    Returns
    -------
    matplotlib.figure.Figure
        One 3-D axes: a dot per parafoil, the landing points and the landing area on
        the ground.
    """
    f = plt.figure(figsize=(7, 5.5))
    ax = axes3d(f)
    for i, p in enumerate(np.asarray(positions)):
        ax.scatter(*p, color=agent_color(i), s=25, label=f"parafoil {i + 1}")
    landing_area(ax, landing_points, center, area_radius)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Fig. 4: initial positions and landing points", fontsize=9)
    f.tight_layout()
    return f


def fig05_wind(t: np.ndarray, wind: np.ndarray, airborne: np.ndarray, flown: Sequence[int],
               mean_wind: Sequence[float], turbulence: str) -> Figure:
    """Fig. 5 of the seed paper: the disturbance wind on each parafoil.

    Parameters
    ----------
    t : (K,) array
        Sample times, s.
    wind : (K, F, 3) array
        Wind on each flown parafoil (x, y, z components), m/s.
    airborne : (K, F) bool array
        Where each flown parafoil is in the air; only those samples are drawn.
    flown : sequence of int
        The flown parafoils' ids (0-based), one per column of ``wind``.
    mean_wind : (3,) or (K, F, 3) array_like
        The mean wind, m/s, subtracted from ``wind`` (one for all, or each sample's where
        it varies with height).
    turbulence : str
        Turbulence level, for the title.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes sharing the time axis: ``w - mean_wind`` along x, y and z.
    """
    f, axs = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    mean = np.broadcast_to(np.asarray(mean_wind, dtype=float), wind.shape)
    for k, a in enumerate(flown):
        ok = airborne[:, k]
        for c in range(3):
            axs[c].plot(t[ok], wind[ok, k, c] - mean[ok, k, c], lw=0.7, color=agent_color(k),
                        label=f"{a + 1}" if c == 0 else None)
    for c, lab in enumerate(("w_dx", "w_dy", "w_dz")):
        axs[c].set_ylabel(f"{lab} [m/s]")
    axs[0].legend(fontsize=7, ncol=6)
    axs[0].set_title(f"Fig. 5: Dryden disturbance wind ({turbulence}) on each parafoil", fontsize=9)
    axs[-1].set_xlabel("t [s]")
    f.tight_layout()
    return f


def fig06_pricing(paths: Sequence[np.ndarray], cost_resolved: np.ndarray, cost_sensitivity: np.ndarray,
                  landing_points: np.ndarray, center: Sequence[float], area_radius: float) -> Figure:
    """Fig. 6 of the seed paper: the sensitivity pricing (eq. 17) against re-solving.

    Parameters
    ----------
    paths : sequence of (T_k, 3) arrays
        x, y, h (m) of parafoil 1's re-solved trajectory to landing point ``k + 1``.
    cost_resolved : (N, M) array
        Control energy R of every parafoil to every landing point, re-solved.
    cost_sensitivity : (N, M) array
        The same estimated by the sensitivity pricing.
    landing_points : (M, 2) array
        x, y of the landing points, m.
    center : (2,) array_like
        Centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.

    Returns
    -------
    matplotlib.figure.Figure
        (a) a 3-D axes with ``paths``; (b) R against the landing point, re-solved
        (circles) and estimated (crosses), one colour per parafoil.
    """
    f = plt.figure(figsize=(12, 5))
    ax = axes3d(f, 121)
    for k, p in enumerate(paths):
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, color=agent_color(k), label=f"LP {k + 1}")
    landing_area(ax, landing_points, center, area_radius)
    ax.set_title("Fig. 6a: parafoil 1 to each landing point (re-solved)", fontsize=9)
    ax.legend(fontsize=7)
    ax2 = f.add_subplot(122)
    m = cost_sensitivity.shape[1]  # the points priced at t0 (alternates follow them in a retargeted run)
    for i in range(cost_sensitivity.shape[0]):
        c = agent_color(i)
        ax2.plot(np.arange(1, m + 1), cost_resolved[i], "o-", color=c, lw=1, label=f"{i + 1} re-solve")
        ax2.plot(np.arange(1, m + 1), cost_sensitivity[i], "x--", color=c, lw=1, label=f"{i + 1} sensitivity")
    ax2.set_xlabel("landing point")
    ax2.set_ylabel("control energy R")
    ax2.legend(fontsize=6, ncol=2)
    ax2.set_title("Fig. 6b: sensitivity estimate (eq. 17) vs re-solve", fontsize=9)
    f.tight_layout()
    return f


def fig07_pricing_time(agents: Sequence[int], pricing_times_s: Sequence[float],
                       resolve_times_s: Sequence[float]) -> Figure:
    """Fig. 7 of the seed paper: computation time of the landing-point evaluation.

    Parameters
    ----------
    agents : sequence of int
        Parafoil ids (0-based), one per bar pair.
    pricing_times_s : sequence of float
        Each parafoil's time to price every landing point by sensitivity, s.
    resolve_times_s : sequence of float
        Each parafoil's time to re-solve every landing point, s.

    Returns
    -------
    matplotlib.figure.Figure
        One axes: paired bars in ms, log scale.
    """
    f, ax = plt.subplots(figsize=(7, 4))
    xs = np.arange(len(agents))
    ax.bar(xs - 0.2, np.asarray(pricing_times_s, dtype=float) * 1e3, 0.4, label="sensitivity pricing")
    ax.bar(xs + 0.2, np.asarray(resolve_times_s, dtype=float) * 1e3, 0.4, label="re-solving every point")
    ax.set_xticks(xs, [str(a + 1) for a in agents])
    ax.set_xlabel("parafoil")
    ax.set_ylabel("time [ms]")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("Fig. 7: computation time of the landing-point evaluation", fontsize=9)
    f.tight_layout()
    return f


def fig08_replanning(assigned: Sequence[np.ndarray], sequential: Sequence[np.ndarray] | None, t: np.ndarray,
                     pairs: Sequence[tuple[int, int]], distance: np.ndarray, d_s: float,
                     landing_points: np.ndarray, center: Sequence[float], area_radius: float) -> Figure:
    """Fig. 8 of the seed paper: the initial plan before and after the sequential replanning.

    Parameters
    ----------
    assigned : sequence of (T_i, 3) arrays
        x, y, h (m) of each parafoil's trajectory as first planned to its assigned point.
    sequential : sequence of (T_i, 3) arrays or None
        The same after the sequential replanning (None if it was not run).
    t : (K,) array
        Clock times of ``distance``, s.
    pairs : sequence of (int, int)
        The pairs (0-based) of the rows of ``distance``.
    distance : (P, K) array
        Distance of each pair in the collision-free plan, m (NaN where not both in the air).
    d_s : float
        Safety distance, m.
    landing_points : (M, 2) array
        x, y of the landing points, m.
    center : (2,) array_like
        Centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.

    Returns
    -------
    matplotlib.figure.Figure
        (a) a 3-D axes: assigned (dotted) and collision-free (solid) plans; (b) every
        pair's distance over time with ``d_s`` dashed.
    """
    f = plt.figure(figsize=(12, 5))
    ax = axes3d(f, 121)
    paths3d(ax, assigned, ":", alpha=0.6)
    if sequential is not None:
        paths3d(ax, sequential, "-", label="")
    landing_area(ax, landing_points, center, area_radius)
    ax.set_title("Fig. 8a: assigned (dotted) and collision-free (solid) plans", fontsize=9)
    ax2 = f.add_subplot(122)
    for p, (i, j) in enumerate(pairs):
        ax2.plot(t, distance[p], lw=0.9, label=f"{i + 1}-{j + 1}")
    ax2.axhline(d_s, color="r", ls="--", lw=1.2)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("relative distance [m]")
    ax2.set_ylim(0, 8 * d_s)
    ax2.set_title("Fig. 8b: relative distances of the collision-free plan", fontsize=9)
    ax2.legend(fontsize=6, ncol=3)
    f.tight_layout()
    return f


def fig09_centralized(centralized: Sequence[np.ndarray], sequential: Sequence[np.ndarray],
                      t_centralized: np.ndarray, closest_centralized: np.ndarray, t_sequential: np.ndarray,
                      closest_sequential: np.ndarray, d_s: float, landing_points: np.ndarray,
                      center: Sequence[float], area_radius: float) -> Figure:
    """Fig. 9 of the seed paper: the centralized plan (eq. 8) against the sequential one.

    Parameters
    ----------
    centralized, sequential : sequence of (T_i, 3) arrays
        x, y, h (m) of each parafoil's planned trajectory, centralized and sequential.
    t_centralized, t_sequential : (K,) arrays
        Clock times of the closest-pair distances, s.
    closest_centralized, closest_sequential : (K,) arrays
        Distance of the closest pair at each clock time, m.
    d_s : float
        Safety distance, m.
    landing_points : (M, 2) array
        x, y of the landing points, m.
    center : (2,) array_like
        Centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.

    Returns
    -------
    matplotlib.figure.Figure
        (a) a 3-D axes: centralized (dashed) and sequential (solid) plans; (b) the
        closest pair's distance over time for both, with ``d_s`` dashed.
    """
    f = plt.figure(figsize=(12, 5))
    ax = axes3d(f, 121)
    paths3d(ax, centralized, "--", alpha=0.8)
    paths3d(ax, sequential, "-")
    landing_area(ax, landing_points, center, area_radius)
    ax.set_title("Fig. 9a: centralized (dashed) vs sequential (solid)", fontsize=9)
    ax2 = f.add_subplot(122)
    for t, d, style, lab in ((t_centralized, closest_centralized, "--", "centralized"),
                             (t_sequential, closest_sequential, "-", "sequential")):
        ax2.plot(t, d, style, label=f"{lab}: closest pair")
    ax2.axhline(d_s, color="r", ls="--")
    ax2.set_ylim(0, 8 * d_s)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("min relative distance [m]")
    ax2.legend(fontsize=8)
    ax2.set_title("Fig. 9b: closest pair over time", fontsize=9)
    f.tight_layout()
    return f


def fig10_correction(corrections: Mapping[int, np.ndarray]) -> Figure:
    """Fig. 10 of the seed paper: the moving-horizon correction (eq. 26) of the kinematic speeds.

    Parameters
    ----------
    corrections : mapping of int to (C, 3) array
        For each parafoil id (0-based), rows ``t`` (s), ``lambda_h``, ``lambda_d`` (m/s);
        parafoils without corrections are left out.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes sharing the time axis: ``lambda_h`` and ``lambda_d`` over time.
    """
    f, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for a, c in corrections.items():
        axs[0].plot(c[:, 0], c[:, 1], lw=1, color=agent_color(a), label=f"{a + 1}")
        axs[1].plot(c[:, 0], c[:, 2], lw=1, color=agent_color(a))
    axs[0].set_ylabel("lambda_h [m/s]")
    axs[1].set_ylabel("lambda_d [m/s]")
    axs[1].set_xlabel("t [s]")
    axs[0].set_title("Fig. 10: moving-horizon correction (eq. 26) of the kinematic speeds", fontsize=9)
    if corrections:
        axs[0].legend(fontsize=7, ncol=6)
    f.tight_layout()
    return f


def fig11_dispersion(miss_with: np.ndarray, miss_without: np.ndarray) -> Figure:
    """Fig. 11 of the seed paper: landing dispersion with and without the model correction.

    Parameters
    ----------
    miss_with : (F, 2) array
        Touchdown minus assigned point of each flown parafoil, m, with the correction.
    miss_without : (F, 2) array
        The same flown without the correction.

    Returns
    -------
    matplotlib.figure.Figure
        One axes (equal aspect): the misses without (crosses) and with (circles) the
        correction, each labelled with its largest miss.
    """
    f, ax = plt.subplots(figsize=(5.5, 5.5))
    for d, marker, label in ((miss_without, "x", "without correction"), (miss_with, "o", "with correction")):
        ax.scatter(d[:, 0], d[:, 1], marker=marker, s=40, label=f"{label} (max {np.nanmax(np.hypot(*d.T)):.1f} m)")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(0, color="0.7", lw=0.6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x miss [m]")
    ax.set_ylabel("y miss [m]")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 11: landing dispersion about the assigned points", fontsize=9)
    f.tight_layout()
    return f


def fig12_closed_loop(rows: np.ndarray, flown: Sequence[int], landing_points: np.ndarray,
                      assigned_points: np.ndarray, touchdown: np.ndarray, center: Sequence[float],
                      area_radius: float) -> Figure:
    """Fig. 12 of the seed paper: closed-loop trajectories and touchdowns.

    Parameters
    ----------
    rows : (R, >=5) array
        Trajectory rows with columns ``t`` (s), ``id`` (1-based), ``x``, ``y``, ``h`` (m).
    flown : sequence of int
        The flown parafoils' ids (0-based), one per row of ``assigned_points`` and ``touchdown``.
    landing_points : (M, 2) array
        x, y of the landing points, m.
    assigned_points : (F, 2) array
        Each flown parafoil's assigned landing point, m.
    touchdown : (F, 2) array
        Each flown parafoil's touchdown, m (NaN if it did not land).
    center : (2,) array_like
        Centre of the landing area, m.
    area_radius : float
        Radius of the landing area, m.

    Returns
    -------
    matplotlib.figure.Figure
        (a) a 3-D axes with the flown trajectories; (b) a plan view: landing points,
        touchdowns joined to their assigned points and the landing area, titled with the
        largest landing error.
    """
    f = plt.figure(figsize=(12, 5))
    ax = axes3d(f, 121)
    for i in np.unique(rows[:, 1]).astype(int):
        r = rows[rows[:, 1] == i]
        ax.plot(r[:, 2], r[:, 3], r[:, 4], lw=1.1, color=agent_color(i - 1), label=f"{i}")
    landing_area(ax, landing_points, center, area_radius)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Fig. 12a: closed-loop trajectories", fontsize=9)
    ax2 = f.add_subplot(122)
    ap, td = assigned_points, touchdown
    ax2.scatter(landing_points[:, 0], landing_points[:, 1], marker="^", color="k", label="landing points")
    for k, a in enumerate(flown):
        ax2.plot([ap[k, 0], td[k, 0]], [ap[k, 1], td[k, 1]], "-", color=agent_color(a), lw=0.8)
        ax2.scatter(td[k, 0], td[k, 1], color=agent_color(a), s=30)
    ax2.plot(*circle(center, area_radius), "k--", lw=0.8)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    error = np.hypot(*(td - ap).T)
    ax2.set_title(f"Fig. 12b: touchdowns (max error {np.nanmax(error):.1f} m)", fontsize=9)
    f.tight_layout()
    return f


#: Fig. 13's series: (keyword of :func:`fig13_solve_times`, legend label, marker).
SOLVE_SERIES = (("guidance", "guidance (eq. 11)", "o"), ("replanning", "replanning (eq. 25)", "s"),
                ("correction", "correction (eq. 26)", "^"), ("nmpc", "NMPC (eq. 31)", "."))


def fig13_solve_times(guidance: tuple[np.ndarray, np.ndarray], replanning: tuple[np.ndarray, np.ndarray],
                      correction: tuple[np.ndarray, np.ndarray], nmpc: tuple[np.ndarray, np.ndarray]) -> Figure:
    """Fig. 13 of the seed paper: computation time of guidance, replanning, correction and NMPC.

    Parameters
    ----------
    guidance, replanning, correction, nmpc : (array, array)
        For each kind of solve, when each ran (s, flight clock) and how long it took (s);
        a kind without solves is left out.

    Returns
    -------
    matplotlib.figure.Figure
        One axes: a scatter per kind, time in ms on a log scale.
    """
    f, ax = plt.subplots(figsize=(8, 4.5))
    given = {"guidance": guidance, "replanning": replanning, "correction": correction, "nmpc": nmpc}
    for key, lab, mk in SOLVE_SERIES:
        tt, vv = given[key]
        if len(vv):
            ax.scatter(tt, np.asarray(vv, dtype=float) * 1e3, s=8 if mk == "." else 16, marker=mk, label=lab)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("solve time [ms]")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 13: computation time of the approach", fontsize=9)
    f.tight_layout()
    return f


def fig14_distances(t: np.ndarray, closest: np.ndarray | None, d_s: float, t_without: np.ndarray | None = None,
                    closest_without: np.ndarray | None = None, advisories: Sequence | None = None) -> Figure:
    """Fig. 14 of the seed paper: the closest airborne pair in the closed loop, with and without replanning.

    Parameters
    ----------
    t : (K,) array
        Clock times of ``closest``, s.
    closest : (K,) array or None
        Distance of the closest airborne pair, m (NaN while fewer than two are in the
        air); None if fewer than two parafoils flew.
    d_s : float
        Safety distance, m.
    t_without, closest_without : arrays, optional
        The same for the flight without replanning (nor NMPC separation).
    advisories : sequence of (float, float, str), optional
        The separation advisories of the flight: ``(start s, end s, pair label)``, shaded
        (beyond the paper).

    Returns
    -------
    matplotlib.figure.Figure
        One axes: a line per flight, labelled with its minimum, ``d_s`` dashed and the
        advisories shaded.
    """
    f, ax = plt.subplots(figsize=(8, 4.5))
    for k, (t0, t1, label) in enumerate(advisories or ()):
        ax.axvspan(t0, t1, color="tab:orange", alpha=0.18, lw=0,
                   label="separation advisory" if k == 0 else None)
        ax.text(t0, 7.6 * d_s, label, fontsize=6, color="tab:orange", va="top")
    for lab, tt, d, style in (("with replanning", t, closest, "-"),
                              ("without replanning (nor NMPC separation)", t_without, closest_without, "--")):
        if d is not None:
            ax.plot(tt, d, style, lw=1.2, label=f"{lab}: closest pair (min {np.nanmin(d):.1f} m)")
    ax.axhline(d_s, color="r", ls="--", lw=1.0)
    ax.set_ylim(0, 8 * d_s)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("relative distance [m]")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("Fig. 14: closest airborne pair in the closed loop", fontsize=9)
    f.tight_layout()
    return f


def fig15_wind_observer(t: np.ndarray, wind: np.ndarray, airborne: np.ndarray, flown: Sequence[int],
                        estimates: Mapping[int, np.ndarray]) -> Figure:
    """Fig. 15, beyond the seed paper: the NMPC's wind observer against the flown wind.

    The seed paper's NMPC predicts in the known mean wind; this one also estimates the
    wind it flies in (``nmpc.wind_observer_s``).

    Parameters
    ----------
    t : (K,) array
        Sample times, s.
    wind : (K, F, 3) array
        Wind on each flown parafoil, m/s.
    airborne : (K, F) bool array
        Where each flown parafoil is in the air; only those samples are drawn.
    flown : sequence of int
        The flown parafoils' ids (0-based), one per column of ``wind``.
    estimates : mapping of int to (E, 4) array
        For each flown parafoil id with estimates, rows ``t`` (s), ``w_x``, ``w_y``,
        ``w_z`` (m/s).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes sharing the time axis: ``w_x`` and ``w_y``, flown (thin) and
        estimated (dashed).
    """
    f, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    flown = list(flown)
    for a, e in estimates.items():
        k = flown.index(a)
        air = airborne[:, k]
        for c, ax in enumerate(axs):
            ax.plot(t[air], wind[air, k, c], lw=0.6, alpha=0.5, color=agent_color(a))
            ax.plot(e[:, 0], e[:, 1 + c], "--", lw=1.1, color=agent_color(a), label=f"{a + 1}" if c == 0 else None)
    axs[0].set_ylabel("w_x [m/s]")
    axs[1].set_ylabel("w_y [m/s]")
    axs[1].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=6)
    axs[0].set_title("Fig. 15: the NMPC's wind observer (dashed) against the flown wind (thin); "
                     "used below its ceiling", fontsize=9)
    f.tight_layout()
    return f


def fig16_wind_profile(heights: np.ndarray, truth: np.ndarray, forecast: np.ndarray,
                       samples: Mapping[int, np.ndarray], estimates: Sequence = ()) -> Figure:
    """Fig. 16, beyond the seed paper: the mean wind by height, true, forecast and estimated.

    Parameters
    ----------
    heights : (G,) array
        Heights above the landing area, m.
    truth, forecast : (G, 2) arrays
        The truth's mean wind and the forecast there, ``(w_x, w_y)`` m/s.
    samples : mapping of int to (E, 3) array
        Each flown parafoil's observer estimates: rows ``height`` (m), ``w_x``, ``w_y``
        (m/s).
    estimates : sequence of (float, (K, 3) array)
        Profiles the coordinator sent over the drop (``estimation.wind`` shared or
        truth), ``(t, rows)``: rows ``height`` (m), ``w_x``, ``w_y`` (m/s).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes sharing the height axis: ``w_x`` and ``w_y`` against height.
    """
    f, axs = plt.subplots(1, 2, figsize=(8, 5), sharey=True)
    for c, ax in enumerate(axs):
        for a, e in samples.items():
            ax.plot(e[:, 1 + c], e[:, 0], ".", ms=2, alpha=0.5, color=agent_color(a),
                    label=f"{a + 1}" if c == 0 else None)
        ax.plot(truth[:, c], heights, "-", lw=1.6, color="k", label="truth mean" if c == 0 else None)
        ax.plot(forecast[:, c], heights, "--", lw=1.2, color="0.4", label="forecast" if c == 0 else None)
        for n, (t_sent, est) in enumerate(estimates):
            ax.plot(est[:, 1 + c], est[:, 0], ":", lw=1.6, color=plt.cm.autumn(n / max(len(estimates), 1)),
                    label=f"estimate at {t_sent:.0f} s" if c == 0 else None)
    axs[0].set_xlabel("w_x [m/s]")
    axs[1].set_xlabel("w_y [m/s]")
    for ax in axs:
        ax.set_ylabel("height [m]")
    axs[0].legend(fontsize=7, ncol=2)
    axs[0].set_title("Fig. 16: the mean wind by height: truth, forecast,\nthe observers' winds (dots), the "
                     "estimates sent", fontsize=9)
    f.tight_layout()
    return f


# ---------------------------------------------------------------------- reading a run
class RunData(NamedTuple):
    """A coordinated run as :func:`run_figures` reads it.

    Attributes
    ----------
    result : RunResult
        The run (:func:`paraswarm.loop.coordinated.fly`).
    scenario : Scenario
        Its scenario.
    rows : (R, 16) array
        Its trajectory rows (:data:`~paraswarm.report.outputs.TRAJECTORY_COLUMNS`, ``id`` 1-based).
    companions : mapping of str to RunResult
        The same seed flown ``"no_correction"`` and ``"no_replan"``, where flown.
    """

    result: Any
    scenario: Any
    rows: np.ndarray
    companions: Mapping[str, Any]


class RunFigure(NamedTuple):
    """One figure of the run report.

    Attributes
    ----------
    key : str
        Its key in :func:`run_figures`' result, ``"fig<N>"``.
    filename : str
        The PNG written.
    draw : callable
        The figure function; returns a :class:`~matplotlib.figure.Figure`.
    inputs : callable
        ``inputs(run)`` (a :class:`RunData`): the keyword arguments of ``draw``.
    available : callable
        ``available(run)``: whether the run computed what the figure shows.
    """

    key: str
    filename: str
    draw: Callable[..., Figure]
    inputs: Callable[[RunData], dict]
    available: Callable[[RunData], bool]


def _xyz(trajectory, dt: float = 1.0) -> np.ndarray:
    """(T, 3) x, y, h of a planned trajectory sampled at most ``dt`` apart."""
    s = trajectory.sample(dt)
    return np.column_stack([s["x"], s["y"], s["h"]])


def _ground(run: RunData) -> dict:
    land = run.scenario.landing
    return {"landing_points": run.result.landing_points, "center": land.center, "area_radius": land.area_radius}


def _flown_wind(run: RunData) -> dict:
    t, x, _, w = run.result.sim.log.arrays()
    return {"t": t, "wind": w, "airborne": np.isfinite(x[:, :, 0]), "flown": list(run.result.flown)}


def _closest_pair(result) -> tuple[np.ndarray, np.ndarray | None]:
    """Clock times and the closest airborne pair's distance of a flight (None if fewer than two flew)."""
    from ..loop.coordinated import flight_separation

    t, pairs, d = flight_separation(result.sim)
    if not pairs:
        return t, None
    closest = np.min(np.where(np.isnan(d), np.inf, d), axis=0)
    closest[~np.isfinite(closest)] = np.nan  # fewer than two airborne
    return t, closest


def _fig04(run: RunData) -> dict:
    return {"positions": run.scenario.initial_states()[:, :3], **_ground(run)}


def _fig05(run: RunData) -> dict:
    wind = run.scenario.wind
    flown = _flown_wind(run)
    sim = run.result.sim
    if sim.wind.error is None and sim.wind.profile.uniform:
        return {**flown, "mean_wind": tuple(sim.wind.mean), "turbulence": wind.turbulence}
    _, x, _, _ = sim.log.arrays()
    h = np.nan_to_num(x[:, :, 2] - run.scenario.landing.altitude)
    mean = sim.wind.mean_at(h.ravel()).reshape(*h.shape, 3)
    return {**flown, "mean_wind": mean, "turbulence": wind.turbulence}


def _fig06(run: RunData) -> dict:
    plan = run.result.plan
    return {"paths": [_xyz(tr) for tr in plan.rows[0].resolved_trajectories or []],
            "cost_resolved": plan.cost_matrix_resolved, "cost_sensitivity": plan.cost_matrix, **_ground(run)}


def _fig07(run: RunData) -> dict:
    rows = run.result.plan.rows
    return {"agents": [r.agent for r in rows], "pricing_times_s": [r.pricing_time_s for r in rows],
            "resolve_times_s": [r.resolve_time_s for r in rows]}


def _fig08(run: RunData) -> dict:
    from ..planning.conflicts import separation_history

    plan = run.result.plan
    h = separation_history(plan.sequential if plan.sequential is not None else plan.assigned, 0.1)
    return {"assigned": [_xyz(tr) for tr in plan.assigned],
            "sequential": None if plan.sequential is None else [_xyz(tr) for tr in plan.sequential],
            "t": h.t, "pairs": h.pairs, "distance": h.distance, "d_s": run.result.d_s, **_ground(run)}


def _fig09(run: RunData) -> dict:
    from ..planning.conflicts import separation_history

    plan = run.result.plan
    out = {"centralized": [_xyz(tr) for tr in plan.centralized], "sequential": [_xyz(tr) for tr in plan.sequential]}
    for name, trajs in (("centralized", plan.centralized), ("sequential", plan.sequential)):
        h = separation_history(trajs, 0.1)
        with warnings.catch_warnings():  # an all-NaN column: nobody in the air
            warnings.simplefilter("ignore", RuntimeWarning)
            out[f"t_{name}"], out[f"closest_{name}"] = h.t, np.nanmin(h.distance, axis=0)
    return {**out, "d_s": run.result.d_s, **_ground(run)}


def _fig10(run: RunData) -> dict:
    res = run.result
    return {"corrections": {r.agent: np.array(r.corrections) for r in res.reports
                            if r.corrections and r.agent in res.flown}}


def _miss(result) -> np.ndarray:
    return result.touchdown - result.assigned_points


def _fig11(run: RunData) -> dict:
    return {"miss_with": _miss(run.result), "miss_without": _miss(run.companions["no_correction"])}


def _fig12(run: RunData) -> dict:
    res = run.result
    return {"rows": run.rows, "flown": list(res.flown), "assigned_points": res.assigned_points,
            "touchdown": res.touchdown, **_ground(run)}


def _fig13(run: RunData) -> dict:
    reports = run.result.reports

    def solves(kind):
        return (np.array([x for r in reports for x in getattr(r, f"{kind}_t")]),
                np.array([x for r in reports for x in getattr(r, f"{kind}_times_s")]))

    return {"guidance": solves("guidance"), "replanning": solves("replan"), "correction": solves("correction"),
            "nmpc": solves("nmpc")}


def _fig14(run: RunData) -> dict:
    t, closest = _closest_pair(run.result)
    out = {"t": t, "closest": closest, "d_s": run.result.d_s}
    if run.companions.get("no_replan") is not None:
        out["t_without"], out["closest_without"] = _closest_pair(run.companions["no_replan"])
    spans = advisory_spans(run.result.events, float(run.result.sim.t))
    if spans:
        out["advisories"] = spans
    return out


def advisory_spans(events, t_end: float) -> list[tuple[float, float, str]]:
    """``(start, end, "a-b")`` of each separation advisory in a run's ``events`` (one open
    at the end of the record ends at ``t_end``)."""
    open_, spans = {}, []
    for e in events:
        key = tuple(e.get("pair", ()))
        if e["type"] == "separation_advisory" and key not in open_:
            open_[key] = float(e["t"])
        elif e["type"] == "separation_clear" and key in open_:
            spans.append((open_.pop(key), float(e["t"]), f"{key[0]}-{key[1]}"))
    spans += [(t0, t_end, f"{k[0]}-{k[1]}") for k, t0 in open_.items()]
    return sorted(spans)


def _wind_estimates(run: RunData) -> dict:
    res = run.result
    return {r.agent: np.array(r.wind_estimates) for r in res.reports if r.wind_estimates and r.agent in res.flown}


def _fig15(run: RunData) -> dict:
    return {**_flown_wind(run), "estimates": _wind_estimates(run)}


def _fig16(run: RunData) -> dict:
    res = run.result
    t, x, _, _ = res.sim.log.arrays()
    top = float(np.nanmax(x[:, :, 2])) - run.scenario.landing.altitude if x.size else 0.0
    heights = np.linspace(0.0, max(top, 1.0), 121)
    truth = res.sim.wind.mean_at(heights)[:, :2]
    forecast = run.scenario.wind.forecast.at(heights)
    flown = list(res.flown)
    samples = {}
    for a, e in _wind_estimates(run).items():
        k = flown.index(a)
        air = np.isfinite(x[:, k, 2])
        h = np.interp(e[:, 0], t[air], x[air, k, 2]) - run.scenario.landing.altitude
        samples[a] = np.column_stack([h, e[:, 1], e[:, 2]])
    sent = res.wind_profiles
    picks = sorted({0, len(sent) // 3, (2 * len(sent)) // 3, len(sent) - 1}) if sent else []  # over the drop
    estimates = []
    for k in picks:
        t_sent, tb = sent[k]
        estimates.append((float(t_sent), np.column_stack([tb[:, 0], run.scenario.wind.forecast.at(tb[:, 0])
                                                          + tb[:, 1:3]])))
    return {"heights": heights, "truth": truth, "forecast": forecast, "samples": samples, "estimates": estimates}


def _always(run: RunData) -> bool:
    return True


def _planned(run: RunData) -> bool:
    return run.result.plan is not None


def _pricing_verified(run: RunData) -> bool:
    return _planned(run) and run.result.plan.cost_matrix_resolved is not None


def _centralized(run: RunData) -> bool:
    return _planned(run) and run.result.plan.centralized is not None and run.result.plan.sequential is not None


def _flown_without_correction(run: RunData) -> bool:
    return run.companions.get("no_correction") is not None


def _wind_observed(run: RunData) -> bool:
    return bool(_wind_estimates(run))


#: The run report's figures, in order: Fig. 6-7 need the pricing verification
#: (re-solves), Fig. 8 the initial plan, Fig. 9 the centralized baseline, Fig. 11 the
#: companion flight without correction, Fig. 15 the NMPC's wind observer; Fig. 14 adds
#: the flight without replanning when there is one.
RUN_FIGURES: tuple[RunFigure, ...] = (
    RunFigure("fig4", "fig04_initial.png", fig04_initial, _fig04, _always),
    RunFigure("fig5", "fig05_wind.png", fig05_wind, _fig05, _always),
    RunFigure("fig6", "fig06_pricing.png", fig06_pricing, _fig06, _pricing_verified),
    RunFigure("fig7", "fig07_pricing_time.png", fig07_pricing_time, _fig07, _pricing_verified),
    RunFigure("fig8", "fig08_replanning.png", fig08_replanning, _fig08, _planned),
    RunFigure("fig9", "fig09_centralized.png", fig09_centralized, _fig09, _centralized),
    RunFigure("fig10", "fig10_correction.png", fig10_correction, _fig10, _always),
    RunFigure("fig11", "fig11_dispersion.png", fig11_dispersion, _fig11, _flown_without_correction),
    RunFigure("fig12", "fig12_closed_loop.png", fig12_closed_loop, _fig12, _always),
    RunFigure("fig13", "fig13_solve_times.png", fig13_solve_times, _fig13, _always),
    RunFigure("fig14", "fig14_distances.png", fig14_distances, _fig14, _always),
    RunFigure("fig15", "fig15_wind_observer.png", fig15_wind_observer, _fig15, _wind_observed),
    RunFigure("fig16", "fig16_wind_profile.png", fig16_wind_profile, _fig16, _always),
)


def run_figures(out: str | Path, res, sc, rows: np.ndarray, companions: dict | None = None) -> dict:
    """Write the figures of :data:`RUN_FIGURES` that a coordinated run can draw.

    Parameters
    ----------
    out : str or Path
        Directory the PNGs are written to (100 dpi).
    res : RunResult
        The run.
    sc : Scenario
        Its scenario.
    rows : (R, 16) array
        Its trajectory rows (``id`` 1-based).
    companions : dict, optional
        ``{"no_correction": RunResult, "no_replan": RunResult}`` flown with the same
        seed (Fig. 11 and 14).

    Returns
    -------
    dict
        ``{key: file name}`` of the figures written (keys ``"fig4"`` ... ``"fig16"``), in
        figure order.
    """
    out = Path(out)
    run = RunData(res, sc, rows, dict(companions or {}))
    names: dict[str, str] = {}
    for spec in RUN_FIGURES:
        if not spec.available(run):
            continue
        fig = spec.draw(**spec.inputs(run))
        try:
            fig.savefig(out / spec.filename, dpi=100)
        finally:
            plt.close(fig)
        names[spec.key] = spec.filename
    return names

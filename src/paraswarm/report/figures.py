"""Figures (Matplotlib, non-interactive): they read plain data, never solver objects."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["relative_distances", "run_figures", "trajectories_3d"]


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


# ---------------------------------------------------------------------- a coordinated run
def _traj_xyz(tr, dt: float = 1.0) -> np.ndarray:
    s = tr.sample(dt)
    return np.column_stack([s["x"], s["y"], s["h"]])


def _ground(ax, sc, points, assignment=None) -> None:
    lp = np.asarray(points)
    ax.scatter(lp[:, 0], lp[:, 1], np.zeros(len(lp)), color="k", marker="^", s=30, label="landing points")
    a = np.linspace(0, 2 * np.pi, 181)
    c, r = sc.landing.center, sc.landing.area_radius
    ax.plot(c[0] + r * np.cos(a), c[1] + r * np.sin(a), 0 * a, "k--", lw=0.8, label="landing area")


def _axes3d(fig, pos=111):
    ax = fig.add_subplot(pos, projection="3d")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("h (m)")
    return ax


def _plans_3d(ax, trajs, style="-", label="", alpha=1.0) -> None:
    cmap = plt.get_cmap("tab10")
    for i, tr in enumerate(trajs):
        p = _traj_xyz(tr)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], style, color=cmap(i % 10), lw=1.1, alpha=alpha,
                label=f"{label}{i + 1}" if label else None)


def _plan_distances(ax, trajs, d_s, title) -> None:
    from ..planning.conflicts import separation_history

    h = separation_history(trajs, 0.1)
    for p, (i, j) in enumerate(h.pairs):
        ax.plot(h.t, h.distance[p], lw=0.9, label=f"{i + 1}-{j + 1}")
    ax.axhline(d_s, color="r", ls="--", lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("relative distance [m]")
    ax.set_ylim(0, 8 * d_s)
    ax.set_title(title, fontsize=9)


def _save(fig, out: Path, name: str, names: dict, key: str) -> None:
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    names[key] = name


def run_figures(out: "str | Path", res, sc, rows: np.ndarray, companions: dict | None = None) -> dict:
    """The paper's Fig. 4-14 for a coordinated run; returns ``{figure: file name}``.

    Figures that need what the run did not compute are left out: Fig. 6-7 need the
    pricing verification (re-solves), Fig. 9 the centralized baseline, Fig. 11 and 14 the
    companion runs without correction and without replanning.
    """
    from ..loop.coordinated import flight_separation

    out = Path(out)
    companions = companions or {}
    names: dict[str, str] = {}
    plan = res.plan
    pts = res.landing_points
    ids = res.flown
    cmap = plt.get_cmap("tab10")
    x0 = sc.initial_states()

    # Fig. 4: initial positions and landing points.
    f = plt.figure(figsize=(7, 5.5))
    ax = _axes3d(f)
    for i in range(sc.n):
        ax.scatter(*x0[i, :3], color=cmap(i % 10), s=25, label=f"parafoil {i + 1}")
    _ground(ax, sc, pts)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Fig. 4: initial positions and landing points", fontsize=9)
    _save(f, out, "fig04_initial.png", names, "fig4")

    # Fig. 5: the disturbance wind on each parafoil.
    t, xs, _, w = res.sim.log.arrays()
    f, axs = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    mean = np.array([sc.wind.speed, 0.0, 0.0])
    for k, a in enumerate(ids):
        ok = np.isfinite(xs[:, k, 0])
        for c in range(3):
            axs[c].plot(t[ok], w[ok, k, c] - mean[c], lw=0.7, color=cmap(k % 10), label=f"{a + 1}" if c == 0 else None)
    for c, lab in enumerate(("w_dx", "w_dy", "w_dz")):
        axs[c].set_ylabel(f"{lab} [m/s]")
    axs[0].legend(fontsize=7, ncol=6)
    axs[0].set_title(f"Fig. 5: Dryden disturbance wind ({sc.wind.turbulence}) on each parafoil", fontsize=9)
    axs[-1].set_xlabel("t [s]")
    _save(f, out, "fig05_wind.png", names, "fig5")

    if plan is not None and plan.cost_matrix_resolved is not None:
        # Fig. 6: (a) one parafoil's re-solved trajectories to every point; (b) costs.
        row = plan.rows[0]
        f = plt.figure(figsize=(12, 5))
        ax = _axes3d(f, 121)
        for k, tr in enumerate(row.resolved_trajectories or []):
            p = _traj_xyz(tr)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, color=cmap(k % 10), label=f"LP {k + 1}")
        _ground(ax, sc, pts)
        ax.set_title("Fig. 6a: parafoil 1 to each landing point (re-solved)", fontsize=9)
        ax.legend(fontsize=7)
        ax2 = f.add_subplot(122)
        m = pts.shape[0]
        for i in range(plan.cost_matrix.shape[0]):
            c = cmap(i % 10)
            ax2.plot(np.arange(1, m + 1), plan.cost_matrix_resolved[i], "o-", color=c, lw=1, label=f"{i + 1} re-solve")
            ax2.plot(np.arange(1, m + 1), plan.cost_matrix[i], "x--", color=c, lw=1, label=f"{i + 1} sensitivity")
        ax2.set_xlabel("landing point")
        ax2.set_ylabel("control energy R")
        ax2.legend(fontsize=6, ncol=2)
        ax2.set_title("Fig. 6b: sensitivity estimate (eq. 17) vs re-solve", fontsize=9)
        _save(f, out, "fig06_pricing.png", names, "fig6")
        # Fig. 7: computation time of pricing vs re-solving.
        f, ax = plt.subplots(figsize=(7, 4))
        xs = np.arange(len(plan.rows))
        ax.bar(xs - 0.2, [r.pricing_time_s * 1e3 for r in plan.rows], 0.4, label="sensitivity pricing")
        ax.bar(xs + 0.2, [r.resolve_time_s * 1e3 for r in plan.rows], 0.4, label="re-solving every point")
        ax.set_xticks(xs, [str(r.agent + 1) for r in plan.rows])
        ax.set_xlabel("parafoil")
        ax.set_ylabel("time [ms]")
        ax.set_yscale("log")
        ax.legend()
        ax.set_title("Fig. 7: computation time of the landing-point evaluation", fontsize=9)
        _save(f, out, "fig07_pricing_time.png", names, "fig7")

    if plan is not None:
        # Fig. 8: the initial plan before and after the sequential replanning.
        f = plt.figure(figsize=(12, 5))
        ax = _axes3d(f, 121)
        _plans_3d(ax, plan.assigned, ":", alpha=0.6)
        if plan.sequential is not None:
            _plans_3d(ax, plan.sequential, "-", label="")
        _ground(ax, sc, pts)
        ax.set_title("Fig. 8a: assigned (dotted) and collision-free (solid) plans", fontsize=9)
        ax2 = f.add_subplot(122)
        _plan_distances(ax2, plan.sequential if plan.sequential is not None else plan.assigned, res.d_s,
                        "Fig. 8b: relative distances of the collision-free plan")
        ax2.legend(fontsize=6, ncol=3)
        _save(f, out, "fig08_replanning.png", names, "fig8")
        if plan.centralized is not None and plan.sequential is not None:
            f = plt.figure(figsize=(12, 5))
            ax = _axes3d(f, 121)
            _plans_3d(ax, plan.centralized, "--", alpha=0.8)
            _plans_3d(ax, plan.sequential, "-")
            _ground(ax, sc, pts)
            ax.set_title("Fig. 9a: centralized (dashed) vs sequential (solid)", fontsize=9)
            ax2 = f.add_subplot(122)
            from ..planning.conflicts import separation_history

            for trajs, style, lab in ((plan.centralized, "--", "centralized"), (plan.sequential, "-", "sequential")):
                h = separation_history(trajs, 0.1)
                ax2.plot(h.t, np.nanmin(h.distance, axis=0), style, label=f"{lab}: closest pair")
            ax2.axhline(res.d_s, color="r", ls="--")
            ax2.set_ylim(0, 8 * res.d_s)
            ax2.set_xlabel("t [s]")
            ax2.set_ylabel("min relative distance [m]")
            ax2.legend(fontsize=8)
            ax2.set_title("Fig. 9b: closest pair over time", fontsize=9)
            _save(f, out, "fig09_centralized.png", names, "fig9")

    # Fig. 10: the kinematic-model correction over time.
    f, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for r in res.reports:
        if r.corrections and r.agent in ids:
            c = np.array(r.corrections)
            axs[0].plot(c[:, 0], c[:, 1], lw=1, color=cmap(r.agent % 10), label=f"{r.agent + 1}")
            axs[1].plot(c[:, 0], c[:, 2], lw=1, color=cmap(r.agent % 10))
    axs[0].set_ylabel("lambda_h [m/s]")
    axs[1].set_ylabel("lambda_d [m/s]")
    axs[1].set_xlabel("t [s]")
    axs[0].set_title("Fig. 10: moving-horizon correction (eq. 26) of the kinematic speeds", fontsize=9)
    if any(r.corrections for r in res.reports):
        axs[0].legend(fontsize=7, ncol=6)
    _save(f, out, "fig10_correction.png", names, "fig10")

    def dispersion(ax, run, marker, label):
        d = run.touchdown - run.assigned_points
        ax.scatter(d[:, 0], d[:, 1], marker=marker, s=40, label=f"{label} (max {np.nanmax(np.hypot(*d.T)):.1f} m)")

    nc = companions.get("no_correction")
    if nc is not None:
        f, ax = plt.subplots(figsize=(5.5, 5.5))
        dispersion(ax, nc, "x", "without correction")
        dispersion(ax, res, "o", "with correction")
        ax.axhline(0, color="0.7", lw=0.6)
        ax.axvline(0, color="0.7", lw=0.6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x miss [m]")
        ax.set_ylabel("y miss [m]")
        ax.legend(fontsize=8)
        ax.set_title("Fig. 11: landing dispersion about the assigned points", fontsize=9)
        _save(f, out, "fig11_dispersion.png", names, "fig11")

    # Fig. 12: closed-loop 3-D trajectories and landing dispersion.
    f = plt.figure(figsize=(12, 5))
    ax = _axes3d(f, 121)
    for i in np.unique(rows[:, 1]).astype(int):
        r = rows[rows[:, 1] == i]
        ax.plot(r[:, 2], r[:, 3], r[:, 4], lw=1.1, color=cmap((i - 1) % 10), label=f"{i}")
    _ground(ax, sc, pts)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Fig. 12a: closed-loop trajectories", fontsize=9)
    ax2 = f.add_subplot(122)
    ap = res.assigned_points
    td = res.touchdown
    ax2.scatter(pts[:, 0], pts[:, 1], marker="^", color="k", label="landing points")
    for k, a in enumerate(ids):
        ax2.plot([ap[k, 0], td[k, 0]], [ap[k, 1], td[k, 1]], "-", color=cmap(a % 10), lw=0.8)
        ax2.scatter(td[k, 0], td[k, 1], color=cmap(a % 10), s=30)
    circ = np.linspace(0, 2 * np.pi, 181)
    c0, rr = sc.landing.center, sc.landing.area_radius
    ax2.plot(c0[0] + rr * np.cos(circ), c0[1] + rr * np.sin(circ), "k--", lw=0.8)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title(f"Fig. 12b: touchdowns (max error {np.nanmax(res.landing_error_m):.1f} m)", fontsize=9)
    _save(f, out, "fig12_closed_loop.png", names, "fig12")

    # Fig. 13: computation time of guidance, correction and NMPC over the flight.
    f, ax = plt.subplots(figsize=(8, 4.5))
    for attr, tattr, lab, mk in (("guidance_times_s", "guidance_t", "guidance (eq. 11)", "o"),
                                 ("replan_times_s", "replan_t", "replanning (eq. 25)", "s"),
                                 ("correction_times_s", "correction_t", "correction (eq. 26)", "^"),
                                 ("nmpc_times_s", "nmpc_t", "NMPC (eq. 31)", ".")):
        tt = [x for r in res.reports for x in getattr(r, tattr)]
        vv = [x for r in res.reports for x in getattr(r, attr)]
        if vv:
            ax.scatter(tt, np.array(vv) * 1e3, s=8 if mk == "." else 16, marker=mk, label=lab)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("solve time [ms]")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 13: computation time of the approach", fontsize=9)
    _save(f, out, "fig13_solve_times.png", names, "fig13")

    # Fig. 14: closed-loop relative distances, with (and without) replanning.
    f, ax = plt.subplots(figsize=(8, 4.5))
    runs = [("with replanning", res, "-")]
    if companions.get("no_replan") is not None:
        runs.append(("without replanning (nor NMPC separation)", companions["no_replan"], "--"))
    for lab, run, style in runs:
        tt, pairs, d = flight_separation(run.sim)
        if pairs:
            closest = np.min(np.where(np.isnan(d), np.inf, d), axis=0)
            closest[~np.isfinite(closest)] = np.nan  # fewer than two airborne
            ax.plot(tt, closest, style, lw=1.2, label=f"{lab}: closest pair (min {np.nanmin(d):.1f} m)")
    ax.axhline(res.d_s, color="r", ls="--", lw=1.0)
    ax.set_ylim(0, 8 * res.d_s)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("relative distance [m]")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("Fig. 14: closest airborne pair in the closed loop", fontsize=9)
    _save(f, out, "fig14_distances.png", names, "fig14")

    # Fig. 15 (beyond the paper): the NMPC's wind observer against the simulator's wind.
    if any(r.wind_estimates for r in res.reports):
        t_log, x_log, _, w_log = res.sim.log.arrays()
        f, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for r in res.reports:
            if not r.wind_estimates or r.agent not in ids:
                continue
            k, e = list(ids).index(r.agent), np.array(r.wind_estimates)
            air = ~np.isnan(x_log[:, k, 0])  # airborne samples
            for c, ax in enumerate(axs):
                ax.plot(t_log[air], w_log[air, k, c], lw=0.6, alpha=0.5, color=cmap(r.agent % 10))
                ax.plot(e[:, 0], e[:, 1 + c], "--", lw=1.1, color=cmap(r.agent % 10),
                        label=f"{r.agent + 1}" if c == 0 else None)
        axs[0].set_ylabel("w_x [m/s]")
        axs[1].set_ylabel("w_y [m/s]")
        axs[1].set_xlabel("t [s]")
        axs[0].legend(fontsize=7, ncol=6)
        axs[0].set_title("Fig. 15: the NMPC's wind observer (dashed) against the flown wind (thin); "
                         "used below its ceiling", fontsize=9)
        _save(f, out, "fig15_wind_observer.png", names, "fig15")
    return names

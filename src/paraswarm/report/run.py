"""A coordinated run on disk: summary, trajectories, references, figures, report page.

Everything here reads :class:`~paraswarm.loop.coordinated.RunResult` (plain data) and
writes files; nothing solves.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..loop.coordinated import RunResult, flight_separation
from . import figures as fig
from .html import write_report
from .maps import write_maps
from .outputs import latlon, trajectory_rows, write_json, write_trajectories_csv

__all__ = ["run_summary", "separation_summary", "write_run"]


def separation_summary(res: RunResult) -> dict:
    """Minimum airborne separation over the flight (0.1 s clock) and the pairs within d_s."""
    t, pairs, d = flight_separation(res.sim)
    out = {"min_separation_m": math.inf, "min_separation_pair": None, "min_separation_time_s": math.nan,
           "separation_violations": []}
    if not pairs or np.all(np.isnan(d)):
        return out
    p, k = np.unravel_index(np.nanargmin(d), d.shape)
    ids = res.flown
    out.update(min_separation_m=float(d[p, k]), min_separation_pair=[ids[pairs[p][0]] + 1, ids[pairs[p][1]] + 1],
               min_separation_time_s=float(t[k]))
    dmin = np.nanmin(np.where(np.isnan(d), np.inf, d), axis=1)
    out["separation_violations"] = [[ids[i] + 1, ids[j] + 1] for (i, j), v in zip(pairs, dmin) if v < res.d_s]
    out["separation_violation_min_m"] = [float(v) for v in dmin if v < res.d_s]
    return out


def fault_summary(res: RunResult) -> dict:
    """The faults as given and the swarm's answer: the non-cooperative vehicles, the
    messages rejected and lost, and separation and landing among the healthy vehicles
    (pairs with at least one vehicle without a vehicle fault)."""
    from ..scenario.faults import fault_table

    t, pairs, d = flight_separation(res.sim)
    bad = res.unhealthy
    ids = res.flown
    keep = [p for p, (i, j) in enumerate(pairs) if not (ids[i] in bad and ids[j] in bad)]
    dmin = np.nanmin(np.where(np.isnan(d[keep]), np.inf, d[keep]), axis=1) if keep else np.array([])
    healthy = [a for a in ids if a not in bad]
    err = res.landing_error_m
    herr = [float(err[k]) for k, a in enumerate(ids) if a not in bad and np.isfinite(err[k])]
    return {
        "faults": fault_table(res.faults),
        "noncooperative": [{"id": a + 1, "declared_at_s": float(when)} for a, when in sorted(res.noncooperative.items())],
        "rejected_messages": int(res.fault_counts.get("rejected_messages", 0)),
        "lost_messages": int(res.fault_counts.get("lost_messages", 0)),
        "healthy": [a + 1 for a in healthy],
        "min_separation_healthy_m": float(dmin.min()) if dmin.size and np.isfinite(dmin.min()) else None,
        "separation_violations_healthy": [[ids[pairs[p][0]] + 1, ids[pairs[p][1]] + 1]
                                          for p, v in zip(keep, dmin) if v < res.d_s],
        "healthy_max_landing_error_m": max(herr) if herr else None,
    }


def _times(reports, attr) -> np.ndarray:
    v = [x for r in reports for x in getattr(r, attr)]
    return np.array(v) if v else np.array([np.nan])


def run_summary(res: RunResult, sc, extra: dict | None = None) -> dict:
    """``summary.json``: the fixed keys of the issue, then details."""
    flown = res.flown
    err = res.landing_error_m
    td = res.touchdown
    center = np.asarray(sc.landing.center, dtype=float)
    reps = res.reports
    nm = _times(reps, "nmpc_times_s")
    plan = res.plan
    by_kind = {"reference": 0, "assigned": 0, "guidance": 0, "replan": 0, "nmpc": 0, "centralized": 0}
    for e in res.events:
        if e["type"] == "solver_failure":
            by_kind[e.get("solve", "other")] = by_kind.get(e.get("solve", "other"), 0) + 1
    flight = float(np.nanmax(res.touchdown_time_s)) if np.any(np.isfinite(res.touchdown_time_s)) else res.sim.t
    rounds = res.rounds
    out = {
        "scenario": res.scenario,
        "seed": res.seed,
        "n_parafoils": res.n,
        "landing_points": res.landing_points.tolist(),
        "assignment": list(res.assignment),
        "touchdown": td.tolist(),
        "touchdown_time_s": res.touchdown_time_s.tolist(),
        "landing_error_m": err.tolist(),
        "max_landing_error_m": float(np.nanmax(err)) if np.any(np.isfinite(err)) else None,
        "mean_landing_error_m": float(np.nanmean(err)) if np.any(np.isfinite(err)) else None,
        "max_distance_to_center_m": float(np.nanmax(np.hypot(*(td - center).T))) if np.any(np.isfinite(td)) else None,
        **{k: v for k, v in separation_summary(res).items() if k in (
            "min_separation_m", "min_separation_pair", "min_separation_time_s", "separation_violations")},
        "timing_s": {
            "pricing": plan.timing_s["pricing"] if plan else None,
            "allocation": plan.timing_s["allocation"] if plan else None,
            "replanning_max": max([plan.timing_s["replanning"] if plan else 0.0] + [r.replanning_s for r in rounds]),
            "guidance_max": float(np.nanmax(_times(reps, "guidance_times_s"))),
            "nmpc_median": float(np.nanmedian(nm)),
            "nmpc_max": float(np.nanmax(nm)),
            "correction_max": float(np.nanmax(_times(reps, "correction_times_s"))),
            "pricing_total": plan.timing_s["pricing_total"] if plan else None,
            "initial_replanning": plan.timing_s["replanning"] if plan else None,
            "setup": res.setup_time_s,
            "codegen_build": res.codegen_build_s,
        },
        "solver_failures": int(sum(by_kind.values())),
        "wall_time_s": res.wall_time_s,
        "real_time_factor": flight / res.wall_time_s if res.wall_time_s > 0 else None,
        # details beyond the fixed keys
        "complete": res.complete,
        "flown": [a + 1 for a in flown],
        "flight_time_s": flight,
        "solver_failures_by_kind": by_kind,
        "late_solves": int(sum(r.late_solves for r in reps)),
        "agent_errors": int(sum(1 for e in res.events if e.get("type") == "agent_error")),
        "terminal_misses": int(sum(1 for e in res.events if e.get("type") == "terminal_miss")),
        **fault_summary(res),
        "transport": res.transport,
        "workers": res.workers,
        "d_s": res.d_s,
        "method": plan.method if plan else None,
        "guidance_rounds": len(rounds),
        "loop_replans": int(sum(len(r.replanned) for r in rounds)),
        "loop_conflicts_detected": int(sum(r.conflicts for r in rounds)),
        # the separation assurance (beyond the paper): advisories begun, pair-seconds under
        # advisory, the least measured distance of a pair under one (None: none, or off)
        "advisories": int(res.assurance.get("advisories", 0)),
        "advisory_s": float(res.assurance.get("advisory_s", 0.0)),
        "advisory_closest_m": res.assurance.get("advisory_closest_m"),
    }
    out["corrections"] = {str(r.agent + 1): [{"t": c[0], "lambda_h": c[1], "lambda_d": c[2]} for c in r.corrections]
                          for r in reps if r.agent in flown}
    if plan is not None:
        out["plan"] = {
            "cost_matrix": plan.cost_matrix.tolist(),
            "conflicts_before": [c.to_dict() for c in plan.conflicts_before.conflicts],
            "conflicts_after": [c.to_dict() for c in plan.conflicts_after.conflicts],
            "min_separation_before_m": plan.conflicts_before.min_separation_m,
            "min_separation_after_m": plan.conflicts_after.min_separation_m,
            "total_control_energy_assigned": float(sum(plan.assigned_costs)),
            "total_control_energy": float(sum(plan.final_costs)),
            "centralized": plan.centralized_info,
            "timing_s": plan.timing_s,
        }
    origin = getattr(sc, "origin", None)
    if origin is not None:  # a scenario on the map (beyond the paper)
        out.update(origin={"latitude_deg": origin.latitude_deg, "longitude_deg": origin.longitude_deg,
                           "ground_msl_m": origin.ground_msl_m},
                   touchdown_latlon=latlon(origin, td), landing_points_latlon=latlon(origin, res.landing_points))
    if extra:
        out.update(extra)
    return out


def _references(res: RunResult, dt: float = 1.0) -> dict:
    """``references.json``: each agent's reference at each update (``t_update``, s; its
    ``kind``: assigned, guidance, replan or imposed), sampled at most ``dt`` apart
    (lists ``t, x, y, h, psi, u_psi``)."""
    out = {"sample_dt_s": dt, "agents": []}
    for r in res.reports:
        out["agents"].append({"id": r.agent + 1, "updates": [
            {"t_update": t, "kind": kind, **tr.sample(dt)} for (t, kind, tr) in r.references]})
    return out


def write_run(out: "str | Path", res: RunResult, sc, companions: dict | None = None, extra: dict | None = None,
              figures: bool = True) -> dict:
    """Write a run's files into ``out`` and return the summary.

    Parameters
    ----------
    companions : dict, optional
        ``{"no_correction": RunResult, "no_replan": RunResult}`` flown with the same
        seed, for the with/without comparisons (Fig. 11 and 14).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    companions = companions or {}
    extra = dict(extra or {})
    for name, c in companions.items():
        sep = separation_summary(c)
        extra.setdefault("companions", {})[name] = {
            "landing_error_m": c.landing_error_m.tolist(),
            "max_landing_error_m": float(np.nanmax(c.landing_error_m)),
            "mean_landing_error_m": float(np.nanmean(c.landing_error_m)),
            "min_separation_m": sep["min_separation_m"], "separation_violations": sep["separation_violations"],
            "wall_time_s": c.wall_time_s}
    summary = run_summary(res, sc, extra)
    sim = res.sim
    t, x, u, _ = sim.log.arrays()
    rows = trajectory_rows(t, x, u, sim.touchdown_time, sim.touchdown_state, sim.u) if len(t) else \
        np.empty((0, 16))
    if len(rows):
        rows[:, 1] = np.asarray(res.flown)[rows[:, 1].astype(int) - 1] + 1
    write_trajectories_csv(out / "trajectories.csv", rows, getattr(sc, "origin", None))
    write_json(out / "references.json", _references(res))
    written = ["summary.json", "trajectories.csv", "references.json", "events.jsonl"]
    from .footprint import footprint_lines, run_footprints, write_footprints_csv

    fps = run_footprints(res, sc)
    write_footprints_csv(out / "footprints.csv", fps, getattr(sc, "origin", None))
    written.append("footprints.csv")
    if getattr(sc, "origin", None) is not None:
        planned = []
        if res.plan is not None:
            for a in res.flown:
                tr = res.plan.final_solutions[a].trajectory.sample(1.0)
                planned.append((a + 1, tr["x"], tr["y"], tr["h"]))
        touchdowns = [(a + 1, *res.touchdown[k]) for k, a in enumerate(res.flown)]
        written += write_maps(out, sc, planned=planned, flown=rows, touchdowns=touchdowns,
                              footprints=footprint_lines(fps))
    figs = fig.run_figures(out, res, sc, rows, companions) if figures and len(rows) else {}
    written += list(figs.values())
    summary["files"] = written + ["report.html"]
    write_json(out / "summary.json", summary)
    write_report(out / "report.html", res, sc, summary, rows, figs)
    return summary

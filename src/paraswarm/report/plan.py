"""``paraswarm plan``'s outputs: the coordinated loop's plan at ``t_0`` as ``plan.json``
and two figures (the planned trajectories in 3-D, the pairs' relative distances)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..planning.conflicts import separation_history
from .figures import relative_distances, trajectories_3d
from .maps import write_maps
from .outputs import latlon, write_json

__all__ = ["plan_data", "write_plan"]


def _finite(v) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def plan_data(plan, sc, tree, events: list[dict] | None = None, sample_dt: float = 1.0) -> dict:
    """The ``plan.json`` layout of an :class:`~paraswarm.coordination.coordinator.InitialPlan`
    (ids 1-based where they name parafoils, 0-based where they index landing points)."""
    sols = plan.final_solutions
    after = plan.conflicts_after
    pair = after.min_separation_pair
    seq = plan.sequential_result
    out = {
        "scenario": sc.name, "method": plan.method, "d_s": sc.landing.safety_distance,
        "d_plan": sc.landing.safety_distance + tree.replan.buffer_m,
        "landing_points": sc.landing.points_array().tolist(), "cost_matrix": plan.cost_matrix.tolist(),
        "cost_matrix_first_order": plan.cost_matrix_first_order.tolist(),
        **({"cost_matrix_resolved": plan.cost_matrix_resolved.tolist()}
           if plan.cost_matrix_resolved is not None else {}),
        "assignment": list(plan.assignment),
        "kinematic": [{"v_h": s.problem.model.v_h, "v_d": s.problem.model.v_d,
                       "psi_dot_max": s.problem.model.psi_dot_max, "w_x": s.problem.model.w_x} for s in sols],
        "timing_s": dict(plan.timing_s),
        "solves": [{"kind": "reference", "parafoil": r.agent + 1, **r.reference_stats} for r in plan.rows]
        + [{"kind": "final", "parafoil": i + 1, "point": plan.assignment[i], **s.stats()} for i, s in enumerate(sols)],
        "conflicts_before": [c.to_dict() for c in plan.conflicts_before.conflicts],
        "conflicts_after": [c.to_dict() for c in after.conflicts],
        "min_separation_m": _finite(after.min_separation_m),
        "min_separation_pair": [pair[0] + 1, pair[1] + 1] if pair else None,
        "replanned": [i + 1 for i in seq.replanned] if seq is not None else [],
        "replan_solves": [r.to_dict() for r in seq.records] if seq is not None else [],
        "total_control_energy_assigned": float(sum(plan.assigned_costs)),
        "total_control_energy": float(sum(plan.final_costs)),
        "coordination": {"order": tree.replan.order, "passes": seq.passes if seq is not None else 0,
                         "max_passes": tree.replan.max_passes, "clean": after.clean,
                         "failures": [r.to_dict() for r in seq.records if not r.success] if seq is not None else []},
        "centralized": plan.centralized_info,
        "escalation": list(plan.escalation),
        "escalation_steps": plan.steps_needed,
        "settings": tree.to_dict(),
        "trajectories": [],
    }
    for i, sol in enumerate(sols):
        tr = sol.trajectory.sample(sample_dt)
        tr.update({"id": i + 1, "landing_point": plan.assignment[i], "control_energy": sol.control_energy,
                   "terminal_miss": {"x_m": sol.terminal_miss[0], "y_m": sol.terminal_miss[1],
                                     "h_m": sol.terminal_miss[2], "psi_rad": sol.terminal_miss[3]},
                   "reachable": sol.reachable, "success": sol.success, "status": sol.status})
        out["trajectories"].append(tr)
    origin = getattr(sc, "origin", None)
    if origin is not None:  # a scenario on the map (beyond the paper)
        out["origin"] = {"latitude_deg": origin.latitude_deg, "longitude_deg": origin.longitude_deg,
                         "ground_msl_m": origin.ground_msl_m}
        out["landing_points_latlon"] = latlon(origin, sc.landing.points_array())
        for tr in out["trajectories"]:
            lat, lon, alt = origin.to_geodetic(np.asarray(tr["x"], dtype=float), np.asarray(tr["y"], dtype=float),
                                               np.asarray(tr["h"], dtype=float))
            tr.update(lat_deg=np.atleast_1d(lat).tolist(), lon_deg=np.atleast_1d(lon).tolist(),
                      alt_msl_m=np.atleast_1d(alt).tolist())
    if events is not None:
        out["events"] = events
    return out


def write_plan(out: "str | Path", plan, sc, tree, events: list[dict] | None = None) -> dict:
    """Write ``plan.json``, ``plan_3d.png`` and ``plan_distances.png`` into ``out``, and
    for a scenario on the map ``drop.kml`` and ``drop.geojson`` (:mod:`.maps`); returns
    the ``plan.json`` data."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = plan_data(plan, sc, tree, events)
    write_json(out / "plan.json", data)
    write_maps(out, sc, planned=[(tr["id"], tr["x"], tr["y"], tr["h"]) for tr in data["trajectories"]])
    rows = [np.column_stack([tr["t"], np.full(len(tr["t"]), tr["id"]), tr["x"], tr["y"], tr["h"]])
            for tr in data["trajectories"]]
    trajectories_3d(out / "plan_3d.png", np.vstack(rows), sc.landing.points_array(), sc.landing.center,
                    sc.landing.area_radius, f"{sc.name}: planned landing trajectories")
    hist = separation_history(plan.final, tree.replan.clock_dt)
    relative_distances(out / "plan_distances.png", hist.t, hist.pairs, hist.distance, sc.landing.safety_distance,
                       f"{sc.name}: relative distances after planning ({plan.method})")
    return data

"""One campaign run: fly it and turn the flight into its rows (worker side).

:func:`fly_run` never raises for a failed flight: the run comes back with ``status =
"failed"`` and its error, after one retry.
"""

from __future__ import annotations

import math
import os
import traceback

import numpy as np

from ..loop.coordinated import fly
from ..provenance import provenance
from ..planning.conflicts import detect_conflicts
from ..report.run import run_summary
from ..scenario import loads_scenario
from ..settings import Settings
from .spec import RunSpec

__all__ = ["RUN_COLUMNS", "LANDING_COLUMNS", "PROVENANCE_COLUMNS", "TIMING_KEYS", "flight_inputs", "fly_run"]

#: The timing keys of ``summary.json`` carried into the run rows as ``timing_<key>_s``.
TIMING_KEYS = ("pricing", "allocation", "replanning_max", "guidance_max", "nmpc_median", "nmpc_max",
               "correction_max", "pricing_total", "initial_replanning", "setup", "codegen_build")

#: The program and the machine that flew a run (:func:`paraswarm.provenance.provenance`;
#: ``node_id`` the Ray node, empty outside Ray).
PROVENANCE_COLUMNS = ("code_hash", "git_commit", "git_dirty", "paraswarm_version", "python_version",
                      "casadi_version", "numpy_version", "ray_version", "node_id")

#: Columns of ``runs/``: one row per run.
RUN_COLUMNS = ("run_id", "scenario", "variant", "seed", "status", "error", "attempts", "n_parafoils",
               "max_landing_error_m", "mean_landing_error_m", "min_separation_m", "min_separation_pair",
               "min_separation_time_s", "separation_violations", "solver_failures", "late_solves", "agent_errors",
               "terminal_misses", "noncooperative", "rejected_messages", "lost_messages", "min_separation_healthy_m",
               "separation_violations_healthy", "healthy_max_landing_error_m", "flight_time_s", "wall_time_s", "real_time_factor", "d_s",
               "plan_min_separation_m", "plan_pairs_within_ds", "escalation_steps", "advisories", "advisory_s",
               "advisory_closest_m", *(f"timing_{k}_s" for k in TIMING_KEYS), *PROVENANCE_COLUMNS)

#: Columns of ``landings/``: one row per landing. ``x`` is along the known wind, so the
#: error along the wind is the touchdown's ``x`` minus the point's.
LANDING_COLUMNS = ("run_id", "scenario", "variant", "seed", "parafoil", "landing_error_m", "touchdown_x",
                   "touchdown_y", "touchdown_time_s", "point_x", "point_y", "error_along_wind_m",
                   "error_across_wind_m")


def _num(v) -> float:
    return float(v) if v is not None and np.isfinite(v) else math.nan


def _rows(spec: RunSpec, res, sc) -> tuple[dict, list[dict]]:
    s = run_summary(res, sc)
    ts = s["timing_s"]
    # the t0 plan flown from, on the dense 0.1 s clock at the true 3-D distance
    plan = detect_conflicts(res.plan.final, res.d_s, 0.1) if res.plan is not None else None
    run = {"run_id": spec.run_id, "scenario": spec.scenario, "variant": spec.variant, "seed": spec.seed,
           "status": "ok" if res.complete else "interrupted", "error": "", "n_parafoils": len(res.flown),
           "max_landing_error_m": _num(s["max_landing_error_m"]),
           "mean_landing_error_m": _num(s["mean_landing_error_m"]),
           "min_separation_m": _num(s["min_separation_m"]),
           "min_separation_pair": "-".join(str(i) for i in s["min_separation_pair"] or []),
           "min_separation_time_s": _num(s["min_separation_time_s"]),
           "separation_violations": len(s["separation_violations"]),
           "solver_failures": int(s["solver_failures"]), "late_solves": int(s["late_solves"]),
           "agent_errors": int(s["agent_errors"]), "terminal_misses": int(s["terminal_misses"]),
           "noncooperative": ",".join(str(v["id"]) for v in s["noncooperative"]),
           "rejected_messages": int(s["rejected_messages"]), "lost_messages": int(s["lost_messages"]),
           "min_separation_healthy_m": _num(s["min_separation_healthy_m"]),
           "separation_violations_healthy": len(s["separation_violations_healthy"]),
           "healthy_max_landing_error_m": _num(s["healthy_max_landing_error_m"]),
           "flight_time_s": _num(s["flight_time_s"]), "wall_time_s": _num(s["wall_time_s"]),
           "real_time_factor": _num(s["real_time_factor"]), "d_s": float(res.d_s),
           "plan_min_separation_m": _num(plan.min_separation_m) if plan is not None else math.nan,
           "plan_pairs_within_ds": len(plan.conflicts) if plan is not None else 0,
           "escalation_steps": ",".join(res.plan.steps_needed) if res.plan is not None else "",
           "advisories": int(s["advisories"]), "advisory_s": float(s["advisory_s"]),
           "advisory_closest_m": _num(s["advisory_closest_m"]),
           **{f"timing_{k}_s": _num(ts.get(k)) for k in TIMING_KEYS}}
    landings = []
    pts = res.assigned_points
    for k, a in enumerate(res.flown):
        td, p = res.touchdown[k], pts[k]
        landings.append({"run_id": spec.run_id, "scenario": spec.scenario, "variant": spec.variant,
                         "seed": spec.seed, "parafoil": a + 1, "landing_error_m": float(res.landing_error_m[k]),
                         "touchdown_x": float(td[0]), "touchdown_y": float(td[1]),
                         "touchdown_time_s": float(res.touchdown_time_s[k]), "point_x": float(p[0]),
                         "point_y": float(p[1]), "error_along_wind_m": float(td[0] - p[0]),
                         "error_across_wind_m": float(td[1] - p[1])})
    return run, landings


def _failed(spec: RunSpec, error: str, attempts: int) -> dict:
    row = {c: math.nan for c in RUN_COLUMNS}
    row.update(run_id=spec.run_id, scenario=spec.scenario, variant=spec.variant, seed=spec.seed, status="failed",
               error=error, n_parafoils=0, separation_violations=0, solver_failures=0, late_solves=0,
               agent_errors=0, terminal_misses=0, attempts=attempts, plan_pairs_within_ds=0, escalation_steps="",
               min_separation_pair="", noncooperative="", rejected_messages=0, lost_messages=0,
               separation_violations_healthy=0, advisories=0, advisory_s=0.0)
    row.update({c: "" for c in PROVENANCE_COLUMNS}, git_dirty=None, code_hash=spec.code)
    return row


def flight_inputs(spec: RunSpec):
    """What :func:`~paraswarm.loop.coordinated.fly` flies ``spec`` with: ``(scenario,
    settings tree, only)``, ``only`` the 0-based agents or None."""
    sc = loads_scenario(spec.scenario_toml, f"<campaign scenario {spec.scenario}>")
    tree = Settings.from_dict(spec.settings, f"<campaign variant {spec.variant}>")
    return sc, tree, None if spec.only is None else (spec.only - 1,)


def _node_id() -> str:
    """The Ray node this process runs on, or ``""`` outside a Ray worker."""
    try:
        import ray

        return ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""
    except Exception:  # noqa: BLE001 - provenance only: never fail a run for it
        return ""


def fly_run(spec: RunSpec, attempts: int = 2) -> dict:
    """Fly ``spec`` (at most ``attempts`` times while it raises).

    Returns
    -------
    dict
        ``{"run": row, "landings": [row, ...]}`` with the columns :data:`RUN_COLUMNS`
        and :data:`LANDING_COLUMNS`; a run that raised every time has ``status =
        "failed"``, its last error (one line, with the exception's type) and no landings.
        The row carries :data:`PROVENANCE_COLUMNS`: the program that flew it. A worker
        whose package source is not the one the run's id names (``spec.code``: another
        version installed on a cluster's node, or the source edited since the campaign
        started) flies nothing and returns ``{"code_mismatch": its provenance, "run":
        None, ...}`` instead.
    """
    here = {**provenance(), "node_id": _node_id()}
    if here["code_hash"] != spec.code:
        return {"code_mismatch": here, "run": None, "landings": []}
    # A campaign's runs wait for their C code rather than fly interpreted while it builds:
    # an interpreted NMPC on busy workers can hit nmpc.max_time_s and change the flight.
    os.environ.setdefault("PARASWARM_CODEGEN_WAIT", "1")
    error = ""
    for attempt in range(1, attempts + 1):
        try:
            sc, tree, only = flight_inputs(spec)
            res = fly(sc, spec.seed, tree, only=only)
            run, landings = _rows(spec, res, sc)
            run.update(attempts=attempt, **here)
            return {"run": run, "landings": landings}
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a failed flight is data, reported in the run's row
            last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
            where = f" ({last.filename.rsplit('/', 1)[-1]}:{last.lineno})" if last else ""
            error = f"{type(exc).__name__}: {' '.join(str(exc).split())}{where}"
    return {"run": {**_failed(spec, error, attempts), **here}, "landings": []}

"""The building blocks of an agent's plan at ``t_0`` (Algorithm 2 lines 1-2): its row of
the cost matrix from its reference solve (eq. 12-17, 19), and its solve to the assigned
point warm-started from the sensitivity prediction (eq. 21). The pipeline that runs
them for every parafoil, allocates (eq. 18-20) and removes the conflicts (eq. 22-25) is
the coordinator's (:func:`paraswarm.loop.coordinated.plan_initial`).
"""

from __future__ import annotations

import numpy as np

from .landing import LandingOCP, LandingProblem, LandingSolution
from .pricing import PointPricing, price_points

__all__ = ["FAILED_COST", "price_row", "solve_assigned"]

FAILED_COST = 1e6  # cost of a point a parafoil could not be priced for (keeps the matrix finite)


def price_row(ocp: LandingOCP, reference: LandingSolution, points) -> tuple[PointPricing | None, np.ndarray,
                                                                            np.ndarray]:
    """One parafoil's row of the cost matrix (eq. 19) from its reference solve.

    Returns the pricing (``None`` if the reference failed) and the second- and
    first-order cost estimates; a parafoil whose reference failed prices every point
    at :data:`FAILED_COST`, so the matrix stays finite and the allocation goes on.
    """
    m = len(points)
    if not reference.success:
        return None, np.full(m, FAILED_COST), np.full(m, FAILED_COST)
    pp = price_points(ocp, reference, points)
    return pp, pp.second_order, pp.first_order


def solve_assigned(ocp: LandingOCP, problem: LandingProblem, reference: LandingSolution,
                   pricing: PointPricing | None, k: int) -> LandingSolution:
    """Solve eq. 11 to the assigned point ``k``, warm-started from eq. 17's prediction
    (eq. 21); a bad prediction falls back to the reference as the warm start."""
    warm = pricing.predicted_primal(k) if pricing is not None else None
    sol = ocp.solve(problem, warm=warm, psi_target=reference.psi_target)
    if not sol.success and reference.success:
        sol = ocp.solve(problem, warm=reference)
    return sol


def _finite(v: float):
    return float(v) if np.isfinite(v) else None


def make_collision_free(plan: LandingPlan, method: str = "sequential", replan: ReplanSettings | None = None,
                        settings: LandingSettings | None = None, replanner: SequentialReplanner | None = None,
                        centralized_max_time_s: float = 120.0) -> LandingPlan:
    """Detect conflicts among the plan's trajectories and remove them (eq. 22-25 or eq. 8).

    ``method``: ``sequential`` (the paper's method), ``centralized`` (eq. 8 paired by
    collocation index, as the paper did), ``centralized-aligned`` (eq. 8 on the common
    absolute clock) or ``none`` (detect only). Updates ``plan`` in place and returns it:
    ``solutions`` become the final trajectories, ``timing_s`` gains ``replanning`` or
    ``centralized``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    replan = replan or ReplanSettings()
    costs = [s.control_energy for s in plan.solutions]
    trajs = [s.trajectory for s in plan.solutions]
    t0 = time.perf_counter()
    before = detect_conflicts(trajs, replan.d_plan, replan.clock_dt, costs)  # d_s + the planning buffer
    t_detect = time.perf_counter() - t0
    plan.method = method
    plan.conflicts_before = before
    plan.timing_s["detection"] = t_detect
    if method == "none":
        plan.conflicts_after = before
    elif method == "sequential":
        rp = replanner or SequentialReplanner(settings, replan)
        res = rp.replan(plan.solutions)  # builds the problems it needs; their setup is not in res.time_s
        plan.solutions = res.solutions
        plan.conflicts_after = res.conflicts_after
        plan.replanned = res.replanned
        plan.replan_records = res.records
        plan.timing_s["replanning"] = res.time_s
        plan.timing_s["replanning_setup"] = res.setup_time_s
        plan.coordination = {"order": replan.order, "passes": res.passes, "max_passes": replan.max_passes,
                             "failures": [r.to_dict() for r in res.failures], "d_s": replan.d_s,
                             "clean": res.clean}
    else:
        res = plan_centralized(plan.solutions, replan.d_plan, aligned=(method == "centralized-aligned"),
                               settings=settings, max_time_s=centralized_max_time_s, clock_dt=replan.clock_dt)
        if res.success:
            plan.solutions = res.solutions
        plan.conflicts_after = res.conflicts if res.success else before
        plan.timing_s["centralized"] = res.time_s
        plan.timing_s["centralized_build"] = res.build_time_s
        plan.coordination = {"success": res.success, "status": res.status, "iterations": res.iterations,
                             "d_s": replan.d_s, "aligned": res.aligned, "max_time_shift_s": res.max_time_shift_s,
                             "clean": res.success and res.conflicts.clean,
                             "min_separation_m_unaccepted": _finite(res.conflicts.min_separation_m),
                             "total_control_energy_unaccepted": res.total_control_energy}
    return plan

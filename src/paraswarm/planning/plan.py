"""The initial landing plan: price, allocate, and plan each parafoil to its point.

Algorithm 2 line 1-2 and Algorithm 1 line 1-2 of the seed, run in one process: every
parafoil solves eq. 11 to the area centre and prices every landing point by sensitivity
(eq. 12-17); the cost matrix (eq. 19) is assigned (eq. 18); each parafoil then re-solves
eq. 11 to its assigned point, warm-started from the sensitivity prediction (eq. 21).
A failed solve is recorded with its IPOPT status and the others carry on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..models.kinematic import KinematicModel
from .allocation import allocate
from .centralized import plan_centralized
from .conflicts import ConflictReport, detect_conflicts
from .landing import LandingOCP, LandingProblem, LandingSettings, LandingSolution
from .pricing import PointPricing, price_points
from .replanning import ReplanRecord, ReplanSettings, SequentialReplanner

__all__ = ["METHODS", "FAILED_COST", "LandingPlan", "make_collision_free", "plan_landing", "price_row",
           "solve_assigned"]

#: Ways of making the assigned trajectories collision-free.
METHODS = ("sequential", "centralized", "centralized-aligned", "none")

FAILED_COST = 1e6  # cost of a point a parafoil could not be priced for (keeps the matrix finite)


@dataclass
class LandingPlan:
    """Result of :func:`plan_landing` (plain data; see :meth:`to_dict`)."""

    landing_points: np.ndarray
    models: list[KinematicModel]
    references: list[LandingSolution]
    pricing: list[PointPricing | None]
    cost_matrix: np.ndarray
    cost_matrix_first_order: np.ndarray
    cost_matrix_resolved: np.ndarray | None
    assignment: list[int]
    solutions: list[LandingSolution]
    timing_s: dict
    solves: list[dict] = field(default_factory=list)
    method: str = "none"
    conflicts_before: ConflictReport | None = None
    conflicts_after: ConflictReport | None = None
    replanned: list[int] = field(default_factory=list)
    replan_records: list[ReplanRecord] = field(default_factory=list)
    coordination: dict = field(default_factory=dict)

    @property
    def total_control_energy(self) -> float:
        return float(sum(s.control_energy for s in self.solutions))

    def to_dict(self, sample_dt: float = 1.0) -> dict:
        """The plan as JSON-ready data (the ``plan.json`` layout)."""
        out = {
            "landing_points": self.landing_points.tolist(),
            "cost_matrix": self.cost_matrix.tolist(),
            "cost_matrix_first_order": self.cost_matrix_first_order.tolist(),
            "assignment": list(self.assignment),
            "kinematic": [{"v_h": m.v_h, "v_d": m.v_d, "psi_dot_max": m.psi_dot_max, "w_x": m.w_x}
                          for m in self.models],
            "trajectories": [],
            "timing_s": dict(self.timing_s),
            "solves": self.solves,
        }
        if self.cost_matrix_resolved is not None:
            out["cost_matrix_resolved"] = self.cost_matrix_resolved.tolist()
        out["method"] = self.method
        out["total_control_energy"] = self.total_control_energy
        if self.conflicts_before is not None:
            out["conflicts_before"] = [c.to_dict() for c in self.conflicts_before.conflicts]
            out["conflicts_after"] = [c.to_dict() for c in self.conflicts_after.conflicts]
            out["min_separation_m"] = _finite(self.conflicts_after.min_separation_m)
            pair = self.conflicts_after.min_separation_pair
            out["min_separation_pair"] = [pair[0] + 1, pair[1] + 1] if pair else None
            out["replanned"] = [i + 1 for i in self.replanned]
            out["replan_solves"] = [r.to_dict() for r in self.replan_records]
            out["coordination"] = dict(self.coordination)
        for i, sol in enumerate(self.solutions):
            tr = sol.trajectory.sample(sample_dt)
            tr.update({
                "id": i + 1,
                "landing_point": self.assignment[i],
                "control_energy": sol.control_energy,
                "terminal_miss": {"x_m": sol.terminal_miss[0], "y_m": sol.terminal_miss[1],
                                  "h_m": sol.terminal_miss[2], "psi_rad": sol.terminal_miss[3]},
                "reachable": sol.reachable,
                "success": sol.success,
                "status": sol.status,
            })
            out["trajectories"].append(tr)
        return out


def plan_landing(starts, models: list[KinematicModel], points, *, center=(0.0, 0.0), z_f: float = 0.0,
                 psi_f: float = np.pi, t0: float = 0.0, settings: LandingSettings | None = None,
                 verify: bool = False, ocp: LandingOCP | None = None) -> LandingPlan:
    """Price every landing point for every parafoil, allocate, and plan each trajectory.

    Parameters
    ----------
    starts : array_like (N, 4)
        Kinematic start states ``(x, y, h, psi)``.
    models : list of KinematicModel
        Each parafoil's kinematic model (eq. 10).
    points : array_like (M, 2), M >= N
        Landing points.
    center : the area centre theta_0 the reference solves aim at, m.
    z_f, psi_f : landing altitude (m) and heading (rad).
    t0 : absolute time of the start states, s.
    settings : LandingSettings, optional
    verify : bool
        Also re-solve every (parafoil, point) pair (``cost_matrix_resolved``).
    ocp : LandingOCP, optional
        A prebuilt problem with matching settings (reused to avoid rebuilding).
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 4)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    n, m = len(starts), len(pts)
    ocp = ocp or LandingOCP(settings)
    solves: list[dict] = []

    def problem(i: int, target) -> LandingProblem:
        return LandingProblem(x0=tuple(starts[i]), model=models[i], target=tuple(target), z_f=z_f, psi_f=psi_f, t0=t0)

    def record(kind, i, sol, k=None):
        solves.append({"kind": kind, "parafoil": i + 1, **({"point": k} if k is not None else {}), **sol.stats()})

    # Reference solves to the centre (each parafoil; parallel in the coordinated loop).
    t_a = time.perf_counter()
    refs = []
    for i in range(n):
        sol = ocp.solve_best_branch(problem(i, center))
        record("reference", i, sol)
        refs.append(sol)
    t_ref = time.perf_counter() - t_a

    # Pricing by sensitivity (the KKT structure is analysed once per discretisation: setup).
    t_s = time.perf_counter()
    ocp.kkt_sensitivity  # noqa: B018
    t_setup = time.perf_counter() - t_s
    R2 = np.full((n, m), FAILED_COST)
    R1 = np.full((n, m), FAILED_COST)
    pricing: list[PointPricing | None] = []
    t_price = 0.0
    for i, ref in enumerate(refs):
        pp, R2[i], R1[i] = price_row(ocp, ref, pts)
        t_price += pp.time_s if pp is not None else 0.0
        pricing.append(pp)

    R_res = None
    t_res = 0.0
    if verify:
        R_res = np.full((n, m), np.nan)
        t_b = time.perf_counter()
        for i, ref in enumerate(refs):
            for k in range(m):
                sol = ocp.solve(problem(i, pts[k]), warm=ref if ref.success else None, psi_target=ref.psi_target)
                record("verify", i, sol, k)
                R_res[i, k] = sol.control_energy if sol.success else np.nan
        t_res = time.perf_counter() - t_b

    t_c = time.perf_counter()
    assignment = allocate(R2)
    t_alloc = time.perf_counter() - t_c

    t_d = time.perf_counter()
    sols = []
    for i, k in enumerate(assignment):
        sol = solve_assigned(ocp, problem(i, pts[k]), refs[i], pricing[i], k)
        record("assigned", i, sol, k)
        sols.append(sol)
    t_traj = time.perf_counter() - t_d

    timing = {"reference": t_ref, "pricing": t_price, "pricing_setup": t_setup, "allocation": t_alloc,
              "trajectories": t_traj}
    if verify:
        timing["resolve"] = t_res
    return LandingPlan(landing_points=pts, models=list(models), references=refs, pricing=pricing, cost_matrix=R2,
                       cost_matrix_first_order=R1, cost_matrix_resolved=R_res, assignment=assignment,
                       solutions=sols, timing_s=timing, solves=solves)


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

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
from .landing import LandingOCP, LandingProblem, LandingSettings, LandingSolution
from .pricing import PointPricing, price_points

__all__ = ["LandingPlan", "plan_landing"]

_FAILED_COST = 1e6  # cost of a point a parafoil could not be priced for (keeps the matrix finite)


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

    # Pricing by sensitivity.
    R2 = np.full((n, m), _FAILED_COST)
    R1 = np.full((n, m), _FAILED_COST)
    pricing: list[PointPricing | None] = []
    t_price = 0.0
    for i, ref in enumerate(refs):
        if not ref.success:
            pricing.append(None)
            continue
        pp = price_points(ocp, ref, pts)
        t_price += pp.time_s
        R2[i], R1[i] = pp.second_order, pp.first_order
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
        pr = problem(i, pts[k])
        pp = pricing[i]
        warm = pp.predicted_primal(k) if pp is not None else None
        sol = ocp.solve(pr, warm=warm, psi_target=refs[i].psi_target)
        if not sol.success and refs[i].success:  # a bad prediction must not cost the plan
            sol = ocp.solve(pr, warm=refs[i])
        record("assigned", i, sol, k)
        sols.append(sol)
    t_traj = time.perf_counter() - t_d

    timing = {"reference": t_ref, "pricing": t_price, "allocation": t_alloc, "trajectories": t_traj}
    if verify:
        timing["resolve"] = t_res
    return LandingPlan(landing_points=pts, models=list(models), references=refs, pricing=pricing, cost_matrix=R2,
                       cost_matrix_first_order=R1, cost_matrix_resolved=R_res, assignment=assignment,
                       solutions=sols, timing_s=timing, solves=solves)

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
    (eq. 21); a bad prediction falls back to the reference as the warm start, and a
    solve that is still no success (IPOPT failed, or a terminal miss beyond
    ``LandingSettings.terminal_tolerance_m``) to the neighbouring heading branches
    (:meth:`LandingOCP.solve_branches`); the best of them is returned."""
    warm = pricing.predicted_primal(k) if pricing is not None else None
    sol = ocp.solve(problem, warm=warm, psi_target=reference.psi_target)
    if not sol.success and reference.success:
        again = ocp.solve(problem, warm=reference)
        sol = again if again.rank > sol.rank else sol
    return ocp.solve_branches(problem, sol)

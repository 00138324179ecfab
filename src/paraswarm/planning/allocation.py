"""Landing-point allocation: the assignment problem of eq. 18-20.

Minimise ``sum_i sum_k R^i(theta^k) a^{ik}`` with each parafoil given exactly one point
and each point at most one parafoil (exactly one when there are as many points as
parafoils). Solved by SciPy's ``linear_sum_assignment`` (a Jonker-Volgenant variant of
the Hungarian algorithm the paper uses), which also handles more points than parafoils.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["allocate", "assignment_cost", "AllocationError"]


class AllocationError(ValueError):
    """A cost matrix that cannot be assigned."""


def _check(cost_matrix) -> np.ndarray:
    R = np.asarray(cost_matrix, dtype=float)
    if R.ndim != 2 or R.size == 0:
        raise AllocationError(f"cost matrix must be 2-D (parafoils x landing points), got shape {R.shape}")
    n, m = R.shape
    if m < n:
        raise AllocationError(
            f"cost matrix has {n} parafoils (rows) but only {m} landing points (columns); "
            "give at least one landing point per parafoil"
        )
    bad = ~np.isfinite(R)
    if bad.any():
        i, k = np.argwhere(bad)[0]
        raise AllocationError(
            f"cost matrix entry (parafoil {i + 1}, point {k + 1}) is {R[i, k]}; every cost must be finite "
            "(price unreachable points with a large finite cost instead)"
        )
    return R


def allocate(cost_matrix) -> list[int]:
    """Optimal assignment of landing points to parafoils (eq. 18).

    Parameters
    ----------
    cost_matrix : array_like (N, M), M >= N
        ``R[i, k]``: control energy of parafoil ``i`` to landing point ``k`` (eq. 19).

    Returns
    -------
    list of int
        The landing-point index (0-based column) of each parafoil, in row order.

    Raises
    ------
    AllocationError
        Fewer columns than rows, NaN or infinite entries, or a matrix that is not 2-D.
    """
    R = _check(cost_matrix)
    rows, cols = linear_sum_assignment(R)
    out = np.empty(R.shape[0], dtype=int)
    out[rows] = cols
    return out.tolist()


def assignment_cost(cost_matrix, assignment) -> float:
    """Total cost ``sum_i R[i, assignment[i]]`` of an assignment."""
    R = _check(cost_matrix)
    return float(sum(R[i, k] for i, k in enumerate(assignment)))

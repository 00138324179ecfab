"""Conflict clusters and the re-allocation of a cluster's landing points (beyond the paper).

When the sequential replanning (eq. 22-25) leaves conflicts, the parafoils in them form
clusters: the connected components of the graph whose edges are the conflicting pairs.
Each cluster is handled on its own, everyone else frozen. One remedy is to exchange the
landing points among a cluster's members: the assignment of eq. 18-20 prices each
parafoil alone, and in a compact formation it often gives two neighbours crossing
approaches, which no replanning of the two can separate. :func:`reallocate` chooses the
assignment of the cluster's points that minimises the priced cost (eq. 19's rows) plus
a penalty per pair of crossing straight approaches (release point to landing point in
the horizontal plane), exhaustively for small clusters and by pairwise exchanges for
larger ones.
"""

from __future__ import annotations

import itertools

import numpy as np

from .conflicts import Conflict

__all__ = ["conflict_clusters", "crossing_matrix", "reallocate"]


def conflict_clusters(conflicts: list[Conflict]) -> list[list[int]]:
    """The connected components of the conflict graph (each sorted; largest first,
    then by first member)."""
    parent: dict[int, int] = {}

    def root(a: int) -> int:
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for c in conflicts:
        ra, rb = root(c.i), root(c.j)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for a in list(parent):
        groups.setdefault(root(a), []).append(a)
    return sorted((sorted(g) for g in groups.values()), key=lambda g: (-len(g), g[0]))


def _segments_cross(p1, p2, q1, q2) -> bool:
    """Whether the closed segments p1-p2 and q1-q2 (2-D) intersect properly or touch."""
    def orient(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    return bool(o1 != o2 and o3 != o4 and o1 * o2 <= 0 and o3 * o4 <= 0)


def crossing_matrix(starts, points) -> np.ndarray:
    """``C[a, k, b, l]``: whether parafoil ``a`` flying straight from ``starts[a]`` to
    ``points[k]`` crosses parafoil ``b``'s straight approach to ``points[l]`` (2-D).

    Parameters
    ----------
    starts : (n, 2) horizontal start positions, m.
    points : (m, 2) landing points, m.
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    n, m = len(starts), len(points)
    C = np.zeros((n, m, n, m), dtype=bool)
    for a, b in itertools.combinations(range(n), 2):
        for k in range(m):
            for l in range(m):
                if k != l and _segments_cross(starts[a], points[k], starts[b], points[l]):
                    C[a, k, b, l] = C[b, l, a, k] = True
    return C


def _score(cost, C, perm, penalty) -> float:
    n = len(perm)
    crossings = sum(C[a, perm[a], b, perm[b]] for a in range(n) for b in range(a + 1, n))
    return float(sum(cost[a, perm[a]] for a in range(n)) + penalty * crossings)


def reallocate(cost, starts, points, current, penalty: float, exhaustive: int = 7) -> tuple[list[int], dict]:
    """The assignment of a cluster's own points among its members.

    Parameters
    ----------
    cost : (n, n) array
        ``cost[a, k]``: member ``a``'s priced cost to the cluster's point ``k`` (rows of
        eq. 19 restricted to the cluster).
    starts : (n, 2) members' horizontal positions now, m.
    points : (n, 2) the cluster's landing points, m.
    current : list of int
        The current assignment (member ``a`` to point ``current[a]``).
    penalty : float
        Cost added per pair of crossing straight approaches.
    exhaustive : int
        Clusters up to this size try every permutation; larger ones exchange pairs
        of points while an exchange lowers the score.

    Returns
    -------
    (list of int, dict)
        The chosen assignment and a record: scores and crossings before and after,
        and the search used.
    """
    cost = np.asarray(cost, dtype=float)
    n = cost.shape[0]
    current = [int(k) for k in current]
    if sorted(current) != list(range(n)) or cost.shape != (n, n):
        raise ValueError("reallocate: current must be a permutation of the cluster's points (n x n costs)")
    C = crossing_matrix(starts, points)
    start_score = _score(cost, C, current, penalty)
    if n <= exhaustive:
        best = min((list(p) for p in itertools.permutations(range(n))),
                   key=lambda p: (_score(cost, C, p, penalty), p != current))
        search = "exhaustive"
    else:
        best = list(current)
        improved = True
        while improved:
            improved = False
            for a, b in itertools.combinations(range(n), 2):
                trial = list(best)
                trial[a], trial[b] = trial[b], trial[a]
                if _score(cost, C, trial, penalty) < _score(cost, C, best, penalty) - 1e-12:
                    best, improved = trial, True
        search = "pairwise exchange"

    def crossings(p):
        return int(sum(C[a, p[a], b, p[b]] for a in range(n) for b in range(a + 1, n)))

    return best, {"search": search, "score_before": start_score, "score_after": _score(cost, C, best, penalty),
                  "crossings_before": crossings(current), "crossings_after": crossings(best),
                  "changed": best != current}

"""Conflict clusters and the re-allocation of a cluster's points against closed forms."""

import itertools

import numpy as np
import pytest

from paraswarm.planning.conflicts import Conflict
from paraswarm.planning.reallocation import conflict_clusters, crossing_matrix, reallocate


def _c(i, j):
    return Conflict(i, j, 10.0, 0.0)


@pytest.mark.parametrize("pairs, expected", [
    ([], []),
    ([(0, 1)], [[0, 1]]),
    ([(0, 1), (2, 3), (1, 4)], [[0, 1, 4], [2, 3]]),
    ([(5, 6), (3, 4), (4, 5), (0, 9)], [[3, 4, 5, 6], [0, 9]]),
])
def test_clusters_are_the_connected_components(pairs, expected):
    assert conflict_clusters([_c(i, j) for i, j in pairs]) == expected


def test_crossing_matrix_closed_form():
    starts = [(0.0, 0.0), (0.0, 100.0)]
    points = [(500.0, 0.0), (500.0, 100.0)]
    C = crossing_matrix(starts, points)
    assert not C[0, 0, 1, 1]  # parallel approaches
    assert C[0, 1, 1, 0] and C[1, 0, 0, 1]  # an X
    assert not C[0, 0, 0, 1]  # a parafoil does not cross itself
    assert C.shape == (2, 2, 2, 2) and np.array_equal(C, C.transpose(2, 3, 0, 1))


@pytest.mark.parametrize("penalty, expect_swap", [(0.0, False), (1.0, True)])
def test_reallocation_uncrosses_when_the_penalty_outweighs_the_cost(penalty, expect_swap):
    starts = [(0.0, 0.0), (0.0, 100.0)]
    points = [(500.0, 100.0), (500.0, 0.0)]  # current assignment: the two approaches cross
    cost = np.array([[0.10, 0.12], [0.12, 0.10]])  # crossing is cheaper by 0.04
    perm, info = reallocate(cost, starts, points, [0, 1], penalty)
    assert info["crossings_before"] == 1
    assert (perm == [1, 0]) is expect_swap and info["changed"] is expect_swap
    assert info["crossings_after"] == (0 if expect_swap else 1)
    assert info["score_after"] <= info["score_before"]


@pytest.mark.parametrize("n, exhaustive", [(5, 7), (9, 3)])
def test_reallocation_of_a_reversed_line_finds_no_crossing(n, exhaustive):
    """n parafoils on a line flying to n points on a parallel line, assigned in reverse
    (every pair crosses): equal costs, so the best is the order-preserving assignment,
    found exhaustively and by pairwise exchange alike."""
    starts = [(0.0, 100.0 * k) for k in range(n)]
    points = [(800.0, 100.0 * k) for k in range(n)]
    current = list(range(n))[::-1]
    perm, info = reallocate(np.zeros((n, n)), starts, points, current, 1.0, exhaustive)
    assert info["crossings_before"] == n * (n - 1) // 2
    assert perm == list(range(n)) and info["crossings_after"] == 0
    assert info["search"] == ("exhaustive" if n <= exhaustive else "pairwise exchange")


def test_reallocation_exhaustive_is_the_true_minimum(rng):
    n = 5
    starts, points = rng.uniform(0, 500, (n, 2)), rng.uniform(0, 500, (n, 2))
    cost = rng.uniform(0, 0.5, (n, n))
    perm, info = reallocate(cost, starts, points, list(range(n)), 0.3)
    C = crossing_matrix(starts, points)
    score = lambda p: sum(cost[a, p[a]] for a in range(n)) + 0.3 * sum(
        C[a, p[a], b, p[b]] for a, b in itertools.combinations(range(n), 2))
    assert info["score_after"] == pytest.approx(min(score(p) for p in itertools.permutations(range(n))))
    assert score(perm) == pytest.approx(info["score_after"])


def test_reallocation_rejects_a_non_permutation():
    with pytest.raises(ValueError, match="permutation"):
        reallocate(np.zeros((2, 2)), [(0, 0), (1, 1)], [(5, 5), (6, 6)], [0, 0], 1.0)

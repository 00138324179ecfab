"""Radau collocation on finite elements (the simultaneous approach of the seed's ref. [25]).

On each element ``[t_k, t_k + h]`` the state is the Lagrange polynomial through the
element's start value and its ``d`` Radau IIA points ``tau_1 < ... < tau_d = 1``; the
dynamics are imposed at the Radau points and continuity links the elements. The
matrices below are those of that polynomial: ``C[r, j]`` is the derivative at point
``j`` of basis polynomial ``r`` (points ``0 = tau_0, tau_1 .. tau_d``), ``D[r]`` its value
at the element end and ``B[j]`` the quadrature weight of point ``j``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

__all__ = ["RadauBasis", "radau_basis"]


@dataclass(frozen=True)
class RadauBasis:
    """Collocation polynomial data for degree ``d``.

    Attributes
    ----------
    degree : int
    tau : ndarray (d + 1,)
        ``[0, tau_1, ..., tau_d]`` with ``tau_d = 1`` (Radau IIA).
    C : ndarray (d + 1, d + 1)
        ``C[r, j] = l_r'(tau_j)``.
    D : ndarray (d + 1,)
        ``D[r] = l_r(1)``.
    B : ndarray (d + 1,)
        Quadrature weights ``integral_0^1 l_j``.
    """

    degree: int
    tau: np.ndarray
    C: np.ndarray
    D: np.ndarray
    B: np.ndarray

    def weights(self, s) -> np.ndarray:
        """Lagrange weights ``(len(s), d + 1)`` of the element nodes at ``s`` in [0, 1]
        (exactly 1 and 0 at the nodes)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        gaps = s[:, None, None] - self.tau[None, None, :]  # s - tau_m, broadcast over r
        eye = np.eye(self.degree + 1, dtype=bool)[None]
        return np.where(eye, 1.0, gaps).prod(axis=2) / _denominators(self.tau.tobytes())

    def element_nodes(self, k: int) -> slice:
        """Element ``k``'s ``d + 1`` nodes (its start, then its Radau points) in the node
        grid of a collocation: the start, then ``d`` nodes per element, consecutive
        elements sharing their boundary node."""
        return slice(k * self.degree, (k + 1) * self.degree + 1)

    def interpolate(self, values: np.ndarray, s) -> np.ndarray:
        """Evaluate the element polynomial through ``values`` ((d + 1, n)) at ``s`` in [0, 1]."""
        return self.weights(s) @ values


@lru_cache(maxsize=16)
def _denominators(tau_bytes: bytes) -> np.ndarray:
    """``prod_{m != r} (tau_r - tau_m)`` for each node ``r``."""
    tau = np.frombuffer(tau_bytes, dtype=float)
    gaps = tau[:, None] - tau[None, :]
    return np.where(np.eye(tau.size, dtype=bool), 1.0, gaps).prod(axis=1)


@lru_cache(maxsize=16)
def radau_basis(degree: int) -> RadauBasis:
    """The Radau IIA collocation basis of the given degree (1 to 9)."""
    if not (1 <= degree <= 9):
        raise ValueError(f"collocation degree must be between 1 and 9, got {degree}")
    tau = np.array([0.0] + list(ca.collocation_points(degree, "radau")))
    d = degree
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for r in range(d + 1):
        p = np.poly1d([1.0])
        for m in range(d + 1):
            if m != r:
                p *= np.poly1d([1.0, -tau[m]]) / (tau[r] - tau[m])
        D[r] = p(1.0)
        dp = np.polyder(p)
        for j in range(d + 1):
            C[r, j] = dp(tau[j])
        B[r] = np.polyint(p)(1.0)
    return RadauBasis(degree=d, tau=tau, C=C, D=D, B=B)

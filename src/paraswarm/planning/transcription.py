"""The kinematic model of eq. 10 transcribed on a Radau collocation (:mod:`.collocation`).

The dynamics part of the landing problem's NLP: the final time, node states and
heading rates of eq. 11's decision vector and its initial and collocation rows. Eq. 25
(:class:`~.landing.LandingOCP` with obstacles) extends that NLP and eq. 8
(:func:`~.centralized.plan_centralized`) stacks it, vehicle by vehicle.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from ..models.kinematic import KIN_PARAM_NAMES, KIN_STATE_NAMES, kinematic_function
from .collocation import radau_basis
from .layout import VectorLayout
from .problem import LANDING_PARAMETERS, WIND_KNOTS, knot_fractions
from .trajectory import KinematicTrajectory

__all__ = ["ALTITUDE", "HORIZONTAL", "POSITION", "STATE", "KinematicCollocation"]

#: The kinematic state of eq. 10, a column of the node states ``X`` (4, n_nodes):
#: ``x``, ``y`` (m), ``h`` (altitude, m), ``psi`` (heading, rad).
STATE = VectorLayout([(name, ()) for name in KIN_STATE_NAMES])
#: The position ``(x, y, h)`` in a state: the rows of ``X`` eq. 24 reads.
POSITION = STATE.span("x", "h")
#: The horizontal position ``(x, y)`` in a state.
HORIZONTAL = STATE.span("x", "y")
#: The altitude ``h`` in a state.
ALTITUDE = STATE.index("h")


class KinematicCollocation:
    """The kinematic model of eq. 10 on a Radau collocation with free final time.

    ``elements`` finite elements of equal length ``h = T / elements`` on ``[0, T]``, the
    heading rate piecewise constant per element (one value per element), the state a
    polynomial of degree ``degree`` per element through its start and its Radau points.

    Decision blocks (:attr:`decision_blocks`): the final time ``T``; the node states
    ``X`` ``(n_nodes, 4)`` (``x, y, h, psi``: the start, then ``degree`` Radau points per
    element); the heading rates ``U`` ``(elements,)``. Constraint blocks
    (:attr:`constraint_blocks`, equalities ``= 0``): ``initial``, ``x(0) = x_init``
    ``(4,)``; ``collocation`` ``(elements, degree, 4)``, element by element and Radau
    point by point, ``sum_r C[r, j] X_r - h f(X_j, U_k, kin) = 0`` with ``f`` eq. 10.
    The parameters read are the leading blocks of :data:`~.problem.LANDING_PARAMETERS`
    (``x0``, ``kin``, ``wind``).

    Beyond the paper: the wind's deviation from ``kin``'s ``(w_x, w_y)`` at the
    :data:`~.problem.WIND_KNOTS` knots enters each node's dynamics, linearly
    interpolated at the node's height fraction of the descent (:attr:`knot_weights`).

    Parameters
    ----------
    elements : int
    degree : int
        Radau collocation degree (1 to 9).
    """

    def __init__(self, elements: int, degree: int):
        self.elements = int(elements)
        self.degree = int(degree)
        self.basis = radau_basis(self.degree)
        #: Number of collocation nodes, ``elements * degree + 1``.
        self.n_nodes = self.elements * self.degree + 1

    @property
    def decision_blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        """The blocks ``T``, ``X`` and ``U`` of the decision vector."""
        return [("T", ()), ("X", (self.n_nodes, 4)), ("U", (self.elements,))]

    @property
    def constraint_blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        """The blocks ``initial`` and ``collocation`` of the constraints."""
        return [("initial", (4,)), ("collocation", (self.elements, self.degree, 4))]

    # ------------------------------------------------------------- symbolic
    def symbols(self) -> tuple:
        """New CasADi MX symbols ``(T, X, U)``: ``X`` is ``(4, n_nodes)``, node by node."""
        return ca.MX.sym("T"), ca.MX.sym("X", 4, self.n_nodes), ca.MX.sym("U", self.elements)

    def step(self, T):
        """The element length ``h = T / elements``."""
        return T / self.elements

    def equations(self, X, U, h, P) -> list:
        """The constraint rows ``[initial, collocation]`` (eq. 10 collocated) of node
        states ``X`` (4, n_nodes), heading rates ``U`` and element length ``h``
        (:meth:`step`), with parameters ``P`` whose leading blocks are
        :data:`~.problem.LANDING_PARAMETERS`. The collocation equations are one element
        function mapped over the elements."""
        K, d = self.elements, self.degree
        L = LANDING_PARAMETERS
        f = kinematic_function()
        th = P[L.slice("kin")]
        C = self.basis.C
        g = [X[:, 0] - P[L.slice("x0")]]
        xs = ca.MX.sym("xs", 4, d + 1)
        us = ca.MX.sym("us")
        hs = ca.MX.sym("hs")
        ths = ca.MX.sym("ths", len(KIN_PARAM_NAMES))
        dws = ca.MX.sym("dws", 2, d + 1)  # the wind's deviation at the element's nodes
        iw = [KIN_PARAM_NAMES.index("w_x"), KIN_PARAM_NAMES.index("w_y")]
        res = []
        for j in range(1, d + 1):
            xp = sum(C[r, j] * xs[:, r] for r in range(d + 1))
            th_j = ca.vertcat(*[ths[i] + dws[iw.index(i), j] if i in iw else ths[i] for i in range(ths.numel())])
            res.append(xp - hs * f(xs[:, j], us, th_j))
        elem = ca.Function("elem", [xs, us, hs, ths, dws], [ca.vertcat(*res)])
        elem_map = elem.map(K)
        Xe = ca.horzcat(*[X[:, self.basis.element_nodes(k)] for k in range(K)])  # 4 x K(d+1)
        node_w = self.node_deviation(P)  # 2 x n_nodes
        We = ca.horzcat(*[node_w[:, self.basis.element_nodes(k)] for k in range(K)])
        g.append(ca.vec(elem_map(Xe, U.T, h, ca.repmat(th, 1, K), We)))
        return g

    def node_deviation(self, P):
        """The wind's deviation ``(2, n_nodes)`` at the nodes: the knots of ``P``'s block
        ``wind`` interpolated at each node's height fraction (:attr:`knot_weights`)."""
        knots = ca.reshape(P[LANDING_PARAMETERS.slice("wind")], 2, WIND_KNOTS)
        return ca.mtimes(knots, ca.DM(self.knot_weights.T))

    # -------------------------------------------------------------- numeric
    def node_times(self, T: float) -> np.ndarray:
        """Times (from the start) of the collocation nodes for duration ``T``."""
        tau = self.basis.tau[1:]
        t = [0.0]
        for k in range(self.elements):
            t.extend(((k + tau) * T / self.elements).tolist())
        return np.array(t)

    @cached_property
    def node_fractions(self) -> np.ndarray:
        """``(n_nodes,)``: each collocation node's time as a fraction of the plan's ``T``."""
        return self.node_times(1.0)

    @cached_property
    def knot_weights(self) -> np.ndarray:
        """``(n_nodes, WIND_KNOTS)``: each node's linear interpolation weights of the wind
        knots, at the node's height fraction ``1 - t / t_f`` of the descent (beyond the
        paper; :attr:`~.problem.LandingProblem.wind`)."""
        s = 1.0 - self.node_fractions
        q = knot_fractions()
        j = np.clip(np.searchsorted(q, s, side="right") - 1, 0, WIND_KNOTS - 2)
        f = (s - q[j]) / (q[j + 1] - q[j])
        Wt = np.zeros((s.size, WIND_KNOTS))
        Wt[np.arange(s.size), j] = 1.0 - f
        Wt[np.arange(s.size), j + 1] += f
        return Wt

    def interpolation_matrix(self, sigma) -> np.ndarray:
        """``(n_nodes, len(sigma))``: column ``c`` maps the node values to the collocation
        polynomial's value at the time fraction ``sigma[c]`` in [0, 1] of ``T`` (the
        element holding it, its Lagrange weights)."""
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        K = self.elements
        k = np.minimum(np.floor(sigma * K).astype(int), K - 1)
        wts = self.basis.weights(sigma * K - k)  # (len, d+1)
        out = np.zeros((self.n_nodes, sigma.size))
        for col, (kk, wr) in enumerate(zip(k, wts)):
            out[self.basis.element_nodes(kk), col] = wr
        return out

    def trajectory(self, T: float, X: np.ndarray, U: np.ndarray, t0: float = 0.0) -> KinematicTrajectory:
        """Final time ``T``, node states ``X`` (n_nodes, 4) and heading rates ``U`` as a
        trajectory on the absolute clock from ``t0``."""
        return KinematicTrajectory(t0=t0, duration=T, nodes=X, controls=np.array(U, dtype=float), basis=self.basis)

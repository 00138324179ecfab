"""The terms of the landing problem's NLP beyond its dynamics: eq. 11's cost and terminal
rows, and the reach rows (beyond the paper).

Each is written on the symbols of a :class:`~.transcription.KinematicCollocation` and
the parameters ``P`` (leading blocks :data:`~.problem.LANDING_PARAMETERS`):

* :func:`control_energy`: ``R = integral u_psi^2 dt`` of eq. 11;
* :func:`terminal_rows` and :func:`terminal_penalty`: eq. 11's l1-penalised terminal
  conditions ``x(t_f) - target = p - n``, cost ``beta * sum(p + n)``;
* :class:`ReachRows`: the landing point kept within the reach disc at the element
  boundaries (beyond the paper: energy management), elastic.

Eq. 24's separation rows (ball and half-space form), shared by eq. 25 and eq. 8, are
:func:`~.obstacles.ball_separation` and :func:`~.obstacles.halfspace_separation`.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from ..models.kinematic import KIN_PARAM_NAMES
from .problem import LANDING_PARAMETERS
from .transcription import ALTITUDE, HORIZONTAL, KinematicCollocation

__all__ = ["REACH_SMOOTHING_M", "TERMINAL_ROW_BLOCKS", "TERMINAL_SLACK_BLOCKS", "ReachRows", "control_energy",
           "terminal_penalty", "terminal_rows"]

#: The reach rows' distance is ``sqrt(d^2 + eps^2)`` with this ``eps`` (m): smooth where
#: the drifted node is at the point (:meth:`ReachRows.expression`).
REACH_SMOOTHING_M = 1.0

#: Eq. 11's terminal slacks in the decision vector: ``p`` and ``n``, each (x, y, h, psi).
TERMINAL_SLACK_BLOCKS = [("p", (4,)), ("n", (4,))]
#: Eq. 11's terminal rows in the constraints (equalities): x and y, h, psi.
TERMINAL_ROW_BLOCKS = [("terminal_xy", (2,)), ("terminal_h", ()), ("terminal_psi", ())]


def control_energy(h, U):
    """Eq. 11's control energy ``R = integral_0^{t_f} u_psi^2 dt = h sum_k U_k^2`` of the
    piecewise-constant heading rates ``U`` on elements of length ``h``."""
    return h * ca.sumsqr(U)


def terminal_rows(x_end, P, sp, sn):
    """Eq. 11's terminal conditions ``x(t_f) - (theta, z_f, psi_f) - p + n = 0`` of the
    end state ``x_end`` (4,) with slacks ``sp``, ``sn`` (4,) and parameters ``P``."""
    L = LANDING_PARAMETERS
    target = ca.vertcat(P[L.slice("theta")], P[L.index("z_f")], P[L.index("psi_f")])
    return x_end - target - sp + sn


def terminal_penalty(beta: float, sp, sn):
    """Eq. 11's l1 penalty ``beta * sum(p + n)`` of the terminal slacks."""
    return beta * (ca.sum1(sp) + ca.sum1(sn))


class ReachRows:
    """The reach rows at the inner element boundaries (beyond the paper: energy management).

    Row ``i`` is ``c_i <= 0`` (:meth:`expression`), written elastic as
    ``c - reach_excess + reach_slack = 0`` with both slacks ``>= 0`` and a cost of
    ``weight`` per metre of ``reach_excess``.

    Parameters
    ----------
    collocation : KinematicCollocation
    weight : float
        ``LandingSettings.reach_weight`` (> 0).
    """

    def __init__(self, collocation: KinematicCollocation, weight: float):
        self.collocation = collocation
        self.weight = float(weight)
        #: Nodes of the rows: the inner element boundaries.
        self.nodes = np.arange(1, collocation.elements) * collocation.degree
        #: Number of rows.
        self.size = len(self.nodes)

    @property
    def slack_blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        """The decision blocks ``reach_excess`` and ``reach_slack``, one per row."""
        return [("reach_excess", (self.size,)), ("reach_slack", (self.size,))]

    @property
    def row_blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        """The constraint block ``reach``."""
        return [("reach", (self.size,))]

    def expression(self, T, X, PL):
        """The reach rows ``c_i <= 0`` at :attr:`nodes`. From node ``i`` at height
        ``h_i``, ``tau_i = (h_i - z_f) / (v_d + lambda_d)`` seconds above the ground,
        eq. 10 reaches at most the disc of radius ``(v_h + lambda_h) tau_i`` about the node
        drifted by the wind of the rest of the descent (less, with the turn-rate limit and
        the terminal heading; every plan that meets its terminal conditions is inside its
        own), so the landing point ``theta`` keeps ``M_i`` metres to spare only if

            c_i = sqrt(|theta - p_i - tau_i wbar_i|^2 + eps^2) - (v_h + lambda_h) tau_i + M_i <= 0,

        ``wbar_i`` the mean wind of the descent below the node (the nodes' winds at their
        heights, :attr:`KinematicCollocation.knot_weights
        <.transcription.KinematicCollocation.knot_weights>`, by the trapezoid rule),
        ``M_i`` the problem's reach margin at the node's height
        (:attr:`~.problem.LandingProblem.reach`), ``eps`` :data:`REACH_SMOOTHING_M`. The
        time left comes from the height, not from the plan's ``T``: a plan cannot buy
        reach by ending below ``z_f``. ``PL`` is a vector of
        :data:`~.problem.LANDING_PARAMETERS`."""
        L = LANDING_PARAMETERS
        col = self.collocation
        kin = PL[L.slice("kin")]
        names = KIN_PARAM_NAMES
        v_h = kin[names.index("v_h")] + kin[names.index("lambda_h")]
        v_d = kin[names.index("v_d")] + kin[names.index("lambda_d")]
        wind = ca.vertcat(kin[names.index("w_x")], kin[names.index("w_y")])
        node_w = col.node_deviation(PL) + ca.repmat(wind, 1, col.n_nodes)
        nodes = [int(i) for i in self.nodes]
        left = (X[ALTITUDE, nodes] - PL[L.index("z_f")]) / v_d  # 1 x rows
        wbar = ca.mtimes(node_w, ca.DM(self.tail_weights.T / (1.0 - col.node_fractions[self.nodes])))
        D = ca.repmat(PL[L.slice("theta")], 1, len(nodes)) - X[HORIZONTAL, nodes] - wbar * ca.repmat(left, 2, 1)
        dist = ca.sqrt(ca.sum1(D ** 2) + REACH_SMOOTHING_M ** 2).T
        margin = ca.mtimes(ca.DM(col.knot_weights[self.nodes]), PL[L.slice("reach")])
        return dist - v_h * left.T + margin

    @cached_property
    def function(self) -> ca.Function:
        """``(T, X (4, n_nodes), PL) -> c`` (:meth:`expression`)."""
        Ts, Xs = ca.MX.sym("T"), ca.MX.sym("X", 4, self.collocation.n_nodes)
        Ps = ca.MX.sym("P", LANDING_PARAMETERS.size)
        return ca.Function("reach_rows", [Ts, Xs, Ps], [self.expression(Ts, Xs, Ps)])

    def transcribe(self, T, X, P) -> tuple:
        """The elastic rows on the NLP's symbols: ``(constraints, cost, slacks)`` with
        ``constraints = c - reach_excess + reach_slack``, ``cost = weight *
        sum(reach_excess)`` and ``slacks`` the two slack symbols by block name."""
        excess, slack = ca.MX.sym("reach_excess", self.size), ca.MX.sym("reach_slack", self.size)
        rows = self.function(T, X, P[:LANDING_PARAMETERS.size]) - excess + slack
        return rows, self.weight * ca.sum1(excess), {"reach_excess": excess, "reach_slack": slack}

    def values(self, T: float, X: np.ndarray, PL: np.ndarray) -> np.ndarray:
        """The rows' values ``c`` (m) for final time ``T``, node states ``X`` (n_nodes, 4)
        and parameters ``PL``."""
        return np.asarray(self.function(T, np.asarray(X).T, PL)).ravel()

    def slack_start(self, T: float, X: np.ndarray, PL: np.ndarray) -> dict:
        """The slacks at the rows' values: a start that meets the rows."""
        c = self.values(T, X, PL)
        return {"reach_excess": np.maximum(c, 0.0), "reach_slack": np.maximum(-c, 0.0)}

    @cached_property
    def tail_weights(self) -> np.ndarray:
        """``(rows, n_nodes)``: the trapezoid weights of ``int_{tau_i}^1 f dtau`` over the
        node fractions, for each row's node ``i``."""
        tau = self.collocation.node_fractions
        Q = np.zeros((self.size, tau.size))
        for r, i in enumerate(self.nodes):
            dt = np.diff(tau[i:])
            Q[r, i:-1] += 0.5 * dt
            Q[r, i + 1:] += 0.5 * dt
        return Q

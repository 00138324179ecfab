"""The landing trajectory optimisation problem of one parafoil (seed paper eq. 11).

    min_{u_psi, t_f}  integral_0^{t_f} u_psi^2 dt + beta * sum(p + n)
    s.t.  kinematic model (eq. 10, with the eq. 26 corrections),  |u_psi| <= psi_dot_max
          x(0) = x_init
          x(t_f) - theta_x = p_x - n_x,   y(t_f) - theta_y = p_y - n_y
          h(t_f) - z_f     = p_z - n_z,   psi(t_f) - psi_f = p_psi - n_psi,   p, n >= 0

What is posed is a :class:`LandingProblem` (start, model, landing point, terminal
altitude and heading); :class:`LandingOCP` is its transcription: Radau collocation on
``elements`` finite elements of equal length ``t_f / elements`` (free final time), with
the heading rate piecewise constant per element, solved by IPOPT (MUMPS). One NLP is
built per settings and reused for every parafoil and landing point: the landing point,
initial state, kinematic parameters, landing altitude and heading are NLP *parameters*
``P``, which is also what the sensitivity pricing (eq. 12-17) differentiates with
respect to. Built with ``n_obstacles``, the same NLP is eq. 25: eq. 11 with the moving
obstacles of eq. 24 (:mod:`.obstacles`).

The NLP's decision vector ``w``, parameters ``P`` and constraints ``g`` are named
:class:`~.layout.VectorLayout` s (:attr:`LandingOCP.w_layout`, :attr:`~LandingOCP.p_layout`,
:attr:`~LandingOCP.g_layout`); the eq. 11 blocks lead each, eq. 25's follow.

Terminal heading: ``psi`` is not wrapped, so ``psi_f`` and ``psi_f + 2 pi k`` are
different targets (turn left or right into the wind). :meth:`LandingOCP.solve` picks the
branch ``k`` nearest to the initial heading unless told otherwise, and
:meth:`LandingOCP.solve_best_branch` tries the neighbouring ones.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..models.kinematic import KIN_PARAM_NAMES, KinematicModel, kinematic_function
from ..settings import LandingSettings
from .collocation import radau_basis
from .layout import VectorLayout
from .obstacles import CheckPoints, MovingObstacles
from .sensitivity import KKTSensitivity
from .trajectory import KinematicTrajectory

__all__ = ["LANDING_PARAMETERS", "WIND_KNOTS", "LandingSettings", "LandingProblem", "LandingSolution", "LandingOCP"]

#: Heights at which a wind varying with height enters eq. 10 (beyond the paper).
WIND_KNOTS = 16

#: The parameters ``P`` of eq. 11: the landing point ``theta = (x_f, y_f)`` (m), the
#: initial state ``x0 = (x, y, h, psi)``, the kinematic parameters ``kin`` (ordered as
#: :data:`~paraswarm.models.kinematic.KIN_PARAM_NAMES`), the landing altitude ``z_f``
#: (m), the terminal heading ``psi_f`` (rad, the branch targeted) and, beyond the paper,
#: the wind's deviation from ``kin``'s ``(w_x, w_y)`` at :data:`WIND_KNOTS` heights
#: (:attr:`LandingProblem.wind`; zero: the paper's constant wind) and the reach margin
#: at the same heights (:attr:`LandingProblem.reach`, m; used by the reach rows only).
LANDING_PARAMETERS = VectorLayout([("theta", (2,)), ("x0", (4,)), ("kin", (len(KIN_PARAM_NAMES),)),
                                   ("z_f", ()), ("psi_f", ()), ("wind", (WIND_KNOTS, 2)),
                                   ("reach", (WIND_KNOTS,))])

#: The reach rows' distance is ``sqrt(d^2 + eps^2)`` with this ``eps`` (m): smooth where
#: the drifted node is at the point (:meth:`LandingOCP._reach_expr`).
REACH_SMOOTHING_M = 1.0


def knot_fractions() -> np.ndarray:
    """The wind knots' height fractions of the descent, ``(j / (WIND_KNOTS - 1))^2``."""
    return (np.arange(WIND_KNOTS) / (WIND_KNOTS - 1)) ** 2


@dataclass(frozen=True)
class LandingProblem:
    """One instance of eq. 11: a parafoil, its start, its model and its landing point.

    Attributes
    ----------
    x0 : tuple
        Initial kinematic state ``(x, y, h, psi)`` (m, rad).
    model : KinematicModel
        The (possibly corrected) kinematic model.
    target : tuple
        Landing point ``theta = (x_f, y_f)``, m.
    z_f : float
        Landing altitude, m.
    psi_f : float
        Terminal heading, rad (pi = into the wind).
    t0 : float
        Absolute time of ``x0``, s (the trajectory is expressed on that clock).
    wind : tuple of (float, float)
        Beyond the paper: the wind's deviation from the model's ``(w_x, w_y)`` at the
        :attr:`knot_heights` (m/s), :data:`WIND_KNOTS` rows; empty: none (the paper's
        constant wind). The collocation meets it linearly interpolated at each node's
        height on the descent at the model's constant sink (node time ``t`` at
        ``h0 - (h0 - z_f) t / t_f``).
    reach : tuple of float
        Beyond the paper (energy management): the range margin ``M`` (m) the plan keeps
        at the :attr:`knot_heights`, :data:`WIND_KNOTS` values; empty: none. With the
        reach rows of :class:`LandingOCP` (``LandingSettings.reach_weight``), the landing
        point stays within the reach disc shrunk by ``M`` at every element boundary.
    """

    x0: tuple[float, float, float, float]
    model: KinematicModel
    target: tuple[float, float]
    z_f: float = 0.0
    psi_f: float = math.pi
    t0: float = 0.0
    wind: tuple = ()
    reach: tuple = ()

    def __post_init__(self):
        if not self.x0[2] > self.z_f:
            raise ValueError(f"LandingProblem: start altitude {self.x0[2]} m must be above z_f = {self.z_f} m")
        if self.wind and np.shape(self.wind) != (WIND_KNOTS, 2):
            raise ValueError(f"LandingProblem: wind must be {WIND_KNOTS} rows (d_x, d_y), got shape "
                             f"{np.shape(self.wind)}")
        if self.reach and np.shape(self.reach) != (WIND_KNOTS,):
            raise ValueError(f"LandingProblem: reach must be {WIND_KNOTS} margins (m), got shape "
                             f"{np.shape(self.reach)}")

    @property
    def knot_heights(self) -> np.ndarray:
        """The :data:`WIND_KNOTS` heights of :attr:`wind`, from ``z_f`` to the start's,
        m: at the height fractions :func:`knot_fractions` (denser near the ground, where
        the wind changes fastest with height)."""
        return self.z_f + (self.x0[2] - self.z_f) * knot_fractions()

    def with_profile(self, wind_at, base=None) -> "LandingProblem":
        """This problem in the wind ``wind_at(heights) -> (m, 2)`` (m/s; heights above
        ``z_f``) less ``base`` (2,) about the model's ``(w_x, w_y)``: the wind at a knot
        is ``(w_x, w_y) + wind_at(h) - base``; default ``base`` the model's wind (the
        profile itself)."""
        h = self.knot_heights
        ref = [self.model.w_x, self.model.w_y] if base is None else np.asarray(base, dtype=float)[:2]
        dev = np.asarray(wind_at(h - self.z_f), dtype=float) - ref
        return dataclasses.replace(self, wind=tuple(tuple(float(v) for v in row) for row in dev))

    def with_reach(self, margin_at) -> "LandingProblem":
        """This problem with the reach margin ``margin_at(heights) -> (m,)`` (m; heights
        above ``z_f``) at the :attr:`knot_heights` (beyond the paper)."""
        m = np.asarray(margin_at(self.knot_heights - self.z_f), dtype=float).reshape(WIND_KNOTS)
        if not np.all(np.isfinite(m) & (m >= 0)):
            raise ValueError(f"LandingProblem.with_reach: margins must be finite and >= 0 m, got {m}")
        return dataclasses.replace(self, reach=tuple(float(v) for v in m))

    @property
    def nearest_branch(self) -> int:
        """The branch ``k`` whose target ``psi_f + 2 pi k`` is nearest the start heading."""
        return round((self.x0[3] - self.psi_f) / (2 * math.pi))

    def branch_target(self, k: int | None = None) -> float:
        """Terminal heading ``psi_f + 2 pi k``; default ``k``: :attr:`nearest_branch`."""
        return self.psi_f + 2 * math.pi * (self.nearest_branch if k is None else k)

    def parameter_blocks(self, psi_target: float) -> dict:
        """The blocks of :data:`LANDING_PARAMETERS` for the terminal heading ``psi_target``."""
        return {"theta": self.target, "x0": self.x0, "kin": self.model.theta, "z_f": self.z_f, "psi_f": psi_target,
                "wind": self.wind if self.wind else 0.0, "reach": self.reach if self.reach else 0.0}

    def parameters(self, psi_target: float) -> np.ndarray:
        """The parameters ``P`` of eq. 11 (:data:`LANDING_PARAMETERS`) for the terminal
        heading ``psi_target``."""
        return LANDING_PARAMETERS.pack(self.parameter_blocks(psi_target))

    @property
    def nominal_duration(self) -> float:
        """Time to descend to ``z_f`` at the model's sink rate, s."""
        return (self.x0[2] - self.z_f) / (self.model.v_d + self.model.lambda_d)


@dataclass
class LandingSolution:
    """Result of one solve of eq. 11 or eq. 25 (plain data).

    Attributes
    ----------
    success : bool
        IPOPT converged and, for eq. 11, the terminal conditions hold within
        ``LandingSettings.terminal_tolerance_m`` / ``terminal_tolerance_deg`` (the l1
        penalty of eq. 11 lets IPOPT converge to a plan that misses them: a local
        optimum on the wrong heading branch, or an unreachable condition). For eq. 25,
        whose elastic rows may trade landing miss for separation, IPOPT's verdict.
        Reach rows (beyond the paper) are elastic: their shortfall is reported
        (``reach_shortfall_m``), not a failure.
    status : str
        IPOPT's return status; ``Terminal_Miss`` when it converged but missed.
    iterations : int
    solve_time : float
        Wall time of the solve, s.
    control_energy : float
        ``R = integral u_psi^2 dt``.
    objective : float
        ``R`` plus the l1 penalty.
    terminal_miss : ndarray (4,)
        ``p - n``: x, y (m), h (m), psi (rad) misses of the terminal conditions.
    terminal_multipliers : ndarray (4,)
        Multipliers of the four terminal equalities.
    beta_ok : bool
        ``beta > ||lambda||_inf`` as the paper requires for an exact penalty: False when
        a terminal multiplier saturates at ``beta`` with a nonzero miss (remedy: raise
        ``LandingSettings.beta``; if the miss persists the point is unreachable).
    trajectory : KinematicTrajectory
    w, lam_w, lam_g, lam_p : ndarray
        Primal and dual solution (for warm starts and sensitivities).
    psi_target : float
        The heading branch targeted, rad.
    problem : LandingProblem
        The problem solved.
    separation_shortfall_m : float
        Eq. 25: the largest shortfall of eq. 24 at a check point, m (0 where eq. 24
        holds; always 0 for eq. 11).
    converged : bool
        IPOPT reported convergence (whatever the terminal miss).
    reach_shortfall_m : float
        With reach rows, the largest distance by which a node leaves the landing point's
        reach disc shrunk by the margin, m (0: every node keeps its margin).
    """

    success: bool
    status: str
    iterations: int
    solve_time: float
    control_energy: float
    objective: float
    terminal_miss: np.ndarray
    terminal_multipliers: np.ndarray
    beta_ok: bool
    trajectory: KinematicTrajectory
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    lam_p: np.ndarray
    psi_target: float
    problem: LandingProblem | None = field(default=None, repr=False)
    separation_shortfall_m: float = 0.0
    converged: bool = False
    reach_shortfall_m: float = 0.0

    @property
    def rank(self) -> tuple:
        """Order of preference among solves of one problem (larger is better): a success,
        then a converged solve, then the lower objective."""
        return (self.success, self.converged, -self.objective if np.isfinite(self.objective) else -np.inf)

    @property
    def reachable(self) -> bool:
        """True when the landing point is met to within 1 m and the heading to 1 deg."""
        m = self.terminal_miss
        return bool(np.hypot(m[0], m[1]) < 1.0 and abs(m[2]) < 1.0 and abs(m[3]) < math.radians(1.0))

    def stats(self) -> dict:
        """Solver statistics as plain data."""
        return {"success": self.success, "converged": self.converged, "status": self.status,
                "iterations": self.iterations,
                "solve_time_s": self.solve_time, "beta_ok": self.beta_ok,
                "terminal_multipliers_inf": float(np.max(np.abs(self.terminal_multipliers)))}


class LandingOCP:
    """The transcribed eq. 11 (eq. 25 with ``n_obstacles``), built once and solved many times.

    Layouts of the NLP (:class:`~.layout.VectorLayout`):

    * decision vector ``w`` (:attr:`w_layout`): the final time ``T``; the node states
      ``X`` ``(K d + 1, 4)`` (the start, then ``d`` Radau points per element); the
      heading rates ``U`` ``(K,)``; the terminal slacks ``p`` and ``n`` ``(4,)``
      (x, y, h, psi); with reach rows, their shortfall ``reach_excess`` and inequality
      slack ``reach_slack`` (one per row); with elastic separation rows, their slacks
      ``elastic`` and ``buffer`` (:class:`~.obstacles.MovingObstacles`);
    * parameters ``P`` (:attr:`p_layout`): :data:`LANDING_PARAMETERS`, then with
      obstacles ``obstacles`` (:attr:`MovingObstacles.parameters
      <.obstacles.MovingObstacles.parameters>`);
    * constraints ``g`` (:attr:`g_layout`): ``initial`` ``x(0) = x_init`` (4,);
      ``collocation`` ``(K, d, 4)``, element by element and Radau point by point;
      the terminal conditions ``terminal_xy`` (2,), ``terminal_h``, ``terminal_psi``
      (equalities, ``= 0``); with reach rows, ``reach`` (:meth:`_reach_expr`, written
      ``c - reach_excess + reach_slack = 0``); with obstacles, the eq. 24 rows
      ``separation`` (``>= 0``).

    :attr:`landing_w_layout` and :attr:`landing_g_layout` are the eq. 11 blocks alone,
    the leading part of :attr:`w_layout` and :attr:`g_layout`.

    Parameters
    ----------
    settings : LandingSettings, optional
    n_obstacles : int
        Moving-obstacle slots of eq. 25 (0: eq. 11).
    """

    def __init__(self, settings: LandingSettings | None = None, n_obstacles: int = 0):
        if n_obstacles < 0:
            raise ValueError(f"LandingOCP: n_obstacles must be >= 0, got {n_obstacles}")
        self.settings = settings or LandingSettings()
        self.n_obstacles = int(n_obstacles)
        s = self.settings
        self.basis = radau_basis(s.degree)
        K, d = s.elements, s.degree
        self.n_nodes = K * d + 1
        #: Where eq. 24 is enforced (also the centralized baseline's check points).
        self.checks = CheckPoints(self.basis, K, s.avoidance_checks_per_element)
        #: Eq. 24-25's moving obstacles (None for eq. 11).
        self.obstacles = MovingObstacles(s, self.n_obstacles, self.checks) if self.n_obstacles else None
        #: Nodes of the reach rows (beyond the paper): the inner element boundaries, with
        #: ``LandingSettings.reach_weight`` > 0; none otherwise (the paper's eq. 11).
        self.reach_nodes = np.arange(1, K) * d if s.reach_weight > 0 else np.zeros(0, dtype=int)
        nr = len(self.reach_nodes)
        reach_w = [("reach_excess", (nr,)), ("reach_slack", (nr,))] if nr else []
        self.landing_w_layout = VectorLayout([("T", ()), ("X", (self.n_nodes, 4)), ("U", (K,)), ("p", (4,)),
                                              ("n", (4,))] + reach_w)
        self.landing_g_layout = VectorLayout([("initial", (4,)), ("collocation", (K, d, 4)), ("terminal_xy", (2,)),
                                              ("terminal_h", ()), ("terminal_psi", ())]
                                             + ([("reach", (nr,))] if nr else []))
        obs = self.obstacles
        if obs is None:
            self.w_layout, self.p_layout, self.g_layout = self.landing_w_layout, LANDING_PARAMETERS, \
                self.landing_g_layout
        else:
            self.w_layout = self.landing_w_layout.extend(obs.slack_blocks)
            self.p_layout = LANDING_PARAMETERS.extend([("obstacles", (obs.parameters.size,))])
            self.g_layout = self.landing_g_layout.extend([("separation", (obs.n_rows,))])
        self._build()

    def _build(self) -> None:
        """The NLP ``{x: w, p: P, f, g}`` of the collocation (CasADi MX).

        Eq. 11 transcribed: the objective ``R = (T / K) sum_k U_k^2`` (the integral of
        the piecewise-constant ``u_psi^2``) plus ``beta`` times the terminal slacks; the
        initial condition; at each Radau point of each element the collocation equation
        of eq. 10, ``sum_r C[r, j] X_r = h f(X_j, U_k, kin)`` with ``h = T / K``; the
        l1-penalised terminal conditions. With obstacles, eq. 24's rows, slacks and
        their cost from :meth:`MovingObstacles.transcribe
        <.obstacles.MovingObstacles.transcribe>` (eq. 25).
        """
        s = self.settings
        K, d = s.elements, s.degree
        pl = self.p_layout
        f = kinematic_function()

        T = ca.MX.sym("T")
        X = ca.MX.sym("X", 4, self.n_nodes)
        U = ca.MX.sym("U", K)
        sp = ca.MX.sym("sp", 4)
        sn = ca.MX.sym("sn", 4)
        P = ca.MX.sym("P", pl.size)
        th = P[pl.slice("kin")]
        C = self.basis.C
        h = T / K
        g = [X[:, 0] - P[pl.slice("x0")]]
        # Collocation equations, vectorised per element through map.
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
        node_w = self._node_deviation(P)  # 2 x n_nodes
        We = ca.horzcat(*[node_w[:, self.basis.element_nodes(k)] for k in range(K)])
        g.append(ca.vec(elem_map(Xe, U.T, h, ca.repmat(th, 1, K), We)))
        x_end = X[:, -1]
        target = ca.vertcat(P[pl.slice("theta")], P[pl.index("z_f")], P[pl.index("psi_f")])
        g.append(x_end - target - sp + sn)
        R = h * ca.sumsqr(U)
        J = R + s.beta * (ca.sum1(sp) + ca.sum1(sn))
        slacks = {}
        if len(self.reach_nodes):
            nr = len(self.reach_nodes)
            excess, slack = ca.MX.sym("reach_excess", nr), ca.MX.sym("reach_slack", nr)
            Ts, Xs, Ps = ca.MX.sym("T"), ca.MX.sym("X", 4, self.n_nodes), ca.MX.sym("P", LANDING_PARAMETERS.size)
            self._reach_rows = ca.Function("reach_rows", [Ts, Xs, Ps], [self._reach_expr(Ts, Xs, Ps)])
            g.append(self._reach_rows(T, X, P[:LANDING_PARAMETERS.size]) - excess + slack)
            J = J + s.reach_weight * ca.sum1(excess)
            slacks.update(reach_excess=excess, reach_slack=slack)
        rows = None
        if self.obstacles is not None:
            rows = self.obstacles.transcribe(X, T, P[pl.slice("obstacles")])
            slacks.update(rows.slacks)
            if rows.cost is not None:
                J = J + rows.cost
            g.append(rows.constraints)
        self._w = self.w_layout.vertcat(T=T, X=X, U=U, p=sp, n=sn, **slacks)
        self._g = ca.vertcat(*g)
        if self._g.numel() != self.g_layout.size:
            raise RuntimeError(f"LandingOCP: {self._g.numel()} constraints built for a layout of {self.g_layout.size}")
        self.n_w = self.w_layout.size
        self.n_g = self.g_layout.size
        if rows is not None:  # the rows' values without the elastic slacks (start, shortfall)
            self._separation_rows = ca.Function("separation_rows", [self._w, P], [rows.rows])
        self.R_fun = ca.Function("R", [self._w], [R])
        self.R_grad = ca.Function("R_grad", [self._w], [ca.gradient(R, self._w)])
        self._nlp = {"x": self._w, "p": P, "f": J, "g": self._g}

    def _node_deviation(self, P):
        """The wind's deviation ``(2, n_nodes)`` at the nodes: the knots of ``P``'s block
        ``wind`` interpolated at each node's height fraction (:attr:`knot_weights`)."""
        knots = ca.reshape(P[LANDING_PARAMETERS.slice("wind")], 2, WIND_KNOTS)
        return ca.mtimes(knots, ca.DM(self.knot_weights.T))

    def _reach_expr(self, T, X, PL):
        """The reach rows ``c_i <= 0`` at :attr:`reach_nodes` (beyond the paper: energy
        management). From node ``i`` at height ``h_i``, ``tau_i = (h_i - z_f) / (v_d +
        lambda_d)`` seconds above the ground, eq. 10 reaches at most the disc of radius
        ``(v_h + lambda_h) tau_i`` about the node drifted by the wind of the rest of the
        descent (less, with the turn-rate limit and the terminal heading; every plan
        that meets its terminal conditions is inside its own), so the landing point
        ``theta`` keeps ``M_i`` metres to spare only if

            c_i = sqrt(|theta - p_i - tau_i wbar_i|^2 + eps^2) - (v_h + lambda_h) tau_i + M_i <= 0,

        ``wbar_i`` the mean wind of the descent below the node (the nodes' winds at their
        heights, :attr:`knot_weights`, by the trapezoid rule), ``M_i`` the problem's
        reach margin at the node's height (:attr:`LandingProblem.reach`), ``eps``
        :data:`REACH_SMOOTHING_M`. The time left comes from the height, not from the
        plan's ``T``: a plan cannot buy reach by ending below ``z_f``."""
        L = LANDING_PARAMETERS
        kin = PL[L.slice("kin")]
        names = KIN_PARAM_NAMES
        v_h = kin[names.index("v_h")] + kin[names.index("lambda_h")]
        v_d = kin[names.index("v_d")] + kin[names.index("lambda_d")]
        wind = ca.vertcat(kin[names.index("w_x")], kin[names.index("w_y")])
        node_w = self._node_deviation(PL) + ca.repmat(wind, 1, self.n_nodes)
        nodes = [int(i) for i in self.reach_nodes]
        left = (X[2, nodes] - PL[L.index("z_f")]) / v_d  # 1 x rows
        wbar = ca.mtimes(node_w, ca.DM(self._tail_weights.T / (1.0 - self.node_fractions[self.reach_nodes])))
        D = ca.repmat(PL[L.slice("theta")], 1, len(nodes)) - X[0:2, nodes] - wbar * ca.repmat(left, 2, 1)
        dist = ca.sqrt(ca.sum1(D ** 2) + REACH_SMOOTHING_M ** 2).T
        margin = ca.mtimes(ca.DM(self.knot_weights[self.reach_nodes]), PL[L.slice("reach")])
        return dist - v_h * left.T + margin

    @cached_property
    def node_fractions(self) -> np.ndarray:
        """``(n_nodes,)``: each collocation node's time as a fraction of the plan's ``T``."""
        return self.node_times(1.0)

    @cached_property
    def _tail_weights(self) -> np.ndarray:
        """``(rows, n_nodes)``: the trapezoid weights of ``int_{tau_i}^1 f dtau`` over the
        node fractions, for each reach row's node ``i``."""
        tau = self.node_fractions
        Q = np.zeros((len(self.reach_nodes), tau.size))
        for r, i in enumerate(self.reach_nodes):
            dt = np.diff(tau[i:])
            Q[r, i:-1] += 0.5 * dt
            Q[r, i + 1:] += 0.5 * dt
        return Q

    def reach_rows(self, w: np.ndarray, problem: LandingProblem, psi_target: float) -> np.ndarray:
        """The reach rows' values ``c_i`` (m; :meth:`_reach_expr`) of the primal vector
        ``w`` (positive: the point is out of the shrunk disc by that much); empty
        without reach rows."""
        if not len(self.reach_nodes):
            return np.zeros(0)
        parts = self._core_layout.unpack(np.asarray(w, dtype=float).ravel()[:self._core_layout.size])
        return np.asarray(self._reach_rows(parts["T"], parts["X"].T, problem.parameters(psi_target))).ravel()

    @cached_property
    def knot_weights(self) -> np.ndarray:
        """``(n_nodes, WIND_KNOTS)``: each node's linear interpolation weights of the wind
        knots, at the node's height fraction ``1 - t / t_f`` of the descent (beyond the
        paper; :attr:`LandingProblem.wind`)."""
        s = 1.0 - self.node_fractions
        q = knot_fractions()
        j = np.clip(np.searchsorted(q, s, side="right") - 1, 0, WIND_KNOTS - 2)
        f = (s - q[j]) / (q[j + 1] - q[j])
        Wt = np.zeros((s.size, WIND_KNOTS))
        Wt[np.arange(s.size), j] = 1.0 - f
        Wt[np.arange(s.size), j + 1] += f
        return Wt

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)``: equalities, then the separation inequalities (>= 0)."""
        lbg = np.zeros(self.n_g)
        ubg = self.g_layout.pack(separation=np.inf) if "separation" in self.g_layout else np.zeros(self.n_g)
        return lbg, ubg

    def parameters(self, problem: LandingProblem, psi_target: float, obstacles: np.ndarray | None = None
                   ) -> np.ndarray:
        """The NLP parameters ``P`` of ``problem`` for the heading ``psi_target``, with
        the obstacle parameters ``obstacles`` (:meth:`MovingObstacles.parameter_values
        <.obstacles.MovingObstacles.parameter_values>`) when the NLP has obstacles."""
        if obstacles is None:
            return self.p_layout.pack(problem.parameter_blocks(psi_target))
        return self.p_layout.pack(problem.parameter_blocks(psi_target), obstacles=obstacles)

    # --------------------------------------------------------------- structure
    def _options(self, warm: bool) -> dict:
        """IPOPT's options of this NLP, for a primal start or a primal-dual (``warm``) one."""
        s = self.settings
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": s.avoidance_max_iter if self.n_obstacles else s.max_iter,
            "ipopt.max_cpu_time": s.max_cpu_time,
            "ipopt.tol": s.avoidance_tol if self.n_obstacles else s.tol,
            "ipopt.linear_solver": "mumps",
            "calc_lam_p": True,
            "error_on_fail": False,
            # Parametric sensitivities (eq. 14-17): without clipping, multipliers of
            # inactive bounds leak into the KKT system and the sensitivities are wrong;
            # MUMPS solves their linear systems.
            "clip_inactive_lam": True,
            "sens_linsol": "mumps",
        }
        # The NLP is expanded to a scalar (SX) graph, whose Jacobian and Hessian
        # evaluations are the cost of an IPOPT iteration.
        opts["expand"] = True
        if warm:
            # Near a previous solution of the same problem the barrier can start near
            # zero, the iterate on its bounds. The collision-avoidance problem starts
            # from a plan its new separation rows cut (their elastic slacks start at the
            # shortfall, their multipliers at zero): there a start on the bounds makes
            # IPOPT's steps collapse, and the barrier starts at avoidance_mu_init with
            # the iterate pushed as far inside.
            push = s.avoidance_mu_init if self.n_obstacles else 1e-9
            opts.update({
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": push,
                "ipopt.warm_start_slack_bound_push": push,
                "ipopt.warm_start_mult_bound_push": push,
                "ipopt.mu_init": s.avoidance_mu_init if self.n_obstacles else 1e-6,
            })
        return opts

    @cached_property
    def solver(self) -> ca.Function:
        """IPOPT on the NLP from a primal start (built on first use: 0.1-0.3 s each, and
        an eq. 25 problem may only ever need :attr:`warm_solver`)."""
        return ca.nlpsol("landing", "ipopt", self._nlp, self._options(warm=False))

    @cached_property
    def warm_solver(self) -> ca.Function:
        """The same NLP with IPOPT's warm-start options (primal and dual start)."""
        return ca.nlpsol("landing_warm", "ipopt", self._nlp, self._options(warm=True))

    @cached_property
    def forward_sensitivity(self) -> ca.Function:
        """Forward derivative of the solver in two parameter directions (the landing point).

        Evaluated at a converged solution it factorises the KKT matrix once (eq. 16) and
        returns ``d(w, f, lam_g, lam_p) / d theta`` without solving again (eq. 17).
        """
        return self.solver.forward(2)

    @cached_property
    def value_terms(self) -> ca.Function:
        """``(w, P, lam_g) -> (dL/dtheta, d2L/dtheta dw, d2L/dtheta2, dg/dtheta)`` of the
        NLP's Lagrangian ``L = f + lam_g' g`` (expanded to scalar form)."""
        fg = ca.Function("landing_fg", [self._nlp["x"], self._nlp["p"]], [self._nlp["f"], self._nlp["g"]]).expand()
        w, p, lam = ca.SX.sym("w", self.n_w), ca.SX.sym("p", self.p_layout.size), ca.SX.sym("lam_g", self.n_g)
        f, g = fg(w, p)
        th = self.p_layout.slice("theta")
        L_th = ca.jacobian(f + ca.dot(lam, g), p)[:, th].T
        return ca.Function("landing_value_terms", [w, p, lam],
                           [L_th, ca.jacobian(L_th, w), ca.jacobian(L_th, p)[:, th], ca.jacobian(g, p)[:, th]])

    def value_derivatives(self, w, P, lam_g, dw, dlam_g) -> tuple[np.ndarray, np.ndarray]:
        """The optimal value's gradient and Hessian in the landing point ``theta`` at a
        solution ``(w, lam_g)`` with parameters ``P``, from the solution sensitivities
        ``dw``, ``dlam_g`` (eq. 16-17, either method of the pricing).

        Envelope theorem: ``dJ*/dtheta = dL/dtheta``; its total derivative
        ``d2L/dtheta2 + d2L/dtheta dw . dw + (dg/dtheta)' dlambda_g`` is the Hessian,
        symmetrised. In eq. 11, where ``theta`` enters only as ``g_xy = ... - theta``,
        these are ``-lambda_xy`` and ``-dlambda_xy/dtheta``; with reach rows their terms
        join.
        """
        L_th, L_th_w, L_th_th, g_th = (np.asarray(v) for v in self.value_terms(w, P, lam_g))
        H = L_th_th + L_th_w @ np.asarray(dw) + g_th.T @ np.asarray(dlam_g)
        return L_th.ravel(), 0.5 * (H + H.T)

    @cached_property
    def kkt_sensitivity(self) -> KKTSensitivity:
        """The fast structured KKT sensitivity solve (eq. 14-17) for this discretisation."""
        if self.n_obstacles:
            raise ValueError("sensitivity pricing is defined on the landing problem without obstacles (eq. 11)")
        g = self.g_layout
        # T and the terminal h row couple globally.
        return KKTSensitivity(self, border_vars=(self.w_layout.index("T"),), border_rows=(g.index("terminal_h"),))

    def solve_best_branch(self, problem: LandingProblem, branches=(-1, 0, 1)) -> LandingSolution:
        """Solve for the terminal-heading branches ``k0 + b`` and keep the best objective.

        ``k0`` is the branch nearest the start heading; a vehicle may do better turning
        the other way into the wind.
        """
        k0 = problem.nearest_branch
        best = None
        for b in branches:
            sol = self.solve(problem, psi_target=problem.branch_target(k0 + b))
            if best is None or sol.rank > best.rank:
                best = sol
        return best

    def solve_branches(self, problem: LandingProblem, first: LandingSolution, warm=None) -> LandingSolution:
        """``first``, a solve of ``problem`` on one heading branch, or where it is not a
        success the best (:attr:`LandingSolution.rank`) of it and cold solves on the two
        neighbouring branches (beyond the paper: a converged solve can sit on the wrong
        branch with a large terminal miss; ``warm``, optional, starts the neighbours)."""
        if first.success:
            return first
        best = first
        for dk in (-1, 1):
            sol = self.solve(problem, warm=warm, psi_target=first.psi_target + 2 * math.pi * dk)
            if sol.rank > best.rank:
                best = sol
        return best

    def bounds(self, problem: LandingProblem, soft_m: float = 0.0):
        """Variable bounds ``(lbw, ubw)`` for a problem: the final time within a factor 4
        of the sink time, the heading rate within ``psi_dot_max``, nonnegative slacks;
        with elastic separation rows, a planning buffer of ``soft_m`` metres
        (:meth:`MovingObstacles.slack_bounds <.obstacles.MovingObstacles.slack_bounds>`)."""
        T0 = problem.nominal_duration
        umax = problem.model.psi_dot_max
        lower = {"T": 0.25 * T0, "U": -umax, "p": 0.0, "n": 0.0}
        if len(self.reach_nodes):
            lower.update(reach_excess=0.0, reach_slack=0.0)
        upper = {"T": 4.0 * T0, "U": umax}
        if self.obstacles is not None:
            for name, (lo, hi) in self.obstacles.slack_bounds(soft_m).items():
                lower[name], upper[name] = lo, hi
        return self.w_layout.pack(lower, fill=-np.inf), self.w_layout.pack(upper, fill=np.inf)

    # ------------------------------------------------------------- guesses
    def _guess(self, problem: LandingProblem, psi_target: float, T: float, X: np.ndarray, U) -> np.ndarray:
        """The primal vector of final time ``T``, node states ``X`` (nodes, 4) and heading
        rates ``U``, its terminal slacks the miss of ``X``'s end (other slacks zero)."""
        miss = X[-1] - np.array([*problem.target, problem.z_f, psi_target])
        parts = dict(T=T, X=X, U=U, p=np.maximum(miss, 0), n=np.maximum(-miss, 0))
        if len(self.reach_nodes):
            parts.update(self._reach_slacks(T, X, problem, psi_target))
        return self.w_layout.pack(parts)

    def _reach_slacks(self, T, X, problem: LandingProblem, psi_target: float) -> dict:
        """The reach rows' slacks at their values for final time ``T`` and node states
        ``X`` (nodes, 4): a start that meets the rows."""
        c = np.asarray(self._reach_rows(T, np.asarray(X).T, problem.parameters(psi_target))).ravel()
        return {"reach_excess": np.maximum(c, 0.0), "reach_slack": np.maximum(-c, 0.0)}

    def initial_guess(self, problem: LandingProblem, psi_target: float) -> np.ndarray:
        """A dynamically consistent guess: constant turn toward the target heading."""
        T = problem.nominal_duration
        umax = problem.model.psi_dot_max
        u = float(np.clip((psi_target - problem.x0[3]) / T, -umax, umax))
        X = np.array([problem.model.propagate(problem.x0, u, t) for t in self.node_times(T)])
        return self._guess(problem, psi_target, T, X, np.full(self.settings.elements, u))

    def shifted_guess(self, previous: LandingSolution, problem: LandingProblem, psi_target: float) -> np.ndarray:
        """The rest of a previous plan as the primal start of a re-plan from ``problem``
        (the receding-horizon warm start of the guidance updates): the remaining
        duration, the previous states at the new node times with the start replaced
        by the measured state (the offset fading out along the horizon), the previous
        heading rates at the new element starts."""
        tr = previous.trajectory
        T = float(tr.t_final - problem.t0)
        if not T > 1.0:
            return self.initial_guess(problem, psi_target)
        times = self.node_times(T)
        X = tr.state(problem.t0 + times)
        offset = np.asarray(problem.x0) - X[0]
        X = X + offset[None, :] * (1.0 - times / T)[:, None]
        K = self.settings.elements
        umax = problem.model.psi_dot_max
        U = np.clip(tr.control(problem.t0 + T * (np.arange(K) + 0.5) / K), -umax, umax)
        return self._guess(problem, psi_target, T, X, U)

    def node_times(self, T: float) -> np.ndarray:
        """Times (from the start) of the collocation nodes for duration ``T``."""
        K = self.settings.elements
        tau = self.basis.tau[1:]
        t = [0.0]
        for k in range(K):
            t.extend(((k + tau) * T / K).tolist())
        return np.array(t)

    # --------------------------------------------------------------- solving
    def solve(self, problem: LandingProblem, warm: "LandingSolution | np.ndarray | None" = None,
              psi_target: float | None = None, frozen: list[KinematicTrajectory] | None = None,
              d_s: float | None = None, soft_m: float = 0.0) -> LandingSolution:
        """Solve eq. 11 (or eq. 25 with ``frozen``) for ``problem``.

        Parameters
        ----------
        problem : LandingProblem
        warm : LandingSolution or ndarray, optional
            A :class:`LandingSolution` (primal and dual start; with obstacles, a
            solution of the problem without them gives the primal start and its
            multipliers of eq. 11) or a primal vector (e.g. the sensitivity prediction);
            a vector of another problem of this family keeps its eq. 11 blocks. Default:
            :meth:`initial_guess`.
        psi_target : float, optional
            Terminal heading targeted; default: ``warm``'s, else the nearest branch.
        frozen : list of KinematicTrajectory, optional
            The other parafoils' trajectories kept fixed (eq. 25; at most
            ``n_obstacles``).
        d_s : float, optional
            Safety distance, m (required with obstacles).
        soft_m : float
            With elastic separation rows (beyond the paper), the last ``soft_m`` metres
            of ``d_s`` are a planning buffer whose shortfall is weighted
            ``avoidance_buffer_weight`` per metre instead of ``avoidance_elastic_weight``.

        IPOPT failures are reported in the result (``success``, ``status``), never raised.
        """
        if psi_target is None:
            psi_target = warm.psi_target if isinstance(warm, LandingSolution) else problem.branch_target()
        if not self.n_obstacles and frozen:
            raise ValueError("LandingOCP.solve: frozen trajectories given to a problem built without obstacles")
        if self.n_obstacles and d_s is None:
            raise ValueError("LandingOCP.solve: d_s is required for a problem with obstacles")
        if soft_m < 0:
            raise ValueError(f"LandingOCP.solve: soft_m must be >= 0 (m), got {soft_m}")
        lbw, ubw = self.bounds(problem, soft_m)
        lbg, ubg = self.constraint_bounds()
        if isinstance(warm, LandingSolution) and warm.lam_g.size not in (self.n_g, self.landing_g_layout.size):
            warm = warm.w  # a solution of another problem: primal start only
        if isinstance(warm, LandingSolution):
            args = dict(x0=self._fit(warm.w, problem, psi_target), lam_x0=self._fit(warm.lam_w),
                        lam_g0=self._fit_constraint_duals(warm.lam_g))
        elif warm is not None:
            args = dict(x0=self._fit(np.asarray(warm, dtype=float), problem, psi_target))
        else:
            args = dict(x0=self.initial_guess(problem, psi_target))
        solver = self.warm_solver if isinstance(warm, LandingSolution) else self.solver
        if self.obstacles is None:
            t0 = time.perf_counter()
            sol = solver(p=self.parameters(problem, psi_target), lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, **args)
            elapsed = time.perf_counter() - t0
            return self._result(problem, sol, elapsed, psi_target, solver.stats())
        return self._solve_avoiding(problem, psi_target, frozen or [], d_s, soft_m, (lbw, ubw), (lbg, ubg), args,
                                    solver)

    def _solve_avoiding(self, problem, psi_target, frozen, d_s, soft_m, w_bounds, g_bounds, args, solver
                        ) -> LandingSolution:
        """Eq. 25 from the start ``args``: the moving obstacles' parameters set about the
        start's final time and the start's trajectory, the elastic slacks started at
        the rows' shortfall, solved within the trust region on ``T`` and re-centred
        while it binds (:meth:`TrustRegion.recentre <.obstacles.TrustRegion.recentre>`)."""
        obs = self.obstacles
        lbw, ubw = w_bounds
        lbg, ubg = g_bounds
        iT = self.w_layout.index("T")
        elapsed, iters = 0.0, 0
        sol = stats = P = None

        def solve_within(T_c, T_lo, T_hi):
            nonlocal args, solver, elapsed, iters, sol, stats, P
            lo, hi = lbw.copy(), ubw.copy()
            lo[iT], hi[iT] = T_lo, T_hi
            current = self.trajectory(np.asarray(args["x0"]), problem.t0)
            P = self.parameters(problem, psi_target, obs.parameter_values(frozen, problem.t0, d_s, T_c,
                                                                          obs.trust_region.window, current))
            if obs.elastic:  # the elastic slacks start at the rows' shortfall: a feasible start
                x0 = np.array(args["x0"], dtype=float)
                for name, value in obs.slack_start(self._separation_rows(x0, P), soft_m).items():
                    x0[self.w_layout.slice(name)] = value
                args["x0"] = x0
            t0 = time.perf_counter()
            sol = solver(p=P, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg, **args)
            elapsed += time.perf_counter() - t0
            stats = dict(solver.stats())
            iters += int(stats.get("iter_count", 0))
            # the start of a re-centred solve: this solution, primal and dual
            args = dict(x0=np.asarray(sol["x"]).ravel(), lam_x0=np.asarray(sol["lam_x"]).ravel(),
                        lam_g0=np.asarray(sol["lam_g"]).ravel())
            solver = self.warm_solver
            return float(sol["x"][iT]), bool(stats.get("success"))

        obs.trust_region.recentre(solve_within, float(args["x0"][iT]), lbw[iT], ubw[iT])
        stats["iter_count"] = iters
        out = self._result(problem, sol, elapsed, psi_target, stats)
        out.separation_shortfall_m = self.shortfall_m(out.w, P)
        return out

    def shortfall_m(self, w: np.ndarray, P: np.ndarray) -> float:
        """The largest shortfall (m) of eq. 24 at the check points of the primal vector
        ``w`` with parameters ``P`` (0 where eq. 24 holds; :meth:`MovingObstacles.shortfall_m
        <.obstacles.MovingObstacles.shortfall_m>`)."""
        if self.obstacles is None:
            raise ValueError("LandingOCP.shortfall_m: the problem has no obstacles")
        return self.obstacles.shortfall_m(self._separation_rows(w, P), P[self.p_layout.slice("obstacles")])

    def _fit(self, v: np.ndarray, problem: LandingProblem | None = None, psi_target: float = 0.0) -> np.ndarray:
        """A primal (or bound-multiplier) vector of this problem from one of another
        problem of this family: the blocks of eq. 11 as the paper poses it (``T``,
        ``X``, ``U``, ``p``, ``n``) kept (a vector of this problem whole); with reach
        rows and a ``problem`` (a primal vector), the reach slacks at the rows' values for
        that problem; the others zero."""
        v = np.asarray(v, dtype=float).ravel()
        core = self._core_layout
        out = v.copy() if v.size == self.n_w else self.w_layout.pack(core.unpack(v[:core.size]))
        if problem is not None and len(self.reach_nodes):
            parts = core.unpack(out[:core.size])
            for name, value in self._reach_slacks(parts["T"], parts["X"], problem, psi_target).items():
                out[self.w_layout.slice(name)] = value
        return out

    @cached_property
    def _core_layout(self) -> VectorLayout:
        """The leading blocks of every primal vector of this family: eq. 11 as the
        paper poses it."""
        return VectorLayout([(name, self.landing_w_layout[name].shape) for name in ("T", "X", "U", "p", "n")])

    def _fit_constraint_duals(self, lam_g: np.ndarray) -> np.ndarray:
        """Constraint multipliers of this problem from those of this problem or of eq. 11
        (the separation multipliers zero)."""
        if lam_g.size == self.n_g:
            return np.array(lam_g, dtype=float)
        return self.g_layout.pack(self.landing_g_layout.unpack(lam_g))

    def _result(self, problem, sol, elapsed, psi_target, st) -> LandingSolution:
        """The :class:`LandingSolution` of IPOPT's output ``sol`` and statistics ``st``."""
        w = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        parts = self.w_layout.unpack(w)
        miss = parts["p"] - parts["n"]
        lam_term = lam_g[self.g_layout.span("terminal_xy", "terminal_psi")]
        traj = self.trajectory(w, problem.t0)
        R = float(self.R_fun(w))
        converged = bool(st.get("success", False))
        ls = self.settings
        # Eq. 11 alone: eq. 25's elastic rows trade landing miss for separation by design
        # (its shortfall and miss are reported), so there IPOPT's verdict stands.
        met = self.obstacles is not None or bool(
            np.all(np.isfinite(miss)) and np.hypot(miss[0], miss[1]) <= ls.terminal_tolerance_m
            and abs(miss[2]) <= ls.terminal_tolerance_m and abs(miss[3]) <= math.radians(ls.terminal_tolerance_deg))
        return LandingSolution(
            success=converged and met,
            status=str(st.get("return_status", "unknown")) if met or not converged else "Terminal_Miss",
            iterations=int(st.get("iter_count", -1)),
            solve_time=elapsed,
            control_energy=R,
            objective=float(sol["f"]),
            terminal_miss=miss,
            terminal_multipliers=lam_term,
            # At a solution of the penalised problem |lambda| <= beta always holds; the
            # paper's condition beta >= ||lambda||_inf fails exactly where a multiplier
            # saturates at beta with a nonzero miss: the penalty is then inexact (beta
            # too small) or the condition is unreachable.
            beta_ok=bool(np.all((np.abs(lam_term) < self.settings.beta * (1 - 1e-3)) | (np.abs(miss) < 1e-6))),
            trajectory=traj,
            w=w,
            lam_w=np.asarray(sol["lam_x"]).ravel(),
            lam_g=lam_g,
            lam_p=np.asarray(sol["lam_p"]).ravel(),
            psi_target=psi_target,
            problem=problem,
            converged=converged,
            reach_shortfall_m=float(np.max(parts["reach_excess"], initial=0.0)) if "reach_excess" in parts else 0.0,
        )

    def trajectory(self, w: np.ndarray, t0: float = 0.0) -> KinematicTrajectory:
        """The collocation solution ``w`` as a trajectory on the absolute clock."""
        parts = self.w_layout.unpack(w)
        return KinematicTrajectory(t0=t0, duration=parts["T"], nodes=parts["X"], controls=parts["U"].copy(),
                                   basis=self.basis)

    def unpack(self, w: np.ndarray) -> dict:
        """Named parts of a primal vector (:attr:`w_layout`)."""
        return self.w_layout.unpack(w)

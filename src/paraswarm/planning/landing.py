"""The landing trajectory optimisation problem of one parafoil, transcribed and solved (seed paper eq. 11).

    min_{u_psi, t_f}  integral_0^{t_f} u_psi^2 dt + beta * sum(p + n)
    s.t.  kinematic model (eq. 10, with the eq. 26 corrections),  |u_psi| <= psi_dot_max
          x(0) = x_init
          x(t_f) - theta_x = p_x - n_x,   y(t_f) - theta_y = p_y - n_y
          h(t_f) - z_f     = p_z - n_z,   psi(t_f) - psi_f = p_psi - n_psi,   p, n >= 0

What is posed is a :class:`~.problem.LandingProblem` (start, model, landing point, terminal
altitude and heading; :mod:`.problem`); :class:`LandingOCP` is its NLP, assembled from
separate pieces:

* the transcription (:class:`~.transcription.KinematicCollocation`): Radau collocation
  of eq. 10 on ``elements`` finite elements of equal length ``t_f / elements`` (free
  final time), with the heading rate piecewise constant per element;
* the terms (:mod:`.terms`): eq. 11's control energy, terminal rows and l1 penalty, the
  reach rows (beyond the paper); with obstacles, eq. 24's rows of eq. 25
  (:class:`~.obstacles.MovingObstacles`);
* the solve (:mod:`.solve`): IPOPT (MUMPS) with the options of the settings, the warm
  starts, the verdict.

The centralized eq. 8 (:mod:`.centralized`) stacks this NLP (:meth:`LandingOCP.nlp_function`)
and reuses the same pieces. One NLP is built per settings and reused for every parafoil
and landing point: the landing point, initial state, kinematic parameters, landing
altitude and heading are NLP *parameters* ``P``, which is also what the sensitivity
pricing (eq. 12-17) differentiates with respect to. Built with ``n_obstacles``, the same NLP is eq. 25: eq. 11 with the moving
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

import math
from functools import cached_property

import casadi as ca
import numpy as np

from ..settings import LandingSettings
from .layout import VectorLayout
from .obstacles import CheckPoints, MovingObstacles
from .problem import LANDING_PARAMETERS, WIND_KNOTS, LandingProblem, LandingSolution, knot_fractions
from .sensitivity import KKTSensitivity
from .solve import beta_condition, fit_constraint_duals, fit_primal, ipopt_options, run_ipopt, terminal_met
from .terms import (REACH_SMOOTHING_M, TERMINAL_ROW_BLOCKS, TERMINAL_SLACK_BLOCKS, ReachRows, control_energy,
                    terminal_penalty, terminal_rows)
from .trajectory import KinematicTrajectory
from .transcription import KinematicCollocation

__all__ = ["LANDING_PARAMETERS", "REACH_SMOOTHING_M", "WIND_KNOTS", "LandingSettings", "LandingProblem",
           "LandingSolution", "LandingOCP", "knot_fractions"]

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
      (equalities, ``= 0``); with reach rows, ``reach`` (:meth:`ReachRows.expression
      <.terms.ReachRows.expression>`, written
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
        #: Eq. 10 on the Radau collocation (the decision blocks T, X, U; the rows
        #: initial and collocation).
        self.collocation = KinematicCollocation(s.elements, s.degree)
        self.basis = self.collocation.basis
        K = s.elements
        self.n_nodes = self.collocation.n_nodes
        #: Where eq. 24 is enforced (also the centralized baseline's check points).
        self.checks = CheckPoints(self.basis, K, s.avoidance_checks_per_element)
        #: Eq. 24-25's moving obstacles (None for eq. 11).
        self.obstacles = MovingObstacles(s, self.n_obstacles, self.checks) if self.n_obstacles else None
        #: The reach rows (beyond the paper), with ``LandingSettings.reach_weight`` > 0;
        #: None otherwise (the paper's eq. 11).
        self.reach = ReachRows(self.collocation, s.reach_weight) if s.reach_weight > 0 else None
        #: Nodes of the reach rows: the inner element boundaries; none without them.
        self.reach_nodes = self.reach.nodes if self.reach is not None else np.zeros(0, dtype=int)
        reach = self.reach
        self.landing_w_layout = VectorLayout(self.collocation.decision_blocks + TERMINAL_SLACK_BLOCKS
                                             + (reach.slack_blocks if reach is not None else []))
        self.landing_g_layout = VectorLayout(self.collocation.constraint_blocks + TERMINAL_ROW_BLOCKS
                                             + (reach.row_blocks if reach is not None else []))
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
        """The NLP :attr:`nlp` ``{x: w, p: P, f, g}`` (CasADi MX), from its pieces.

        Eq. 11 transcribed: the initial condition and at each Radau point of each
        element the collocation equation of eq. 10, ``sum_r C[r, j] X_r = h f(X_j, U_k,
        kin)`` with ``h = T / K`` (:meth:`KinematicCollocation.equations
        <.transcription.KinematicCollocation.equations>`); the l1-penalised terminal
        conditions (:func:`~.terms.terminal_rows`); the objective ``R = (T / K) sum_k
        U_k^2`` (:func:`~.terms.control_energy`) plus ``beta`` times the terminal slacks
        (:func:`~.terms.terminal_penalty`); with reach rows, :meth:`ReachRows.transcribe
        <.terms.ReachRows.transcribe>`. With obstacles, eq. 24's rows, slacks and their
        cost from :meth:`MovingObstacles.transcribe <.obstacles.MovingObstacles.transcribe>`
        (eq. 25).
        """
        s = self.settings
        pl = self.p_layout
        col = self.collocation

        T, X, U = col.symbols()
        sp = ca.MX.sym("sp", 4)
        sn = ca.MX.sym("sn", 4)
        P = ca.MX.sym("P", pl.size)
        h = col.step(T)
        g = col.equations(X, U, h, P)
        g.append(terminal_rows(X[:, -1], P, sp, sn))
        R = control_energy(h, U)
        J = R + terminal_penalty(s.beta, sp, sn)
        slacks = {}
        if self.reach is not None:
            reach_g, reach_cost, reach_slacks = self.reach.transcribe(T, X, P)
            g.append(reach_g)
            J = J + reach_cost
            slacks.update(reach_slacks)
        rows = None
        if self.obstacles is not None:
            rows = self.obstacles.transcribe(X, T, P[pl.slice("obstacles")])
            slacks.update(rows.slacks)
            if rows.cost is not None:
                J = J + rows.cost
            g.append(rows.constraints)
        w = self.w_layout.vertcat(T=T, X=X, U=U, p=sp, n=sn, **slacks)
        g = ca.vertcat(*g)
        if g.numel() != self.g_layout.size:
            raise RuntimeError(f"LandingOCP: {g.numel()} constraints built for a layout of {self.g_layout.size}")
        self.n_w = self.w_layout.size
        self.n_g = self.g_layout.size
        if rows is not None:
            #: Eq. 24's rows ``(w, P) -> rows`` without the elastic slacks (the start of
            #: those slacks, the shortfall), with obstacles only.
            self.separation_rows = ca.Function("separation_rows", [w, P], [rows.rows])
        self.R_fun = ca.Function("R", [w], [R])
        self.R_grad = ca.Function("R_grad", [w], [ca.gradient(R, w)])
        #: The NLP ``{x: w, p: P, f: J, g: g}`` (CasADi MX): ``w``, ``P`` and ``g`` laid
        #: out as :attr:`w_layout`, :attr:`p_layout` and :attr:`g_layout`.
        self.nlp = {"x": w, "p": P, "f": J, "g": g}

    def nlp_function(self, name: str = "landing_fg") -> ca.Function:
        """``(w, P) -> (J, g)``: the NLP's objective and constraints as one function."""
        return ca.Function(name, [self.nlp["x"], self.nlp["p"]], [self.nlp["f"], self.nlp["g"]])

    @property
    def node_fractions(self) -> np.ndarray:
        """``(n_nodes,)``: each collocation node's time as a fraction of the plan's ``T``
        (:attr:`KinematicCollocation.node_fractions
        <.transcription.KinematicCollocation.node_fractions>`)."""
        return self.collocation.node_fractions

    @property
    def knot_weights(self) -> np.ndarray:
        """``(n_nodes, WIND_KNOTS)``: each node's interpolation weights of the wind knots
        (:attr:`KinematicCollocation.knot_weights
        <.transcription.KinematicCollocation.knot_weights>`)."""
        return self.collocation.knot_weights

    def reach_rows(self, w: np.ndarray, problem: LandingProblem, psi_target: float) -> np.ndarray:
        """The reach rows' values ``c_i`` (m; :meth:`ReachRows.expression
        <.terms.ReachRows.expression>`) of the primal vector ``w`` (positive: the point is
        out of the shrunk disc by that much); empty without reach rows."""
        if self.reach is None:
            return np.zeros(0)
        parts = self._core_layout.unpack(np.asarray(w, dtype=float).ravel()[:self._core_layout.size])
        return self.reach.values(parts["T"], parts["X"], problem.parameters(psi_target))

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
    def options(self, warm: bool) -> dict:
        """IPOPT's options of this NLP, for a primal start or a primal-dual (``warm``) one
        (:func:`~.solve.ipopt_options`)."""
        return ipopt_options(self.settings, avoidance=bool(self.n_obstacles), warm=warm)

    @cached_property
    def solver(self) -> ca.Function:
        """IPOPT on the NLP from a primal start (built on first use: 0.1-0.3 s each, and
        an eq. 25 problem may only ever need :attr:`warm_solver`)."""
        return ca.nlpsol("landing", "ipopt", self.nlp, self.options(warm=False))

    @cached_property
    def warm_solver(self) -> ca.Function:
        """The same NLP with IPOPT's warm-start options (primal and dual start)."""
        return ca.nlpsol("landing_warm", "ipopt", self.nlp, self.options(warm=True))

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
        fg = self.nlp_function().expand()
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
        branch with a large terminal miss; ``warm``, optional, starts the neighbours). A
        neighbour whose heading the vehicle cannot turn to before the landing altitude
        (:meth:`LandingProblem.heading_reachable`) cannot be a success and is not solved
        (``landing.prune_branches``)."""
        if first.success:
            return first
        best = first
        for dk in (-1, 1):
            psi = first.psi_target + 2 * math.pi * dk
            if self.settings.prune_branches and not problem.heading_reachable(psi):
                continue
            sol = self.solve(problem, warm=warm, psi_target=psi)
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
        if self.reach is not None:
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
        if self.reach is not None:
            parts.update(self.reach.slack_start(T, X, problem.parameters(psi_target)))
        return self.w_layout.pack(parts)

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
        """Times (from the start) of the collocation nodes for duration ``T``
        (:meth:`KinematicCollocation.node_times <.transcription.KinematicCollocation.node_times>`)."""
        return self.collocation.node_times(T)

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
            args = dict(x0=self.fit(warm.w, problem, psi_target), lam_x0=self.fit(warm.lam_w),
                        lam_g0=self.fit_constraint_duals(warm.lam_g))
        elif warm is not None:
            args = dict(x0=self.fit(np.asarray(warm, dtype=float), problem, psi_target))
        else:
            args = dict(x0=self.initial_guess(problem, psi_target))
        solver = self.warm_solver if isinstance(warm, LandingSolution) else self.solver
        if self.obstacles is None:
            sol, elapsed, stats = run_ipopt(solver, p=self.parameters(problem, psi_target), lbx=lbw, ubx=ubw,
                                            lbg=lbg, ubg=ubg, **args)
            return self.result(problem, sol, elapsed, psi_target, stats)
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
                for name, value in obs.slack_start(self.separation_rows(x0, P), soft_m).items():
                    x0[self.w_layout.slice(name)] = value
                args["x0"] = x0
            sol, dt, stats = run_ipopt(solver, p=P, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg, **args)
            elapsed += dt
            iters += int(stats.get("iter_count", 0))
            # the start of a re-centred solve: this solution, primal and dual
            args = dict(x0=np.asarray(sol["x"]).ravel(), lam_x0=np.asarray(sol["lam_x"]).ravel(),
                        lam_g0=np.asarray(sol["lam_g"]).ravel())
            solver = self.warm_solver
            return float(sol["x"][iT]), bool(stats.get("success"))

        obs.trust_region.recentre(solve_within, float(args["x0"][iT]), lbw[iT], ubw[iT])
        stats["iter_count"] = iters
        out = self.result(problem, sol, elapsed, psi_target, stats)
        out.separation_shortfall_m = self.shortfall_m(out.w, P)
        return out

    def shortfall_m(self, w: np.ndarray, P: np.ndarray) -> float:
        """The largest shortfall (m) of eq. 24 at the check points of the primal vector
        ``w`` with parameters ``P`` (0 where eq. 24 holds; :meth:`MovingObstacles.shortfall_m
        <.obstacles.MovingObstacles.shortfall_m>`)."""
        if self.obstacles is None:
            raise ValueError("LandingOCP.shortfall_m: the problem has no obstacles")
        return self.obstacles.shortfall_m(self.separation_rows(w, P), P[self.p_layout.slice("obstacles")])

    def fit(self, v: np.ndarray, problem: LandingProblem | None = None, psi_target: float = 0.0) -> np.ndarray:
        """A primal (or bound-multiplier) vector of this problem from one of another
        problem of this family (the warm start): the blocks of eq. 11 as the paper poses
        it (``T``, ``X``, ``U``, ``p``, ``n``) kept (a vector of this problem whole;
        :func:`~.solve.fit_primal`); with reach rows and a ``problem`` (a primal vector),
        the reach slacks at the rows' values for that problem; the others zero."""
        core = self._core_layout
        out = fit_primal(v, self.w_layout, core)
        if problem is not None and self.reach is not None:
            parts = core.unpack(out[:core.size])
            for name, value in self.reach.slack_start(parts["T"], parts["X"], problem.parameters(psi_target)).items():
                out[self.w_layout.slice(name)] = value
        return out

    @cached_property
    def _core_layout(self) -> VectorLayout:
        """The leading blocks of every primal vector of this family: eq. 11 as the
        paper poses it."""
        return VectorLayout([(name, self.landing_w_layout[name].shape) for name in ("T", "X", "U", "p", "n")])

    def fit_constraint_duals(self, lam_g: np.ndarray) -> np.ndarray:
        """Constraint multipliers of this problem from those of this problem or of eq. 11
        (the separation multipliers zero; :func:`~.solve.fit_constraint_duals`)."""
        return fit_constraint_duals(lam_g, self.g_layout, self.landing_g_layout)

    def result(self, problem: LandingProblem, sol: dict, elapsed: float, psi_target: float, st: dict
               ) -> LandingSolution:
        """The :class:`~.problem.LandingSolution` of IPOPT's output ``sol`` (``x``, ``f``,
        ``lam_x``, ``lam_g``, ``lam_p``; a vector of this NLP) and statistics ``st``, with
        the verdict: converged and, for eq. 11, the terminal conditions met
        (:func:`~.solve.terminal_met`); the exact-penalty condition of eq. 11
        (:func:`~.solve.beta_condition`)."""
        w = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        parts = self.w_layout.unpack(w)
        miss = parts["p"] - parts["n"]
        lam_term = lam_g[self.g_layout.span("terminal_xy", "terminal_psi")]
        traj = self.trajectory(w, problem.t0)
        R = float(self.R_fun(w))
        converged = bool(st.get("success", False))
        # Eq. 11 alone: eq. 25's elastic rows trade landing miss for separation by design
        # (its shortfall and miss are reported), so there IPOPT's verdict stands.
        met = self.obstacles is not None or terminal_met(miss, self.settings)
        return LandingSolution(
            success=converged and met,
            status=str(st.get("return_status", "unknown")) if met or not converged else "Terminal_Miss",
            iterations=int(st.get("iter_count", -1)),
            solve_time=elapsed,
            control_energy=R,
            objective=float(sol["f"]),
            terminal_miss=miss,
            terminal_multipliers=lam_term,
            beta_ok=beta_condition(lam_term, miss, self.settings.beta),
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
        return self.collocation.trajectory(parts["T"], parts["X"], parts["U"], t0)

    def unpack(self, w: np.ndarray) -> dict:
        """Named parts of a primal vector (:attr:`w_layout`)."""
        return self.w_layout.unpack(w)

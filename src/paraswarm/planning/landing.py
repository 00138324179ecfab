"""The landing trajectory optimisation problem of one parafoil (seed paper eq. 11).

    min_{u_psi, t_f}  integral_0^{t_f} u_psi^2 dt + beta * sum(p + n)
    s.t.  kinematic model (eq. 10, with the eq. 26 corrections),  |u_psi| <= psi_dot_max
          x(0) = x_init
          x(t_f) - theta_x = p_x - n_x,   y(t_f) - theta_y = p_y - n_y
          h(t_f) - z_f     = p_z - n_z,   psi(t_f) - psi_f = p_psi - n_psi,   p, n >= 0

Discretised by Radau collocation on ``elements`` finite elements of equal length
``t_f / elements`` (free final time), with the heading rate piecewise constant per
element; solved by IPOPT (MUMPS). One NLP is built per settings and reused for every
parafoil and landing point: the landing point, initial state, kinematic parameters,
landing altitude and heading are NLP *parameters* ``P``, which is also what the
sensitivity pricing (eq. 12-17) differentiates with respect to.

Terminal heading: ``psi`` is not wrapped, so ``psi_f`` and ``psi_f + 2 pi k`` are
different targets (turn left or right into the wind). :meth:`LandingOCP.solve` picks the
branch ``k`` nearest to the initial heading unless told otherwise, and
:func:`best_heading_branch` tries the neighbouring ones.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..models.kinematic import KIN_PARAM_NAMES, KinematicModel, kinematic_function
from .collocation import radau_basis
from .sensitivity import KKTSensitivity
from .trajectory import KinematicTrajectory

__all__ = ["LandingSettings", "LandingProblem", "LandingSolution", "LandingOCP", "P_THETA", "N_P"]

#: Index slice of the landing point (theta_x, theta_y) in the parameter vector.
P_THETA = slice(0, 2)
_P_X0 = slice(2, 6)
_P_KIN = slice(6, 6 + len(KIN_PARAM_NAMES))
_P_ZF = 6 + len(KIN_PARAM_NAMES)
_P_PSIF = _P_ZF + 1
N_P = _P_PSIF + 1


@dataclass(frozen=True)
class LandingSettings:
    """Discretisation and solver settings of the landing problem.

    Attributes
    ----------
    elements : int
        Finite elements (the heading rate is constant on each).
    degree : int
        Radau collocation degree.
    beta : float
        l1 penalty weight of the terminal conditions (must exceed the terminal
        multipliers, see :attr:`LandingSolution.beta_ok`).
    max_iter : int
        IPOPT iteration limit.
    max_cpu_time : float
        IPOPT time limit per solve, s.
    tol : float
        IPOPT convergence tolerance.
    """

    elements: int = 30
    degree: int = 3
    beta: float = 10.0
    max_iter: int = 300
    max_cpu_time: float = 5.0
    tol: float = 1e-8

    def __post_init__(self):
        if self.elements < 2:
            raise ValueError(f"LandingSettings.elements must be at least 2, got {self.elements}")
        if not 1 <= self.degree <= 9:
            raise ValueError(f"LandingSettings.degree must lie in 1..9, got {self.degree}")
        if not self.beta > 0:
            raise ValueError(f"LandingSettings.beta must be positive, got {self.beta}")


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
    """

    x0: tuple[float, float, float, float]
    model: KinematicModel
    target: tuple[float, float]
    z_f: float = 0.0
    psi_f: float = math.pi
    t0: float = 0.0

    def __post_init__(self):
        if not self.x0[2] > self.z_f:
            raise ValueError(f"LandingProblem: start altitude {self.x0[2]} m must be above z_f = {self.z_f} m")

    @property
    def nearest_branch(self) -> int:
        """The branch ``k`` whose target ``psi_f + 2 pi k`` is nearest the start heading."""
        return round((self.x0[3] - self.psi_f) / (2 * math.pi))

    def branch_target(self, k: int | None = None) -> float:
        """Terminal heading ``psi_f + 2 pi k``; default ``k``: :attr:`nearest_branch`."""
        return self.psi_f + 2 * math.pi * (self.nearest_branch if k is None else k)

    def parameters(self, psi_target: float) -> np.ndarray:
        """The NLP parameter vector ``P``."""
        return np.concatenate([self.target, self.x0, self.model.theta, [self.z_f, psi_target]])

    @property
    def nominal_duration(self) -> float:
        """Time to descend to ``z_f`` at the model's sink rate, s."""
        return (self.x0[2] - self.z_f) / (self.model.v_d + self.model.lambda_d)


@dataclass
class LandingSolution:
    """Result of one solve of eq. 11 (plain data).

    Attributes
    ----------
    success : bool
        IPOPT reported convergence.
    status : str
        IPOPT's return status.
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

    @property
    def reachable(self) -> bool:
        """True when the landing point is met to within 1 m and the heading to 1 deg."""
        m = self.terminal_miss
        return bool(np.hypot(m[0], m[1]) < 1.0 and abs(m[2]) < 1.0 and abs(m[3]) < math.radians(1.0))

    def stats(self) -> dict:
        """Solver statistics as plain data."""
        return {"success": self.success, "status": self.status, "iterations": self.iterations,
                "solve_time_s": self.solve_time, "beta_ok": self.beta_ok,
                "terminal_multipliers_inf": float(np.max(np.abs(self.terminal_multipliers)))}


class LandingOCP:
    """The discretised eq. 11, built once and solved many times.

    Parameters
    ----------
    settings : LandingSettings, optional
    """

    def __init__(self, settings: LandingSettings | None = None):
        self.settings = settings or LandingSettings()
        s = self.settings
        self.basis = radau_basis(s.degree)
        K, d = s.elements, s.degree
        self.n_nodes = K * d + 1
        f = kinematic_function()

        T = ca.MX.sym("T")
        X = ca.MX.sym("X", 4, self.n_nodes)
        U = ca.MX.sym("U", K)
        sp = ca.MX.sym("sp", 4)
        sn = ca.MX.sym("sn", 4)
        P = ca.MX.sym("P", N_P)
        th = P[_P_KIN]
        C = self.basis.C
        h = T / K
        g = [X[:, 0] - P[_P_X0]]
        # Collocation equations, vectorised per element through map.
        xs = ca.MX.sym("xs", 4, d + 1)
        us = ca.MX.sym("us")
        hs = ca.MX.sym("hs")
        ths = ca.MX.sym("ths", len(KIN_PARAM_NAMES))
        res = []
        for j in range(1, d + 1):
            xp = sum(C[r, j] * xs[:, r] for r in range(d + 1))
            res.append(xp - hs * f(xs[:, j], us, ths))
        elem = ca.Function("elem", [xs, us, hs, ths], [ca.vertcat(*res)])
        elem_map = elem.map(K)
        Xe = ca.horzcat(*[X[:, k * d:(k + 1) * d + 1] for k in range(K)])  # 4 x K(d+1)
        g.append(ca.vec(elem_map(Xe, U.T, h, ca.repmat(th, 1, K))))
        x_end = X[:, -1]
        target = ca.vertcat(P[P_THETA], P[_P_ZF], P[_P_PSIF])
        g.append(x_end - target - sp + sn)
        R = h * ca.sumsqr(U)
        J = R + s.beta * (ca.sum1(sp) + ca.sum1(sn))
        self._w = ca.vertcat(T, ca.vec(X), U, sp, sn)
        self._g = ca.vertcat(*g)
        self.n_w = self._w.numel()
        self.n_g = self._g.numel()
        self._idx_T = 0
        self._idx_X = slice(1, 1 + 4 * self.n_nodes)
        self._idx_U = slice(1 + 4 * self.n_nodes, 1 + 4 * self.n_nodes + K)
        self._idx_sp = slice(self._idx_U.stop, self._idx_U.stop + 4)
        self._idx_sn = slice(self._idx_sp.stop, self._idx_sp.stop + 4)
        self._g_term = slice(self.n_g - 4, self.n_g)
        self.R_fun = ca.Function("R", [self._w], [R])
        self.R_grad = ca.Function("R_grad", [self._w], [ca.gradient(R, self._w)])
        self._nlp = {"x": self._w, "p": P, "f": J, "g": self._g}
        self.solver = ca.nlpsol("landing", "ipopt", self._nlp, self._options(warm=False))

    # --------------------------------------------------------------- structure
    def _options(self, warm: bool) -> dict:
        s = self.settings
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": s.max_iter,
            "ipopt.max_cpu_time": s.max_cpu_time,
            "ipopt.tol": s.tol,
            "ipopt.linear_solver": "mumps",
            "calc_lam_p": True,
            "error_on_fail": False,
            # Parametric sensitivities (eq. 14-17): without clipping, multipliers of
            # inactive bounds leak into the KKT system and the sensitivities are wrong;
            # the default 'qr' linear solver is about 100x slower than MUMPS here.
            "clip_inactive_lam": True,
            "sens_linsol": "mumps",
        }
        if warm:
            opts.update({
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_slack_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9,
                "ipopt.mu_init": 1e-6,
            })
        return opts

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
    def kkt_sensitivity(self) -> KKTSensitivity:
        """The fast structured KKT sensitivity solve (eq. 14-17) for this discretisation."""
        t = self._g_term.start
        # theta enters the terminal x, y rows; T and the terminal h row couple globally.
        return KKTSensitivity(self, theta_rows=(t, t + 1), border_vars=(self._idx_T,), border_rows=(t + 2,))

    def solve_best_branch(self, problem: LandingProblem, branches=(-1, 0, 1)) -> LandingSolution:
        """Solve for the terminal-heading branches ``k0 + b`` and keep the best objective.

        ``k0`` is the branch nearest the start heading; a vehicle may do better turning
        the other way into the wind.
        """
        k0 = problem.nearest_branch
        best = None
        for b in branches:
            sol = self.solve(problem, psi_target=problem.branch_target(k0 + b))
            if best is None or (sol.success, -sol.objective) > (best.success, -best.objective):
                best = sol
        return best

    def bounds(self, problem: LandingProblem):
        """Variable bounds ``(lbw, ubw)`` for a problem."""
        T0 = problem.nominal_duration
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        lbw[self._idx_T], ubw[self._idx_T] = 0.25 * T0, 4.0 * T0
        umax = problem.model.psi_dot_max
        lbw[self._idx_U], ubw[self._idx_U] = -umax, umax
        lbw[self._idx_sp], lbw[self._idx_sn] = 0.0, 0.0
        return lbw, ubw

    # ------------------------------------------------------------- guesses
    def initial_guess(self, problem: LandingProblem, psi_target: float) -> np.ndarray:
        """A dynamically consistent guess: constant turn toward the target heading."""
        T = problem.nominal_duration
        umax = problem.model.psi_dot_max
        u = float(np.clip((psi_target - problem.x0[3]) / T, -umax, umax))
        w = np.zeros(self.n_w)
        w[self._idx_T] = T
        times = self.node_times(T)
        X = np.array([problem.model.propagate(problem.x0, u, t) for t in times]).T
        w[self._idx_X] = X.T.ravel()
        w[self._idx_U] = u
        end = X[:, -1]
        miss = end - np.array([*problem.target, problem.z_f, psi_target])
        w[self._idx_sp] = np.maximum(miss, 0)
        w[self._idx_sn] = np.maximum(-miss, 0)
        return w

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
              psi_target: float | None = None) -> LandingSolution:
        """Solve eq. 11 for ``problem``, warm-started from a previous solution if given.

        ``warm`` may be a :class:`LandingSolution` (primal and dual start) or a primal
        vector (e.g. the sensitivity prediction). IPOPT failures are reported in the
        result (``success``, ``status``), never raised.
        """
        if psi_target is None:
            psi_target = warm.psi_target if isinstance(warm, LandingSolution) else problem.branch_target()
        P = problem.parameters(psi_target)
        lbw, ubw = self.bounds(problem)
        args = dict(p=P, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
        if isinstance(warm, LandingSolution):
            args.update(x0=warm.w, lam_x0=warm.lam_w, lam_g0=warm.lam_g)
        elif warm is not None:
            args.update(x0=np.asarray(warm, dtype=float))
        else:
            args.update(x0=self.initial_guess(problem, psi_target))
        solver = self.warm_solver if isinstance(warm, LandingSolution) else self.solver
        t0 = time.perf_counter()
        sol = solver(**args)
        elapsed = time.perf_counter() - t0
        return self._result(problem, sol, elapsed, psi_target, solver.stats())

    def _result(self, problem, sol, elapsed, psi_target, st) -> LandingSolution:
        w = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        miss = w[self._idx_sp] - w[self._idx_sn]
        lam_term = lam_g[self._g_term]
        traj = self.trajectory(w, problem.t0)
        R = float(self.R_fun(w))
        return LandingSolution(
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", "unknown")),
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
        )

    def trajectory(self, w: np.ndarray, t0: float = 0.0) -> KinematicTrajectory:
        """The collocation solution as a trajectory on the absolute clock."""
        T = float(w[self._idx_T])
        X = w[self._idx_X].reshape(self.n_nodes, 4)
        U = w[self._idx_U].copy()
        return KinematicTrajectory(t0=t0, duration=T, nodes=X, controls=U, basis=self.basis)

    def unpack(self, w: np.ndarray) -> dict:
        """Named parts of a primal vector."""
        return {"T": float(w[self._idx_T]), "X": w[self._idx_X].reshape(self.n_nodes, 4),
                "U": w[self._idx_U], "sp": w[self._idx_sp], "sn": w[self._idx_sn]}

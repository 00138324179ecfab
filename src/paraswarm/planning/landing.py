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
from ..settings import LandingSettings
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
    separation_shortfall_m : float
        Eq. 25 with elastic separation rows: the largest shortfall of eq. 24 at a check
        point, m (0 where eq. 24 holds; always 0 for eq. 11).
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


def _lagrange(s, m: int, M: int):
    """The Lagrange basis polynomial of node ``m`` on the nodes ``0..M-1``, at ``s``."""
    out = 1.0
    for k in range(M):
        if k != m:
            out = out * (s - k) / (m - k)
    return out


def _relative_velocity(current: KinematicTrajectory, other: KinematicTrajectory, times,
                       e: float = 0.05) -> np.ndarray:
    """Velocity of ``current`` relative to ``other`` at ``times`` (central differences,
    ``e`` s), (n, 3) in m/s."""
    rel = lambda t: current.state(t)[:, :3] - other.state(t)[:, :3]  # noqa: E731
    return (rel(times + e) - rel(times - e)) / (2 * e)


class LandingOCP:
    """The discretised eq. 11, built once and solved many times.

    Parameters
    ----------
    settings : LandingSettings, optional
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
        f = kinematic_function()

        T = ca.MX.sym("T")
        X = ca.MX.sym("X", 4, self.n_nodes)
        U = ca.MX.sym("U", K)
        sp = ca.MX.sym("sp", 4)
        sn = ca.MX.sym("sn", 4)
        P = ca.MX.sym("P", N_P + (2 + self.n_obstacles * self._slot(0)[3] if self.n_obstacles else 0))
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
        n_eq = sum(gi.numel() for gi in g)
        R = h * ca.sumsqr(U)
        J = R + s.beta * (ca.sum1(sp) + ca.sum1(sn))
        parts = [T, ca.vec(X), U, sp, sn]
        self.n_sep = self.n_buffer = 0
        self.elastic = bool(self.n_obstacles and s.avoidance_elastic_weight > 0 and s.avoidance_form == "halfspace")
        sep = None
        if self.n_obstacles:
            sep = self._avoidance_constraints(X, T, P[N_P:])
            self.n_sep = sep.numel()
            self.n_buffer = self.n_obstacles if s.avoidance_buffer_slack == "obstacle" else self.n_sep
            g_sep = sep
            if self.elastic:  # eq. 24 made elastic: g + b + e >= 0, b, e >= 0, l1 cost on both
                E = ca.MX.sym("E", self.n_sep)
                B = ca.MX.sym("B", self.n_buffer)
                parts += [E, B]
                if s.avoidance_buffer_slack == "row":  # a buffer slack per row (eq. 24's rows, eq. 25's cost)
                    g_sep = sep + E + B
                else:  # one per obstacle, shared by its rows: the encounter's deepest intrusion
                    rows = self.n_sep // self.n_obstacles
                    g_sep = sep + E + ca.vertcat(*[ca.repmat(B[o], rows, 1) for o in range(self.n_obstacles)])
                J = J + self.HALFSPACE_SCALE_M * (s.avoidance_elastic_weight * ca.sum1(E)
                                                  + s.avoidance_buffer_weight * ca.sum1(B))
            g.append(g_sep)
        self._w = ca.vertcat(*parts)
        self._g = ca.vertcat(*g)
        self.n_w = self._w.numel()
        self.n_g = self._g.numel()
        self._idx_T = 0
        self._idx_X = slice(1, 1 + 4 * self.n_nodes)
        self._idx_U = slice(1 + 4 * self.n_nodes, 1 + 4 * self.n_nodes + K)
        self._idx_sp = slice(self._idx_U.stop, self._idx_U.stop + 4)
        self._idx_sn = slice(self._idx_sp.stop, self._idx_sp.stop + 4)
        self._idx_E = slice(self._idx_sn.stop, self._idx_sn.stop + (self.n_sep if self.elastic else 0))
        self._idx_B = slice(self._idx_E.stop, self._idx_E.stop + (self.n_buffer if self.elastic else 0))
        self.n_w_base = self._idx_sn.stop  # T, X, U and the terminal slacks
        if sep is not None:  # the rows' values without the elastic slacks (start, shortfall)
            self._sep_fun = ca.Function("separation_rows", [self._w, P], [sep])
        self._g_term = slice(n_eq - 4, n_eq)
        self._n_eq = n_eq
        self.R_fun = ca.Function("R", [self._w], [R])
        self.R_grad = ca.Function("R_grad", [self._w], [ca.gradient(R, self._w)])
        self._nlp = {"x": self._w, "p": P, "f": J, "g": self._g}

    # ------------------------------------------------------- collision avoidance
    #: How far below its touchdown point a landed obstacle is put (in units of d_s): a
    #: parafoil on the ground is no longer airborne and imposes no constraint (eq. 22).
    LANDED_DROP = 10.0
    #: Length (m) by which the half-space rows of eq. 24 are divided.
    HALFSPACE_SCALE_M = 50.0

    def _slot(self, o: int):
        """Obstacle ``o``'s parameters in the tail after ``(T_c, W)``: the slices of its
        frozen samples (3 n M), half-space normals (3 n) and demanded distances (n) for
        ``n`` check points, and the slot's length."""
        n = self.settings.elements * self.settings.avoidance_checks_per_element
        M = self.settings.avoidance_window_samples
        size = 3 * n * M + 4 * n
        base = 2 + o * size
        return (slice(base, base + 3 * n * M), slice(base + 3 * n * M, base + 3 * n * M + 3 * n),
                slice(base + 3 * n * M + 3 * n, base + size), size)

    def _avoidance_constraints(self, X, T, Pobs):
        """Eq. 24: ``||r(t_j) - r_s(t_j)||^2 - d_s^2 >= 0`` at every collocation time.

        The node times ``t_j = tau_j T`` move with the free final time ``T``, so the
        frozen trajectory is needed at a variable time. Within a trust region
        ``|T - T_c| <= W`` about a centre ``T_c`` (the warm start's duration; the
        terminal altitude condition pins ``T`` to the sink time in practice) each node's
        obstacle position is the polynomial interpolant (Lagrange, degree ``M - 1``), in
        ``T``, of the frozen trajectory sampled at ``tau_j T_m`` for ``M`` values ``T_m``
        uniformly covering the region (exact at the samples, smooth in ``T``; a
        piecewise-linear interpolant has a kink at the start ``T = T_c``, where IPOPT's
        steps collapse): one weight vector of ``T`` shared by every node and obstacle,
        and a matrix-vector product per obstacle. :meth:`solve` re-centres and
        solves again when ``T`` ends on the region's edge, so the region never binds.
        The constraint is enforced at :meth:`check_times` (the start is excluded: it is
        fixed, a violation there cannot be planned away) with ``d_s`` raised by
        ``avoidance_margin_m``.
        """
        M = self.settings.avoidance_window_samples
        Xc = self.check_positions(X)
        n = Xc.size2()
        Tc, W = Pobs[0], Pobs[1]
        s = (T - Tc + W) / (2 * W) * (M - 1)  # position on the window grid, 0..M-1
        hats = ca.vertcat(*[_lagrange(s, m, M) for m in range(M)])
        out = []
        for o in range(self.n_obstacles):
            samples, normal_slice, demand, _ = self._slot(o)
            Q = ca.reshape(Pobs[samples], 3 * n, M)
            r_s = ca.reshape(ca.mtimes(Q, hats), 3, n)
            d_eff = Pobs[demand]  # per check point, m
            if self.settings.avoidance_form == "ball":
                # eq. 24, scaled (a shortfall of x metres reads about 2 x / d)
                out.append(ca.sum1((Xc - r_s) ** 2).T / d_eff ** 2 - 1.0)
            else:  # half-space n . (r - r_s) >= d: inside eq. 24's feasible set, linear in r
                normals = ca.reshape(Pobs[normal_slice], 3, n)
                # Scaled by a fixed length, not by d: a near-term row's demand can be
                # small or negative (the recovery cap), and dividing by it would make the
                # row's gradient arbitrarily large.
                out.append((ca.sum1(normals * (Xc - r_s)).T - d_eff) / self.HALFSPACE_SCALE_M)
        return ca.vertcat(*out)

    def check_positions(self, X):
        """Positions ``(3, K c)`` at :meth:`check_times` of the node states ``X`` (4, nodes):
        each element's collocation polynomial, linear in ``X`` (symbolic or numeric)."""
        K, d, c = self.settings.elements, self.settings.degree, self.settings.avoidance_checks_per_element
        L = ca.DM(self.basis.weights(np.arange(1, c + 1) / c)).T  # (d+1, c)
        return ca.horzcat(*[ca.mtimes(X[0:3, k * d:(k + 1) * d + 1], L) for k in range(K)])

    def _obstacle_positions(self, tr: KinematicTrajectory, times, d_s: float) -> np.ndarray:
        """A frozen trajectory's positions at ``times`` (any shape), ``LANDED_DROP * d_s``
        below its touchdown point once it has landed."""
        times = np.asarray(times, dtype=float)
        r = tr.state(times.ravel())[:, :3].reshape(times.shape + (3,))
        r[..., 2] -= np.where(times > tr.t_final, self.LANDED_DROP * d_s, 0.0)
        return r

    def obstacle_parameters(self, frozen: list[KinematicTrajectory], t0: float, d_s: float, T_center: float,
                            window: float, current: KinematicTrajectory | None = None) -> np.ndarray:
        """Parameter tail for eq. 24: the trust region, the frozen samples, the
        half-space normals and the distance demanded at each check point.

        ``frozen`` may hold fewer trajectories than ``n_obstacles``; the rest are
        placed far below the ground (no constraint). A frozen parafoil is held at its
        first state before its trajectory starts and is dropped ``LANDED_DROP * d_s``
        below the ground after its touchdown. The half-space normals and demands are
        linearised about ``current`` (the parafoil's present trajectory) at the check
        times for duration ``T_center`` (:meth:`_halfspace_rows`; without ``current``
        the normals are vertical placeholders and the demand ``d_s`` plus the margin).
        """
        if len(frozen) > self.n_obstacles:
            raise ValueError(f"{len(frozen)} frozen trajectories for a problem built for {self.n_obstacles}")
        M = self.settings.avoidance_window_samples
        tau = self.check_times(1.0)
        Tm = T_center + np.linspace(-window, window, M)
        times = t0 + np.outer(tau, Tm)  # (n, M) absolute
        out = [np.array([T_center, window])]
        t_now = t0 + tau * T_center
        up = np.tile([0.0, 0.0, 1.0], len(tau))
        for tr in frozen:
            r = self._obstacle_positions(tr, times, d_s)  # (n, M, 3)
            out.append(np.transpose(r, (1, 0, 2)).ravel())  # column m of Q = node-major r[:, m, :]
            normals = up  # the ball form does not read them
            if current is None:
                d_req = np.full_like(t_now, d_s + self.settings.avoidance_margin_m)
            else:
                diff, v_rel = self._pair(current, tr, t_now, d_s)
                d_req = self._required_distance(diff, v_rel, tau * T_center, d_s)
                if self.settings.avoidance_form == "halfspace":
                    normals, d_req = self._halfspace_rows(diff, v_rel, tau * T_center, d_req)
            out.append(normals)
            out.append(d_req)
        far = np.zeros((M, len(tau), 3))
        far[..., 2] = -1e3
        for _ in range(self.n_obstacles - len(frozen)):
            out.extend([far.ravel(), up, np.full(len(tau), d_s + self.settings.avoidance_margin_m)])
        return np.concatenate(out)

    def _pair(self, current: KinematicTrajectory, tr: KinematicTrajectory, times, d_s: float):
        """The pair on its current trajectories at ``times``: ``current``'s offset from
        the obstacle ``tr`` (as eq. 24 sees it, :meth:`_obstacle_positions`) and its
        velocity relative to it, both (n, 3), m and m/s."""
        diff = current.state(times)[:, :3] - self._obstacle_positions(tr, times, d_s)
        return diff, _relative_velocity(current, tr, times)

    def _required_distance(self, diff, v_rel, t_rel, d_s) -> np.ndarray:
        """Distance to demand at each check point so that ``d_s`` holds between them.

        With relative velocity ``v`` (from the current trajectories) and check points
        ``dt`` apart, the closest approach lies within ``dt / 2`` of a check point, where
        straight relative motion gives ``d_check^2 <= d_min^2 + (v dt / 2)^2``:
        demanding ``sqrt(d_s^2 + (v dt / 2)^2)`` (plus ``avoidance_margin_m``) keeps
        ``d_min >= d_s`` between check points for crossing traffic too. A pair closer
        than that on the current trajectories within the next seconds is demanded only
        ``d_current(t) + a t^2 / 2`` (``a = avoidance_recovery_mps2``) there.

        ``diff`` and ``v_rel``: :meth:`_pair` at the check times, ``t_rel`` s after the
        problem's start.
        """
        dt = np.diff(np.concatenate([[0.0], t_rel]))
        v = np.linalg.norm(v_rel, axis=1)
        need = np.sqrt(d_s ** 2 + (v * dt / 2) ** 2) + self.settings.avoidance_margin_m
        # Near-term conflicts of the current trajectories (a pair the flown vehicles
        # brought too close) can only be opened at a bounded rate: the start is fixed.
        d_cur = np.linalg.norm(diff, axis=1)
        return np.minimum(need, d_cur + 0.5 * self.settings.avoidance_recovery_mps2 * t_rel ** 2)

    def _halfspace_rows(self, diff, v_rel, t_rel, d_req):
        """Normals and demanded distances of the half-space form, in the horizontal plane.

        The kinematic model sinks at a constant rate (eq. 10), so at each check time the
        vertical separation ``dz`` of the pair is fixed by the clock, whatever the heading
        rates: only the horizontal separation can be planned. Eq. 24,
        ``||r - r_s|| >= d``, is then ``||r_h - r_s,h|| >= d_h = sqrt(d^2 - dz^2)``, and
        each row is a tangent half-space of that horizontal disk,
        ``n . (r_h - r_s,h) >= d_h`` (inside eq. 24 for any unit ``n``). A 3-D normal
        would tilt toward the fixed vertical offset of a stacked pair and demand
        horizontal distance no manoeuvre gives: the eq. 25 failures of the closed loop
        were mostly that. Where ``|dz| >= d`` the row is inactive (normal along ``dz``,
        demand ``|dz| / 2``).

        ``n`` is the horizontal direction from the obstacle to the current trajectory
        where that passes wide enough (``d_h,current >= d_h``); where it does not, the
        horizontal perpendicular to the pair's relative velocity (pass, don't stop), on
        ONE side for all those rows, the side of their summed miss vectors (the miss
        vector of a near-collision flips sign along the encounter, and normals that
        follow it demand both sides at once); ties pass on the left of the relative
        velocity. Near-term rows are capped at what the vehicle can open from the
        current trajectory, ``n . r_current + a t^2 / 2`` (see :meth:`_required_distance`;
        ``diff``, ``v_rel`` and ``t_rel`` as there).
        """
        dz = diff[:, 2]
        dh_vec = diff[:, :2]
        dh = np.linalg.norm(dh_vec, axis=1)
        need = np.sqrt(np.maximum(np.asarray(d_req, dtype=float) ** 2 - dz ** 2, 0.0))
        active = need >= 1.0
        n = np.zeros((len(dz), 3))
        radial = dh > 1e-6
        n[radial, :2] = dh_vec[radial] / dh[radial, None]
        n[~radial, 0] = 1.0
        close = np.flatnonzero(active & (dh < need))
        if close.size:
            v = v_rel[close, :2]
            vn = np.linalg.norm(v, axis=1)
            left = np.stack([-v[:, 1], v[:, 0]], axis=1) / np.maximum(vn, 1e-12)[:, None]
            moving = vn > 1e-3
            # a tie (a head-on pair, miss vectors at round-off level) passes on the left
            side = -1.0 if float(np.sum(dh_vec[close] * left)) < -1e-6 * close.size else 1.0
            n[close[moving], :2] = side * left[moving]
        proj = np.sum(n[:, :2] * dh_vec, axis=1)
        need = np.minimum(need, proj + 0.5 * self.settings.avoidance_recovery_mps2 * np.asarray(t_rel) ** 2)
        inactive = ~active
        n[inactive] = 0.0
        n[inactive, 2] = np.where(dz[inactive] >= 0, 1.0, -1.0)
        need = np.where(inactive, np.maximum(np.abs(dz), 1e-3) / 2.0, need)
        return n.ravel(), need

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)``: equalities, then the separation inequalities (>= 0)."""
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        ubg[self._n_eq:] = np.inf
        return lbg, ubg

    # --------------------------------------------------------------- structure
    def _options(self, warm: bool) -> dict:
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
            # the default 'qr' linear solver is about 100x slower than MUMPS here.
            "clip_inactive_lam": True,
            "sens_linsol": "mumps",
        }
        # Scalar (SX) graph: the Jacobian and Hessian evaluations dominate an iteration
        # of the MX graph; expanded, a guidance re-plan takes 14 ms instead of 36 (same
        # iterates to 1e-12 m) and the separation rows evaluate ~3x faster.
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
    def kkt_sensitivity(self) -> KKTSensitivity:
        """The fast structured KKT sensitivity solve (eq. 14-17) for this discretisation."""
        if self.n_obstacles:
            raise ValueError("sensitivity pricing is defined on the landing problem without obstacles (eq. 11)")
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
        lbw[self._idx_E] = 0.0
        lbw[self._idx_B], ubw[self._idx_B] = 0.0, 0.0  # the buffer tier: opened by solve(soft_m=...)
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
        w = np.zeros(self.n_w)
        w[self._idx_T] = T
        times = self.node_times(T)
        X = tr.state(problem.t0 + times)
        offset = np.asarray(problem.x0) - X[0]
        X = X + offset[None, :] * (1.0 - times / T)[:, None]
        w[self._idx_X] = X.ravel()
        K = self.settings.elements
        w[self._idx_U] = np.clip(tr.control(problem.t0 + T * (np.arange(K) + 0.5) / K), -problem.model.psi_dot_max,
                                 problem.model.psi_dot_max)
        miss = X[-1] - np.array([*problem.target, problem.z_f, psi_target])
        w[self._idx_sp] = np.maximum(miss, 0)
        w[self._idx_sn] = np.maximum(-miss, 0)
        return w

    def check_times(self, T: float) -> np.ndarray:
        """Times (from the start) where eq. 24 is enforced for duration ``T``: each
        element's ``avoidance_checks_per_element`` uniformly spaced points, its end included."""
        K, c = self.settings.elements, self.settings.avoidance_checks_per_element
        return (np.arange(K)[:, None] + np.arange(1, c + 1)[None, :] / c).ravel() * T / K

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

        ``warm`` may be a :class:`LandingSolution` (primal and dual start; with
        obstacles, a solution of the problem without them gives the primal start only)
        or a primal vector (e.g. the sensitivity prediction). ``frozen`` are the other
        parafoils' trajectories kept fixed (at most ``n_obstacles``) and ``d_s`` the
        safety distance (m), both required when the problem has obstacles. ``soft_m``
        (m, eq. 25 with elastic rows): the last ``soft_m`` of ``d_s`` is a planning
        buffer whose shortfall is weighted ``avoidance_buffer_weight`` per metre instead
        of ``avoidance_elastic_weight``. IPOPT failures are reported in the result
        (``success``, ``status``), never raised.
        """
        if psi_target is None:
            psi_target = warm.psi_target if isinstance(warm, LandingSolution) else problem.branch_target()
        P = problem.parameters(psi_target)
        if not self.n_obstacles and frozen:
            raise ValueError("LandingOCP.solve: frozen trajectories given to a problem built without obstacles")
        if self.n_obstacles and d_s is None:
            raise ValueError("LandingOCP.solve: d_s is required for a problem with obstacles")
        if soft_m < 0:
            raise ValueError(f"LandingOCP.solve: soft_m must be >= 0 (m), got {soft_m}")
        lbw, ubw = self.bounds(problem)
        soft = float(soft_m) / self.HALFSPACE_SCALE_M
        ubw[self._idx_B] = soft
        lbg, ubg = self.constraint_bounds()
        if isinstance(warm, LandingSolution) and warm.lam_g.size not in (self.n_g, self._n_eq):
            warm = warm.w  # a solution of another problem: primal start only
        if isinstance(warm, LandingSolution):
            lam_g0 = np.zeros(self.n_g)  # separation multipliers start at zero
            lam_g0[:warm.lam_g.size] = warm.lam_g
            args = dict(x0=self._fit(warm.w), lam_x0=self._fit(warm.lam_w), lam_g0=lam_g0)
        elif warm is not None:
            args = dict(x0=self._fit(np.asarray(warm, dtype=float)))
        else:
            args = dict(x0=self.initial_guess(problem, psi_target))
        solver = self.warm_solver if isinstance(warm, LandingSolution) else self.solver
        if not self.n_obstacles:
            t0 = time.perf_counter()
            sol = solver(p=P, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, **args)
            elapsed = time.perf_counter() - t0
            return self._result(problem, sol, elapsed, psi_target, solver.stats())
        # Eq. 25: the trust region on T (see _avoidance_constraints), re-centred while it binds.
        W = self.settings.avoidance_window_s
        Tc = float(args["x0"][self._idx_T])
        elapsed, iters = 0.0, 0
        for _ in range(4):
            Tc = float(np.clip(Tc, lbw[self._idx_T], ubw[self._idx_T]))
            lo, hi = lbw.copy(), ubw.copy()
            lo[self._idx_T] = max(lbw[self._idx_T], Tc - W)
            hi[self._idx_T] = min(ubw[self._idx_T], Tc + W)
            current = self.trajectory(np.asarray(args["x0"]), problem.t0)
            Pfull = np.concatenate([P, self.obstacle_parameters(frozen or [], problem.t0, d_s, Tc, W, current)])
            if self.elastic:  # the elastic slacks start at the rows' shortfall: a feasible start
                x0 = np.array(args["x0"], dtype=float)
                x0[self._idx_E] = x0[self._idx_B] = 0.0
                short = np.maximum(-np.asarray(self._sep_fun(x0, Pfull)).ravel(), 0.0)
                b = np.minimum(short.reshape(self.n_buffer, -1).max(axis=1), soft)  # per row or per obstacle
                x0[self._idx_B] = b
                x0[self._idx_E] = np.maximum(short - np.repeat(b, short.size // self.n_buffer), 0.0)
                args["x0"] = x0
            t0 = time.perf_counter()
            sol = solver(p=Pfull, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg, **args)
            elapsed += time.perf_counter() - t0
            st = dict(solver.stats())
            iters += int(st.get("iter_count", 0))
            T = float(sol["x"][self._idx_T])
            binding = (T - lo[self._idx_T] < 1e-6 and lo[self._idx_T] > lbw[self._idx_T]) or \
                      (hi[self._idx_T] - T < 1e-6 and hi[self._idx_T] < ubw[self._idx_T])
            if not (st.get("success") and binding):
                break
            Tc = T
            args = dict(x0=np.asarray(sol["x"]).ravel(), lam_x0=np.asarray(sol["lam_x"]).ravel(),
                        lam_g0=np.asarray(sol["lam_g"]).ravel())
            solver = self.warm_solver
        st["iter_count"] = iters
        out = self._result(problem, sol, elapsed, psi_target, st)
        out.separation_shortfall_m = self._shortfall_m(out.w, Pfull)
        return out

    def _shortfall_m(self, w: np.ndarray, Pfull: np.ndarray) -> float:
        """The largest shortfall (m) of the separation rows at ``w`` (0 if all hold)."""
        rows = np.asarray(self._sep_fun(w, Pfull)).ravel()
        if self.settings.avoidance_form == "halfspace":
            return float(max(0.0, -rows.min(initial=0.0)) * self.HALFSPACE_SCALE_M)
        # ball rows ||r - r_s||^2 / d^2 - 1: the distance is d sqrt(1 + row)
        d = np.concatenate([Pfull[N_P:][self._slot(o)[2]] for o in range(self.n_obstacles)])
        return float(max(0.0, np.max(d * (1.0 - np.sqrt(np.maximum(1.0 + rows, 0.0))))))

    def _fit(self, v: np.ndarray) -> np.ndarray:
        """A primal (or bound-multiplier) vector of this problem from one of another
        problem's: the common part (T, X, U, terminal slacks) kept, elastic slacks zero."""
        v = np.asarray(v, dtype=float).ravel()
        if v.size == self.n_w:
            return v.copy()
        out = np.zeros(self.n_w)
        out[:self.n_w_base] = v[:self.n_w_base]
        return out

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

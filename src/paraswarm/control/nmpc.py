"""NMPC tracking of a reference trajectory on the nominal 6-DOF model (seed paper eq. 27-31).

The controller knows the NOMINAL vehicle and the known constant wind only. Every
``T_track`` it minimises eq. 27,

    sum_{l=1}^{N-1} ||p_l - p_ref(t_n + l T)||_Q^2 + ||p_N - p_ref(t_n + N T)||_Qf^2
      + sum_{l=0}^{N-1} ||u_l - u_ref(t_n + l T)||_R^2,     p = (x, y, h, psi),

subject to the 6-DOF dynamics (eq. 28, each interval integrated by ``substeps`` RK4
steps of the one symbolic model), ``x_0 = x(t_n)`` (eq. 29) and the control limits of
eq. 30 (``0 <= delta_s``, ``delta_s +- delta_a <= 1``), with the controls held over each
interval. The dynamics are eliminated (single shooting; a parafoil is open-loop stable
over a 10-20 s horizon), leaving a problem in the ``2 N`` controls solved by a
Gauss-Newton SQP: each iteration linearises the residuals (compiled per-interval
Jacobians, chained over the horizon) and solves a dense QP (qpOASES) with the eq. 30
rows, with a backtracking step on the cost. Warm start: the previous solution shifted by one
interval. Every solve has an iteration and a wall-time limit; a solve that fails (QP
failure or no decrease) returns the shifted previous solution, flagged.

The control reference (the ``u_ref`` of eq. 27) comes from the reference turn rate
through the steady-turn trim relation of the nominal vehicle (``turn_rate_curve``).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..codegen import Evaluator, compiled
from ..models.params import ParafoilParams
from ..models.sixdof import BODY_VELOCITY, KINEMATIC_STATE, POSITION, STATE_NAMES, dynamics_functions, rk4_steps
from ..models.trim import kinematic_speeds, turn_rate_curve
from ..settings import NMPCSettings

_PSI = STATE_NAMES.index("psi")
#: The fallback prediction's step is the interval's RK4 step divided by this.
FINE_FACTOR = 10

__all__ = ["NMPCSettings", "NMPCResult", "NMPCTracker", "SolveContext", "TurnRateMap"]


class TurnRateMap:
    """Steady turn rate versus ``(delta_s, delta_a)`` of a vehicle, inverted.

    ``controls(r)`` returns the ``(delta_s, delta_a)`` giving the steady turn rate ``r``
    (rad/s): ``delta_s = trim_brake`` while that brake can turn at ``r``, lower brake
    (down to 0, the largest turn rates) beyond.
    """

    def __init__(self, params: ParafoilParams | None = None, trim_brake: float = 0.5, levels: int = 3):
        self.brakes = np.linspace(trim_brake, 0.0, levels) if trim_brake > 0 else np.array([0.0])
        self.curves = []
        for ds in self.brakes:
            pts = turn_rate_curve(params, float(ds))
            da = np.array([p.delta_a for p in pts])
            r = np.array([p.turn_rate for p in pts])
            self.curves.append((da, r))

    def controls(self, rate: float) -> tuple[float, float]:
        sign = 1.0 if rate >= 0 else -1.0
        a = abs(rate)
        for ds, (da, r) in zip(self.brakes, self.curves):
            if a <= r[-1] or ds == self.brakes[-1]:
                return float(ds), sign * float(np.interp(a, r, da))
        raise AssertionError("unreachable")


@dataclass
class SolveContext:
    """The data of one eq. 31 solve, passed explicitly to each term of the cost
    (:meth:`NMPCTracker.context` builds it).

    Attributes
    ----------
    wind : (3, N) array
        The prediction's wind on each interval (ground frame, m/s): the known wind, plus
        the decaying gust when one is given.
    drift : tuple or None
        The gust's part of the touchdown term's extension: ``(g0 (2,), tau (2,),
        t_end)``, the horizontal gust at the horizon's start (m/s), its correlation
        times (s) and the horizon's length (s); ``None`` without a gust.
    neighbours : (K, N, 3) array or None
        The other vehicles' predicted positions (the separation term).
    landing : tuple or None
        ``(start (3,), target (3,))``: the vehicle's position at the solve's start and the
        landing point with its altitude, m (the touchdown term).
    landing_rho : float or None
        The extension's weight ramp, fixed at its first evaluation in the solve.
    """

    wind: np.ndarray
    drift: tuple | None = None
    neighbours: np.ndarray | None = None
    landing: tuple | None = None
    landing_rho: float | None = None


@dataclass
class NMPCResult:
    """One NMPC solve."""

    u: np.ndarray            # (N, 2) (delta_s, delta_a)
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    cost: float
    #: (N, 3) the predicted positions ``(x, y, h)`` at ``t_n + l T``, l = 1..N, under
    #: :attr:`u` (the intent an agent broadcasts); ``None`` when not asked for or when
    #: the prediction failed.
    positions: np.ndarray | None = None
    #: Under an advisory (:meth:`NMPCTracker.solve_advisory`): the largest slack of the
    #: distance constraints, m (0: every constraint met in the linearised prediction).
    slack_m: float = 0.0


class NMPCTracker:
    """The eq. 31 controller for one vehicle model (nominal parameters by default).

    Parameters
    ----------
    settings : NMPCSettings, optional
    params : ParafoilParams, optional
        The controller's model (the NOMINAL vehicle, not the flown one).
    wind : tuple
        The known constant wind (ground frame, m/s).
    period_s : float
        ``T_track``, s (the scenario's control period).
    trim_brake : float
        Symmetric brake of the control reference in straight flight (the scenario's
        planning trim).
    separation_m : float, optional
        Radius of the separation sphere about each neighbour, m (required when
        :meth:`solve` is given neighbours; an agent takes ``d_s +
        NMPCSettings.separation_margin_m``).
    """

    def __init__(self, settings: NMPCSettings | None = None, params: ParafoilParams | None = None,
                 wind=(0.0, 0.0, 0.0), *, period_s: float = 1.0, trim_brake: float = 0.5,
                 separation_m: float | None = None):
        self.settings = s = settings or NMPCSettings()
        if not period_s > 0:
            raise ValueError(f"NMPCTracker: period_s must be positive (s), got {period_s}")
        if not 0.0 <= trim_brake < 1.0:
            raise ValueError(f"NMPCTracker: trim_brake must lie in [0, 1), got {trim_brake}")
        if separation_m is not None and not separation_m > 0:
            raise ValueError(f"NMPCTracker: separation_m must be positive (m), got {separation_m}")
        self.period_s, self.trim_brake, self.separation_m = float(period_s), float(trim_brake), separation_m
        self.params = params or ParafoilParams()
        self.wind = np.asarray(wind, dtype=float)
        #: The known wind on each interval of the next solve's horizon, (3, N) m/s, where
        #: it varies along the descent (beyond the paper: a wind by height); ``None``:
        #: :attr:`wind` on every interval.
        self.known_winds: np.ndarray | None = None
        self.turn_map = TurnRateMap(self.params, self.trim_brake)
        N = s.horizon
        f = dynamics_functions().f_sa
        pv = ca.DM(self.params.to_vector())
        x = ca.SX.sym("x", 12)
        u = ca.SX.sym("u", 2)
        w = ca.SX.sym("w", 3)
        xk = rk4_steps(f, x, u, w, pv, self.period_s / s.substeps, s.substeps)  # one interval (eq. 28)
        step_sx = ca.Function("nmpc_step", [x, u, w], [xk])
        self._step = Evaluator(compiled(step_sx, background=True))
        # The same interval at a tenth of the step (interpreted): where a state far from
        # trim (a release transient, a violent gust) puts the RK4 step of eq. 28 outside
        # its stability region, the one-period prediction is taken from this one.
        self._step_fine = ca.Function("nmpc_step_fine", [x, u, w], [
            rk4_steps(f, x, u, w, pv, self.period_s / (FINE_FACTOR * s.substeps), FINE_FACTOR * s.substeps)])
        self._step_w = Evaluator(compiled(ca.Function("nmpc_step_w", [x, u, w], [xk, ca.jacobian(xk, w)]),
                                          background=True))
        # One interval and its Jacobians; the horizon's sensitivities are chained from
        # these (a fully unrolled scalar horizon is too large for the C compiler).
        step_jac_sx = ca.Function("nmpc_step_jac", [x, u, w], [xk, ca.jacobian(xk, x), ca.jacobian(xk, u)])
        # The horizon: an MX graph calling the interval functions N times (compiled C
        # contains each interval function once), returning the predicted outputs
        # p_l = (x, y, h, psi) and their sensitivities to all controls.
        x0m = ca.MX.sym("x0", 12)
        Um = ca.MX.sym("U", 2 * N)
        wm = ca.MX.sym("w", 3, N)  # the wind on each interval
        xs, S, P, dP, Pv = x0m, ca.MX(12, 2 * N), [], [], []
        xv = x0m
        sel = KINEMATIC_STATE  # the tracked outputs p = (x, y, h, psi) of eq. 27
        for l in range(N):
            xn, A, B = step_jac_sx(xs, Um[2 * l:2 * l + 2], wm[:, l])
            S = ca.mtimes(A, S)
            S = S + ca.horzcat(ca.MX(12, 2 * l), B, ca.MX(12, 2 * (N - l - 1)))
            xs = xn
            P.append(xs[sel])
            dP.append(S[sel, :])
            xv = step_sx(xv, Um[2 * l:2 * l + 2], wm[:, l])
            Pv.append(xv[sel])
        horizon = ca.Function("nmpc_horizon", [x0m, Um, wm], [ca.vertcat(*P), ca.vertcat(*dP)])
        self._horizon = Evaluator(compiled(horizon, background=True))
        self._horizon_value = Evaluator(compiled(ca.Function("nmpc_horizon_value", [x0m, Um, wm], [ca.vertcat(*Pv)]),
                                                       background=True))
        ks = kinematic_speeds(self.params, self.trim_brake)
        self._vh, self._vd = ks.v_h, ks.v_d
        q = np.array([s.q_along, s.q_cross, s.q_alt, s.q_psi, s.q_energy])
        self._sq = np.sqrt(q)
        self._sq_f = np.sqrt(q * s.terminal_factor)
        self._sr = math.sqrt(s.r_delta)
        self._wdiag = np.vstack([np.tile(self._sq, (N - 1, 1)), self._sq_f])  # (N, 5)
        # Eq. 30 rows on U + dU: -ds <= 0, ds + da <= 1, ds - da <= 1 (per interval).
        A = np.zeros((3 * N, 2 * N))
        for l in range(N):
            A[3 * l, 2 * l] = -1.0
            A[3 * l + 1, 2 * l:2 * l + 2] = (1.0, 1.0)
            A[3 * l + 2, 2 * l:2 * l + 2] = (1.0, -1.0)
        self._A = A
        self._ub = np.tile([0.0, 1.0, 1.0], N)
        self._qp = _dense_qp(2 * N, 3 * N)
        self._adv_qp: dict[int, ca.Function] = {}
        self._U = None

    # ------------------------------------------------------------------ model
    def predict(self, x, u_sa, wind=None) -> np.ndarray:
        """The nominal model's state one period after ``x`` under ``u_sa`` (eq. 28), in
        the known wind or in ``wind`` (ground frame, m/s)."""
        w = self.wind if wind is None else np.asarray(wind, dtype=float)
        x = np.asarray(x, dtype=float)
        out = np.asarray(self._step(x, u_sa, w)).ravel()
        if not np.all(np.isfinite(out)):  # the step diverged: integrate at the fine step
            out = np.asarray(self._step_fine(x, u_sa, w)).ravel()
        return out

    def explained_wind(self, x_prev, u_sa, x_now, wind=None, axes: int = 3) -> np.ndarray:
        """The constant wind over the last interval that best explains a measurement.

        One Gauss-Newton step from ``wind`` on the position and velocity residuals of
        eq. 28's interval (the nominal model): what the model error adds to the
        residual is attributed to the wind too (a disturbance model; repeated over
        successive intervals, each from the last estimate, the steps converge on a
        constant wind).

        Parameters
        ----------
        x_prev, x_now : (12,)
            Measured states one period apart.
        u_sa : (2,)
            ``(delta_s, delta_a)`` held over the interval.
        wind : (3,), optional
            Where the step starts (ground frame, m/s); default the known wind.
        axes : int
            3: all components; 2: the vertical one stays at ``wind``'s.

        Returns
        -------
        (3,) the wind, m/s.
        """
        w = self.wind.copy() if wind is None else np.array(wind, dtype=float)
        xk, Jw = self._step_w(np.asarray(x_prev, dtype=float), u_sa, w)
        idx = POSITION + BODY_VELOCITY
        r = np.asarray(x_now, dtype=float)[idx] - np.asarray(xk).ravel()[idx]
        J = np.asarray(Jw)[idx, :axes]
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return w  # the interval's step diverged (far from trim): nothing is explained
        w[:axes] += np.linalg.lstsq(J, r, rcond=None)[0]
        return w

    def control_reference(self, rates) -> np.ndarray:
        """``u_ref`` (N, 2) for reference turn rates (rad/s) via the trim relation."""
        return np.array([self.turn_map.controls(float(r)) for r in np.atleast_1d(rates)])

    # ------------------------------------------------------------------ solve
    def solve(self, x0, ref_states, ref_rates, neighbours=None, landing=None, gust=None,
              gust_tau_s=None, positions: bool = False) -> NMPCResult:
        """Solve eq. 31 from ``x0`` for references at ``t_n + l T``, ``l = 1..N``.

        Parameters
        ----------
        x0 : (12,) the (predicted) state at ``t_n``.
        ref_states : (N, 4) reference ``(x, y, h, psi)`` at ``t_n + l T``, l = 1..N.
        ref_rates : (N,) reference heading rate on each interval, rad/s.
        neighbours : (K, N, 3), optional
            Other vehicles' predicted positions ``(x, y, h)`` at ``t_n + l T`` (the
            separation term, ``NMPCSettings.q_separation``).
        landing : (x, y, z_f), optional
            The landing point and altitude, m (the touchdown term,
            ``NMPCSettings.q_landing``).
        gust : (3,), optional
            The wind's deviation from the known wind at ``t_n`` (ground frame, m/s;
            :meth:`explained_wind`); the prediction's wind on interval ``l`` is the
            known wind plus ``gust * exp(-(l + 1/2) T / gust_tau_s)``, the conditional
            mean of a first-order Gauss-Markov gust (Dryden's horizontal components;
            ``gust_tau_s`` inf holds it). Default: the known wind only (the paper).
        gust_tau_s : float or (3,), optional
            Correlation time of each component, s (required with ``gust``).
        positions : bool
            Also return the predicted positions under the solution
            (:attr:`NMPCResult.positions`; one more rollout).
        """
        s = self.settings
        ctx = self.context(x0, neighbours, landing, gust, gust_tau_s)
        N = s.horizon
        t0 = time.perf_counter()
        ref = np.array(ref_states, dtype=float).reshape(N, 4)
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(ref)) and np.all(np.isfinite(ref_rates))):
            return self._failed("non_finite_input", 0, t0, np.nan)
        # Heading branch: move the reference by 2 pi k next to the vehicle's heading.
        ref[:, 3] += 2 * math.pi * np.round((x0[_PSI] - ref[0, 3]) / (2 * math.pi))
        uref = self.control_reference(ref_rates)
        U = self._U if self._U is not None else uref.ravel().copy()
        U = self._project(U).ravel()
        x0 = np.asarray(x0, dtype=float)
        uref = uref.ravel()
        W = self._weight_matrix(ctx, ref)  # fixed during the solve
        r, J = self._residuals(ctx, x0, U, ref, uref, W)
        cost = float(r @ r)
        status, ok, it = "max_iter", True, 0
        if not (np.isfinite(cost) and np.all(np.isfinite(J))):
            # The horizon's RK4 steps diverge from this start (far from trim): no
            # Gauss-Newton step can be taken; the shifted previous solution is flown.
            return self._failed("non_finite_prediction", 0, t0, cost, uref)
        for it in range(1, s.max_iter + 1):
            H = J.T @ J + 1e-8 * np.eye(2 * N)
            g = J.T @ r
            qp = self._qp(h=H, g=g, a=self._A, lba=-np.inf, uba=self._ub - self._A @ U)
            if not self._qp.stats().get("success", False):
                status, ok = "qp_failed", False
                break
            dU = np.asarray(qp["x"]).ravel()
            alpha, cn = _backtrack(lambda Uv: self._cost(ctx, x0, Uv, ref, uref, W), U, dU, cost)
            Un = U + alpha * dU
            if cn > cost:
                if float(np.max(np.abs(dU))) < 1e-3:
                    status = "converged"
                else:
                    status, ok = "no_decrease", False
                break
            step_norm = float(np.max(np.abs(alpha * dU)))
            U, cost = Un, cn
            if step_norm < 1e-4:
                status = "converged"
                break
            if time.perf_counter() - t0 > s.max_time_s:
                status = "time_limit"
                break
            if it < s.max_iter:
                r, J = self._residuals(ctx, x0, U, ref, uref, W)
        if not ok:
            U = self._shifted(uref)
        Uo = self._project(U)
        self._U = np.vstack([Uo[1:], Uo[-1:]]).ravel()  # warm start: shifted by one interval
        return NMPCResult(u=Uo, success=ok, status=status, iterations=it,
                          solve_time_s=time.perf_counter() - t0, cost=cost,
                          positions=self._positions(ctx, x0, Uo) if positions else None)

    def _positions(self, ctx: SolveContext, x0, U) -> np.ndarray | None:
        """The predicted positions ``(N, 3)`` under ``U`` from ``x0`` (a value rollout)."""
        P = np.asarray(self._horizon_value(np.asarray(x0, float), np.asarray(U, float).ravel(), ctx.wind))
        P = P.reshape(self.settings.horizon, 4)[:, :3]
        return P.copy() if np.all(np.isfinite(P)) else None

    # ------------------------------------------------------------------ under an advisory
    def solve_advisory(self, x0, u_manoeuvre, threats, required, settings, gust=None,
                       gust_tau_s=None) -> NMPCResult:
        """The NMPC under a separation advisory (beyond the paper;
        :mod:`paraswarm.coordination.assurance`): landing tracking is overridden.

        Minimises ``r ||U - U_m||^2 + sum_kl (q s_kl^2 + c s_kl)`` over the controls
        ``U`` and one slack ``s_kl >= 0`` per threat and interval, subject to the eq. 28
        prediction, eq. 30 and the distance constraints ``||p_l - q_kl|| + s_kl >= d_kl``
        (l = 1..N): ``U_m``
        the manoeuvre's command held, ``q_kl`` the threat's predicted position and
        ``d_kl`` the required distance. Each Gauss-Newton SQP iteration linearises the
        distances about the current prediction (``n_kl^T dp_l``, ``n_kl`` the unit
        vector from the threat) and solves the dense QP in ``(dU, s)`` (qpOASES); the
        slack keeps the QP feasible when the threats cannot be cleared. The step is
        taken with backtracking on the exact penalty ``r ||U - U_m||^2 + sum_kl (q v_kl^2
        + c v_kl)``, ``v_kl = max(0, d_kl - ||p_l - q_kl||)``.

        Parameters
        ----------
        x0 : (12,) the predicted state at ``t_n``.
        u_manoeuvre : (2,) the manoeuvre's ``(delta_s, delta_a)``.
        threats : (K, N, 3) the others' predicted positions at ``t_n + l T``, m.
        required : (K, N) the distance to keep from each, m.
        settings : AssuranceSettings
            ``r_manoeuvre``, ``q_slack``, ``slack_linear``.
        gust, gust_tau_s : optional
            As :meth:`solve`.
        """
        s = self.settings
        N = s.horizon
        t0 = time.perf_counter()
        ctx = self.context(x0, None, None, gust, gust_tau_s)
        Q = np.asarray(threats, float).reshape(-1, N, 3)
        R = np.asarray(required, float).reshape(-1, N)
        K = len(Q)
        x0 = np.asarray(x0, float)
        um = np.tile(np.asarray(u_manoeuvre, float).ravel()[:2], N)
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(R))):
            return self._failed("non_finite_input", 0, t0, np.nan)
        U = self._project(self._U if self._U is not None else um).ravel()
        sr, qs, c = math.sqrt(settings.r_manoeuvre), float(settings.q_slack), float(settings.slack_linear)

        def distances(Uv):
            P = np.asarray(self._horizon_value(x0, Uv, ctx.wind)).reshape(N, 4)[:, :3]
            return P, np.linalg.norm(P[None] - Q, axis=2)

        def merit(Uv):
            P, d = distances(Uv)
            if not np.all(np.isfinite(d)):
                return math.inf, 0.0
            v = np.maximum(R - d, 0.0)
            return float(sr ** 2 * np.sum((Uv - um) ** 2) + np.sum(qs * v ** 2 + c * v)), float(v.max(initial=0.0))

        cost, viol = merit(U)
        if not np.isfinite(cost):
            return self._failed("non_finite_prediction", 0, t0, cost, um)
        qp = self._advisory_qp(K)
        n = 2 * N + K * N
        status, ok, it = "max_iter", True, 0
        A30 = np.hstack([self._A, np.zeros((3 * N, K * N))])
        for it in range(1, s.max_iter + 1):
            P, dP = self._horizon(x0, U, ctx.wind)
            P = np.asarray(P).reshape(N, 4)[:, :3]
            D = np.asarray(dP).reshape(N, 4, 2 * N)[:, :3, :]
            diff = P[None] - Q  # (K, N, 3)
            dist = np.maximum(np.linalg.norm(diff, axis=2), 1e-6)
            nrm = diff / dist[..., None]
            # rows: -n^T dP dU - s_kl <= d - R
            Ad = -np.einsum("knc,ncj->knj", nrm, D).reshape(K * N, 2 * N)
            A = np.vstack([A30, np.hstack([Ad, -np.eye(K * N)])])
            ub = np.concatenate([self._ub - self._A @ U, (dist - R).ravel()])
            # 1/2 z^T H z + g^T z of r ||U + dU - U_m||^2 + q s^2 + c s, z = (dU, s)
            H = 2.0 * np.diag(np.r_[np.full(2 * N, sr ** 2 + 1e-8), np.full(K * N, qs)])
            g = np.r_[2.0 * sr ** 2 * (U - um), np.full(K * N, c)]
            sol = qp(h=H, g=g, a=A, lba=-np.inf, uba=ub, lbx=np.r_[np.full(2 * N, -np.inf), np.zeros(K * N)],
                     ubx=np.full(n, np.inf))
            if not qp.stats().get("success", False):
                status, ok = "qp_failed", False
                break
            dU = np.asarray(sol["x"]).ravel()[:2 * N]
            alpha, cn = _backtrack(lambda Uv: merit(Uv)[0], U, dU, cost, smallest=1.0 / 8.0)
            if cn > cost:
                status = "converged" if float(np.max(np.abs(dU))) < 1e-3 else "no_decrease"
                break
            step = float(np.max(np.abs(alpha * dU)))
            U, cost = U + alpha * dU, cn
            viol = merit(U)[1]
            if step < 1e-4:
                status = "converged"
                break
            if time.perf_counter() - t0 > s.max_time_s:
                status = "time_limit"
                break
        Uo = self._project(U)
        self._U = np.vstack([Uo[1:], Uo[-1:]]).ravel()
        return NMPCResult(u=Uo, success=ok, status=status, iterations=it, solve_time_s=time.perf_counter() - t0,
                          cost=cost, positions=self._positions(ctx, x0, Uo), slack_m=viol)

    def _advisory_qp(self, K: int) -> ca.Function:
        """This tracker's dense QP of an advisory with ``K`` threats (built on first use)."""
        if K not in self._adv_qp:
            N = self.settings.horizon
            self._adv_qp[K] = _dense_qp(2 * N + K * N, 3 * N + K * N)
        return self._adv_qp[K]

    def fallback(self) -> np.ndarray:
        """The command a solve that is not used leaves in force next period: the first of
        the shifted previous solution, or the trim command without one."""
        if self._U is None:
            return np.array([self.trim_brake, 0.0])
        return np.asarray(self._U, dtype=float).reshape(-1, 2)[0].copy()

    def _failed(self, status: str, it: int, t0: float, cost: float, uref=None) -> NMPCResult:
        """A failed solve's result: the shifted previous solution (the trim command when
        there is none and no finite reference), the warm start shifted by one interval."""
        if uref is None or not np.all(np.isfinite(uref)):
            uref = np.tile([self.trim_brake, 0.0], self.settings.horizon)
        Uo = self._project(self._shifted(uref))
        self._U = np.vstack([Uo[1:], Uo[-1:]]).ravel()
        return NMPCResult(u=Uo, success=False, status=status, iterations=it,
                          solve_time_s=time.perf_counter() - t0, cost=cost)

    def context(self, x0, neighbours=None, landing=None, gust=None, gust_tau_s=None) -> SolveContext:
        """The :class:`SolveContext` of a solve from ``x0`` (arguments as :meth:`solve`):
        the interval winds with the decaying gust, and the terms that are on.

        Raises
        ------
        ValueError
            Neighbours without a separation radius, a gust without its correlation
            times, or a gust or times of the wrong shape.
        """
        s = self.settings
        N = s.horizon
        wind, drift = self._interval_winds(gust, gust_tau_s)
        ctx = SolveContext(wind=wind, drift=drift)
        if landing is not None and s.q_landing > 0:
            ctx.landing = (np.asarray(x0, dtype=float)[:3].copy(), np.asarray(landing, dtype=float).ravel()[:3])
        if neighbours is not None and s.q_separation > 0:
            if self.separation_m is None:
                raise ValueError("NMPCTracker.solve: neighbours given but the tracker has no separation_m")
            nb = np.asarray(neighbours, dtype=float).reshape(-1, N, 3)
            ctx.neighbours = nb if nb.shape[0] else None
        return ctx

    def _residuals(self, ctx: SolveContext, x0, U, ref, uref, W):
        """Eq. 27's weighted residuals and their Jacobian in ``U`` (chained sensitivities)."""
        P, dP = self._horizon(x0, U, ctx.wind)
        return self._stack(ctx, P, np.asarray(dP), U, ref, uref, W)

    def _stack(self, ctx: SolveContext, P, dP, U, ref, uref, W):
        """The residual vector of the horizon's outputs ``P`` and, with their
        sensitivities ``dP``, its Jacobian in ``U`` (else ``None``): tracking and control
        terms, then the separation and touchdown terms where they are on."""
        P = np.asarray(P).ravel()
        parts = [W @ (P - ref.ravel()), self._sr * (U - uref)]
        blocks = None if dP is None else [W @ dP, self._sr * np.eye(2 * self.settings.horizon)]
        for on, term in ((ctx.neighbours is not None, self._separation), (ctx.landing is not None, self._touchdown)):
            if on:
                r, J = term(ctx, P, dP)
                parts.append(r)
                if blocks is not None:
                    blocks.append(J)
        return np.concatenate(parts), (None if blocks is None else np.vstack(blocks))

    def _touchdown(self, ctx: SolveContext, P, dP=None):
        """Residuals ``sqrt(q_landing) (p_td - p_land)`` (2) of the predicted touchdown
        point ``p_td`` and, with ``dP``, their Jacobian in ``U``; zero (and a zero
        Jacobian) while the predicted altitude stays above the landing altitude.

        ``p_td`` interpolates linearly between the predicted states ``l - 1`` and ``l``
        about the first crossing of ``z_f`` (state ``-1`` is the start, fixed), so it
        moves smoothly with the controls while the crossing stays in one interval.
        """
        N = self.settings.horizon
        start, (xt, yt, zf) = ctx.landing
        w = math.sqrt(self.settings.q_landing)
        out = P.reshape(N, 4)
        below = np.flatnonzero(out[:, 2] <= zf)
        nU = 2 * N
        if not below.size:
            return self._extended_touchdown(ctx, out[-1], dP, w)
        k = int(below[0])
        p1 = out[k, :3]
        p0 = out[k - 1, :3] if k > 0 else start
        dh = max(p0[2] - p1[2], 1e-9)
        a = (p0[2] - zf) / dh  # fraction of the interval flown above z_f
        r = w * (p0[:2] + a * (p1[:2] - p0[:2]) - np.array([xt, yt]))
        if dP is None:
            return r, None
        D = np.asarray(dP).reshape(N, 4, nU)
        d1 = D[k, :3]
        d0 = D[k - 1, :3] if k > 0 else np.zeros((3, nU))
        # a = (h0 - zf) / (h0 - h1): da = (dh0 (h0 - h1) - (h0 - zf)(dh0 - dh1)) / (h0 - h1)^2
        da = (d0[2] * dh - (p0[2] - zf) * (d0[2] - d1[2])) / dh ** 2
        J = w * (d0[:2] + a * (d1[:2] - d0[:2]) + np.outer(p1[:2] - p0[:2], da))
        return r, J

    def _extended_touchdown(self, ctx: SolveContext, last, dP, w):
        """The touchdown term beyond a horizon that ends above the ground at ``last`` =
        ``(x, y, h, psi)``: the straight trim glide from there in the known wind plus the
        solve's horizontal gust, decaying (``NMPCSettings.landing_extension_s``; the sink
        rate is the known wind's: a vertical gust is not carried into the extension);
        zero when that is too long."""
        s = self.settings
        N = s.horizon
        nU = 2 * N
        _, (xt, yt, zf) = ctx.landing
        sink = self._vd + self.wind[2]  # the wind's third axis is down
        tau = (last[2] - zf) / sink  # s of sink left after the horizon
        if ctx.landing_rho is None:
            ext = s.landing_extension_s
            ctx.landing_rho = float(np.clip(2.0 * (ext - tau) / ext, 0.0, 1.0)) if ext > 0 else 0.0
        rho = ctx.landing_rho
        if rho == 0.0 or tau < 0.0:
            return np.zeros(2), (np.zeros((2, nU)) if dP is not None else None)
        c, sn = math.cos(last[3]), math.sin(last[3])
        g = self._vh * np.array([c, sn]) + self.wind[:2]  # ground velocity of the trim glide
        drift, g_end = np.zeros(2), g
        if ctx.drift is not None:  # the gust, decaying over the extension
            g0, tg, t_end = ctx.drift
            held = ~np.isfinite(tg)
            tf = np.where(held, 1.0, tg)
            drift = np.where(held, g0 * tau, g0 * tf * (np.exp(-t_end / tf) - np.exp(-(t_end + tau) / tf)))
            g_end = g + np.where(held, g0, g0 * np.exp(-(t_end + tau) / tf))  # d (tau g + drift) / d tau
        r = w * rho * (last[:2] + tau * g + drift - np.array([xt, yt]))
        if dP is None:
            return r, None
        dN = np.asarray(dP).reshape(N, 4, nU)[-1]
        J = w * rho * (dN[:2] + np.outer(g_end, dN[2] / sink) + tau * self._vh * np.outer([-sn, c], dN[3]))
        return r, J

    def _separation(self, ctx: SolveContext, P, dP=None):
        """Residuals ``sqrt(q_sep) max(0, d - ||p_l - q_kl||)`` (K N) and, with ``dP``,
        their Jacobian in ``U``."""
        s = self.settings
        N = s.horizon
        pos = P.reshape(N, 4)[:, :3]
        diff = pos[None, :, :] - ctx.neighbours  # (K, N, 3)
        dist = np.maximum(np.linalg.norm(diff, axis=2), 1e-6)
        w = math.sqrt(s.q_separation)
        r = (w * np.maximum(self.separation_m - dist, 0.0)).ravel()
        if dP is None:
            return r, None
        active = (dist < self.separation_m)[..., None]
        g = np.where(active, -w * diff / dist[..., None], 0.0)  # d r / d p_l, (K, N, 3)
        dpos = dP.reshape(N, 4, -1)[:, :3, :]  # (N, 3, 2N)
        return r, np.einsum("knc,ncj->knj", g, dpos).reshape(-1, dP.shape[1])

    def _weight_matrix(self, ctx: SolveContext, ref) -> np.ndarray:
        """Block-diagonal ``Q^(1/2)``: the horizontal error rotated into the reference's
        along/cross-track frame, then weighted."""
        N = self.settings.horizon
        W = np.zeros((5 * N, 4 * N))
        c, s_ = np.cos(ref[:, 3]), np.sin(ref[:, 3])
        # Glide ratio over ground along the reference heading (nominal trim, known wind):
        # along-track error + G * altitude error is where the vehicle would land relative
        # to the reference's landing point if it glided on at trim from there.
        Wd = ctx.wind
        G = (self._vh + Wd[0] * c + Wd[1] * s_) / (self._vd + Wd[2])
        for l in range(N):
            w = self._wdiag[l]
            b, r = 4 * l, 5 * l
            W[r, b:b + 2] = w[0] * c[l], w[0] * s_[l]
            W[r + 1, b:b + 2] = -w[1] * s_[l], w[1] * c[l]
            W[r + 2, b + 2] = w[2]
            W[r + 3, b + 3] = w[3]
            W[r + 4, b:b + 3] = w[4] * c[l], w[4] * s_[l], w[4] * G[l]
        return W

    def _cost(self, ctx: SolveContext, x0, U, ref, uref, W) -> float:
        """Eq. 27's value (the residuals' squared norm) by a value-only rollout."""
        r = self._stack(ctx, self._horizon_value(x0, U, ctx.wind), None, U, ref, uref, W)[0]
        return float(r @ r)

    def _interval_winds(self, gust, tau):
        """The wind on each interval, (3, N), and the gust's part of the touchdown
        term's extension (:attr:`SolveContext.drift`; ``None`` without a gust)."""
        N, T = self.settings.horizon, self.period_s
        W = np.tile(self.wind[:, None], (1, N)) if self.known_winds is None else np.array(self.known_winds, float)
        if gust is None:
            return W, None
        if tau is None:
            raise ValueError("NMPCTracker.solve: gust given without gust_tau_s (s per component)")
        g = np.asarray(gust, dtype=float).ravel()
        tg = np.asarray(tau, dtype=float).ravel()
        if tg.size == 1:
            tg = np.full(3, tg[0])
        if g.shape != (3,) or not np.all(np.isfinite(g)) or tg.shape != (3,) or not np.all(tg > 0):
            raise ValueError("NMPCTracker.solve: gust must be a finite 3-vector (m/s) and gust_tau_s positive "
                             f"(s, a scalar or one per component), got {gust!r} and {tau!r}")
        mid = (np.arange(N) + 0.5) * T
        return W + g[:, None] * np.exp(-mid[None, :] / tg[:, None]), (g[:2], tg[:2], N * T)

    def _shifted(self, uref) -> np.ndarray:
        return self._U.copy() if self._U is not None else uref.ravel().copy()

    @staticmethod
    def _project(U) -> np.ndarray:
        """Nearest point satisfying eq. 30 (guards the round-off of the QP)."""
        U = np.array(U, dtype=float).reshape(-1, 2)
        U[:, 0] = np.clip(U[:, 0], 0.0, 1.0)
        U[:, 1] = np.clip(U[:, 1], -(1.0 - U[:, 0]), 1.0 - U[:, 0])
        return U

    def reset(self) -> None:
        """Forget the warm start, and the QP solver's too."""
        self._U = None
        self._qp = _dense_qp(2 * self.settings.horizon, 3 * self.settings.horizon)
        self._adv_qp = {}

    def fresh(self) -> "NMPCTracker":
        """A tracker for another vehicle sharing this one's compiled functions, with its
        own warm start and its own QP solver (building a tracker costs ~0.7 s, a fresh
        one ~1 ms).

        qpOASES hot-starts each QP from the previous one solved by the same instance;
        a shared instance would make a vehicle's commands depend, at rounding level,
        on the other vehicles' QPs and on every run before in the process, which the
        closed loop can amplify into a different flight. With one instance per tracker, a
        seed flies the same flight whatever ran before it and with any ``--jobs``.
        """
        other = copy.copy(self)
        other.reset()
        return other


def _backtrack(cost_of, U, dU, cost: float, smallest: float = 1.0 / 16.0) -> tuple[float, float]:
    """Backtracking on a cost along the step ``dU`` from ``U`` (value-only rollouts):
    the first ``alpha`` of 1, 1/2, ..., down to ``smallest``, whose cost does not exceed
    ``cost``; a diverging trial (not finite) is no decrease. Returns ``(alpha, its
    cost)``, the last trial's when none decreases."""
    alpha = 1.0
    while True:
        cn = cost_of(U + alpha * dU)
        if not np.isfinite(cn):
            cn = math.inf
        if cn <= cost or alpha * 0.5 < smallest:
            return alpha, cn
        alpha *= 0.5


def _dense_qp(n: int, m: int) -> ca.Function:
    """A dense QP solver (qpOASES; its licence banner, printed once on stdout when the
    plugin starts, is kept off the terminal)."""
    import os
    import sys

    opts = {"printLevel": "none", "error_on_fail": False, "sparse": False}
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            qp = ca.conic("nmpc_qp", "qpoases", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)}, opts)
            qp(h=np.eye(n), g=np.zeros(n), a=np.zeros((m, n)), lba=-np.inf, uba=np.ones(m))
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return qp

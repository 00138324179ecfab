"""One parafoil's agent: its planner, pricing, correction and NMPC (Algorithm 2 of the seed).

The agent talks only through :mod:`~paraswarm.coordination.messages`: it prices the
landing points from one solve (eq. 11-17) and sends its cost row; it plans to the point
it is given (eq. 21); every guidance period it corrects its kinematic model from its
own measurements (eq. 26) and re-plans from its measured state (eq. 11); when asked it
re-plans around frozen trajectories (eq. 25); at every control period it predicts its
state one period ahead and solves the NMPC (eq. 27-31) for the command applied then.

The controller uses the NOMINAL 6-DOF model and the known constant wind only; it never
sees the flown vehicle's coefficients or the turbulence.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from ..control.correction import SpeedFilter, correct_model, speed_prior_std
from ..control.nmpc import NMPCTracker
from ..models.kinematic import KinematicModel
from ..models.params import ParafoilParams
from ..models.sixdof import controls_sa_to_lr
from ..models.trim import kinematic_speeds
from ..planning.landing import LandingOCP, LandingProblem, LandingSolution
from ..planning.plan import price_row, solve_assigned
from ..planning.replanning import AvoidanceSolver
from ..settings import Settings
from ..wind.dryden import Intensity, scale_lengths
from .messages import (AgentReport, Command, ControlRequest, CostRow, GuidanceRequest, LandingPointMsg,
                       PriceRequest, ReplanRequest, TrajectoryMsg)

__all__ = ["Agent", "AgentSpec", "reference_states"]


@dataclass(frozen=True)
class AgentSpec:
    """Everything an agent is built from (picklable: a worker process builds its agents
    from these).

    Attributes
    ----------
    agent : int
        0-based id.
    settings : Settings
        The settings tree (the agent reads ``landing``, ``nmpc``, ``correction``,
        ``guidance`` and ``phases``).
    wind_speed : float
        The known constant wind along +x, m/s.
    trim_brake, turn_fraction : float
        The planning trim of the kinematic model (eq. 10).
    center : (float, float)
        Landing-area centre theta_0, m (the reference solve's target).
    z_f, psi_f : float
        Landing altitude (m) and heading (rad).
    control_period_s, guidance_period_s : float
        T_track and the guidance period, s.
    safety_distance : float
        d_s, m (the NMPC's separation sphere is ``d_s + NMPCSettings.separation_margin_m``).
    alone : bool
        The agent's vehicle is the only one flown (``GuidanceSettings.range_reserve_alone``).
    turbulence : str
        The turbulence level the flight is forecast to meet (the scenario's), for the
        noise-aware correction filter (``CorrectionSettings.filter``).
    aero_dispersion : float
        The stated 3-sigma dispersion of the vehicle's aerodynamic coefficients (the
        scenario's), that filter's prior on the model error. The defaults (no
        turbulence, no dispersion) describe a nominal vehicle in still air, which that
        filter never corrects: :func:`~paraswarm.loop.coordinated.fly` passes the
        scenario's.
    """

    agent: int
    settings: Settings
    wind_speed: float
    trim_brake: float
    turn_fraction: float
    center: tuple[float, float]
    z_f: float
    psi_f: float
    control_period_s: float
    guidance_period_s: float
    safety_distance: float = 50.0
    alone: bool = False
    turbulence: str = "none"
    aero_dispersion: float = 0.0

    def __post_init__(self):
        try:
            Intensity.parse(self.turbulence)
        except ValueError as exc:
            raise ValueError(f"AgentSpec.turbulence: {exc}") from None
        if not 0.0 <= self.aero_dispersion < 1.0:
            raise ValueError("AgentSpec.aero_dispersion must be a 3-sigma fraction in [0, 1) (0.05 = 5 %), "
                             f"got {self.aero_dispersion}")


def reference_states(sol: LandingSolution, times, close_altitude: bool = False) -> np.ndarray:
    """The reference at ``times``, continued past its touchdown along its final heading
    (eq. 10 with zero turn rate): a reference that stopped at the landing point would
    make the controller brake in the last seconds and float past the point.

    ``close_altitude``: the plan's terminal altitude miss (a point out of reach at the
    planned glide ends the plan above or below the ground) is spread linearly over the
    plan's span, so the reference reaches the ground at the plan's end.
    """
    tr = sol.trajectory
    times = np.atleast_1d(np.asarray(times, dtype=float))
    out = tr.state(times)
    late = times > tr.t_final
    if np.any(late):
        end = tr.state(tr.t_final)[0]
        model = sol.problem.model
        out[late] = [model.propagate(end, 0.0, dt) for dt in times[late] - tr.t_final]
    if close_altitude:
        frac = np.clip((times - tr.t0) / max(tr.duration, 1e-9), 0.0, 1.0)
        out[:, 2] -= sol.terminal_miss[2] * frac
    return out


@functools.lru_cache(maxsize=8)
def _glide_table(points: int = 12):
    """Nominal straight-glide ``v_h``, ``v_d`` (m/s) versus symmetric brake (for np.interp)."""
    b = np.linspace(0.0, 0.95, points)
    sp = [kinematic_speeds(None, float(x)) for x in b]
    return b, np.array([q.v_h for q in sp]), np.array([q.v_d for q in sp])


def _kin_state(x) -> np.ndarray:
    return np.array([x[0], x[1], x[2], x[5]], dtype=float)


_TOOLKITS: dict = {}


def _toolkit(spec: AgentSpec):
    """The solvers an agent needs, built once per process and shared by the agents of
    the same settings (they are stateless between solves; each agent keeps its own
    NMPC warm start)."""
    s = spec.settings
    key = (s.landing, s.nmpc, spec.trim_brake, spec.control_period_s, spec.wind_speed, spec.safety_distance)
    if key not in _TOOLKITS:
        ocp = LandingOCP(s.landing)
        # Set-up, not solve time: the solver the guidance and the assignment start from
        # (a primal guess) and the pricing's KKT solve; the warm-start instance is only
        # a fallback's and is built if one is ever needed.
        ocp.solver, ocp.kkt_sensitivity  # noqa: B018
        nmpc = NMPCTracker(s.nmpc, ParafoilParams(), wind=(spec.wind_speed, 0.0, 0.0),
                           period_s=spec.control_period_s, trim_brake=spec.trim_brake,
                           separation_m=spec.safety_distance + s.nmpc.separation_margin_m)
        _TOOLKITS[key] = (ocp, AvoidanceSolver(s.landing), nmpc)
    return _TOOLKITS[key]


class Agent:
    """One parafoil's side of Algorithm 2.

    Parameters
    ----------
    spec : AgentSpec
    """

    def __init__(self, spec: AgentSpec):
        self.spec = spec
        self.id = spec.agent
        s = spec.settings
        self.settings = s
        self.km0 = KinematicModel.from_trim(None, spec.wind_speed, spec.trim_brake, spec.turn_fraction)
        self.model = self.km0
        self.ocp, self.avoidance, proto = _toolkit(spec)
        self.nmpc = proto.fresh()
        self.T = spec.control_period_s
        self.Tg = spec.guidance_period_s
        self.ref: LandingSolution | None = None
        self.center_ref: LandingSolution | None = None
        self.pricing = None
        self.point: tuple[float, float] | None = None
        self.u_sa: np.ndarray | None = None
        self.meas: list[tuple[float, np.ndarray]] = []
        self.applied: dict[float, float] = {}  # symmetric brake held from each control time
        self.wind_estimate = self.nmpc.wind.copy()  # the NMPC's wind observer (NMPCSettings.wind_observer_s)
        self._last_control: tuple[float, np.ndarray, np.ndarray] | None = None
        self.next_guidance = self.Tg
        self.report_data = AgentReport(agent=self.id)
        self.speed_filter = None
        c = s.correction
        if c.enabled and c.filter == "noise-aware":
            self.speed_filter = SpeedFilter(speed_prior_std(spec.aero_dispersion, spec.trim_brake), spec.turbulence,
                                            math.hypot(self.km0.v_h, self.km0.v_d), c.horizon * spec.control_period_s,
                                            c.misfit_std)

    # ------------------------------------------------------------------ helpers
    def _observe(self, t: float, x) -> np.ndarray:
        z = _kin_state(x)
        if not self.meas or t > self.meas[-1][0] + 1e-9:
            self.meas.append((float(t), z))
        return z

    def _problem(self, z, t: float, target, model: KinematicModel | None = None) -> LandingProblem:
        sp = self.spec
        return LandingProblem(x0=tuple(z), model=model or self.model, target=tuple(target), z_f=sp.z_f,
                              psi_f=sp.psi_f, t0=float(t))

    def _msg(self, t, kind, sol, success, status, solve_time, iterations=0) -> TrajectoryMsg:
        return TrajectoryMsg(agent=self.id, t=float(t), kind=kind, solution=sol, success=bool(success),
                             status=status, solve_time_s=float(solve_time), iterations=int(iterations),
                             next_guidance_s=self.next_guidance)

    def _adopt(self, t: float, kind: str, sol: LandingSolution) -> None:
        self.ref = sol
        self.report_data.references.append((float(t), kind, sol.trajectory))

    # ------------------------------------------------------------------ Algorithm 2, line 1
    def price(self, req: PriceRequest) -> CostRow:
        """Solve eq. 11 to the area centre and price every landing point (eq. 12-17)."""
        z = self._observe(req.t, req.x)
        pts = np.asarray(req.points, dtype=float).reshape(-1, 2)
        t0 = time.perf_counter()
        ref = self.ocp.solve_best_branch(self._problem(z, req.t, self.spec.center))
        t_ref = time.perf_counter() - t0
        self.center_ref = ref
        pp, r2, r1 = price_row(self.ocp, ref, pts)
        self.pricing = pp
        resolved, trajs, t_res = None, None, 0.0
        if req.verify and ref.success:
            t1 = time.perf_counter()
            resolved, trajs = np.full(len(pts), np.nan), []
            for k, p in enumerate(pts):
                sol = self.ocp.solve(self._problem(z, req.t, p), warm=ref, psi_target=ref.psi_target)
                resolved[k] = sol.control_energy if sol.success else np.nan
                trajs.append(sol.trajectory)
            t_res = time.perf_counter() - t1
        return CostRow(agent=self.id, second_order=np.asarray(r2), first_order=np.asarray(r1), resolved=resolved,
                       reference_ok=ref.success, reference_time_s=t_ref,
                       pricing_time_s=pp.time_s if pp is not None else 0.0, resolve_time_s=t_res,
                       reference=ref.trajectory if ref.success else None, resolved_trajectories=trajs)

    # ------------------------------------------------------------------ line 2
    def assign(self, msg: LandingPointMsg) -> TrajectoryMsg:
        """Plan to the assigned point, warm-started from eq. 17's prediction (eq. 21)."""
        self.point = tuple(float(v) for v in msg.point)
        t, z = self.meas[-1]
        t0 = time.perf_counter()
        sol = solve_assigned(self.ocp, self._problem(z, t, self.point), self.center_ref, self.pricing, msg.k)
        elapsed = time.perf_counter() - t0
        self._adopt(t, "assigned", sol)  # even a failed solve is the best reference there is
        self.u_sa = self.nmpc.control_reference([sol.trajectory.control(t)[0]])[0]
        return self._msg(t, "assigned", sol, sol.success, sol.status, elapsed, sol.iterations)

    def impose(self, msg: TrajectoryMsg) -> TrajectoryMsg:
        """Take a reference computed elsewhere (the centralized baseline, eq. 8)."""
        self._adopt(msg.t, "imposed", msg.solution)
        return self._msg(msg.t, "imposed", msg.solution, True, "imposed", 0.0)

    # ------------------------------------------------------------------ lines 4 and 8
    def guidance(self, req: GuidanceRequest) -> TrajectoryMsg:
        """Correct the kinematic model (eq. 26) and re-plan from the measured state (eq. 11).

        A failed solve keeps the previous reference (``success`` False in the reply).
        """
        g, ph, sp = self.settings.guidance, self.settings.phases, self.spec
        t = float(req.t)
        z = self._observe(t, req.x)
        sink = self.model.v_d + self.model.lambda_d
        ahead = sink * self.Tg if g.terminal_lookahead else 0.0  # where the next regular update would come
        low = z[2] - sp.z_f - ahead < ph.terminal_m
        if req.scheduled:  # eq. 26 belongs to the guidance period (its filter's memory is in periods)
            self.next_guidance = t + (g.terminal_period_s if low else self.Tg)
            self._correct(z)
        t0 = time.perf_counter()
        above = z[2] - sp.z_f - ph.terminal_m
        taper = float(np.clip(above / max(ph.reserve_full_m - ph.terminal_m, 1e-9), 0.0, 1.0))
        reserve = g.range_reserve_alone if sp.alone else g.range_reserve
        plan_model = dataclasses.replace(self.model, v_h=self.model.v_h * (1.0 - reserve * taper))
        if low and g.terminal_turn_factor != 1.0:
            plan_model = dataclasses.replace(plan_model, psi_dot_max=plan_model.psi_dot_max * g.terminal_turn_factor)
        wind = self._planning_wind(z, sink)
        if wind is not None:
            plan_model = dataclasses.replace(plan_model, w_x=wind[0], w_y=wind[1])
        rs = self.ref.trajectory.state(t)[0]
        branch = self.ref.psi_target + 2 * math.pi * round((z[3] - rs[3]) / (2 * math.pi))
        problem = self._problem(z, t, self.point, plan_model)
        new = self.ocp.solve(problem, warm=self.ocp.shifted_guess(self.ref, problem, branch), psi_target=branch)
        if not new.success:  # the shifted plan can be a poor start after a large deviation
            new = self.ocp.solve(problem, psi_target=branch)
        elapsed = time.perf_counter() - t0
        self.report_data.guidance_times_s.append(elapsed)
        self.report_data.guidance_t.append(t)
        if new.success:
            self._adopt(t, "guidance", new)
        else:
            self.report_data.guidance_failures += 1
        return self._msg(t, "guidance", self.ref, new.success, new.status, elapsed, new.iterations)

    def _planning_wind(self, z, sink: float):
        """The horizontal wind over the rest of the flight expected from the observer's
        estimate (its deviation from the known wind decaying at Dryden's correlation
        time, averaged over the time left to the ground at ``sink``), or ``None`` above
        the ceiling (``PhaseSchedule.planning_wind_ceiling_m``), with the observer off, before its first
        estimate, or when eq. 26 estimates the wind itself
        (``CorrectionSettings.estimate_wind``: its model carries that estimate). The
        correlation time is the one at the current height (it shortens during the
        descent, 16 s at 200 m to 8 s at 30 m), and with the correction on its lambda
        and this wind may both carry part of the same model error."""
        ns = self.settings.nmpc
        height = z[2] - self.spec.z_f
        if not ns.wind_observer_s > 0 or height >= self.settings.phases.planning_wind_ceiling_m \
                or not self.report_data.wind_estimates or self.settings.correction.estimate_wind:
            return None
        g = (self.wind_estimate - self.nmpc.wind)[:2]
        left = max(height, 0.0) / max(sink, 1e-6)
        tau = self._gust_times(height)[:2]
        mean = g * tau / left * (1.0 - np.exp(-left / tau)) if left > 0 else g
        return self.nmpc.wind[:2] + mean

    def _gust_times(self, height: float) -> np.ndarray:
        """Dryden's correlation times (s) of the three gust components at ``height`` (m
        above the landing area): the scale lengths over the nominal airspeed."""
        airspeed = math.hypot(self.km0.v_h, self.km0.v_d)
        return np.array(scale_lengths(max(height, 0.0), self.spec.turbulence)) / airspeed

    def _correct(self, z) -> None:
        """Eq. 26 on the last N_real + 1 usable measurements, filtered across windows."""
        c, sp = self.settings.correction, self.spec
        if not c.enabled or z[2] - sp.z_f < self.settings.phases.correction_floor_m:
            return
        usable = [(tm, m) for (tm, m) in self.meas if tm >= c.start_s - 1e-9]
        if len(usable) < 3:
            return
        recent = usable[-(c.horizon + 1):]
        window = np.array([m for _, m in recent])
        offsets = None
        if c.brake_aware:  # the nominal glide at the brake held over each interval
            b, vh, vd = _glide_table()
            ds = np.array([self.applied.get(round(tm, 6), self.spec.trim_brake) for tm, _ in recent[:-1]])
            offsets = np.column_stack([np.interp(ds, b, vh) - self.km0.v_h, np.interp(ds, b, vd) - self.km0.v_d])
        corr = correct_model(self.km0, window, self.T, c, speed_offsets=offsets)
        self.report_data.correction_times_s.append(corr.solve_time_s)
        self.report_data.correction_t.append(self.meas[-1][0])
        if self.speed_filter is not None:  # the windows weighed against the gust they average
            lam_h, lam_d = self.speed_filter.update(self.meas[-1][0], z[2] - sp.z_f, corr.lambda_h, corr.lambda_d,
                                                    window_s=recent[-1][0] - recent[0][0])
        else:
            g = c.gain  # fixed filter across windows (1 = each window alone)
            lam_h = self.model.lambda_h + g * (corr.lambda_h - self.model.lambda_h)
            lam_d = self.model.lambda_d + g * (corr.lambda_d - self.model.lambda_d)
        self.model = dataclasses.replace(corr.model, lambda_h=lam_h, lambda_d=lam_d)
        self.report_data.corrections.append((self.meas[-1][0], lam_h, lam_d))

    # ------------------------------------------------------------------ line 6
    def replan(self, req: ReplanRequest) -> TrajectoryMsg:
        """Re-solve the current problem with the others frozen (eq. 25); a failure keeps
        the current reference."""
        sol, elapsed, iters = self.avoidance.solve(self.ref, list(req.frozen), req.d_s, req.soft_m)
        self.report_data.replan_times_s.append(elapsed)
        self.report_data.replan_t.append(float(req.t))
        if sol.success:
            self._adopt(req.t, "replan", sol)
        else:
            self.report_data.replan_failures += 1
        return self._msg(req.t, "replan", self.ref, sol.success, sol.status, elapsed, iters)

    # ------------------------------------------------------------------ lines 10-11
    def control(self, req: ControlRequest) -> Command:
        """Record the measurement, predict ``x(t + T)`` under the command in force and
        solve the NMPC (eq. 31) for the command applied at ``t + T``.

        The command in force over ``[t, t + T]`` is the one returned at the previous
        period (the paper's timing); a failed or late solve applies the shifted previous
        solution (the tracker's own fallback) and is counted.
        """
        g, T, N = self.settings.guidance, self.T, self.settings.nmpc.horizon
        t = float(req.t)
        x = np.asarray(req.x, dtype=float)
        z = self._observe(t, x)
        ref = self.ref
        rs = ref.trajectory.state(t)[0]
        cross = -(z[0] - rs[0]) * math.sin(rs[3]) + (z[1] - rs[1]) * math.cos(rs[3])
        self.report_data.tracking.append((t, float(cross), float(z[2] - rs[2])))
        u_now = self.u_sa
        obs = self._observe_wind(t, x, u_now, z)
        x_pred = self.nmpc.predict(x, u_now, None if obs is None else obs[0])
        t_ref = t + T
        ca_ = g.close_altitude
        if g.altitude_sync:  # the reference time whose altitude is the predicted one
            h_ref = reference_states(ref, t_ref, ca_)[0, 2]
            sink = ref.problem.model.v_d + ref.problem.model.lambda_d
            t_ref = float(max(t_ref + (h_ref - x_pred[2]) / sink, ref.trajectory.t0))
        times = t_ref + T * np.arange(1, N + 1)
        nb = None
        if req.neighbours is not None and len(req.neighbours):
            q = np.asarray(req.neighbours, dtype=float).reshape(-1, 6)
            lead = T * np.arange(2, N + 2)  # the horizon's times t + T + l T, from the measurement at t
            nb = q[:, None, :3] + lead[None, :, None] * q[:, None, 3:]
        res = self.nmpc.solve(x_pred, reference_states(ref, times, ca_),
                              ref.trajectory.control(t_ref + T * np.arange(N)), neighbours=nb,
                              landing=(*self.point, self.spec.z_f),
                              gust=None if obs is None else obs[1], gust_tau_s=None if obs is None else obs[2])
        self.applied[round(t, 6)] = float(u_now[0])
        late = res.solve_time_s > T
        rep = self.report_data
        rep.nmpc_times_s.append(res.solve_time_s)
        rep.nmpc_t.append(t)
        rep.late_solves += int(late)
        rep.nmpc_failures += int(not res.success)
        self.u_sa = res.u[0]
        return Command(agent=self.id, t_apply=t, u_lr=controls_sa_to_lr(u_now), solve_time_s=res.solve_time_s,
                       success=res.success, late=late)

    def _observe_wind(self, t: float, x, u_now, z):
        """The NMPC's wind observer: the wind that explains the last interval
        (:meth:`~paraswarm.control.nmpc.NMPCTracker.explained_wind`), filtered with
        time constant ``NMPCSettings.wind_observer_s``. Returns ``(wind over the next
        period, gust at the horizon's start, correlation times)``, the gust the
        estimate's deviation from the known wind decayed at the Dryden correlation
        times at the vehicle's height (``L / V``, nominal airspeed); ``None`` when the
        observer is off or the vehicle above ``PhaseSchedule.observer_ceiling_m``.

        The decay is counted from the last interval's middle (``t - T/2``: lags ``T``
        for the next period, ``3T/2`` to the horizon's start), as if the filtered
        estimate were that interval's gust; counting the filter's mean delay too
        (``(1 - a) T / a``, 2.5 s at 3 s) predicts a weaker gust and flew worse (one
        parafoil alone, 20 seeds, light: 4.44 / 14.57 m without correction against
        4.24 / 14.54 m, 5.90 / 18.02 m with it against 5.72 / 18.22 m)."""
        ns = self.settings.nmpc
        if not ns.wind_observer_s > 0:
            return None
        last = self._last_control
        if last is not None and abs(t - last[0] - self.T) < 1e-6:
            w = self.nmpc.explained_wind(last[1], last[2], x, self.wind_estimate, ns.wind_observer_axes)
            self.wind_estimate = self.wind_estimate + (1.0 - math.exp(-self.T / ns.wind_observer_s)) * (
                w - self.wind_estimate)
            self.report_data.wind_estimates.append((t, *map(float, self.wind_estimate)))
        self._last_control = (t, x.copy(), np.array(u_now, dtype=float))
        height = z[2] - self.spec.z_f
        if height >= self.settings.phases.observer_ceiling_m:
            return None
        g = self.wind_estimate - self.nmpc.wind
        tau = self._gust_times(height) if ns.wind_observer_decay else np.full(3, np.inf)
        T = self.T
        return self.nmpc.wind + g * np.exp(-T / tau), g * np.exp(-1.5 * T / tau), tau

    def report(self, _msg=None) -> AgentReport:
        """Everything this agent measured."""
        return self.report_data

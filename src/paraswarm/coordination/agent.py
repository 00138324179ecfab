"""One parafoil's agent: the message adapter of Algorithm 2.

The agent talks only through :mod:`~paraswarm.coordination.messages` and turns each
request into calls of its parts:

* the planner (:class:`~paraswarm.planning.landing.LandingOCP`): it prices the landing
  points from one solve (eq. 11-17) and sends its cost row; it plans to the point it is
  given (eq. 21); every guidance period it re-plans from its measured state (eq. 11);
  when asked it re-plans around frozen trajectories (eq. 25,
  :class:`~paraswarm.planning.replanning.AvoidanceSolver`);
* the guidance policy (:mod:`~paraswarm.coordination.guidance`): the phases, the
  planning model of each re-plan, the NMPC's reference and the correction of its
  kinematic model from its own measurements (eq. 26);
* the wind observer (:class:`~paraswarm.control.observer.WindObserver`, beyond the
  paper);
* the NMPC (:class:`~paraswarm.control.nmpc.NMPCTracker`): at every control period it
  predicts its state one period ahead and solves eq. 27-31 for the command applied then.

What it measures goes into one :class:`~paraswarm.coordination.recorder.Recorder`
(channels :data:`~paraswarm.coordination.messages.AGENT_CHANNELS`), returned as its
:class:`~paraswarm.coordination.messages.AgentReport`.

The controller uses the NOMINAL 6-DOF model and the known constant wind only; it never
sees the flown vehicle's coefficients or the turbulence.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..control.nmpc import NMPCTracker
from ..control.navfilter import NavigationFilter
from ..control.observer import WindForecast, WindObserver
from ..models.kinematic import KinematicModel
from ..models.params import ParafoilParams
from ..models.sixdof import controls_sa_to_lr
from ..planning.landing import LandingOCP, LandingProblem, LandingSolution
from ..planning.plan import price_row, solve_assigned
from ..planning.replanning import AvoidanceSolver
from ..settings import Settings
from ..wind.dryden import Intensity, intensities
from ..wind.estimation import EstimatedProfile, ProfileEstimator
from ..wind.profile import WindProfile
from .guidance import GuidancePolicy, ModelCorrection, reference_states
from .messages import (AgentReport, Command, ControlRequest, CostRow, DeadlineMissed, GlideRequest, GuidanceRequest, LandingPointMsg,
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
        The agent's vehicle is the only one flown (it plans without range reserve).
    turbulence : str
        The turbulence level the flight is forecast to meet (the scenario's), for the
        reach margin and the wind observer.
    forecast : WindProfile or None
        The forecast's wind by height (beyond the paper); ``None``: ``wind_speed`` along
        ``+x`` at every height.
    navigation : NavigationSpec or None
        The navigation sensor's error levels and latency (the scenario's ``[navigation]``;
        beyond the paper), for the state filter; ``None``: exact measurements.
    release_s : float
        Its vehicle's release time, s (beyond the paper; 0: at ``t_0``, the paper's): the
        model correction skips the release transient after it.
    start_s : float
        When the agent starts, s: its vehicle's release plus the opening phase (beyond
        the paper; 0: at ``t_0``, the paper's). Its first scheduled guidance re-plan comes
        then (after ``t_0``), and its first command is its reference's there.
    sonde : bool
        A dropsonde's profile may come from the coordinator in flight (the scenario's
        ``[wind.sonde]``; beyond the paper): with ``estimation.wind = own`` the agent keeps
        its samples to regress them about it.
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
    forecast: WindProfile | None = None
    navigation: object = None
    release_s: float = 0.0
    start_s: float = 0.0
    sonde: bool = False

    def __post_init__(self):
        try:
            Intensity.parse(self.turbulence)
        except ValueError as exc:
            raise ValueError(f"AgentSpec.turbulence: {exc}") from None


def _kin_state(x) -> np.ndarray:
    """The kinematic part ``(x, y, h, psi)`` of a measured 12-state."""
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
    """One parafoil's side of Algorithm 2: requests in, replies out.

    Parameters
    ----------
    spec : AgentSpec

    Attributes
    ----------
    model : KinematicModel
        The kinematic model in use (``km0`` corrected by eq. 26).
    ref : LandingSolution or None
        The reference being tracked.
    policy : GuidancePolicy
    correction : ModelCorrection
    observer : WindObserver
    nmpc : NMPCTracker
        This agent's tracker (its own warm start).
    meas : list of (float, (4,) ndarray)
        The measured ``(t, (x, y, h, psi))``, one per time.
    applied : dict
        Symmetric brake held from each control time (``round(t, 6)``).
    next_guidance : float
        The next scheduled guidance time, s.
    recorder : Recorder
        What the agent measured (:meth:`report`).
    """

    def __init__(self, spec: AgentSpec):
        self.spec = spec
        self.id = spec.agent
        s = spec.settings
        self.settings = s
        self.T = spec.control_period_s
        self.Tg = spec.guidance_period_s
        self.ref: LandingSolution | None = None
        self.center_ref: LandingSolution | None = None
        self.pricing = None
        self.point: tuple[float, float] | None = None
        self.u_sa: np.ndarray | None = None
        self._fallback: np.ndarray | None = None  # the shifted previous solution of the last NMPC solve
        self._probe: NMPCTracker | None = None  # the tracking solve beside an advisory's (its own warm start)
        self.meas: list[tuple[float, np.ndarray]] = []
        self.applied: dict[float, float] = {}
        # the first re-plan: one guidance period after t0, or when a later start comes
        self.next_guidance = spec.start_s if spec.start_s > 0 else self.Tg
        #: The agent has been asked for a command (:meth:`control`).
        self.controlling = False
        self.policy = GuidancePolicy(s, self.Tg, spec.alone, spec.turbulence)
        self.forecast = spec.forecast or WindProfile(speed=spec.wind_speed)
        #: The wind by height flown in: the forecast, or the forecast plus an estimated
        #: deviation (the coordinator's, or this agent's own with ``estimation.wind = own``).
        self.wind = EstimatedProfile(self.forecast)
        e = s.estimation
        self.own_wind = ProfileEstimator(e.prior_std_mps, e.layer_m, e.bin_m) if e.wind == "own" else None
        #: ``own``: the forecast plus the coordinator's table the own estimate is regressed
        #: about (a dropsonde's profile from a file; ``None``: the forecast alone), and the raw
        #: samples (``spec.sonde``), regressed again when it changes.
        self._own_base: EstimatedProfile | None = None
        self._own_samples: list[tuple[float, np.ndarray, float]] = []
        self._trim(spec)
        nav = spec.navigation
        self.nav_filter = None if nav is None or nav.exact or not e.state_filter else NavigationFilter(
            nav, self.T, math.hypot(self.km0.v_h, self.km0.v_d), e.position_process_m, e.attitude_process_deg)
        self.report_data = AgentReport(agent=self.id)
        self.recorder = self.report_data.recorder

    def _trim(self, spec: AgentSpec) -> None:
        """What follows from the glide trim ``spec.trim_brake``: the kinematic model
        (eq. 10), the solvers, the NMPC, the model correction and the wind observer."""
        self.spec = spec
        self.km0 = KinematicModel.from_trim(None, spec.wind_speed, spec.trim_brake, spec.turn_fraction)
        self.model = self.km0
        self.ocp, self.avoidance, proto = _toolkit(spec)
        self.nmpc = proto.fresh()
        if self.forecast.uniform:  # its wind, turned or not
            w = self.forecast.at(0.0)[0]
            self.km0 = dataclasses.replace(self.km0, w_x=float(w[0]), w_y=float(w[1]))
            self.model = self.km0
            self.nmpc.wind = np.array([w[0], w[1], 0.0])
        s = self.settings
        self.correction = ModelCorrection(s, self.km0, self.T, spec.trim_brake, spec.release_s)
        self.observer = WindObserver(s.nmpc, self.nmpc.wind, self.T, math.hypot(self.km0.v_h, self.km0.v_d),
                                     spec.turbulence, s.phases.observer_ceiling_m)
        if not self.wind.uniform and self.meas:  # a glide rebuilt in flight: start from the wind here
            self.nmpc.wind = self._local(self._height(self.meas[-1][1]))
            self.observer.known = self.nmpc.wind.copy()
            self.observer.estimate = self.nmpc.wind.copy()

    # ------------------------------------------------------------------ helpers
    def _state(self, t: float, x) -> np.ndarray:
        """The state flown on at ``t``: the measurement ``x``, or the state filter's
        estimate from it (:class:`~paraswarm.control.navfilter.NavigationFilter`)."""
        x = np.asarray(x, dtype=float)
        return x if self.nav_filter is None else self.nav_filter.update(float(t), x)

    def _observe(self, t: float, x) -> np.ndarray:
        """The kinematic measurement of ``x``, kept in :attr:`meas` when later than the last."""
        z = _kin_state(x)
        if not self.meas or t > self.meas[-1][0] + 1e-9:
            self.meas.append((float(t), z))
        return z

    def _height(self, z) -> float:
        """The measured height above the landing area, m."""
        return z[2] - self.spec.z_f

    def _take_wind(self, table) -> None:
        """Fly in the forecast plus the deviation ``table`` (rows ``(height, d_x, d_y)``)
        the coordinator sent; ``None`` keeps the profile in use."""
        if table is None:
            return
        self.wind = EstimatedProfile(self.forecast, table)
        if self.own_wind is None:
            return
        base = self._own_base
        if base is not None and base.table.shape == self.wind.table.shape and np.array_equal(base.table,
                                                                                            self.wind.table):
            return
        self._own_base = self.wind  # a new prior mean: the samples so far are regressed about it again
        e = self.settings.estimation
        self.own_wind = ProfileEstimator(e.prior_std_mps, e.layer_m, e.bin_m)
        for h, w, noise in self._own_samples:
            self.own_wind.add(self.id, h, w - self._own_prior(h), noise)

    def _own_prior(self, h: float) -> np.ndarray:
        """``own``: the prior mean wind ``(2,)`` at height ``h``: the forecast plus the
        coordinator's table when it sent one."""
        return (self.forecast if self._own_base is None else self._own_base).at(h)[0]

    def _own_profile(self, top_m: float) -> EstimatedProfile:
        """``own``: the wind by height of the own estimate (about the prior mean) up to ``top_m``."""
        tb = self.own_wind.table(top_m)
        if self._own_base is not None:
            tb[:, 1:] += self._own_base.deviation(tb[:, 0])
        return EstimatedProfile(self.forecast, tb)

    def _mean_below(self, height: float) -> np.ndarray:
        """The wind ``(2,)`` the profile in use averages below ``height`` (the drift of a
        constant sink to the ground), m/s."""
        return self.wind.mean_between(0.0, max(height, 0.0))

    def _planned(self, model: KinematicModel, height: float) -> KinematicModel:
        """``model`` in :meth:`_mean_below`; ``model`` itself in a uniform forecast."""
        if self.wind.uniform:
            return model
        w = self._mean_below(height)
        return dataclasses.replace(model, w_x=float(w[0]), w_y=float(w[1]))

    def _local(self, height: float) -> np.ndarray:
        """The wind ``(3,)`` the profile in use has at ``height``, m/s (no vertical)."""
        w = self.wind.at(max(height, 0.0))[0]
        return np.array([w[0], w[1], 0.0])

    def _problem(self, z, t: float, target, model: KinematicModel | None = None) -> LandingProblem:
        """Eq. 11 from the kinematic state ``z`` at ``t`` to ``target``, with ``model`` or
        the agent's model in the wind below the vehicle (:meth:`_planned`);
        in a wind that varies with height, its layers' deviations from their mean below
        the vehicle (:meth:`LandingProblem.with_profile`); with reach rows, the reach
        margin (:func:`~.guidance.reach_margin`, :meth:`LandingProblem.with_reach`)."""
        sp = self.spec
        height = self._height(z)
        if model is None:
            model = self._planned(self.model, height)
        problem = LandingProblem(x0=tuple(z), model=model, target=tuple(target), z_f=sp.z_f, psi_f=sp.psi_f,
                                 t0=float(t))
        if len(self.ocp.reach_nodes):
            sink = model.v_d + model.lambda_d
            problem = problem.with_reach(lambda h: self.policy.reach_margin(h, sink))
        if self.wind.uniform:
            return problem
        # The wind by height about its mean below: the plan meets each layer's wind.
        return problem.with_profile(self.wind.at, self._mean_below(height))

    def _msg(self, t, kind, sol, success, status, solve_time, iterations=0) -> TrajectoryMsg:
        return TrajectoryMsg(agent=self.id, t=float(t), kind=kind, solution=sol, success=bool(success),
                             status=status, solve_time_s=float(solve_time), iterations=int(iterations),
                             next_guidance_s=self.next_guidance)

    def _adopt(self, t: float, kind: str, sol: LandingSolution) -> None:
        self.ref = sol
        self.recorder.log("reference", float(t), kind=kind, trajectory=sol.trajectory)

    # ------------------------------------------------------------------ Algorithm 2, line 1
    def price(self, req: PriceRequest) -> CostRow:
        """Solve eq. 11 to the area centre and price every landing point (eq. 12-17)."""
        z = self._observe(req.t, req.x)
        self._take_wind(req.wind)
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
                resolved[k] = sol.objective if sol.success else np.nan  # the optimal value priced
                trajs.append(sol.trajectory)
            t_res = time.perf_counter() - t1
        return CostRow(agent=self.id, second_order=np.asarray(r2), first_order=np.asarray(r1), resolved=resolved,
                       reference_ok=ref.success, reference_time_s=t_ref,
                       pricing_time_s=pp.time_s if pp is not None else 0.0, resolve_time_s=t_res,
                       reference=ref.trajectory if ref.success else None, resolved_trajectories=trajs,
                       reference_stats=ref.stats())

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

    def glide(self, req: GlideRequest) -> TrajectoryMsg:
        """Fly another glide (beyond the paper; the coordinator's vertical separation):
        rebuild the model, NMPC, correction and observer about the trim at brake
        ``req.brake`` and plan from the last measured state to the landing point with
        it (eq. 11, the three nearest heading branches). A failed plan is reported; the
        glide is taken either way (the coordinator restores the old one if it keeps the
        old plan)."""
        if not 0.0 <= req.brake < 1.0:
            raise ValueError(f"glide: brake must lie in [0, 1), got {req.brake}")
        if self.point is None:
            raise ValueError("glide: no landing point assigned yet")
        self._trim(dataclasses.replace(self.spec, trim_brake=float(req.brake)))
        t, z = self.meas[-1]
        t0 = time.perf_counter()
        sol = self.ocp.solve_best_branch(self._problem(z, t, self.point))
        elapsed = time.perf_counter() - t0
        self._adopt(t, "glide", sol)
        self.u_sa = self.nmpc.control_reference([sol.trajectory.control(t)[0]])[0]
        return self._msg(t, "glide", sol, sol.success, sol.status, elapsed, sol.iterations)

    def impose(self, msg: TrajectoryMsg) -> TrajectoryMsg:
        """Take a reference computed elsewhere (the centralized baseline, eq. 8)."""
        self._adopt(msg.t, "imposed", msg.solution)
        return self._msg(msg.t, "imposed", msg.solution, True, "imposed", 0.0)

    # ------------------------------------------------------------------ lines 4 and 8
    def guidance(self, req: GuidanceRequest) -> TrajectoryMsg:
        """Correct the kinematic model (eq. 26, scheduled updates only) and re-plan from
        the measured state (eq. 11) with the policy's planning model.

        A scheduled update also sets the next guidance time (the phase is judged at the
        model's sink before the correction). A solve on the current heading branch that is
        no success (:attr:`LandingSolution.success`: IPOPT failed or the terminal
        conditions are missed) is retried cold, then, unless the better of the two is short
        of range (:meth:`LandingSolution.short_of_range`: the point lies beyond the glide on
        the shortest turn, which no longer turn changes), on the neighbouring branches
        (:meth:`LandingOCP.solve_branches`; ``landing.prune_branches``); the best
        converged plan is taken, even one that still misses (the closest approach the
        model has; ``success`` False and status ``Terminal_Miss`` in the reply), and only when none converged is the
        previous reference kept (``success`` False).
        """
        t = float(req.t)
        z = self._observe(t, self._state(t, req.x))
        height = self._height(z)
        self._take_wind(req.wind)
        if self.own_wind is not None and self.own_wind.samples:
            self.wind = self._own_profile(height + 100.0)
        sink = self.model.v_d + self.model.lambda_d
        low = self.policy.terminal(height, sink)
        if req.scheduled:  # eq. 26 belongs to the guidance period (its filter's memory is in periods)
            self.next_guidance = self.policy.next_guidance_time(t, low)
            self._correct(z)
        t0 = time.perf_counter()
        plan_model = self.policy.planning_model(self._planned(self.model, height), height, low,
                                                self._planning_wind(height, sink))
        rs = self.ref.trajectory.state(t)[0]
        branch = self.ref.psi_target + 2 * math.pi * round((z[3] - rs[3]) / (2 * math.pi))
        problem = self._problem(z, t, self.point, plan_model)
        new = self.ocp.solve(problem, warm=self.ocp.shifted_guess(self.ref, problem, branch), psi_target=branch)
        if not new.success:  # the shifted plan can be a poor start after a large deviation
            cold = self.ocp.solve(problem, psi_target=branch)
            new = cold if cold.rank > new.rank else new
            land = self.ocp.settings
            if not (land.prune_branches and new.short_of_range(land.terminal_tolerance_m)):  # no longer turn adds range
                new = self.ocp.solve_branches(problem, new)
        elapsed = time.perf_counter() - t0
        self.recorder.log("guidance", t, solve_time_s=elapsed, success=bool(new.converged),
                          scheduled=bool(req.scheduled))
        if new.converged:
            self._adopt(t, "guidance", new)
        return self._msg(t, "guidance", self.ref, new.success, new.status, elapsed, new.iterations)

    def _planning_wind(self, height: float, sink: float):
        """The policy's planning wind (:meth:`GuidancePolicy.planning_wind`) from the
        observer's estimate (none before its first) at ``height`` (m above the landing
        area) and ``sink`` (m/s)."""
        obs = self.observer
        base = None if self.wind.uniform else self._mean_below(height)
        return self.policy.planning_wind(height, sink, obs.known, obs.estimate if obs.updates else None,
                                         obs.gust_times(height), base)

    def _correct(self, z) -> None:
        """Eq. 26 (:meth:`ModelCorrection.correct`); the corrected model replaces the one
        in use and is recorded."""
        wind = None if self.wind.uniform else self._local(self._height(z))  # the window just flown
        step = self.correction.correct(self.model, self.meas, self._height(z), self.applied, wind)
        if step is None:
            return
        self.model = step.model
        self.recorder.log("correction", step.t, solve_time_s=step.solve_time_s, lambda_h=step.lambda_h,
                          lambda_d=step.lambda_d)

    # ------------------------------------------------------------------ line 6
    def replan(self, req: ReplanRequest) -> TrajectoryMsg:
        """Re-solve the current problem with the others frozen (eq. 25); a failure keeps
        the current reference."""
        sol, elapsed, iters = self.avoidance.solve(self.ref, list(req.frozen), req.d_s, req.soft_m)
        self.recorder.log("replan", float(req.t), solve_time_s=elapsed, success=bool(sol.success))
        if sol.success:
            self._adopt(req.t, "replan", sol)
        return self._msg(req.t, "replan", self.ref, sol.success, sol.status, elapsed, iters)

    # ------------------------------------------------------------------ lines 10-11
    def control(self, req: ControlRequest) -> Command:
        """Record the measurement, update the wind observer, predict ``x(t + T)`` under
        the command in force and solve the NMPC (eq. 31) for the command applied at
        ``t + T``.

        The command in force over ``[t, t + T]`` is the one returned at the previous
        period (the paper's timing); a failed or late solve applies the shifted previous
        solution (the tracker's own fallback) and is recorded.
        """
        T, N = self.T, self.settings.nmpc.horizon
        t = float(req.t)
        x = self._state(t, req.x)
        z = self._observe(t, x)
        ref = self.ref
        if not self.controlling and self.spec.start_s > 0:
            # starting after t0 (beyond the paper): the vehicle flew the trim command until now,
            # and the command from now is the reference's here, as at t0
            self.u_sa = self.nmpc.control_reference([ref.trajectory.control(t)[0]])[0]
        self.controlling = True
        rs = ref.trajectory.state(t)[0]
        cross = -(z[0] - rs[0]) * math.sin(rs[3]) + (z[1] - rs[1]) * math.cos(rs[3])
        self.recorder.log("tracking", t, cross_track_m=float(cross), altitude_m=float(z[2] - rs[2]))
        u_now = self.u_sa
        if not self.wind.uniform:  # the NMPC and its observer start from the profile's wind here
            h = self._height(z)
            self.nmpc.wind = self.observer.known = self._local(h)
            if not self.observer.updates:  # the observer starts from the profile's wind here
                self.observer.estimate = self.observer.known.copy()
            sink = self.model.v_d + self.model.lambda_d  # the horizon's intervals at their heights
            hs = np.maximum(h - sink * T * (1.5 + np.arange(N)), 0.0)
            self.nmpc.known_winds = np.vstack([self.wind.at(hs).T, np.zeros(N)])
        fc = self._observe_wind(t, x, u_now, z)
        x_pred = self.nmpc.predict(x, u_now, None if fc is None else fc.wind)
        t_ref = self.policy.reference_time(ref, t + T, x_pred[2])
        times = t_ref + T * np.arange(1, N + 1)
        nb = None
        if req.neighbour_paths is not None and len(req.neighbour_paths):
            nb = np.asarray(req.neighbour_paths, dtype=float).reshape(-1, N, 3)
        elif req.neighbours is not None and len(req.neighbours):
            q = np.asarray(req.neighbours, dtype=float).reshape(-1, 6)
            lead = T * np.arange(2, N + 2)  # the horizon's times t + T + l T, from the measurement at t
            nb = q[:, None, :3] + lead[None, :, None] * q[:, None, 3:]
        fallback = self.nmpc.fallback()
        gust, tau = (None, None) if fc is None else (fc.gust, fc.tau_s)
        adv = req.advisory
        tracking = None
        if adv is not None:  # a separation advisory overrides the landing tracking (beyond the paper)
            res = self.nmpc.solve_advisory(x_pred, adv.u, adv.threats, adv.required, self.settings.assurance,
                                           gust=gust, gust_tau_s=tau)
            # what tracking would fly from here (its own warm start): the advisory's end is judged on it
            if self._probe is None:
                self._probe = self.nmpc.fresh()
            tracking = self._probe.solve(x_pred, self.policy.reference_states(ref, times),
                                         ref.trajectory.control(t_ref + T * np.arange(N)), neighbours=nb,
                                         landing=(*self.point, self.spec.z_f), gust=gust, gust_tau_s=tau,
                                         positions=True)
        else:
            self._probe = None
            res = self.nmpc.solve(x_pred, self.policy.reference_states(ref, times),
                                  ref.trajectory.control(t_ref + T * np.arange(N)), neighbours=nb,
                                  landing=(*self.point, self.spec.z_f), gust=gust, gust_tau_s=tau,
                                  positions=self.settings.assurance.enabled)
        self.applied[round(t, 6)] = float(u_now[0])
        late = res.solve_time_s > T
        self.recorder.log("nmpc", t, solve_time_s=res.solve_time_s, success=bool(res.success), late=bool(late))
        # A solve merely slow on this machine is used, so that a seed's flight does not
        # depend on the machine's load; one whose command reaches the vehicle after its
        # slot is replaced by the shifted previous solution (:meth:`overrun`).
        self.u_sa, self._fallback = res.u[0], fallback
        intent = track = None
        if self.settings.assurance.enabled and res.positions is not None:
            intent = self._intent(res.positions, t_ref, adv is not None)
            track = intent if tracking is None or tracking.positions is None else \
                self._intent(tracking.positions, t_ref, False)
        return Command(agent=self.id, t_apply=t, u_lr=controls_sa_to_lr(u_now), solve_time_s=res.solve_time_s,
                       success=res.success, late=late, wind_sample=self._wind_sample(z), intent=intent,
                       tracking_intent=track, u_next=np.asarray(res.u[0], float).copy())

    def _intent(self, horizon, t_ref: float, advised: bool) -> np.ndarray:
        """The predicted positions ``(M, 3)`` broadcast with a command (the separation
        assurance's intent; beyond the paper): the NMPC's horizon ``horizon`` (N, 3), then
        to ``assurance.lookahead_s`` along the reference offset by the horizon's last
        departure from it, or, under an advisory, straight on at the horizon's last
        velocity."""
        T, N = self.T, len(horizon)
        M = max(int(round(self.settings.assurance.lookahead_s / T)), N + 1)
        extra = np.arange(1, M - N + 1)
        if advised or self.ref is None:
            v = (horizon[-1] - horizon[-2]) / T if N > 1 else np.zeros(3)
            tail = horizon[-1] + (extra * T)[:, None] * v
        else:
            ref = self.policy.reference_states(self.ref, t_ref + T * np.arange(N, M + 1))[:, :3]
            tail = ref[1:] + (horizon[-1] - ref[0])
        return np.vstack([horizon, tail])

    def overrun(self, msg: DeadlineMissed) -> None:
        """The command solved at ``msg.t`` (the last :meth:`control`) came after its slot:
        the shifted previous solution it would have replaced flies, and the solve is
        recorded late (beyond the paper)."""
        self.u_sa = self._fallback
        self.recorder.amend("nmpc", late=True)

    def _wind_sample(self, z):
        """The observer's latest estimate as a sample of the wind by height ``(height m,
        w_x, w_y, noise std m/s)`` (``estimation.wind`` own or shared; else ``None``);
        ``own`` also pools it in this agent's estimator."""
        e = self.settings.estimation
        if e.wind not in ("own", "shared") or not self.observer.updates or self.observer.last is None:
            return None
        h = self._height(z)
        w = self.observer.estimate
        noise = math.hypot(float(np.asarray(intensities(max(h, 0.0), self.spec.turbulence)[0])), e.model_std_mps)
        if self.own_wind is not None:
            self._own_sample(h, w, noise)
        return (float(h), float(w[0]), float(w[1]), float(noise))

    def _own_sample(self, h: float, w, noise: float) -> None:
        """``own``: pool a sample of the wind ``w`` at height ``h`` in this agent's estimator,
        as its deviation from the prior mean (:meth:`_own_prior`)."""
        self.own_wind.add(self.id, h, np.asarray(w[:2], dtype=float) - self._own_prior(h), noise)
        if self.spec.sonde:  # kept to be regressed again about a table that comes
            self._own_samples.append((float(h), np.array(w[:2], dtype=float), float(noise)))

    def _observe_wind(self, t: float, x, u_now, z) -> WindForecast | None:
        """Update the wind observer with the measurement ``x`` at ``t`` and the command
        ``u_now`` held from it (:meth:`WindObserver.update`, recording a new estimate),
        and return its forecast at the measured height (:meth:`WindObserver.forecast`)."""
        est = self.observer.update(t, x, u_now, self.nmpc.explained_wind)
        if est is not None:
            self.recorder.log("wind", t, w_x=float(est[0]), w_y=float(est[1]), w_z=float(est[2]))
        return self.observer.forecast(self._height(z))

    def report(self, _msg=None) -> AgentReport:
        """Everything this agent measured (its recorder)."""
        return self.report_data

"""The coordinated closed loop at two rates (Algorithms 1-2 and Section IV of the seed).

At ``t_0`` every agent prices the landing points from one solve, the coordinator
allocates them, collects the trajectories, detects conflicts and runs the sequential
replanning (or the centralized baseline). Then, on the control clock ``T_track``:

- every guidance period (0.1 Hz; every ``terminal_period_s`` below
  ``terminal_altitude_m``) the due agents correct their kinematic model and re-plan
  from their measured state, and the coordinator detects conflicts among the airborne
  and has those re-planned now re-solve with the others frozen;
- every control period each airborne agent receives its measured state and returns
  the command for the period (NMPC, eq. 27-31);
- the truth simulator flies every vehicle (own dispersed coefficients, own Dryden
  turbulence) for one period; a landed parafoil leaves the loop;

until all have landed. Ctrl-C ends the loop where it is: the result is marked
incomplete and holds everything so far.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..codegen import build_time_s
from ..coordination.agent import AgentSettings, AgentSpec
from ..coordination.coordinator import Coordinator, InitialPlan, RoundRecord
from ..coordination.events import EventLog
from ..coordination.messages import AgentReport, ControlRequest
from ..coordination.transport import make_transport
from ..models.sixdof import ground_velocity
from ..planning.replanning import ReplanSettings
from ..sim.simulator import TruthSimulator
from ..wind.field import WindField, check_band

__all__ = ["INITIAL_METHODS", "PROXIMITY_RULES", "RunResult", "RunSettings", "fly", "flight_separation"]

#: Rules of the proximity trigger (:attr:`RunSettings.proximity_rule`).
PROXIMITY_RULES = ("distance", "plan")

#: Methods of the initial collision-free plan.
INITIAL_METHODS = ("sequential", "centralized", "centralized-aligned")


@dataclass(frozen=True)
class RunSettings:
    """Settings of a coordinated run.

    Attributes
    ----------
    agent : AgentSettings
        Every agent's guidance and control.
    replan : ReplanSettings, optional
        Sequential replanning (``d_s`` defaults to the scenario's safety distance).
    replanning : bool
        False: detect conflicts and report them, never replan (the paper's Fig. 14).
    method : str
        The initial collision-free plan, one of :data:`INITIAL_METHODS` (the loop's
        rounds always replan sequentially).
    compare_centralized : bool
        Also solve the centralized baseline at ``t_0`` for the comparison (Table 3).
    centralized_max_time_s : float
        IPOPT's time limit for the centralized baseline, s.
    verify_pricing : bool
        Agents also re-solve every landing point at ``t_0`` (the pricing figures; timed
        apart from the pricing).
    separation_buffer_m : float
        The planning buffer over ``d_s`` when ``replan`` is not given
        (:attr:`ReplanSettings.buffer_m`), m.
    proximity_horizon_s : float
        Every control period the coordinator extrapolates each airborne pair's measured
        relative motion this far ahead; a pair that would come within ``d_s +
        buffer`` re-plans at once, off its schedule, with the replanning that follows
        (at most once per ``proximity_cooldown_s`` per agent; 0 disables; beyond the
        paper, whose gusts are otherwise met only at the next 0.1 Hz round).
    proximity_cooldown_s : float
        Least time between two proximity-triggered re-plans of one agent, s.
    proximity_start_s : float
        No proximity-triggered re-plans before this time, s: the release transient,
        where each vehicle settles from its release state into its glide and a
        straight extrapolation of its measured velocity says little (the t_0 plan has
        just been made collision-free, and the first regular round comes at one
        guidance period). On seed 2 of the paper scenario 20 of 69 eq. 25 solves come
        in the first 5 s, all for pairs 60-70 m apart on their plans (inside the
        buffer, outside d_s); 10 s would save them (real-time factor mean 13.2 -> 14.0
        on 10 seeds), but seed 3 then flew a pair within d_s (30 m) and landed one
        161 m off: the default keeps the trigger from the start.
    proximity_distance_m : float, optional
        The distance (m) whose predicted crossing triggers a proximity re-plan; default
        ``d_s + buffer`` (the distance the replanning demands). ``d_s + 10`` with the
        per-obstacle buffer slack (``LandingSettings.avoidance_buffer_slack``) landed
        the held-out seeds 11-20 better (``bench/paper.py --proximity-distance 60
        --buffer-slack obstacle``: 9.49 m mean, worst 35.15 m) but flew a pair at 34 m
        there (seed 12).
    proximity_rule : str
        Which predicted closings trigger a proximity re-plan. ``"distance"``: every pair
        predicted within ``proximity_distance_m``. ``"plan"`` (default): of those, only a
        pair predicted closer than its current plans bring it over the same look-ahead
        by ``proximity_plan_margin_m``, or within ``d_s + proximity_floor_m``, or whose
        plans themselves come within ``d_s + proximity_floor_m`` (a shortfall eq. 25
        left): a pair is re-planned when it strays toward the other from what its plans
        priced, not every second while the straight extrapolation of its measured motion
        (a curving plan's chord) cuts the buffer, and not while the plans themselves
        keep it inside the buffer. Each such re-plan re-solves eq. 11 and eq. 25 off schedule, and each
        costs detours. ``python bench/paper.py --seeds 20 [--proximity-rule distance]``
        (the seeds the rule was chosen on): mean landing error 8.09 m, per-seed max
        19.20 m on average, worst 57.78 m, worst separation 52.86 m (0 of 20 within
        d_s), against 9.60 / 27.77 / 117.89 m and 52.86 m with ``"distance"``; new seeds
        21-30, never used for a choice: 13.13 / 37.01 / 149.72 m against 12.99 / 39.29 /
        157.77 m (the same within noise), 2 runs of 10 within d_s with either rule, 1
        eq. 25 failure against 10, real-time factor min 6.8 against 3.0.
    proximity_plan_margin_m, proximity_floor_m : float
        The two thresholds of the ``"plan"`` rule, m.
    replan_floor_m : float
        Below this altitude an agent no longer re-solves for separation (it stays a
        frozen obstacle for the others): its last seconds belong to the landing, and
        the landing points are spread at least ``d_s`` apart.
    neighbour_radius_m : float
        Every control period each agent receives the measured positions and velocities
        of the others within this distance, m, for its NMPC's separation term
        (:attr:`~paraswarm.control.nmpc.NMPCSettings.q_separation`; 0: none).
    jobs : int
        1: agents in this process; K > 1: K worker processes; 0: one worker per agent.
    only : tuple of int, optional
        Fly only these agents (0-based; all are priced and allocated).
    turbulence_band_m : (float, float)
        The truth simulator's turbulence blows only between these heights (m above
        the landing area, ``low <= h < high``; :class:`~paraswarm.wind.field.WindField`):
        a diagnostic of where the landing error is made (``bench/error_budget.py``;
        the run's events say so, ``turbulence_band``). Default: every height.
    """

    agent: AgentSettings = field(default_factory=AgentSettings)
    replan: ReplanSettings | None = None
    replanning: bool = True
    method: str = "sequential"
    compare_centralized: bool = False
    centralized_max_time_s: float = 120.0
    verify_pricing: bool = False
    separation_buffer_m: float = 20.0
    proximity_horizon_s: float = 10.0
    proximity_cooldown_s: float = 1.0
    proximity_start_s: float = 0.0
    proximity_distance_m: float | None = None
    proximity_rule: str = "plan"
    proximity_plan_margin_m: float = 10.0
    proximity_floor_m: float = 5.0
    replan_floor_m: float = 150.0
    neighbour_radius_m: float = 400.0
    jobs: int = 1
    only: tuple[int, ...] | None = None
    turbulence_band_m: tuple[float, float] = (0.0, float("inf"))

    def __post_init__(self):
        if self.method not in INITIAL_METHODS:
            raise ValueError(f"RunSettings.method must be one of {', '.join(INITIAL_METHODS)}; got {self.method!r}")
        if self.jobs < 0:
            raise ValueError(f"RunSettings.jobs must be >= 0 (0: one worker per agent), got {self.jobs}")
        if self.proximity_cooldown_s < 0:
            raise ValueError(f"RunSettings.proximity_cooldown_s must be >= 0 (s), got {self.proximity_cooldown_s}")
        if self.proximity_start_s < 0:
            raise ValueError(f"RunSettings.proximity_start_s must be >= 0 (s), got {self.proximity_start_s}")
        if self.proximity_distance_m is not None and not self.proximity_distance_m > 0:
            raise ValueError("RunSettings.proximity_distance_m must be positive (m) or None (d_s + buffer), "
                             f"got {self.proximity_distance_m}")
        if self.neighbour_radius_m < 0:
            raise ValueError(f"RunSettings.neighbour_radius_m must be >= 0 (m; 0: none), got {self.neighbour_radius_m}")
        check_band(self.turbulence_band_m, "RunSettings.turbulence_band_m")
        if self.proximity_rule not in PROXIMITY_RULES:
            raise ValueError(f"RunSettings.proximity_rule must be one of {', '.join(PROXIMITY_RULES)}; "
                             f"got {self.proximity_rule!r}")
        for name in ("proximity_plan_margin_m", "proximity_floor_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"RunSettings.{name} must be >= 0 (m), got {getattr(self, name)}")


@dataclass
class RunResult:
    """Result of :func:`fly` (plain data; agent ids 0-based)."""

    scenario: str
    seed: int
    n: int
    flown: list[int]
    landing_points: np.ndarray
    plan: InitialPlan | None
    reports: list[AgentReport]
    rounds: list[RoundRecord]
    events: list[dict]
    sim: TruthSimulator
    d_s: float
    transport: str
    workers: int
    setup_time_s: float
    wall_time_s: float
    complete: bool = True
    codegen_build_s: float = 0.0  # C generated and compiled in this process (cache misses), part of wall_time_s

    @property
    def assignment(self) -> list[int]:
        return self.plan.assignment if self.plan is not None else []

    @property
    def touchdown(self) -> np.ndarray:
        """(F, 2) touchdown positions of the flown agents (NaN if not landed)."""
        return self.sim.touchdown_state[:, :2].copy()

    @property
    def touchdown_time_s(self) -> np.ndarray:
        return self.sim.touchdown_time.copy()

    @property
    def assigned_points(self) -> np.ndarray:
        return np.array([self.landing_points[self.assignment[a]] for a in self.flown]).reshape(-1, 2)

    @property
    def landing_error_m(self) -> np.ndarray:
        """Distance of each flown agent's touchdown to its assigned point, m."""
        return np.hypot(*(self.touchdown - self.assigned_points).T)


def flight_separation(sim: TruthSimulator, dt: float = 0.1):
    """Pairwise 3-D distances of the flown vehicles on the ``dt`` clock, airborne pairs only.

    Returns ``(t (K,), pairs, distance (P, K))`` with NaN where a pair is not both
    airborne (the simulator samples every wind window; ``dt`` must be a multiple).
    """
    t, x, _, _ = sim.log.arrays()
    if len(t) == 0:
        return np.zeros(0), [], np.zeros((0, 0))
    step = max(1, int(round(dt / max(sim.config.wind_dt, 1e-12))))
    t, pos = t[::step], x[::step, :, :3]
    n = pos.shape[1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    d = np.array([np.linalg.norm(pos[:, i] - pos[:, j], axis=1) for i, j in pairs]).reshape(len(pairs), len(t))
    return t, pairs, d


def fly(sc, seed: int | None = None, settings: RunSettings | None = None, progress=None,
        events_path=None) -> RunResult:
    """Fly scenario ``sc`` through the coordinated closed loop.

    Parameters
    ----------
    sc : Scenario
    seed : int, optional
        The run's seed (dispersion and turbulence); default the scenario's.
    settings : RunSettings, optional
    progress : callable, optional
        ``progress(t, airborne, info)`` after each control period (``info``: the last
        solve times ``nmpc_max_s`` / ``guidance_max_s`` and ``altitude_m`` per airborne
        agent).
    events_path : path, optional
        ``events.jsonl``, written as the run goes.
    """
    wall0 = time.perf_counter()
    build0 = build_time_s()
    settings = settings or RunSettings()
    seed = sc.seed if seed is None else int(seed)
    n = sc.n
    flown = list(range(n)) if settings.only is None else sorted(set(settings.only))
    for a in flown:
        if not 0 <= a < n:
            raise ValueError(f"parafoil {a + 1} is outside 1..{n}")
    T = 1.0 / sc.rates.control_hz
    Tg = settings.agent.guidance_period_s or 1.0 / sc.rates.guidance_hz
    replan = settings.replan or ReplanSettings(d_s=sc.landing.safety_distance, buffer_m=settings.separation_buffer_m,
                                               request_margin_m=2.0)
    specs = [AgentSpec(agent=i, settings=settings.agent, wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                       turn_fraction=sc.vehicle.turn_fraction, center=tuple(sc.landing.center),
                       z_f=sc.landing.altitude, psi_f=sc.landing.heading, control_period_s=T,
                       guidance_period_s=Tg, safety_distance=sc.landing.safety_distance, alone=len(flown) == 1,
                       turbulence=str(sc.wind.turbulence), aero_dispersion=sc.vehicle.aero_dispersion)
             for i in range(n)]
    events = EventLog(events_path)
    x_all = sc.initial_states()
    params = sc.vehicle_params(seed)
    wind = WindField(sc.wind.speed, sc.wind.turbulence, len(flown), seed=seed, ids=flown,
                     turbulence_band_m=settings.turbulence_band_m)
    sim = TruthSimulator([params[a] for a in flown], x_all[flown], wind, sc.sim_config())
    if wind.banded:  # a diagnostic run: say so in its record
        lo, hi = wind.band
        events.emit("turbulence_band", 0.0, low_m=lo, high_m=hi if np.isfinite(hi) else None)
    transport = make_transport(specs, settings.jobs)
    setup = time.perf_counter() - wall0
    coord = Coordinator(transport, sc.landing.points_array(), replan, events, settings.agent.landing)
    plan, reports, complete = None, [], True
    try:
        plan = coord.initial_plan(0.0, {i: x_all[i] for i in range(n)}, settings.method, settings.replanning,
                                  settings.verify_pricing, settings.compare_centralized,
                                  settings.centralized_max_time_s)
        _loop(sc, sim, coord, transport, flown, T, events, settings, progress)
    except KeyboardInterrupt:
        complete = False
        events.emit("interrupted", sim.t)
    finally:
        try:  # the agents' records, also of an interrupted run
            reports = transport.map([(a, "report", None) for a in range(n)])
        finally:
            transport.close()
            events.close()
    return RunResult(scenario=sc.name, seed=seed, n=n, flown=flown, landing_points=sc.landing.points_array(),
                     plan=plan, reports=reports, rounds=coord.rounds, events=events.events, sim=sim,
                     d_s=replan.d_s, transport=getattr(transport, "name", type(transport).__name__),
                     workers=transport.workers, setup_time_s=setup, wall_time_s=time.perf_counter() - wall0,
                     complete=complete, codegen_build_s=build_time_s() - build0)


def _loop(sc, sim, coord: Coordinator, transport, flown, T, events: EventLog, settings: RunSettings,
          progress) -> None:
    """The two-rate loop until every flown vehicle has landed."""
    z_f = sc.landing.altitude
    t = 0.0
    last_extra: dict[int, float] = {}
    cooldown = settings.proximity_cooldown_s
    while sim.airborne.any():
        idx = np.flatnonzero(sim.airborne)
        airborne = [flown[k] for k in idx]
        states = {flown[k]: sim.x[k].copy() for k in idx}
        above = [a for a in airborne if states[a][2] > z_f + 1.0]
        pos, vel = sim.x[idx, :3], ground_velocity(sim.x[idx])  # measured, for the separation checks
        due = coord.due(t, above) if t > 0 else []
        extra = []
        if t >= settings.proximity_start_s - 1e-9 and t > 0 and settings.replanning and \
                settings.proximity_horizon_s > 0 and len(above) > 1:
            d_prox = settings.proximity_distance_m or coord.replan.d_plan
            pairs = _closing(pos, vel, idx, flown, settings.proximity_horizon_s, d_prox)
            if settings.proximity_rule == "plan":
                pairs = _strayed(pairs, coord.trajs, t, settings.proximity_horizon_s, coord.replan.d_s,
                                 settings.proximity_plan_margin_m, settings.proximity_floor_m)
            for a in sorted({a for p in pairs for a in p[:2]}):
                eligible = a in above and a not in due and states[a][2] - z_f >= settings.replan_floor_m
                if eligible and t - last_extra.get(a, -np.inf) >= cooldown - 1e-9:
                    extra.append(a)
                    last_extra[a] = t
            if extra:
                events.emit("proximity", t, agents=[a + 1 for a in extra], horizon_s=settings.proximity_horizon_s)
        info = {}
        if due or extra:
            low = {a for a in airborne if states[a][2] - z_f < settings.replan_floor_m}
            rec = coord.guidance_round(t, states, due, airborne, settings.replanning, extra, frozen=low)
            info["guidance_max_s"] = rec.guidance_max_s
        near = _neighbours(pos, vel, idx, flown, settings.neighbour_radius_m)
        cmds = transport.map([(a, "control", ControlRequest(t=t, x=states[a], neighbours=near.get(a)))
                              for a in airborne])
        U = sim.u.copy()
        for k, c in zip(idx, cmds):
            U[k] = c.u_lr
            if c.late:
                events.emit("late_solve", t, agent=c.agent + 1, solve="nmpc", solve_time_s=c.solve_time_s,
                            slot_s=T)
            if not c.success:
                events.emit("solver_failure", t, agent=c.agent + 1, solve="nmpc",
                            fallback="shifted previous solution applied")
        info["nmpc_max_s"] = max((c.solve_time_s for c in cmds), default=0.0)
        sim.advance(T, U)
        for k in idx[~sim.airborne[idx]]:  # landed during this period
            a = flown[k]
            pt = coord.points[coord.assignment[a]]
            td = sim.touchdown_state[k]
            events.emit("touchdown", float(sim.touchdown_time[k]), agent=a + 1, x=float(td[0]), y=float(td[1]),
                        landing_error_m=float(np.hypot(td[0] - pt[0], td[1] - pt[1])))
        t += T
        if progress is not None:
            info["altitude_m"] = {flown[k]: float(sim.x[k, 2]) for k in np.flatnonzero(sim.airborne)}
            progress(t, int(sim.airborne.sum()), info)


def _neighbours(pos, vel, idx, flown, radius: float) -> dict:
    """Per airborne agent (measured positions ``pos`` and ground velocities ``vel`` of the
    vehicles ``idx``), the others within ``radius`` (m): (K, 6) positions and velocities
    (the NMPC's separation term); agents with none are absent."""
    if radius <= 0 or len(idx) < 2:
        return {}
    q = np.hstack([pos, vel])
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    out = {}
    for k in range(len(idx)):
        near = np.flatnonzero((d[k] < radius) & (np.arange(len(idx)) != k))
        if near.size:
            out[flown[idx[k]]] = q[near]
    return out


def _closing(pos, vel, idx, flown, horizon: float, d: float) -> list[tuple[int, int, float]]:
    """Pairs ``(a, b, d_min)`` (agent ids, ``a < b``) whose measured relative motion
    (positions ``pos``, ground velocities ``vel`` of the vehicles ``idx``), extrapolated
    straight for ``horizon`` s, comes within ``d``; ``d_min`` the closest, m."""
    dp = pos[:, None, :] - pos[None, :, :]
    dv = vel[:, None, :] - vel[None, :, :]
    vv = np.maximum(np.sum(dv * dv, axis=2), 1e-12)
    tau = np.clip(-np.sum(dp * dv, axis=2) / vv, 0.0, horizon)
    dmin = np.linalg.norm(dp + dv * tau[..., None], axis=2)
    i, j = np.nonzero(np.triu(dmin < d, 1))
    return [(flown[idx[a]], flown[idx[b]], float(dmin[a, b])) for a, b in zip(i, j)]


def _planned_min(trajs, a: int, b: int, t: float, horizon: float, samples: int = 21) -> float:
    """The least 3-D distance of agents ``a`` and ``b`` on their current plans over
    ``[t, t + horizon]``, m (each plan held at its end after touchdown); ``inf`` when a
    plan is missing or not finite (the rule then falls back to the distance alone)."""
    if a not in trajs or b not in trajs:
        return np.inf
    ts = t + np.linspace(0.0, horizon, samples)
    d = float(np.min(np.linalg.norm(trajs[a].state(ts)[:, :3] - trajs[b].state(ts)[:, :3], axis=1)))
    return d if np.isfinite(d) else np.inf


def _strayed(pairs, trajs, t: float, horizon: float, d_s: float, margin: float, floor: float):
    """The ``"plan"`` proximity rule (:attr:`RunSettings.proximity_rule`): of the closing
    ``pairs`` ``(a, b, d_min)``, those predicted within ``d_s + floor``, or whose plans
    themselves come within ``d_s + floor`` over the look-ahead (an eq. 25 shortfall),
    or predicted closer by ``margin`` than their plans bring them."""
    out = []
    for a, b, dm in pairs:
        if dm < d_s + floor:  # the plans need not be looked at
            out.append((a, b, dm))
            continue
        planned = _planned_min(trajs, a, b, t, horizon)
        if planned < d_s + floor or dm < planned - margin:
            out.append((a, b, dm))
    return out

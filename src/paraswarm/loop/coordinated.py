"""The coordinated closed loop at two rates (Algorithms 1-2 and Section IV of the seed).

At ``t_0`` every agent prices the landing points from one solve, the coordinator
allocates them, collects the trajectories, detects conflicts and runs the sequential
replanning (or the centralized baseline). Then, on the control clock ``T_track``:

- every guidance period (0.1 Hz; every ``terminal_period_s`` below
  ``phases.terminal_m``) the due agents correct their kinematic model and re-plan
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

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..codegen import build_time_s
from ..coordination.agent import AgentSpec
from ..coordination.coordinator import Coordinator, InitialPlan, RoundRecord
from ..coordination.events import EventLog
from ..coordination.messages import AgentReport, ControlRequest
from ..coordination.proximity import ProximityPolicy
from ..coordination.sensing import WindSensing
from ..coordination.transport import AgentError, make_transport
from ..coordination.declarations import SteeringMonitor, declare_silent_or_departed, declare_steering
from .faults import FaultInjector, FaultyLink
from .navigation import Navigation
from ..models.params import ParafoilParams
from ..models.sixdof import ground_velocity, state_index
from ..settings import INITIAL_METHODS, PROXIMITY_RULES, RunSettings, Settings
from ..sim.simulator import TruthSimulator
from ..sim.vehicle_faults import VehicleFaults
from ..wind.field import WindField

__all__ = ["INITIAL_METHODS", "PROXIMITY_RULES", "RunResult", "RunSettings", "agent_specs", "coordinator", "fly",
           "flight_separation", "plan_initial"]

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
    faults: tuple = ()  # the scenario's FaultSpec
    noncooperative: dict = dataclasses.field(default_factory=dict)  # agent -> declared at, s
    fault_counts: dict = dataclasses.field(default_factory=dict)  # rejected_messages, lost_messages
    wind_profiles: list = dataclasses.field(default_factory=list)  # (t, (K, 3) table) sent (WindSensing.snapshots)

    @property
    def unhealthy(self) -> set[int]:
        """Agents hit by a vehicle fault (``agent-off``, ``controls-stuck``, ``canopy``)."""
        return {f.agent for f in self.faults if f.unhealthy and f.agent is not None}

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


def fly(sc, seed: int | None = None, settings: Settings | None = None, *, only=None, progress=None,
        events_path=None) -> RunResult:
    """Fly scenario ``sc`` through the coordinated closed loop.

    Parameters
    ----------
    sc : Scenario
    seed : int, optional
        The run's seed (dispersion and turbulence); default the scenario's.
    settings : Settings, optional
        The settings tree (default: the defaults).
    only : sequence of int, optional
        Fly only these agents (0-based; all are priced and allocated).
    progress : callable, optional
        ``progress(t, airborne, info)`` after each control period (``info``: the last
        solve times ``nmpc_max_s`` / ``guidance_max_s`` and ``altitude_m`` per airborne
        agent).
    events_path : path, optional
        ``events.jsonl``, written as the run goes.
    """
    wall0 = time.perf_counter()
    build0 = build_time_s()
    tree = settings or Settings()
    settings = tree.run
    seed = sc.seed if seed is None else int(seed)
    n = sc.n
    flown = list(range(n)) if only is None else sorted(set(only))
    for a in flown:
        if not 0 <= a < n:
            raise ValueError(f"parafoil {a + 1} is outside 1..{n}")
    T = 1.0 / sc.rates.control_hz
    specs = agent_specs(sc, tree, alone=len(flown) == 1)
    events = EventLog(events_path)
    x_all = sc.initial_states()
    params = sc.vehicle_params(seed)
    wind = WindField(sc.wind.speed, sc.wind.turbulence, len(flown), seed=seed, ids=flown,
                     turbulence_band_m=settings.turbulence_band_m, field=sc.wind.turbulence_field,
                     forecast_error=sc.wind.forecast_error, profile=sc.wind.forecast)
    sim = TruthSimulator([params[a] for a in flown], x_all[flown], wind, sc.sim_config(tree.sim),
                         faults=VehicleFaults(sc.faults, flown, sc.vehicle.trim_brake))
    if wind.banded:  # a diagnostic run: say so in its record
        lo, hi = wind.band
        events.emit("turbulence_band", 0.0, low_m=lo, high_m=hi if np.isfinite(hi) else None)
    faults = FaultInjector(sc.faults, seed, events)
    transport = make_transport(specs, settings.jobs, settings.address or None)
    if faults:  # the link and the agents' computers as the faults make them
        transport = FaultyLink(transport, faults, T)
    setup = time.perf_counter() - wall0
    coord = coordinator(sc, tree, transport, events)
    replan = coord.replan
    nav = Navigation(sc.navigation, seed, flown, sim.config.wind_dt)
    sensing = WindSensing(tree.estimation, sc.wind.forecast, str(sc.wind.turbulence), tuple(sc.landing.center))
    if sensing.mode == "truth":
        sensing.set_truth(wind)
    sensing.station(0.0, wind)
    top = float(np.max(x_all[flown, 2])) - sc.landing.altitude + 100.0
    sensing.sonde(wind, top)
    wind_table = sensing.table(0.0, top)
    plan, reports, complete = None, [], True
    try:
        plan = _initial_plan(coord, sc, tree, wind_table)
        _loop(sc, sim, coord, transport, flown, T, events, settings, tree.phases, progress, faults, sensing, nav,
              wind_table)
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
                     complete=complete, codegen_build_s=build_time_s() - build0, faults=tuple(sc.faults),
                     noncooperative=dict(coord.noncooperative), fault_counts=dict(coord.counts),
                     wind_profiles=list(sensing.snapshots))


def agent_specs(sc, tree: Settings, alone: bool = False) -> list[AgentSpec]:
    """What each of scenario ``sc``'s agents is built from, with the settings tree
    ``tree`` (``alone``: only one vehicle is flown)."""
    return [AgentSpec(agent=i, settings=tree, wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                      turn_fraction=sc.vehicle.turn_fraction, center=tuple(sc.landing.center),
                      z_f=sc.landing.altitude, psi_f=sc.landing.heading, control_period_s=1.0 / sc.rates.control_hz,
                      guidance_period_s=1.0 / sc.rates.guidance_hz, safety_distance=sc.landing.safety_distance,
                      alone=alone, turbulence=str(sc.wind.turbulence), forecast=sc.wind.forecast,
                      navigation=sc.navigation)
            for i in range(sc.n)]


def coordinator(sc, tree: Settings, transport, events: EventLog) -> Coordinator:
    """The coordinator of scenario ``sc`` over ``transport``: the replanning at the
    scenario's ``d_s`` and the proximity policy, with the settings tree ``tree``."""
    replan = dataclasses.replace(tree.replan, d_s=sc.landing.safety_distance)  # d_s: the scenario's
    proximity = ProximityPolicy(tree.run, replan.d_s, replan.d_plan, tree.phases.replan_floor_m)
    return Coordinator(transport, sc.landing.points_array(), replan, events, tree.landing, proximity,
                       trim_brake=sc.vehicle.trim_brake)  # the vertical separation's middle glide


def _initial_plan(coord: Coordinator, sc, tree: Settings, wind=None) -> InitialPlan:
    s = tree.run
    x = sc.initial_states()
    return coord.initial_plan(0.0, {i: x[i] for i in range(sc.n)}, s.method, s.replanning, s.verify_pricing,
                              s.compare_centralized, s.centralized_max_time_s, wind)


def plan_initial(sc, settings: Settings | None = None, events_path=None) -> tuple[InitialPlan, list[dict]]:
    """The coordinated loop's plan at ``t_0`` alone (Algorithm 1 lines 1-2 and the first
    replanning): every agent prices the landing points from one solve (eq. 11-17), the
    coordinator allocates them (eq. 18-20), the agents plan to their points (eq. 21)
    and the conflicts are removed (eq. 22-25, or eq. 8 with ``run.method``
    centralized; ``run.replanning`` false detects only). The same pipeline, with the
    same settings, as :func:`fly`'s first step.

    Returns
    -------
    (InitialPlan, list of dict)
        The plan and the events it emitted.
    """
    tree = settings or Settings()
    events = EventLog(events_path)
    transport = make_transport(agent_specs(sc, tree), tree.run.jobs, tree.run.address or None)
    try:
        plan = _initial_plan(coordinator(sc, tree, transport, events), sc, tree)
    finally:
        transport.close()
        events.close()
    return plan, events.events


def _loop(sc, sim, coord: Coordinator, transport, flown, T, events: EventLog, settings: RunSettings,
          phases, progress, faults: FaultInjector | None = None, sensing: WindSensing | None = None,
          nav: Navigation | None = None, wind_table=None) -> None:
    """The two-rate loop until every flown vehicle has landed (with ``faults`` injected,
    the coordinator's wind profile from ``sensing`` and the states measured by ``nav``)."""
    z_f = sc.landing.altitude
    Tg = 1.0 / sc.rates.guidance_hz
    faults = faults or FaultInjector((), 0, events)
    nav = nav or Navigation(sc.navigation, 0, flown, sim.config.wind_dt)
    forecast = sc.wind.forecast
    steering = (SteeringMonitor(ParafoilParams(), round(settings.steering_window_s / T),
                                settings.steering_excitation_radps)
                if settings.steering_effectiveness_min > 0 else None)
    (r_index,) = state_index("r")
    t = 0.0
    while sim.airborne.any():
        faults.tick(t)
        coord.deliver(t)
        idx = np.flatnonzero(sim.airborne)
        airborne = [flown[k] for k in idx]
        measured = nav.measure(sim, idx)
        states = {a: measured[j] for j, a in enumerate(airborne)}
        above = [a for a in airborne if states[a][2] > z_f + 1.0]
        pos, vel = measured[:, :3], ground_velocity(measured)  # measured, for the separation checks
        silent = {a for a in airborne if faults.silent(a, t)}
        w_here = forecast.at(pos[:, 2] - z_f)
        air_track = np.arctan2(vel[:, 1] - w_here[:, 1], vel[:, 0] - w_here[:, 0])  # the beacons', for turn rates
        tracks = coord.declarations.tracks
        for j, a in enumerate(airborne):
            tracks.add(a, air_track[j])
        if t > 0:
            declare_silent_or_departed(coord, t, airborne, above, pos, settings, Tg)
            if steering is not None:
                declare_steering(coord, t, airborne, above, silent, states, r_index, steering, settings)
            for j, a in enumerate(airborne):  # the beacons of the non-cooperative
                if a in coord.noncooperative and a in above:
                    coord.beacon(a, t, pos[j], vel[j], z_f, forecast.mean_between(0.0, pos[j, 2] - z_f),
                                 tracks.turn_rate(a, T))
        due = [a for a in coord.due(t, above) if a not in silent] if t > 0 else []
        heights = {a: states[a][2] - z_f for a in airborne}
        extra = coord.proximity_replans(t, pos, vel, idx, flown, heights, above, due) if t > 0 else []
        extra = [a for a in extra if a not in silent]
        info = {}
        if sensing is not None:
            sensing.station(t, sim.wind)
        if (due or extra) and sensing is not None and sensing.sends:
            wind_table = sensing.table(t, max(heights.values(), default=0.0) + 100.0)
        if due or extra:
            low = {a for a in airborne if heights[a] < phases.replan_floor_m}
            rec = coord.guidance_round(t, states, due, airborne, settings.replanning, extra, frozen=low | silent,
                                       wind=wind_table)
            info["guidance_max_s"] = rec.guidance_max_s
        near = _neighbours(pos, vel, idx, flown, settings.neighbour_radius_m)
        asked = [(k, a) for k, a in zip(idx, airborne) if a not in silent]  # a dead computer answers nothing
        cmds = transport.map([(a, "control", ControlRequest(t=t, x=states[a], neighbours=near.get(a)))
                              for _, a in asked], errors="return")
        U = sim.u.copy()
        for (k, _), c in zip(asked, cmds):
            if isinstance(c, AgentError):  # the vehicle flies on with the command in force
                events.emit("agent_error", t, agent=flown[k] + 1, method="control", error=str(c).splitlines()[0],
                            fallback="last command held")
                continue
            U[k] = c.u_lr
            if steering is not None:
                steering.command(c.agent, c.u_lr)
            if sensing is not None:
                sensing.take(c.agent, c.wind_sample)
            if c.late:
                events.emit("late_solve", t, agent=c.agent + 1, solve="nmpc", solve_time_s=c.solve_time_s,
                            slot_s=T)
            if not c.success:
                events.emit("solver_failure", t, agent=c.agent + 1, solve="nmpc",
                            fallback="shifted previous solution applied")
        info["nmpc_max_s"] = max((c.solve_time_s for c in cmds if not isinstance(c, AgentError)), default=0.0)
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

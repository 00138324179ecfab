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

until all have been released and have landed. One :class:`Flight` per run holds the
world, the transport and the coordinator and flies these steps; :func:`fly` builds it
and runs it. Ctrl-C ends the loop where it is: the result is marked incomplete and holds
everything so far.

Staggered release and the opening phase (beyond the paper, which releases every vehicle
at ``t_0`` under control at once): a vehicle leaves the aircraft at its ``release_s``
and glides uncontrolled at the trim command (``vehicle.trim_brake`` on both sides) for
``vehicle.opening_s``; only then does its agent start (a ``release`` and an
``agent_start`` event). Until it starts its agent is neither asked for commands nor due
for guidance, is never asked to re-solve and is not judged silent, departed or not
steering; it is measured and, airborne, a hazard in the separation checks and the
others' NMPC neighbour lists. Its plan at ``t_0`` is posed from its release state at its
release time; its first in-flight re-plan comes when its agent starts. A vehicle not yet
released keeps its plan at ``t_0`` in the replanning among the airborne, frozen.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..codegen import build_time_s
from ..coordination.agent import AgentSpec
from ..coordination.assurance import SeparationAssurance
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
from ..models.trim import kinematic_speeds
from ..models.sixdof import controls_sa_to_lr, ground_velocity, state_index
from ..settings import INITIAL_METHODS, PROXIMITY_RULES, RunSettings, Settings
from ..sim.simulator import TruthSimulator
from ..sim.vehicle_faults import VehicleFaults
from ..wind.estimation import EstimatedProfile

__all__ = ["INITIAL_METHODS", "PROXIMITY_RULES", "Flight", "Period", "RunResult", "RunSettings", "agent_specs",
           "coordinator", "fly", "flight_separation", "plan_initial"]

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
    #: The separation assurance's record: advisories (onsets), pair-seconds under advisory,
    #: the least measured distance of a pair under one (m); empty with it off.
    assurance: dict = dataclasses.field(default_factory=dict)

    @property
    def unhealthy(self) -> set[int]:
        """Agents hit by a vehicle fault (``agent-off``, ``controls-stuck``, ``canopy``)."""
        return {f.agent for f in self.faults if f.unhealthy and f.agent is not None}

    #: Each agent's landing point at the end of the run (index into ``landing_points``): the
    #: plan's as the coordinator revised it in flight (``[[retarget]]``); empty: the plan's.
    assigned: list = dataclasses.field(default_factory=list)

    @property
    def assignment(self) -> list[int]:
        if self.assigned:
            return list(self.assigned)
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
    seed = sc.seed if seed is None else int(seed)
    n = sc.n
    flown = list(range(n)) if only is None else sorted(set(only))
    for a in flown:
        if not 0 <= a < n:
            raise ValueError(f"parafoil {a + 1} is outside 1..{n}")
    events = EventLog(events_path)
    flight = Flight(sc, seed, tree, flown, events, progress, started=wall0)
    transport, coord = flight.transport, flight.coord
    plan, reports, complete = None, [], True
    try:
        plan = flight.plan()
        flight.run()
    except KeyboardInterrupt:
        complete = False
        events.emit("interrupted", flight.sim.t)
    finally:
        try:  # the agents' records, also of an interrupted run
            reports = transport.map([(a, "report", None) for a in range(n)])
        finally:
            transport.close()
            events.close()
    return RunResult(scenario=sc.name, seed=seed, n=n, flown=flown, landing_points=coord.points.copy(),
                     plan=plan, reports=reports, rounds=coord.rounds, events=events.events, sim=flight.sim,
                     d_s=coord.replan.d_s, transport=getattr(transport, "name", type(transport).__name__),
                     workers=transport.workers, setup_time_s=flight.setup_time_s, assigned=list(coord.assignment),
                     wall_time_s=time.perf_counter() - wall0, complete=complete,
                     codegen_build_s=build_time_s() - build0, faults=tuple(sc.faults),
                     noncooperative=dict(coord.noncooperative), fault_counts=dict(coord.counts),
                     wind_profiles=list(flight.sensing.snapshots), assurance=flight.assurance_record())


def agent_specs(sc, tree: Settings, alone: bool = False) -> list[AgentSpec]:
    """What each of scenario ``sc``'s agents is built from, with the settings tree
    ``tree`` (``alone``: only one vehicle is flown)."""
    releases, starts = sc.release_times(), sc.start_times()
    return [AgentSpec(agent=i, settings=tree, wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                      turn_fraction=sc.vehicle.turn_fraction, center=tuple(sc.landing.center),
                      z_f=sc.landing.altitude, psi_f=sc.landing.heading, control_period_s=1.0 / sc.rates.control_hz,
                      guidance_period_s=1.0 / sc.rates.guidance_hz, safety_distance=sc.landing.safety_distance,
                      alone=alone, turbulence=str(sc.wind.turbulence), forecast=sc.wind.forecast,
                      navigation=sc.navigation, release_s=float(releases[i]), start_s=float(starts[i]),
                      sonde=sc.wind.sonde.given)
            for i in range(sc.n)]


def coordinator(sc, tree: Settings, transport, events: EventLog) -> Coordinator:
    """The coordinator of scenario ``sc`` over ``transport``: the replanning at the
    scenario's ``d_s`` and the proximity policy, with the settings tree ``tree``."""
    replan = dataclasses.replace(tree.replan, d_s=sc.landing.safety_distance)  # d_s: the scenario's
    proximity = ProximityPolicy(tree.run, replan.d_s, replan.d_plan, tree.phases.replan_floor_m)
    return Coordinator(transport, sc.landing.points_array(), replan, events, tree.landing, proximity,
                       trim_brake=sc.vehicle.trim_brake)  # the vertical separation's middle glide


def _initial_plan(coord: Coordinator, sc, tree: Settings, wind=None) -> InitialPlan:
    """The plan at ``t_0 = 0`` with the settings ``tree.run``: each vehicle priced and
    planned from its release state at its release time (``release_s``; beyond the paper,
    whose vehicles are all released at ``t_0``)."""
    s = tree.run
    x = sc.initial_states()
    release = sc.release_times()
    times = {i: float(release[i]) for i in range(sc.n)} if np.any(release > 0) else None
    return coord.initial_plan(0.0, {i: x[i] for i in range(sc.n)}, s.method, s.replanning, s.verify_pricing,
                              s.compare_centralized, s.centralized_max_time_s, wind, times=times)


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


@dataclass
class Period:
    """What the loop knows at one control time ``t`` (agent ids 0-based): the airborne
    vehicles (their simulator rows ``idx`` and agents ``airborne``), their measured
    ``states``, positions ``pos`` and ground velocities ``vel``, heights above the
    landing altitude, those above the ground (``above``), those whose computer is off
    (``silent``), those in their opening phase (``opening``: released, their agent not
    started; beyond the paper), those whose agent starts now (``starting``) and those not
    yet released (``pending``); then the commands ``U`` for the period and the ``info``
    for ``progress``."""

    t: float
    idx: np.ndarray
    airborne: list[int]
    states: dict[int, np.ndarray]
    above: list[int]
    pos: np.ndarray
    vel: np.ndarray
    silent: set[int]
    heights: dict[int, float]
    opening: set[int] = dataclasses.field(default_factory=set)
    starting: set[int] = dataclasses.field(default_factory=set)
    pending: list[int] = dataclasses.field(default_factory=list)
    U: np.ndarray | None = None
    info: dict = dataclasses.field(default_factory=dict)


class Flight:
    """One coordinated flight: the world (the truth simulator with its vehicles' own
    dispersed coefficients and turbulence, the wind, the navigation's measurements, the
    injected faults), the transport to the agents and the coordinator, flown one control
    period at a time.

    Each period (:meth:`run`) is :meth:`sense` (the faults' schedule, the late replies,
    the measured states and the beacons' tracks), :meth:`declare` (non-cooperative
    vehicles and their beacon plans), :meth:`guide` (the due and off-schedule re-plans
    and the replanning among the airborne), :meth:`control` (every airborne agent's
    NMPC command), :meth:`advance` (the truth simulator over the period) and
    :meth:`record` (touchdowns, ``progress``).

    Parameters
    ----------
    sc : Scenario
    seed : int
        The run's seed (dispersion, turbulence, navigation errors, link losses).
    tree : Settings
    flown : list of int
        The agents flown (0-based; all are priced and allocated).
    events : EventLog
    progress : callable, optional
        ``progress(t, airborne, info)`` after each control period (:func:`fly`).
    started : float, optional
        ``time.perf_counter()`` when the run started (:attr:`setup_time_s` counts from it).
    """

    def __init__(self, sc, seed: int, tree: Settings, flown: list[int], events: EventLog, progress=None,
                 started: float | None = None):
        started = time.perf_counter() if started is None else started
        settings = tree.run
        self.sc, self.tree, self.settings, self.phases = sc, tree, settings, tree.phases
        self.flown, self.events, self.progress = list(flown), events, progress
        self.T = T = 1.0 / sc.rates.control_hz
        self.Tg = 1.0 / sc.rates.guidance_hz
        self.z_f = sc.landing.altitude
        self.forecast = sc.wind.forecast
        specs = agent_specs(sc, tree, alone=len(flown) == 1)
        x_all = sc.initial_states()
        params = sc.vehicle_params(seed)
        release = sc.release_times()
        #: Each agent's release time and when its agent starts (release plus the opening), s.
        self.release_s = {a: float(release[a]) for a in flown}
        self.start_s = {a: float(release[a] + sc.vehicle.opening_s) for a in flown}
        #: The trim command ``(delta_l, delta_r)`` flown during the opening phase.
        self.trim_lr = controls_sa_to_lr(np.array([sc.vehicle.trim_brake, 0.0]))
        self._started: set[int] = {a for a in flown if self.start_s[a] <= 0.0}
        self._appeared: set[int] = set()
        self.wind = wind = sc.wind_field(seed, ids=flown, turbulence_band_m=settings.turbulence_band_m)
        self.sim = TruthSimulator([params[a] for a in flown], x_all[flown], wind, sc.sim_config(tree.sim),
                                  faults=VehicleFaults(sc.faults, flown, sc.vehicle.trim_brake),
                                  release_s=release[flown])
        if wind.banded:  # a diagnostic run: say so in its record
            lo, hi = wind.band
            events.emit("turbulence_band", 0.0, low_m=lo, high_m=hi if np.isfinite(hi) else None)
        self.faults = FaultInjector(sc.faults, seed, events)
        transport = make_transport(specs, settings.jobs, settings.address or None)
        if self.faults:  # the link and the agents' computers as the faults make them
            transport = FaultyLink(transport, self.faults, T)
        self.transport = transport
        #: Wall time to build the agents' transport, from ``started``, s.
        self.setup_time_s = time.perf_counter() - started
        self.coord = coordinator(sc, tree, transport, events)
        self.nav = Navigation(sc.navigation, seed, flown, self.sim.config.wind_dt)
        self.sensing = sensing = WindSensing(tree.estimation, sc.wind.forecast, str(sc.wind.turbulence),
                                             tuple(sc.landing.center), sonde=sc.wind.sonde)
        if sensing.mode == "truth":
            sensing.set_truth(wind)
        sensing.station(0.0, wind)
        top = float(np.max(x_all[flown, 2])) - sc.landing.altitude + 100.0
        sensing.sonde(wind, top)
        #: The wind by height sent with the price and guidance requests (:mod:`..coordination.sensing`).
        self.wind_table = sensing.table(0.0, top)
        self.steering = (SteeringMonitor(ParafoilParams(), round(settings.steering_window_s / T),
                                         settings.steering_excitation_radps)
                         if settings.steering_effectiveness_min > 0 else None)
        (self.r_index,) = state_index("r")
        #: The separation assurance (``assurance.enabled``; beyond the paper), or None.
        self.assurance = None
        if tree.assurance.enabled and len(flown) > 1:
            ks = kinematic_speeds(None, sc.vehicle.trim_brake)
            self.assurance = SeparationAssurance(tree.assurance, sc.landing.safety_distance, T, tree.nmpc.horizon,
                                                 sc.vehicle.trim_brake, str(sc.wind.turbulence),
                                                 sc.wind.turbulence_field, float(np.hypot(ks.v_h, ks.v_d)), events)

    @property
    def known_wind(self) -> EstimatedProfile:
        """The coordinator's wind by height: the forecast plus the table it sends
        (:attr:`wind_table`: its estimate, a dropsonde's profile once arrived), or the
        forecast alone."""
        return EstimatedProfile(self.forecast, self.wind_table)

    def assurance_record(self) -> dict:
        """:attr:`RunResult.assurance` of this flight."""
        a = self.assurance
        if a is None:
            return {}
        return {"advisories": a.count, "advisory_s": a.seconds,
                "advisory_closest_m": a.closest_m if np.isfinite(a.closest_m) else None}

    def plan(self) -> InitialPlan:
        """The plan at ``t_0`` (Algorithm 1 lines 1-2 and the first replanning)."""
        return _initial_plan(self.coord, self.sc, self.tree, self.wind_table)

    def run(self) -> None:
        """The two-rate loop until every flown vehicle has landed; the scenario's
        ``[[retarget]]`` events are answered before the period's guidance."""
        from ..coordination.retarget import Retargeting

        retarget = Retargeting.of_flight(self)
        t = 0.0
        while not self.sim.all_landed:
            p = self.sense(t)
            self.declare(p)
            retarget.step(p, self.wind_table)
            self.guide(p)
            self.control(p)
            self.advance(p)
            self.record(p)
            t += self.T

    def sense(self, t: float) -> Period:
        """At control time ``t``: the faults starting or ending now, the late replies
        taken, every airborne vehicle's measured state, and each beacon's air track."""
        sim, flown, coord, z_f = self.sim, self.flown, self.coord, self.z_f
        self.faults.tick(t)
        coord.deliver(t)
        idx = np.flatnonzero(sim.airborne)
        airborne = [flown[k] for k in idx]
        opening, starting = self._opening(t, idx)
        measured = self.nav.measure(sim, idx)
        states = {a: measured[j] for j, a in enumerate(airborne)}
        above = [a for a in airborne if states[a][2] > z_f + 1.0]
        pos, vel = measured[:, :3], ground_velocity(measured)  # measured, for the separation checks
        silent = {a for a in airborne if self.faults.silent(a, t)}
        w_here = self.known_wind.at(pos[:, 2] - z_f)
        air_track = np.arctan2(vel[:, 1] - w_here[:, 1], vel[:, 0] - w_here[:, 0])  # the beacons', for turn rates
        tracks = coord.declarations.tracks
        for j, a in enumerate(airborne):
            tracks.add(a, air_track[j])
        return Period(t=t, idx=idx, airborne=airborne, states=states, above=above, pos=pos, vel=vel, silent=silent,
                      heights={a: states[a][2] - z_f for a in airborne}, opening=opening, starting=starting,
                      pending=[flown[k] for k in np.flatnonzero(sim.pending)])

    def _opening(self, t: float, idx) -> tuple[set[int], set[int]]:
        """At control time ``t``, of the airborne vehicles ``idx`` (simulator rows): those
        in their opening phase and those whose agent starts now (beyond the paper). The
        vehicles released since the last period are ``release`` events (at the time they
        appeared), the agents starting ``agent_start`` events; an agent's silence counts
        from its start."""
        sim, flown = self.sim, self.flown
        opening, starting = set(), set()
        for k in idx:
            a = flown[k]
            if a not in self._appeared:
                self._appeared.add(a)
                if self.release_s[a] > 0.0:
                    self.events.emit("release", float(sim.release_time[k]), agent=a + 1,
                                     release_s=self.release_s[a])
            if a in self._started:
                continue
            if t < self.start_s[a] - 1e-9:
                opening.add(a)
                continue
            self._started.add(a)
            starting.add(a)
            self.coord.declarations.start(a, t)
            self.events.emit("agent_start", t, agent=a + 1, release_s=self.release_s[a],
                             opening_s=self.start_s[a] - self.release_s[a])
        return opening, starting

    def declare(self, p: Period) -> None:
        """After release: the vehicles found silent, departed or not steering declared
        non-cooperative, and the declared ones' plans from their beacons (beyond the
        paper)."""
        if p.t <= 0:
            return
        coord, settings = self.coord, self.settings
        # a vehicle whose agent has not started, or starts now (not yet re-planned), is not judged
        judged = [j for j, a in enumerate(p.airborne) if a not in p.opening and a not in p.starting]
        declare_silent_or_departed(coord, p.t, [p.airborne[j] for j in judged], p.above, p.pos[judged], settings,
                                   self.Tg)
        if self.steering is not None:
            declare_steering(coord, p.t, [p.airborne[j] for j in judged], p.above, p.silent, p.states,
                             self.r_index, self.steering, settings)
        for j, a in enumerate(p.airborne):  # the beacons of the non-cooperative
            if a in coord.noncooperative and a in p.above:
                coord.beacon(a, p.t, p.pos[j], p.vel[j], self.z_f,
                             self.known_wind.mean_between(0.0, p.pos[j, 2] - self.z_f),
                             coord.declarations.tracks.turn_rate(a, self.T))

    def guide(self, p: Period) -> None:
        """The guidance round (Algorithm 2 line 4, Algorithm 1 lines 4-10) when agents are
        due or pairs close off schedule, with the wind profile brought up to date."""
        coord, t, silent = self.coord, p.t, p.silent
        idle = silent | p.opening  # no agent to ask: its computer is off, or it has not started
        due = [a for a in coord.due(t, p.above) if a not in idle] if t > 0 else []
        extra = coord.proximity_replans(t, p.pos, p.vel, p.idx, self.flown, p.heights, p.above, due) \
            if t > 0 else []
        if self.assurance is not None:  # advisories ended: re-plan from where the vehicles are
            extra = sorted(set(extra) | {a for a in self.assurance.take_replans() if a in p.above and a not in due})
        extra = [a for a in extra if a not in idle]
        sensing = self.sensing
        sensing.station(t, self.sim.wind)
        if (due or extra) and sensing.sends:
            self.wind_table = sensing.table(t, max(p.heights.values(), default=0.0) + 100.0)
        if due or extra:
            low = {a for a in p.airborne if p.heights[a] < self.phases.replan_floor_m}
            # the vehicles still to be released keep their plans at t0 among the others', frozen
            pending = [a for a in p.pending if a in coord.trajs]
            rec = coord.guidance_round(t, p.states, due, p.airborne + pending, self.settings.replanning, extra,
                                       frozen=low | idle | set(pending), wind=self.wind_table)
            p.info["guidance_max_s"] = rec.guidance_max_s

    def control(self, p: Period) -> None:
        """Every airborne agent whose computer runs returns its command for the period
        (eq. 27-31); a vehicle without one flies on with the command in force."""
        t, flown, events, T = p.t, self.flown, self.events, self.T
        # a dead computer answers nothing; an agent not started is not asked
        asked = [(k, a) for k, a in zip(p.idx, p.airborne) if a not in p.silent and a not in p.opening]
        if self.assurance is None:
            near = _neighbours(p.pos, p.vel, p.idx, flown, self.settings.neighbour_radius_m)
            requests = {a: ControlRequest(t=t, x=p.states[a], neighbours=near.get(a)) for _, a in asked}
        else:
            advisories, paths = self._assure(p)
            requests = {a: ControlRequest(t=t, x=p.states[a], neighbour_paths=paths.get(a),
                                          advisory=advisories.get(a)) for _, a in asked}
        cmds = self.transport.map([(a, "control", requests[a]) for _, a in asked], errors="return")
        U = self.sim.u.copy()
        for k, a in zip(p.idx, p.airborne):  # the opening phase: uncontrolled, at the trim command
            if a in p.opening:
                U[k] = self.trim_lr
        for (k, _), c in zip(asked, cmds):
            if isinstance(c, AgentError):  # the vehicle flies on with the command in force
                events.emit("agent_error", t, agent=flown[k] + 1, method="control", error=str(c).splitlines()[0],
                            fallback="last command held")
                continue
            U[k] = c.u_lr
            if self.assurance is not None:
                self.assurance.take(c.agent, t, c.intent, None if c.late else c.u_next, c.tracking_intent)
            if self.steering is not None:
                self.steering.command(c.agent, c.u_lr)
            self.sensing.take(c.agent, c.wind_sample)
            if c.late:
                events.emit("late_solve", t, agent=c.agent + 1, solve="nmpc", solve_time_s=c.solve_time_s,
                            slot_s=T)
            if not c.success:
                events.emit("solver_failure", t, agent=c.agent + 1, solve="nmpc",
                            fallback="shifted previous solution applied")
        p.info["nmpc_max_s"] = max((c.solve_time_s for c in cmds if not isinstance(c, AgentError)), default=0.0)
        p.U = U

    def _assure(self, p: Period) -> tuple[dict, dict]:
        """The separation assurance's period (:meth:`SeparationAssurance.step`) among the
        vehicles above the ground: the advisories and the neighbours' predictions."""
        rows = [j for j, a in enumerate(p.airborne) if a in p.above]
        agents = [p.airborne[j] for j in rows]
        w = self.known_wind.at(np.array([p.heights[a] for a in agents])) if agents else np.zeros((0, 2))
        winds = {a: np.array([w[k, 0], w[k, 1], 0.0]) for k, a in enumerate(agents)}
        blind = set(p.silent) | set(self.coord.noncooperative) | p.opening
        plans = {a: self.coord.trajs[a] for a in agents if a in self.coord.trajs}
        return self.assurance.step(p.t, agents, p.states, p.pos[rows], p.vel[rows], p.heights, winds, stale=blind,
                                   fixed=blind, radius=self.settings.neighbour_radius_m, plans=plans)

    def advance(self, p: Period) -> None:
        """The truth simulator flies every vehicle for one period with the commands."""
        self.sim.advance(self.T, p.U)

    def record(self, p: Period) -> None:
        """The touchdowns of the period (``touchdown`` events) and ``progress``."""
        sim, flown, coord = self.sim, self.flown, self.coord
        for k in p.idx[~sim.airborne[p.idx]]:  # landed during this period
            a = flown[k]
            pt = coord.points[coord.assignment[a]]
            td = sim.touchdown_state[k]
            self.events.emit("touchdown", float(sim.touchdown_time[k]), agent=a + 1, x=float(td[0]), y=float(td[1]),
                             landing_error_m=float(np.hypot(td[0] - pt[0], td[1] - pt[1])))
        if self.progress is not None:
            p.info["altitude_m"] = {flown[k]: float(sim.x[k, 2]) for k in np.flatnonzero(sim.airborne)}
            self.progress(p.t + self.T, int(sim.airborne.sum()), p.info)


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

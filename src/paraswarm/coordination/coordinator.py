"""The coordinator: allocation, collision detection, replanning order (Algorithm 1 of the seed).

The coordinator owns no solver of the agents: it asks them through a
:class:`~paraswarm.coordination.transport.Transport` and keeps what they send back,
each agent's current trajectory and control energy. At ``t_0`` it collects the cost
rows (eq. 19), assigns the landing points (eq. 18), collects the trajectories, detects
conflicts (eq. 22) and has the parafoils involved re-plan one by one in ascending order
of cost with the others frozen (eq. 23-25), or solves the centralized baseline (eq. 8)
itself. At every guidance round it collects the agents' re-plans and does the same
among the airborne. A failed solve of an agent leaves its last good trajectory frozen
here; every failure is an event.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..planning.allocation import allocate
from ..planning.centralized import plan_centralized
from ..planning.conflicts import ConflictReport, detect_conflicts
from ..planning.landing import LandingSettings, LandingSolution
from ..planning.replanning import PassResult, ReplanRecord, ReplanSettings, replan_passes
from ..planning.trajectory import KinematicTrajectory
from .events import EventLog
from .messages import CostRow, GuidanceRequest, LandingPointMsg, PriceRequest, ReplanRequest, TrajectoryMsg
from .proximity import ProximityPolicy
from .transport import Transport

__all__ = ["Coordinator", "InitialPlan", "RoundRecord"]


@dataclass
class InitialPlan:
    """What the coordinator did at ``t_0`` (plain data; agent ids 0-based).

    ``assigned`` are the trajectories as first planned to the assigned points,
    ``sequential`` after the sequential replanning (``None`` if not run), ``centralized``
    the eq. 8 solution when it was computed (adopted if ``method`` is centralized and it
    succeeded), ``final`` the trajectories flown from and ``final_solutions`` their
    solves (terminal misses, multipliers, status).
    """

    cost_matrix: np.ndarray
    cost_matrix_first_order: np.ndarray
    cost_matrix_resolved: np.ndarray | None
    rows: list[CostRow]
    assignment: list[int]
    assigned: list[KinematicTrajectory]
    assigned_costs: list[float]
    conflicts_before: ConflictReport
    sequential: list[KinematicTrajectory] | None
    sequential_costs: list[float] | None
    sequential_result: PassResult | None
    sequential_time_s: float
    centralized: list[KinematicTrajectory] | None
    centralized_info: dict
    final: list[KinematicTrajectory]
    final_costs: list[float]
    conflicts_after: ConflictReport
    method: str
    timing_s: dict = field(default_factory=dict)
    final_solutions: list[LandingSolution] = field(default_factory=list)


@dataclass
class RoundRecord:
    """One guidance round in the loop."""

    t: float
    agents: list[int]
    guidance_max_s: float
    failures: list[int]
    conflicts: int
    replanned: list[int]
    replanning_s: float
    clean: bool


class Coordinator:
    """Algorithm 1 over a transport.

    Parameters
    ----------
    transport : Transport
    points : (M, 2) landing points, m.
    replan : ReplanSettings
    events : EventLog
    landing : LandingSettings
        The agents' landing settings (the centralized baseline builds its NLP from them).
    proximity : ProximityPolicy, optional
        Which agents re-plan off schedule when pairs close in flight
        (:meth:`proximity_replans`); none without it.
    """

    def __init__(self, transport: Transport, points, replan: ReplanSettings, events: EventLog,
                 landing: LandingSettings | None = None, proximity: ProximityPolicy | None = None):
        self.transport = transport
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.replan = replan
        self.events = events
        self.landing = landing or LandingSettings()
        self.proximity = proximity
        self.solutions: dict[int, LandingSolution] = {}
        self.trajs: dict[int, KinematicTrajectory] = {}
        self.costs: dict[int, float] = {}
        self.next_guidance: dict[int, float] = {}
        self.rounds: list[RoundRecord] = []
        self.assignment: list[int] = []

    def proximity_replans(self, t: float, pos, vel, idx, flown, heights: dict, above, due) -> list[int]:
        """The agents to re-plan off schedule at control time ``t`` because their measured
        motion closes on another's (:meth:`ProximityPolicy.select`, with this
        coordinator's plans); emits a ``proximity`` event when there are any."""
        if self.proximity is None:
            return []
        extra = self.proximity.select(t, pos, vel, idx, flown, self.trajs, heights, above, due)
        if extra:
            self.events.emit("proximity", t, agents=[a + 1 for a in extra],
                             horizon_s=self.proximity.settings.proximity_horizon_s)
        return extra

    # ------------------------------------------------------------------ helpers
    def _take(self, msg: TrajectoryMsg) -> None:
        self.solutions[msg.agent] = msg.solution
        self.trajs[msg.agent] = msg.trajectory
        self.costs[msg.agent] = msg.control_energy
        self.next_guidance[msg.agent] = msg.next_guidance_s

    def _replan(self, agents: list[int], t: float, replannable: set[int] | None) -> tuple[PassResult, float]:
        """Eq. 22-25 among ``agents`` through the transport (Algorithm 1 lines 4-10)."""
        trajs = [self.trajs[a] for a in agents]
        costs = [self.costs[a] for a in agents]
        rp = self.replan

        def solve_one(b, obstacles, pass_index):
            a = agents[b]
            before = costs[b]
            msg = self.transport.call(a, "replan", ReplanRequest(
                agent=a, t=t, frozen=[trajs[j] for j in obstacles], obstacles=[agents[j] for j in obstacles],
                d_s=rp.d_request, pass_index=pass_index, soft_m=rp.soft_m))
            shortfall = msg.solution.separation_shortfall_m if msg.success else float("nan")
            self.events.emit("replan", t, agent=a + 1, pass_index=pass_index + 1,
                             obstacles=[agents[j] + 1 for j in obstacles], success=msg.success, status=msg.status,
                             solve_time_s=msg.solve_time_s, control_energy_before=before,
                             control_energy_after=msg.control_energy, separation_shortfall_m=shortfall)
            if not msg.success:
                self.events.emit("solver_failure", t, agent=a + 1, solve="replan", status=msg.status)
            self._take(msg)
            rec = ReplanRecord(parafoil=a, pass_index=pass_index, obstacles=[agents[j] for j in obstacles],
                               success=msg.success, status=msg.status, iterations=msg.iterations,
                               solve_time_s=msg.solve_time_s, control_energy_before=before,
                               control_energy_after=msg.control_energy, kept_previous=not msg.success,
                               shortfall_m=shortfall)
            return rec, (msg.trajectory if msg.success else None), msg.control_energy

        repl = None if replannable is None else {b for b, a in enumerate(agents) if a in replannable}
        t0 = time.perf_counter()
        res = replan_passes(trajs, costs, rp, solve_one, t_start=t, replannable=repl)
        elapsed = time.perf_counter() - t0
        for c in res.conflicts_before.conflicts:
            self.events.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1],
                             min_distance_m=c.min_distance_m, at_s=c.time_s, stage="detected")
        for c in res.conflicts_after.conflicts:
            self.events.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1],
                             min_distance_m=c.min_distance_m, at_s=c.time_s, stage="unresolved")
        return res, elapsed

    # ------------------------------------------------------------------ t_0
    def initial_plan(self, t: float, states: dict[int, np.ndarray], method: str = "sequential",
                     replanning: bool = True, verify: bool = False, compare_centralized: bool = False,
                     centralized_max_time_s: float = 120.0) -> InitialPlan:
        """Algorithm 1 lines 1-2 and the first detection / replanning (or eq. 8).

        Parameters
        ----------
        states : measured 12-states of every agent at ``t``.
        method : ``sequential`` | ``centralized`` | ``centralized-aligned``.
        replanning : False detects only (the paper's Fig. 14 comparison).
        verify : the agents also re-solve every point (the pricing figures).
        compare_centralized : also solve eq. 8 for the comparison (not adopted unless
            ``method`` is centralized).
        """
        agents = sorted(states)
        ev = self.events
        t0 = time.perf_counter()
        rows: list[CostRow] = self.transport.map(
            [(a, "price", PriceRequest(t=t, x=states[a], points=self.points, verify=verify)) for a in agents])
        t_rows = time.perf_counter() - t0
        for r in rows:
            if not r.reference_ok:
                ev.emit("solver_failure", t, agent=r.agent + 1, solve="reference",
                        status="reference solve to the centre failed; its cost row is the failure cost")
        R2 = np.array([r.second_order for r in rows])
        R1 = np.array([r.first_order for r in rows])
        R_res = np.array([r.resolved for r in rows]) if verify and all(r.resolved is not None for r in rows) \
            else None
        t1 = time.perf_counter()
        assignment = allocate(R2)
        t_alloc = time.perf_counter() - t1
        self.assignment = [int(k) for k in assignment]
        ev.emit("allocation", t, assignment=[int(k) + 1 for k in assignment], time_s=t_alloc)
        t2 = time.perf_counter()
        msgs = self.transport.map([(a, "assign", LandingPointMsg(agent=a, k=int(k), point=tuple(self.points[k])))
                                   for a, k in zip(agents, assignment)])
        t_traj = time.perf_counter() - t2
        solutions: list[LandingSolution] = []
        for m in msgs:
            self._take(m)
            solutions.append(m.solution)
            if not m.success:
                ev.emit("solver_failure", t, agent=m.agent + 1, solve="assigned", status=m.status)
        assigned = [self.trajs[a] for a in agents]
        assigned_costs = [self.costs[a] for a in agents]
        before = detect_conflicts(assigned, self.replan.d_plan, self.replan.clock_dt, assigned_costs, t)
        for c in before.conflicts:
            ev.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1], min_distance_m=c.min_distance_m,
                    at_s=c.time_s, stage="initial plan")
        seq = seq_costs = seq_res = None
        t_seq = 0.0
        if replanning:
            seq_res, t_seq = self._replan(agents, t, None)
            seq = [self.trajs[a] for a in agents]
            seq_costs = [self.costs[a] for a in agents]
        cen, cen_info = None, {}
        if replanning and (method.startswith("centralized") or compare_centralized):
            res = plan_centralized(solutions, self.replan.d_plan, aligned=(method == "centralized-aligned"),
                                   settings=self.landing, max_time_s=centralized_max_time_s,
                                   clock_dt=self.replan.clock_dt)
            cen_info = {"success": res.success, "status": res.status, "time_s": res.time_s,
                        "build_time_s": res.build_time_s, "iterations": res.iterations, "aligned": res.aligned,
                        "min_separation_m": res.conflicts.min_separation_m,
                        "total_control_energy": res.total_control_energy,
                        "adopted": bool(method.startswith("centralized") and res.success)}
            ev.emit("centralized", t, **cen_info)
            if res.success:
                cen = [s.trajectory for s in res.solutions]
                if method.startswith("centralized"):
                    for a, sol in zip(agents, res.solutions):
                        self._take(self.transport.call(a, "impose", TrajectoryMsg(
                            agent=a, t=t, kind="imposed", solution=sol, success=True, status="centralized",
                            solve_time_s=res.time_s)))
            else:
                ev.emit("solver_failure", t, solve="centralized", status=res.status,
                        fallback="the sequential replanning's trajectories are flown")
        final = [self.trajs[a] for a in agents]
        final_costs = [self.costs[a] for a in agents]
        after = detect_conflicts(final, self.replan.d_plan, self.replan.clock_dt, final_costs, t)
        pricing = [r.pricing_time_s for r in rows]
        timing = {"reference_max": max(r.reference_time_s for r in rows), "pricing": max(pricing),
                  "pricing_total": float(sum(pricing)), "cost_rows_wall": t_rows, "allocation": t_alloc,
                  "trajectories_wall": t_traj, "replanning": t_seq,
                  "resolve_total": float(sum(r.resolve_time_s for r in rows))}
        return InitialPlan(cost_matrix=R2, cost_matrix_first_order=R1, cost_matrix_resolved=R_res, rows=rows,
                           assignment=[int(k) for k in assignment], assigned=assigned, assigned_costs=assigned_costs,
                           conflicts_before=before, sequential=seq, sequential_costs=seq_costs,
                           sequential_result=seq_res, sequential_time_s=t_seq, centralized=cen,
                           centralized_info=cen_info, final=final, final_costs=final_costs, conflicts_after=after,
                           method=method if replanning else "none", timing_s=timing,
                           final_solutions=[self.solutions[a] for a in agents])

    # ------------------------------------------------------------------ each guidance round
    def due(self, t: float, airborne: list[int]) -> list[int]:
        """The airborne agents whose next guidance update is due at ``t``."""
        return [a for a in airborne if t >= self.next_guidance.get(a, 0.0) - 1e-9]

    def guidance_round(self, t: float, states: dict[int, np.ndarray], due: list[int], airborne: list[int],
                       replanning: bool = True, extra: list[int] = (), frozen=()) -> RoundRecord:
        """Collect the due agents' re-plans (Algorithm 2 line 4), then detect and replan
        among the airborne (Algorithm 1 lines 4-10); only agents re-planned now (from the
        present state) may re-solve, the others stay frozen. ``extra`` agents re-plan
        off their schedule (a pair found closing in between rounds); ``frozen`` agents
        never re-solve for separation."""
        extra = [a for a in extra if a not in due]
        due = list(due) + extra
        msgs = self.transport.map([(a, "guidance", GuidanceRequest(t=t, x=states[a], scheduled=a not in extra))
                                   for a in due])
        failures = []
        for m in msgs:
            self._take(m)
            if not m.success:
                failures.append(m.agent)
                self.events.emit("solver_failure", t, agent=m.agent + 1, solve="guidance", status=m.status,
                                 fallback="previous reference kept")
        conflicts, replanned, elapsed, clean = 0, [], 0.0, True
        if replanning and len(airborne) > 1:
            fresh = set(due) - set(failures) - set(frozen)
            res, elapsed = self._replan(sorted(airborne), t, fresh)
            conflicts = len(res.conflicts_before.conflicts)
            replanned = [sorted(airborne)[b] for b in res.replanned]
            clean = res.conflicts_after.clean
        rec = RoundRecord(t=t, agents=list(due), guidance_max_s=max((m.solve_time_s for m in msgs), default=0.0),
                          failures=failures, conflicts=conflicts, replanned=replanned, replanning_s=elapsed,
                          clean=clean)
        self.rounds.append(rec)
        return rec

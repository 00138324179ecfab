"""The coordinator's plan at ``t_0`` (Algorithm 1 lines 1-2 and the first replanning)
and its escalation (beyond the paper).

:class:`InitialPlanner` collects the agents' cost rows (eq. 19), assigns the landing
points (eq. 18), collects the trajectories, detects conflicts (eq. 22) and has the
parafoils involved re-plan one by one with the others frozen (eq. 23-25,
:class:`~paraswarm.coordination.separation.Separation`), or solves the centralized
baseline (eq. 8) itself; when the sequential passes leave a pair within ``d_s`` it
escalates (joint solves, prioritized planning, re-allocation, vertical separation:
:meth:`InitialPlanner.escalate`). The plans it adopts are the coordinator's
(:class:`~paraswarm.coordination.separation.PlanBook`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..planning.allocation import allocate
from ..planning.centralized import plan_centralized
from ..planning.conflicts import ConflictReport, detect_conflicts, min_distances_to
from ..planning.landing import LandingSettings, LandingSolution
from ..planning.reallocation import conflict_clusters, reallocate
from ..planning.replanning import PassResult, ReplanSettings, replan_order
from ..planning.trajectory import KinematicTrajectory
from .events import EventLog
from .messages import CostRow, GlideRequest, LandingPointMsg, PriceRequest, ReplanRequest, TrajectoryMsg
from .separation import PlanBook, Separation
from .transport import Transport

__all__ = ["InitialPlan", "InitialPlanner"]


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
    escalation: list[dict] = field(default_factory=list)

    @property
    def steps_needed(self) -> list[str]:
        """The escalation steps that changed the plan (``joint``, ``prioritized``,
        ``reallocation``, ``vertical``), in order of first use; empty when the
        sequential passes sufficed."""
        out: list[str] = []
        for e in self.escalation:
            if e.get("adopted") and e["step"] not in out:
                out.append(e["step"])
        return out


class InitialPlanner:
    """The plan at ``t_0`` and its escalation, over a transport.

    Parameters
    ----------
    transport : Transport
    points : (M, 2) landing points, m.
    replan : ReplanSettings
    events : EventLog
    plans : PlanBook
        The coordinator's plans, which it fills.
    separation : Separation
        The sequential replanning over ``plans``.
    landing : LandingSettings, optional
        The agents' landing settings (the centralized baseline builds its NLP from them).
    trim_brake : float, optional
        The agents' glide trim brake: the vertical separation's middle level (None: no
        vertical step).
    """

    def __init__(self, transport: Transport, points, replan: ReplanSettings, events: EventLog, plans: PlanBook,
                 separation: Separation, landing: LandingSettings | None = None, trim_brake: float | None = None):
        self.transport = transport
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.replan = replan
        self.events = events
        self.plans = plans
        self.separation = separation
        self.landing = landing or LandingSettings()
        self.trim_brake = None if trim_brake is None else float(trim_brake)
        #: Each agent's landing point (index into ``points``), and its current glide
        #: brake where it differs from the trim.
        self.assignment: list[int] = []
        self.brakes: dict[int, float] = {}

    def plan(self, t: float, states: dict[int, np.ndarray], method: str = "sequential", replanning: bool = True,
             verify: bool = False, compare_centralized: bool = False, centralized_max_time_s: float = 120.0,
             wind: np.ndarray | None = None, times: dict[int, float] | None = None) -> InitialPlan:
        """Algorithm 1 lines 1-2 and the first detection / replanning (or eq. 8).

        Parameters
        ----------
        t : the plan's time, s (the events' and the conflict detection's start).
        states : measured 12-states of every agent at ``t``, or at its ``times``.
        method : ``sequential`` | ``centralized`` | ``centralized-aligned``.
        replanning : False detects only (the paper's Fig. 14 comparison).
        verify : the agents also re-solve every point (the pricing figures).
        compare_centralized : also solve eq. 8 for the comparison (not adopted unless
            ``method`` is centralized).
        centralized_max_time_s : the eq. 8 solve's time limit, s.
        wind : the wind by height sent with the price requests (rows ``(height m, d_x,
            d_y)``, the deviation from the forecast, :mod:`.sensing`), or None.
        times : each agent's release time, s (beyond the paper: a staggered release), at
            which its ``states`` hold: it is priced and planned from there (its
            trajectory starts then, and the conflict detection compares the plans on
            absolute time over the times both are airborne); None: every agent at ``t``.
        """
        agents = sorted(states)
        ev = self.events
        at = {a: float(t) if times is None else float(times.get(a, t)) for a in agents}
        t0 = time.perf_counter()
        rows: list[CostRow] = self.transport.map(
            [(a, "price", PriceRequest(t=at[a], x=states[a], points=self.points, verify=verify, wind=wind))
             for a in agents])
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
            self.plans.take(m)
            solutions.append(m.solution)
            if not m.success:
                ev.emit("solver_failure", t, agent=m.agent + 1, solve="assigned", status=m.status)
        assigned = [self.plans.trajs[a] for a in agents]
        assigned_costs = [self.plans.costs[a] for a in agents]
        before = detect_conflicts(assigned, self.replan.d_plan, self.replan.clock_dt, assigned_costs, t)
        for c in before.conflicts:
            ev.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1], min_distance_m=c.min_distance_m,
                    at_s=c.time_s, stage="initial plan")
        seq = seq_costs = seq_res = None
        t_seq = 0.0
        escalation: list[dict] = []
        t_esc = 0.0
        if replanning:
            seq_res, t_seq = self.separation.replan(agents, t, None, self.transport.map)
            seq = [self.plans.trajs[a] for a in agents]
            seq_costs = [self.plans.costs[a] for a in agents]
            if self.replan.escalate and seq_res.conflicts_after.min_separation_m < self.replan.d_s:
                t3 = time.perf_counter()
                escalation = self.escalate(agents, t, states, R2)
                t_esc = time.perf_counter() - t3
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
                        self.plans.take(self.transport.call(a, "impose", TrajectoryMsg(
                            agent=a, t=t, kind="imposed", solution=sol, success=True, status="centralized",
                            solve_time_s=res.time_s)))
            else:
                ev.emit("solver_failure", t, solve="centralized", status=res.status,
                        fallback="the sequential replanning's trajectories are flown")
        final = [self.plans.trajs[a] for a in agents]
        final_costs = [self.plans.costs[a] for a in agents]
        after = detect_conflicts(final, self.replan.d_plan, self.replan.clock_dt, final_costs, t)
        pricing = [r.pricing_time_s for r in rows]
        timing = {"reference_max": max(r.reference_time_s for r in rows), "pricing": max(pricing),
                  "pricing_total": float(sum(pricing)), "cost_rows_wall": t_rows, "allocation": t_alloc,
                  "trajectories_wall": t_traj, "replanning": t_seq, "escalation": t_esc,
                  "resolve_total": float(sum(r.resolve_time_s for r in rows))}
        return InitialPlan(cost_matrix=R2, cost_matrix_first_order=R1, cost_matrix_resolved=R_res, rows=rows,
                           assignment=list(self.assignment), assigned=assigned, assigned_costs=assigned_costs,
                           conflicts_before=before, sequential=seq, sequential_costs=seq_costs,
                           sequential_result=seq_res, sequential_time_s=t_seq, centralized=cen,
                           centralized_info=cen_info, final=final, final_costs=final_costs, conflicts_after=after,
                           method=method if replanning else "none", timing_s=timing,
                           final_solutions=[self.plans.solutions[a] for a in agents], escalation=escalation)

    def escalate(self, agents: list[int], t: float, states: dict, cost_matrix) -> list[dict]:
        """What follows a sequential replanning that left conflicts (beyond the paper).

        Run when a pair is left within ``d_s``; the clusters are those of the
        conflicts at ``d_s + buffer_m``. Each cluster of conflicting parafoils
        (connected by conflicts, everyone else frozen) of at most
        ``replan.joint_max_size`` is (1) solved jointly: eq. 8 restricted to the cluster with the others
        as moving obstacles (:func:`~paraswarm.planning.centralized.plan_centralized`
        with ``frozen``), adopted when it leaves the cluster's closest conflict farther
        apart; if conflicts remain, (1b) the cluster is replanned in priority order
        (:meth:`_prioritized`: each member against the others outside the cluster and
        the members already replanned only); if conflicts remain, (2) the cluster's
        landing points are re-allocated
        among its members (:func:`~paraswarm.planning.reallocation.reallocate`: the
        priced costs plus a penalty per crossing approach), the members plan to their
        new points and replan sequentially (eq. 22-25), and steps (1) and (1b) are
        tried again; if conflicts remain, (3) the cluster is separated vertically
        (:meth:`_vertical`: neighbours glide at different brakes, so at different sink
        rates). What still conflicts is (4) reported (``conflict`` events, stage
        ``unresolved``). Every step is an ``escalation`` event and a record of the
        returned list (``step``, ``cluster`` 1-based, ``adopted``, ``time_s``, the
        closest distance before and after).

        Parameters
        ----------
        agents : every agent of the plan (0-based, sorted).
        t : the plan's time, s.
        states : the agents' measured 12-states at ``t``.
        cost_matrix : (n, M) priced costs of eq. 19 (rows in ``agents`` order).
        """
        out: list[dict] = []
        row = {a: r for r, a in enumerate(agents)}
        for step in ("joint", "prioritized", "reallocation", "vertical", "joint", "prioritized"):
            report = self.separation.conflicts(agents, t)
            if report.clean:
                break
            for cl in conflict_clusters(report.conflicts):
                cluster = [agents[b] for b in cl]
                t0 = time.perf_counter()
                before = self.separation.closest(self.separation.conflicts(agents, t), set(cl))
                if before == float("inf"):  # resolved by an earlier cluster's step
                    continue
                if step == "joint" and len(cluster) > self.replan.joint_max_size:
                    continue
                if step == "joint":
                    info = self._joint(cluster, agents, t, before)
                elif step == "prioritized":
                    info = self._prioritized(cluster, agents, t, before)
                elif step == "vertical":
                    if self.trim_brake is None or self.replan.stack_brake_step <= 0:
                        continue
                    info = self._vertical(cluster, agents, t, report)
                else:
                    info = self._reallocate(cluster, agents, t, states, cost_matrix, row, before)
                after = self.separation.closest(self.separation.conflicts(agents, t), set(cl))
                rec = {"step": step, "cluster": [a + 1 for a in cluster], "closest_before_m": before,
                       "closest_after_m": after, "time_s": time.perf_counter() - t0, **info}
                out.append(rec)
                self.events.emit("escalation", t, **rec)
        for c in self.separation.conflicts(agents, t).conflicts if out else []:
            self.events.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1],
                             min_distance_m=c.min_distance_m, at_s=c.time_s, stage="unresolved after escalation")
        return out

    def _restore(self, solutions: dict, t: float) -> None:
        """Give each agent of ``solutions`` that plan back (an escalation step undone)."""
        for a, sol in solutions.items():
            self.plans.take(self.transport.call(a, "impose", TrajectoryMsg(
                agent=a, t=t, kind="imposed", solution=sol, success=True, status="restored", solve_time_s=0.0)))

    def _joint(self, cluster: list[int], agents: list[int], t: float, before: float) -> dict:
        """Step (1): eq. 8 for ``cluster`` with the others frozen; adopted if it moves
        the cluster's closest conflict (``before``, m) farther apart."""
        rp = self.replan
        idx = [agents.index(a) for a in cluster]
        trajs = [self.plans.trajs[a] for a in agents]
        near = np.zeros(len(agents), dtype=bool)
        for b in idx:
            near |= min_distances_to(trajs, b, rp.clock_dt) < rp.relevance_radius_m
        near[idx] = False
        others = [agents[b] for b in np.flatnonzero(near)]
        res = plan_centralized([self.plans.solutions[a] for a in cluster], rp.d_request, aligned=True,
                               settings=self.landing, max_time_s=rp.joint_max_time_s, clock_dt=rp.clock_dt,
                               frozen=[self.plans.trajs[a] for a in others])
        info = {"frozen": [a + 1 for a in others], "success": res.success, "status": res.status,
                "iterations": res.iterations, "adopted": False}
        if not res.success:
            self.events.emit("solver_failure", t, solve="joint", status=res.status,
                             agents=[a + 1 for a in cluster], fallback="the cluster keeps its sequential plans")
            return info
        saved = {a: (self.plans.solutions[a], self.plans.trajs[a], self.plans.costs[a]) for a in cluster}
        for a, sol in zip(cluster, res.solutions):
            self.plans.solutions[a], self.plans.trajs[a], self.plans.costs[a] = sol, sol.trajectory, sol.control_energy
        if self.separation.closest(self.separation.conflicts(agents, t), set(idx)) > before:
            for a, sol in zip(cluster, res.solutions):
                self.plans.take(self.transport.call(a, "impose", TrajectoryMsg(
                    agent=a, t=t, kind="imposed", solution=sol, success=True, status="joint",
                    solve_time_s=res.time_s)))
            info["adopted"] = True
        else:
            for a, (sol, tr, c) in saved.items():
                self.plans.solutions[a], self.plans.trajs[a], self.plans.costs[a] = sol, tr, c
        return info

    def _prioritized(self, cluster: list[int], agents: list[int], t: float, before: float) -> dict:
        """Step (1b): prioritized planning of ``cluster``. In eq. 23's order each member
        re-solves eq. 25 against the parafoils outside the cluster and the members
        before it only (those after it adapt to it in turn), so that no sub-problem is
        posed against plans that are about to change. Adopted when it moves the
        cluster's closest conflict (``before``, m) farther apart; otherwise every member
        gets its plan back."""
        rp = self.replan
        idx = [agents.index(a) for a in cluster]
        saved = {a: self.plans.solutions[a] for a in cluster}
        order = [agents[b] for b in replan_order(idx, [self.plans.costs[a] for a in agents], rp.order)]
        done: set[int] = set()
        solves, failures = 0, 0
        for a in order:
            trajs = [self.plans.trajs[x] for x in agents]
            dmin = min_distances_to(trajs, agents.index(a), rp.clock_dt)
            obstacles = [agents[j] for j in np.flatnonzero(dmin < rp.relevance_radius_m)
                         if agents[j] not in cluster or agents[j] in done]
            done.add(a)
            if not obstacles or min(dmin[agents.index(o)] for o in obstacles) >= rp.d_plan:
                continue
            msg = self.transport.call(a, "replan", ReplanRequest(
                agent=a, t=t, frozen=[self.plans.trajs[o] for o in obstacles], obstacles=obstacles, d_s=rp.d_request,
                pass_index=0, soft_m=rp.soft_m))
            solves += 1
            self.events.emit("replan", t, agent=a + 1, pass_index=0, obstacles=[o + 1 for o in obstacles],
                             success=msg.success, status=msg.status, solve_time_s=msg.solve_time_s,
                             control_energy_before=self.plans.costs[a], control_energy_after=msg.control_energy,
                             separation_shortfall_m=msg.solution.separation_shortfall_m if msg.success
                             else float("nan"))
            if msg.success:
                self.plans.take(msg)
            else:
                failures += 1
        adopted = self.separation.closest(self.separation.conflicts(agents, t), set(idx)) > before
        if not adopted:
            self._restore(saved, t)
        return {"order": [a + 1 for a in order], "solves": solves, "failures": failures, "adopted": adopted}

    def _vertical(self, cluster: list[int], agents: list[int], t: float, report: ConflictReport) -> dict:
        """Step (3): vertical separation. The cluster's members are given glide brakes
        from ``trim - step, trim, trim + step`` (``replan.stack_brake_step``) by a
        greedy colouring of their conflict graph (most conflicts first; the trim where
        no conflicting neighbour has it, else the level fewest of them have), so that
        conflicting neighbours sink at different rates (the kinematic model's ``v_h``,
        ``v_d`` from the 6-DOF trim at each brake) and part vertically. The members off
        the trim fly that glide (:meth:`Agent.glide`: model, NMPC and correction about
        the new trim, a plan to their point), then the cluster replans sequentially.
        Adopted when it moves the cluster's closest conflict farther apart; otherwise
        every member gets its glide and plan back."""
        rp = self.replan
        trim = float(self.trim_brake)
        levels = [trim] + [b for b in (trim - rp.stack_brake_step, trim + rp.stack_brake_step) if 0.0 <= b < 0.9]
        idx = {agents.index(a): a for a in cluster}
        nbrs: dict[int, set[int]] = {a: set() for a in cluster}
        for c in report.conflicts:
            if c.i in idx and c.j in idx:
                nbrs[idx[c.i]].add(idx[c.j])
                nbrs[idx[c.j]].add(idx[c.i])
        brake: dict[int, float] = {}
        for a in sorted(cluster, key=lambda m: (-len(nbrs[m]), m)):
            used = [brake[o] for o in nbrs[a] if o in brake]
            brake[a] = min(levels, key=lambda b: (used.count(b), levels.index(b)))
        before = self.separation.closest(report, set(idx))
        saved = {a: (self.plans.solutions[a], self.brakes.get(a, trim)) for a in cluster}
        moved = [a for a in cluster if abs(brake[a] - saved[a][1]) > 1e-12]
        msgs = self.transport.map([(a, "glide", GlideRequest(agent=a, t=t, brake=brake[a])) for a in moved])
        for m in msgs:
            self.plans.take(m)
            self.brakes[m.agent] = brake[m.agent]
            if not m.success:
                self.events.emit("solver_failure", t, agent=m.agent + 1, solve="glide", status=m.status)
        if moved:
            self.separation.replan(agents, t, set(cluster), self.transport.map)
        adopted = bool(moved) and self.separation.closest(self.separation.conflicts(agents, t), set(idx)) > before
        if moved and not adopted:
            self.transport.map([(a, "glide", GlideRequest(agent=a, t=t, brake=saved[a][1])) for a in moved])
            for a in cluster:
                self.brakes[a] = saved[a][1]
            self._restore({a: saved[a][0] for a in cluster}, t)
        return {"brakes": [brake[a] for a in cluster], "moved": [a + 1 for a in moved], "adopted": adopted}

    def _reallocate(self, cluster: list[int], agents: list[int], t: float, states: dict, cost_matrix,
                    row: dict, before: float) -> dict:
        """Step (2): exchange the cluster's landing points (fewer crossing approaches at
        a priced cost), plan to them (eq. 21) and replan the cluster (eq. 22-25).
        Adopted when it moves the cluster's closest conflict (``before``, m) farther
        apart; otherwise every member gets its point and its plan back."""
        rp = self.replan
        idx = {agents.index(a) for a in cluster}
        saved = {a: (self.plans.solutions[a], self.assignment[a]) for a in cluster}
        ks = [self.assignment[a] for a in cluster]
        cost = np.asarray(cost_matrix)[np.ix_([row[a] for a in cluster], ks)]
        perm, info = reallocate(cost, [states[a][:2] for a in cluster], self.points[ks],
                                list(range(len(cluster))), rp.crossing_penalty, rp.reallocation_exhaustive)
        info["adopted"] = False
        if not info["changed"]:
            return info
        new_k = {a: ks[perm[m]] for m, a in enumerate(cluster)}
        msgs = self.transport.map([(a, "assign", LandingPointMsg(agent=a, k=int(new_k[a]),
                                                                 point=tuple(self.points[new_k[a]])))
                                   for a in cluster])
        for m in msgs:
            self.plans.take(m)
            self.assignment[m.agent] = int(new_k[m.agent])
            if not m.success:
                self.events.emit("solver_failure", t, agent=m.agent + 1, solve="assigned", status=m.status)
        self.events.emit("reallocation", t, agents=[a + 1 for a in cluster],
                         points=[int(new_k[a]) + 1 for a in cluster])
        info["points"] = [int(new_k[a]) + 1 for a in cluster]
        self.separation.replan(agents, t, set(cluster), self.transport.map)
        info["adopted"] = self.separation.closest(self.separation.conflicts(agents, t), idx) > before
        if not info["adopted"]:
            self.transport.map([(a, "assign", LandingPointMsg(agent=a, k=int(k), point=tuple(self.points[k])))
                                for a, (_, k) in saved.items()])
            for a, (_, k) in saved.items():
                self.assignment[a] = int(k)
            self._restore({a: sol for a, (sol, _) in saved.items()}, t)
            self.events.emit("reallocation", t, agents=[a + 1 for a in cluster],
                             points=[int(k) + 1 for _, k in saved.values()], restored=True)
        return info

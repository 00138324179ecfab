"""The coordinator's plan book and the sequential replanning among its agents (eq. 22-25).

:class:`PlanBook` holds what the agents sent back: each one's current solution,
trajectory, control energy and next guidance time. :class:`Separation` detects the
conflicts among their plans (eq. 22) and has the parafoils involved re-plan one by one
in ascending order of cost with the others frozen (eq. 23-25, Algorithm 1 lines 4-10),
asking them through whatever delivers a batch of requests; the plan at ``t_0`` and every
guidance round both use it.
"""

from __future__ import annotations

import time

from ..planning.conflicts import ConflictReport, detect_conflicts
from ..planning.landing import LandingSolution
from ..planning.replanning import PassResult, ReplanRecord, ReplanSettings, replan_passes
from ..planning.trajectory import KinematicTrajectory
from .events import EventLog
from .messages import FAULT_STATUSES, ReplanRequest, TrajectoryMsg

__all__ = ["PlanBook", "Separation"]


class PlanBook:
    """Each agent's current plan as the coordinator holds it (agent ids 0-based)."""

    def __init__(self):
        self.solutions: dict[int, LandingSolution] = {}
        self.trajs: dict[int, KinematicTrajectory] = {}
        self.costs: dict[int, float] = {}
        self.next_guidance: dict[int, float] = {}

    def take(self, msg: TrajectoryMsg) -> None:
        """Adopt the plan of trajectory message ``msg`` as its agent's."""
        self.solutions[msg.agent] = msg.solution
        self.trajs[msg.agent] = msg.trajectory
        self.costs[msg.agent] = msg.control_energy
        self.next_guidance[msg.agent] = msg.next_guidance_s


class Separation:
    """The sequential replanning among the coordinator's agents (eq. 22-25).

    Parameters
    ----------
    plans : PlanBook
        The plans it reads and updates.
    replan : ReplanSettings
    events : EventLog
        ``replan``, ``solver_failure`` and ``conflict`` events go here.
    """

    def __init__(self, plans: PlanBook, replan: ReplanSettings, events: EventLog):
        self.plans = plans
        self.settings = replan
        self.events = events

    def replan(self, agents: list[int], t: float, replannable: set[int] | None, send) -> tuple[PassResult, float]:
        """Eq. 22-25 among ``agents`` (Algorithm 1 lines 4-10): detect their conflicts and have
        those involved re-solve one by one (a wave of them at once where independent) with
        the others frozen; only ``replannable`` agents (None: all) may re-solve.
        ``send(calls)`` delivers a batch of requests and returns the replies (those whose
        status is in :data:`FAULT_STATUSES` keep the agent's previous plan). Returns the
        passes' result and their wall time, s."""
        trajs = [self.plans.trajs[a] for a in agents]
        costs = [self.plans.costs[a] for a in agents]
        rp = self.settings

        def request(b, obstacles, pass_index):
            a = agents[b]
            return (a, "replan", ReplanRequest(
                agent=a, t=t, frozen=[trajs[j] for j in obstacles], obstacles=[agents[j] for j in obstacles],
                d_s=rp.d_request, pass_index=pass_index, soft_m=rp.soft_m))

        def reply(b, obstacles, pass_index, msg):
            a = agents[b]
            before = costs[b]
            shortfall = msg.solution.separation_shortfall_m if msg.success else float("nan")
            self.events.emit("replan", t, agent=a + 1, pass_index=pass_index + 1,
                             obstacles=[agents[j] + 1 for j in obstacles], success=msg.success, status=msg.status,
                             solve_time_s=msg.solve_time_s, control_energy_before=before,
                             control_energy_after=msg.control_energy, separation_shortfall_m=shortfall)
            if not msg.success and msg.status not in FAULT_STATUSES:
                self.events.emit("solver_failure", t, agent=a + 1, solve="replan", status=msg.status)
            if msg.status not in FAULT_STATUSES:
                self.plans.take(msg)
            rec = ReplanRecord(parafoil=a, pass_index=pass_index, obstacles=[agents[j] for j in obstacles],
                               success=msg.success, status=msg.status, iterations=msg.iterations,
                               solve_time_s=msg.solve_time_s, control_energy_before=before,
                               control_energy_after=msg.control_energy, kept_previous=not msg.success,
                               shortfall_m=shortfall)
            return rec, (msg.trajectory if msg.success else None), msg.control_energy

        def solve_one(b, obstacles, pass_index):
            return reply(b, obstacles, pass_index, send([request(b, obstacles, pass_index)])[0])

        def solve_batch(jobs):  # one wave: the agents' workers solve it in parallel
            msgs = send([request(*job) for job in jobs])
            return [reply(*job, msg) for job, msg in zip(jobs, msgs)]

        repl = None if replannable is None else {b for b, a in enumerate(agents) if a in replannable}
        t0 = time.perf_counter()
        res = replan_passes(trajs, costs, rp, solve_one, t_start=t, replannable=repl, solve_batch=solve_batch)
        elapsed = time.perf_counter() - t0
        for c in res.conflicts_before.conflicts:
            self.events.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1],
                             min_distance_m=c.min_distance_m, at_s=c.time_s, stage="detected")
        for c in res.conflicts_after.conflicts:
            self.events.emit("conflict", t, pair=[agents[c.i] + 1, agents[c.j] + 1],
                             min_distance_m=c.min_distance_m, at_s=c.time_s, stage="unresolved")
        return res, elapsed

    def conflicts(self, agents: list[int], t: float) -> ConflictReport:
        """The conflicts (eq. 22, at ``d_plan``) among the current plans of ``agents`` from ``t``."""
        rp = self.settings
        return detect_conflicts([self.plans.trajs[a] for a in agents], rp.d_plan, rp.clock_dt,
                                [self.plans.costs[a] for a in agents], t)

    @staticmethod
    def closest(report: ConflictReport, members: set[int]) -> float:
        """The smallest distance of a conflict involving ``members`` (inf if none)."""
        return min((c.min_distance_m for c in report.conflicts if c.i in members or c.j in members),
                   default=float("inf"))

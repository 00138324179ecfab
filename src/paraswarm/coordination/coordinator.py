"""The coordinator: allocation, collision detection, replanning order (Algorithm 1 of the seed).

The coordinator owns no solver of the agents: it asks them through a
:class:`~paraswarm.coordination.transport.Transport` and keeps what they send back,
each agent's current trajectory and control energy
(:class:`~paraswarm.coordination.separation.PlanBook`). It composes the pieces that do
each job: the plan at ``t_0`` and its escalation
(:class:`~paraswarm.coordination.initial_plan.InitialPlanner`: cost rows, eq. 19;
allocation, eq. 18; trajectories; conflict removal, eq. 22-25, or the centralized
baseline, eq. 8), the sequential replanning among the airborne
(:class:`~paraswarm.coordination.separation.Separation`), the declarations of
non-cooperative vehicles and their beacons
(:class:`~paraswarm.coordination.declarations.Declarations`) and the off-schedule
re-plans of pairs closing in flight
(:class:`~paraswarm.coordination.proximity.ProximityPolicy`). Itself it runs the
guidance rounds: it collects the due agents' re-plans and has the conflicts among the
airborne removed. A failed solve of an agent leaves its last good trajectory frozen
here; every failure is an event.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..planning.landing import LandingSettings
from ..planning.replanning import ReplanSettings
from .declarations import Declarations
from .events import EventLog
from .initial_plan import InitialPlan, InitialPlanner
from .messages import FAULT_STATUSES, GuidanceRequest, TrajectoryMsg, valid_reply
from .proximity import ProximityPolicy
from .separation import PlanBook, Separation
from .transport import AgentError, Transport, Undelivered

__all__ = ["Coordinator", "InitialPlan", "RoundRecord"]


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
    trim_brake : float, optional
        The agents' glide trim brake: the vertical separation's middle level (None: no
        vertical step).
    """

    def __init__(self, transport: Transport, points, replan: ReplanSettings, events: EventLog,
                 landing: LandingSettings | None = None, proximity: ProximityPolicy | None = None,
                 trim_brake: float | None = None):
        self.transport = transport
        self.replan = replan
        self.events = events
        self.proximity = proximity
        self.plans = PlanBook()
        self.separation = Separation(self.plans, replan, events)
        self.initial = InitialPlanner(transport, points, replan, events, self.plans, self.separation, landing,
                                      trim_brake)
        self.declarations = Declarations(self.plans, events)
        self.rounds: list[RoundRecord] = []
        #: The replies lost and rejected in flight (beyond the paper).
        self.counts = {"rejected_messages": 0, "lost_messages": 0}

    # ------------------------------------------------------------------ the pieces' state, read here
    points = property(lambda self: self.initial.points, doc="(M, 2) landing points, m.")
    assignment = property(lambda self: self.initial.assignment, doc="Each agent's landing point (index).")
    landing = property(lambda self: self.initial.landing, doc="The agents' landing settings.")
    trim_brake = property(lambda self: self.initial.trim_brake, doc="The vertical separation's middle glide.")
    brakes = property(lambda self: self.initial.brakes, doc="Each agent's glide brake where not the trim.")
    solutions = property(lambda self: self.plans.solutions, doc="Each agent's current solution.")
    trajs = property(lambda self: self.plans.trajs, doc="Each agent's current trajectory.")
    costs = property(lambda self: self.plans.costs, doc="Each agent's current control energy.")
    next_guidance = property(lambda self: self.plans.next_guidance, doc="Each agent's next guidance time, s.")
    noncooperative = property(lambda self: self.declarations.noncooperative,
                              doc="The agents declared non-cooperative and when, s.")
    last_heard = property(lambda self: self.declarations.last_heard,
                          doc="When each agent's last valid guidance reply came, s.")

    def initial_plan(self, t: float, states: dict[int, np.ndarray], method: str = "sequential",
                     replanning: bool = True, verify: bool = False, compare_centralized: bool = False,
                     centralized_max_time_s: float = 120.0, wind: np.ndarray | None = None,
                     times: dict[int, float] | None = None) -> InitialPlan:
        """Algorithm 1 lines 1-2 and the first detection / replanning (or eq. 8):
        :meth:`InitialPlanner.plan <paraswarm.coordination.initial_plan.InitialPlanner.plan>`
        (``times``: each agent's release time, where its ``states`` hold)."""
        return self.initial.plan(t, states, method, replanning, verify, compare_centralized,
                                 centralized_max_time_s, wind, times)

    def declare_noncooperative(self, a: int, t: float, reason: str) -> None:
        """From ``t`` agent ``a`` is non-cooperative (:meth:`Declarations.declare
        <paraswarm.coordination.declarations.Declarations.declare>`)."""
        self.declarations.declare(a, t, reason)

    def beacon(self, a: int, t: float, position, velocity, z_f: float, wind=(0.0, 0.0),
               turn_rate: float = 0.0) -> None:
        """A non-cooperative vehicle's plan from its beacon at ``t`` (:meth:`Declarations.beacon
        <paraswarm.coordination.declarations.Declarations.beacon>`)."""
        self.declarations.beacon(a, t, position, velocity, z_f, wind, turn_rate)

    def silent_for(self, a: int, t: float) -> float:
        """How long agent ``a`` has sent no valid guidance reply, s (since its plan at t0)."""
        return self.declarations.silent_for(a, t)

    # ------------------------------------------------------------------ each guidance round
    def proximity_replans(self, t: float, pos, vel, idx, flown, heights: dict, above, due) -> list[int]:
        """The agents to re-plan off schedule at control time ``t`` because their measured
        motion closes on another's (:meth:`ProximityPolicy.select`, with this
        coordinator's plans); emits a ``proximity`` event when there are any."""
        if self.proximity is None:
            return []
        extra = self.proximity.select(t, pos, vel, idx, flown, self.plans.trajs, heights, above, due)
        if extra:
            self.events.emit("proximity", t, agents=[a + 1 for a in extra],
                             horizon_s=self.proximity.settings.proximity_horizon_s)
        return extra

    def due(self, t: float, airborne: list[int]) -> list[int]:
        """The airborne agents whose next guidance update is due at ``t``."""
        return [a for a in airborne if t >= self.plans.next_guidance.get(a, 0.0) - 1e-9]

    def _kept(self, a: int, t: float, method: str, status: str) -> TrajectoryMsg:
        """The reply that stands for one not taken: the agent's previous reference kept."""
        return TrajectoryMsg(agent=a, t=float(t), kind=method, solution=self.plans.solutions[a], success=False,
                             status=status, solve_time_s=0.0, next_guidance_s=self.plans.next_guidance[a])

    def _map_in_flight(self, t: float, calls: list) -> list:
        """``transport.map`` for the loop's re-plans: an agent that raises is reported
        (an ``agent_error`` event) and answered for, so that the run goes on; the reply
        in its place keeps the agent's previous reference (``success`` False, status
        ``agent_error``) and it is due again at the next control period. A reply the link
        did not deliver (:class:`~paraswarm.coordination.transport.Undelivered`) is lost
        (``message_lost``) or on its way (``message_delayed``, taken by :meth:`deliver`
        when it arrives); one that fails :func:`valid_reply` is rejected
        (``message_rejected``); each stands as the previous reference (beyond the
        paper)."""
        replies = self.transport.map(calls, errors="return")
        out = []
        for (a, method, _), r in zip(calls, replies):
            if isinstance(r, AgentError):
                self.events.emit("agent_error", t, agent=a + 1, method=method, error=str(r).splitlines()[0],
                                 fallback="previous reference kept")
                r = self._kept(a, t, method, "agent_error")
            elif isinstance(r, Undelivered) and r.delay_s is None:
                self.counts["lost_messages"] += 1
                self.events.emit("message_lost", t, agent=a + 1, method=method)
                r = self._kept(a, t, method, "message_lost")
            elif isinstance(r, Undelivered):
                self.events.emit("message_delayed", t, agent=a + 1, method=method, delay_s=r.delay_s)
                r = self._kept(a, t, method, "message_delayed")
            else:
                r = self._checked(r, t, a, method)
            if r.status not in FAULT_STATUSES:
                self.declarations.heard(a, t)
            out.append(r)
        return out

    def _checked(self, r, t: float, a: int, method: str) -> TrajectoryMsg:
        """Reply ``r`` of agent ``a`` if :func:`valid_reply` takes it at ``t``, else (a
        ``message_rejected`` event) the previous reference kept in its place."""
        why = valid_reply(r, t, self.plans.solutions.get(a))
        if not why:
            return r
        self.counts["rejected_messages"] += 1
        self.events.emit("message_rejected", t, agent=a + 1, method=method, reason=why)
        return self._kept(a, t, method, "message_rejected")

    def deliver(self, t: float) -> list[int]:
        """Take the late replies that have arrived by ``t`` (``transport.arrivals``; the
        plans they carry become the coordinator's, when valid); returns their agents."""
        ready = self.transport.arrivals(t)
        for m in ready:
            if m.agent not in self.declarations.noncooperative:
                if self._checked(m, t, m.agent, m.kind).status == "message_rejected":
                    continue
                self.plans.take(m)
                self.declarations.heard(m.agent, t)
        return [m.agent for m in ready]

    def guidance_round(self, t: float, states: dict[int, np.ndarray], due: list[int], airborne: list[int],
                       replanning: bool = True, extra: list[int] = (), frozen=(),
                       wind: np.ndarray | None = None) -> RoundRecord:
        """Collect the due agents' re-plans (Algorithm 2 line 4), then detect and replan
        among the airborne (Algorithm 1 lines 4-10); only agents re-planned now (from the
        present state) may re-solve, the others stay frozen. ``extra`` agents re-plan
        off their schedule (a pair found closing in between rounds); ``frozen`` agents
        never re-solve for separation. ``wind``: the wind by height sent with the
        requests (rows ``(height m, d_x, d_y)``, the deviation from the forecast,
        :mod:`.sensing`), or None."""
        extra = [a for a in extra if a not in due]
        due = list(due) + extra
        msgs = self._map_in_flight(t, [(a, "guidance", GuidanceRequest(t=t, x=states[a], scheduled=a not in extra,
                                                                       wind=wind)) for a in due])
        failures = []
        for m in msgs:
            if m.agent in self.declarations.noncooperative or m.status in FAULT_STATUSES:  # a beacon, or the plan kept
                continue
            self.plans.take(m)
            if m.status == "Terminal_Miss":  # adopted: the closest approach the model has
                miss = m.solution.terminal_miss
                self.events.emit("terminal_miss", t, agent=m.agent + 1, solve="guidance",
                                 miss_xy_m=float(np.hypot(miss[0], miss[1])), miss_h_m=float(miss[2]),
                                 miss_psi_deg=float(np.degrees(miss[3])))
            elif not m.success:
                failures.append(m.agent)
                self.events.emit("solver_failure", t, agent=m.agent + 1, solve="guidance", status=m.status,
                                 fallback="previous reference kept")
        conflicts, replanned, elapsed, clean = 0, [], 0.0, True
        if replanning and len(airborne) > 1:
            fresh = set(due) - set(failures) - set(frozen) - set(self.declarations.noncooperative)
            res, elapsed = self.separation.replan(sorted(airborne), t, fresh, lambda calls: self._map_in_flight(t, calls))
            conflicts = len(res.conflicts_before.conflicts)
            replanned = [sorted(airborne)[b] for b in res.replanned]
            clean = res.conflicts_after.clean
        rec = RoundRecord(t=t, agents=list(due), guidance_max_s=max((m.solve_time_s for m in msgs), default=0.0),
                          failures=failures, conflicts=conflicts, replanned=replanned, replanning_s=elapsed,
                          clean=clean)
        self.rounds.append(rec)
        return rec

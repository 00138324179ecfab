"""Retargeting in flight: a landing point closed or moved at a given time, and the
alternate points (beyond the paper, whose drop zone does not change).

At the first control time from a ``[[retarget]]`` event's ``at_s``
(:class:`~paraswarm.scenario.retargets.RetargetSpec`) the coordinator takes the change
(a ``retarget`` event) and re-allocates the vehicles still airborne as at ``t_0``:
every cooperative vehicle above the ground prices the open points and the alternates
from one solve (eq. 11-17, :meth:`Agent.price <paraswarm.coordination.agent.Agent.price>`
from its measured state), :func:`choose` assigns them (eq. 18-20 on what is left open),
and the vehicles given a new point, or whose point moved, plan to it (eq. 21,
:meth:`Agent.assign <paraswarm.coordination.agent.Agent.assign>` with a
:class:`~paraswarm.coordination.messages.LandingPointMsg`) and the conflicts they bring
are removed with the others frozen (eq. 22-25). A ``reallocated`` event lists every
vehicle's old and new point and why. The coordinator's assignment and points are
updated, so the touchdowns are measured against the point each vehicle was finally
given.

Which vehicles and points take part:

* re-allocated: the airborne vehicles above the ground whose computer answers and that
  are not declared non-cooperative; every other vehicle (landed, silent,
  non-cooperative, not flown) keeps its point, and that point is taken (a vehicle that
  cannot be told lands on its point even if it closed: the ``reallocated`` event says
  so under ``kept``);
* the columns: the scenario's landing points not closed and the alternates
  (``landing.alternates``), less the points kept by the others. The coordinator's
  points are the scenario's (as moved) followed by the alternates from the first event
  on: an alternate's index is ``M + j``.

A point is within a vehicle's reach when its priced cost is finite and below the
failure cost, the vehicle's reference solve succeeded, and the point lies within
:data:`REACH_FRACTION` of the still-air glide range (the trim's ``v_h`` times the
descent time ``h / v_d``) about where the forecast's mean wind below it drifts the
vehicle over its descent. A vehicle whose reference solve failed keeps its point where
that point is open and in glide reach; any other vehicle with no open point in reach
goes to the nearest alternate in reach (by that drifted distance), or, with none in
reach, to the nearest of the alternates left and its own point if open (it is not sent
farther); the others are allocated eq. 18's way with the alternates priced above
every open point (:data:`ALTERNATE_COST`), so that as few vehicles as possible take an
alternate and, among those allocations, the priced cost is least. The vehicles whose
point changes then exchange their new points for fewer crossing straight approaches
(:func:`~paraswarm.planning.reallocation.reallocate`, the plan's escalation remedy,
with ``replan.crossing_penalty``). The alternates are priced by the same sensitivity
about the area centre's solve: far from the centre the second-order estimate is rough
(it only orders them; the plan to the chosen one is solved in full).
"""

from __future__ import annotations

import numpy as np

from ..models.trim import kinematic_speeds
from ..planning.allocation import allocate
from ..planning.plan import FAILED_COST
from ..planning.reallocation import reallocate
from ..wind.estimation import EstimatedProfile
from .events import EventLog
from .messages import FAULT_STATUSES, LandingPointMsg, PriceRequest
from .transport import AgentError

__all__ = ["ALTERNATE_COST", "REACH_FRACTION", "UNREACHED_COST", "Retargeting", "choose", "glide_reach"]

#: A point is in reach within this fraction of the still-air glide range about the
#: drifted position (the rest is left for the turns and the terminal heading).
REACH_FRACTION = 0.9
#: Added to an alternate's priced cost in the allocation: more than any sum of priced
#: costs (those are below :data:`~paraswarm.planning.plan.FAILED_COST`).
ALTERNATE_COST = 1e9
#: The cost of a point out of a vehicle's reach in the allocation (plus its drifted
#: distance, m): above every alternate in reach.
UNREACHED_COST = 1e12


def glide_reach(positions, heights, points, v_h: float, v_d: float, drift_winds) -> tuple[np.ndarray, np.ndarray]:
    """Which ``points`` each vehicle can glide to, and how far.

    Parameters
    ----------
    positions : (n, 2) horizontal positions, m.
    heights : (n,) heights above the landing area, m.
    points : (C, 2) points, m.
    v_h, v_d : float
        The glide's horizontal and sink speeds, m/s.
    drift_winds : (n, 2) mean wind below each vehicle, m/s.

    Returns
    -------
    (ndarray (n, C) bool, ndarray (n, C))
        In reach (within :data:`REACH_FRACTION` of the still-air range ``v_h h / v_d``
        about the position drifted by the wind over the descent ``h / v_d``), and the
        distance from that drifted position, m.
    """
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    h = np.maximum(np.asarray(heights, dtype=float).reshape(-1), 0.0)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    descent = h / v_d
    centre = pos + np.asarray(drift_winds, dtype=float).reshape(-1, 2) * descent[:, None]
    dist = np.linalg.norm(pts[None, :, :] - centre[:, None, :], axis=2)
    return dist <= REACH_FRACTION * v_h * descent[:, None], dist


def choose(cost, reach, alternate, distance, reference_ok, current, starts, points, penalty: float,
           exhaustive: int = 7) -> tuple[list[int], list[str]]:
    """Each re-allocated vehicle's point among the columns left (beyond the paper).

    Parameters
    ----------
    cost : (n, C) priced costs (eq. 19's rows on the columns).
    reach : (n, C) bool, the points in glide reach (:func:`glide_reach`).
    alternate : (C,) bool, which columns are alternates.
    distance : (n, C) drifted distances, m (:func:`glide_reach`).
    reference_ok : (n,) bool, the vehicles whose reference solve succeeded.
    current : (n,) each vehicle's column now, -1 where its point is no column (closed).
    starts : (n, 2) horizontal positions, m; ``points`` (C, 2) the columns' points, m.
    penalty : float
        Cost per pair of crossing straight approaches among the vehicles whose point
        changes (:func:`~paraswarm.planning.reallocation.reallocate`).
    exhaustive : int
        :func:`reallocate`'s exhaustive size.

    Returns
    -------
    (list of int, list of str)
        Each vehicle's column (-1: none was left, it keeps its point) and why.
    """
    cost = np.asarray(cost, dtype=float).reshape(len(current), -1)
    n, C = cost.shape
    alternate = np.asarray(alternate, dtype=bool).reshape(C)
    reach = np.asarray(reach, dtype=bool).reshape(n, C)
    distance = np.asarray(distance, dtype=float).reshape(n, C)
    ok = np.asarray(reference_ok, dtype=bool).reshape(n)
    cur = [int(c) for c in np.asarray(current).reshape(n)]
    usable = reach & np.isfinite(cost) & (cost < FAILED_COST) & ok[:, None]
    out, why = [-1] * n, ["no point left: keeps its point"] * n
    stranded = [i for i in range(n) if not (usable[i] & ~alternate).any()]
    taken: set[int] = set()
    for i in [i for i in stranded if not ok[i] and cur[i] >= 0 and reach[i, cur[i]]]:
        # its reference solve failed, its point is open and in glide reach: nothing says it
        # cannot land there, so it is not sent off to an alternate
        out[i] = cur[i]
        taken.add(cur[i])
        why[i] = "kept: its reference solve failed, its point in glide reach"
    stranded = [i for i in stranded if out[i] < 0]
    for i in sorted(stranded, key=lambda i: (int((reach[i] & alternate).sum()), i)):  # fewest options first
        left = [c for c in range(C) if alternate[c] and c not in taken]
        near = [c for c in left if reach[i, c]]
        own = [cur[i]] if cur[i] >= 0 and cur[i] not in taken and not near else []
        if not (left or own):
            continue
        # with nothing in reach, the nearest of the alternates left and its own open point:
        # a vehicle is not sent from its point to an alternate farther still
        out[i] = min(near or left + own, key=lambda c: (distance[i, c], c))
        taken.add(out[i])
        why[i] = ("no open point in reach: nearest alternate in reach" if near else
                  "no point in reach: its own the nearest" if out[i] == cur[i] else
                  "no point in reach: nearest alternate")
    rest = [i for i in range(n) if i not in stranded and out[i] < 0]
    free = [c for c in range(C) if c not in taken]
    if rest:
        tiered = np.where(usable, cost, UNREACHED_COST + distance) + np.where(alternate, ALTERNATE_COST, 0.0)[None, :]
        sub = tiered[np.ix_(rest, free)]
        if len(free) < len(rest):  # columns that mean "keep the point": only when nothing is left
            sub = np.hstack([sub, np.full((len(rest), len(rest) - len(free)), 10 * UNREACHED_COST)])
        for i, j in zip(rest, allocate(sub)):
            if j < len(free):
                out[i] = free[j]
        moved = [i for i in rest if out[i] >= 0 and out[i] != cur[i]]
        if len(moved) > 1:  # the movers exchange their new points for fewer crossing approaches
            ks = [out[i] for i in moved]
            perm, _ = reallocate(tiered[np.ix_(moved, ks)], np.asarray(starts, dtype=float)[moved],
                                 np.asarray(points, dtype=float)[ks], list(range(len(moved))), penalty, exhaustive)
            for m, i in enumerate(moved):
                out[i] = ks[perm[m]]
        for i in rest:
            c = out[i]
            if c < 0:
                continue
            if c == cur[i]:
                why[i] = "kept"
            elif alternate[c]:
                why[i] = "alternate: no open point left for it" if usable[i, c] else "alternate out of reach"
            elif not usable[i, c]:
                why[i] = "out of reach: no point in reach left"
            else:
                why[i] = "re-allocated" if cur[i] >= 0 else "its point closed"
    return out, why


class Retargeting:
    """The scenario's ``[[retarget]]`` events and the coordinator's answer to them.

    Parameters
    ----------
    coord : Coordinator
        Its points and assignment are updated.
    transport : Transport
    events : EventLog
    retargets : sequence of RetargetSpec
    alternates : (A, 2) alternate points, m.
    z_f : float
        The landing altitude, m.
    forecast : WindProfile
        The forecast's wind by height (the reach's drift).
    trim_brake : float
        The glide trim brake (the reach's ``v_h``, ``v_d``).
    replan_floor_m : float
        A vehicle below this height does not re-solve for separation.
    replanning : bool
        Remove the conflicts the new plans bring (eq. 22-25).
    penalty : float, exhaustive : int
        :func:`choose`'s crossing penalty and exhaustive size.

    Attributes
    ----------
    closed : set of int
        The scenario's points (0-based) closed now.
    record : list of dict
        Each re-allocation: ``t``, ``changes`` and ``kept`` (as the ``reallocated`` event).
    """

    def __init__(self, coord, transport, events: EventLog, retargets, alternates, z_f: float, forecast,
                 trim_brake: float, replan_floor_m: float, replanning: bool = True, penalty: float = 1.0,
                 exhaustive: int = 7):
        self.coord, self.transport, self.events = coord, transport, events
        self.pending = sorted(retargets, key=lambda e: e.at_s)
        self.alternates = np.asarray(alternates, dtype=float).reshape(-1, 2)
        self.m = len(coord.points)
        self.z_f, self.forecast, self.trim_brake = float(z_f), forecast, float(trim_brake)
        self.replan_floor_m, self.replanning = replan_floor_m, replanning
        self.penalty, self.exhaustive = penalty, exhaustive
        self.closed: set[int] = set()
        self.record: list[dict] = []
        self._extended = False

    @classmethod
    def of_flight(cls, flight) -> "Retargeting":
        """The retargeting of a :class:`~paraswarm.loop.coordinated.Flight` (its scenario's
        events and alternates, its coordinator, transport, events and settings)."""
        sc, tree = flight.sc, flight.tree
        return cls(flight.coord, flight.transport, flight.events, sc.retargets, sc.landing.alternates,
                   sc.landing.altitude, sc.wind.forecast, sc.vehicle.trim_brake, tree.phases.replan_floor_m,
                   tree.run.replanning, tree.replan.crossing_penalty, tree.replan.reallocation_exhaustive)

    def _label(self, k: int) -> dict:
        """A coordinator point ``k`` for the events: 1-based ``point`` (alternates after
        the scenario's) and the 1-based ``alternate`` or None."""
        return {"point": int(k) + 1, "alternate": int(k) - self.m + 1 if k >= self.m else None}

    def step(self, p, wind=None) -> None:
        """At control time ``p.t`` (a :class:`~paraswarm.loop.coordinated.Period`): take the
        events due and re-allocate; ``wind`` is the wind table sent with the price
        requests (:mod:`.sensing`), or None."""
        t = p.t
        due = [e for e in self.pending if e.at_s <= t + 1e-9]
        if not due:
            return
        self.pending = [e for e in self.pending if e.at_s > t + 1e-9]
        coord = self.coord
        points = coord.points.copy()
        if not self._extended:  # the alternates become the coordinator's points M..M+A-1
            points = np.vstack([points, self.alternates])
            self._extended = True
        moved = set()
        for e in due:
            k = e.point - 1
            if e.action == "close":
                self.closed.add(k)
            else:
                self.closed.discard(k)
                points[k] = e.to
                moved.add(k)
            self.events.emit("retarget", t, point=e.point, action=e.action, at_s=e.at_s,
                             **({"to": [float(v) for v in e.to]} if e.action == "move" else {}))
        coord.initial.points = points
        self._reallocate(p, wind, moved)

    def _reallocate(self, p, wind, moved: set[int]) -> None:
        """Eq. 18-21 for the cooperative airborne vehicles on the points left open."""
        coord, t = self.coord, p.t
        asg = coord.initial.assignment
        points = coord.points
        silent = set(getattr(p, "silent", ()))
        cands = [a for a in p.airborne if a in p.above and a not in silent and a not in coord.noncooperative
                 and a not in getattr(p, "opening", ())]  # an agent not started is not asked
        open_cols = [k for k in range(len(points)) if k not in self.closed]
        replies = self.transport.map([(a, "price", PriceRequest(t=t, x=p.states[a], points=points[open_cols],
                                                                wind=wind)) for a in cands], errors="return")
        rows = {}
        for a, r in zip(cands, replies):
            if isinstance(r, AgentError):
                self.events.emit("agent_error", t, agent=a + 1, method="price", error=str(r).splitlines()[0],
                                 fallback="keeps its point")
            else:
                rows[a] = r
        cands = [a for a in cands if a in rows]
        held = {asg[a] for a in range(len(asg)) if a not in rows}
        cols = [k for k in open_cols if k not in held]
        at = [open_cols.index(k) for k in cols]  # each column in the priced points
        kept = [{"agent": a + 1, **self._label(asg[a]), "reason": self._why_kept(a, silent)}
                for a in range(len(asg)) if a not in rows and asg[a] in self.closed and a in p.airborne]
        changes: list[dict] = []
        new: set[int] = set()  # the vehicles flying a new plan
        if cands:
            cost = np.array([np.asarray(rows[a].second_order, dtype=float)[at] for a in cands])
            cost = cost.reshape(len(cands), -1)
            ok = np.array([bool(rows[a].reference_ok) for a in cands])
            xy = np.array([p.states[a][:2] for a in cands])
            h = np.array([p.states[a][2] - self.z_f for a in cands])
            known = EstimatedProfile(self.forecast, wind)  # the forecast and the table sent
            drift = np.array([known.mean_between(0.0, max(hh, 0.0)) for hh in h]).reshape(-1, 2)
            ks = kinematic_speeds(None, self.trim_brake)
            reach, dist = glide_reach(xy, h, points[cols], ks.v_h, ks.v_d, drift)
            current = [cols.index(asg[a]) if asg[a] in cols else -1 for a in cands]
            choice, why = choose(cost, reach, np.array([k >= self.m for k in cols]), dist, ok, current, xy,
                                 points[cols], self.penalty, self.exhaustive)
            send = []
            for i, a in enumerate(cands):
                if choice[i] < 0:
                    if asg[a] in self.closed:
                        kept.append({"agent": a + 1, **self._label(asg[a]), "reason": why[i]})
                    continue
                k = cols[choice[i]]
                if k == asg[a] and k not in moved:
                    continue
                send.append((a, "assign", LandingPointMsg(agent=a, k=at[choice[i]], point=tuple(points[k]))))
                changes.append({"agent": a + 1, "from": self._label(asg[a]), "to": self._label(k),
                                "reason": "its point moved" if k == asg[a] else why[i],
                                "priced_cost": float(cost[i, choice[i]]), "in_reach": bool(reach[i, choice[i]])})
            replied = coord._map_in_flight(t, send) if send else []  # faults of the link and agents answered for
            for (a, _, msg), m, c in zip(send, replied, changes):
                if m.status in FAULT_STATUSES:
                    c["to"], c["reason"] = c["from"], f"not told ({m.status}): keeps its point"
                    continue
                coord.plans.take(m)
                asg[a] = cols[at.index(msg.k)]
                new.add(a)
                if not m.success:
                    self.events.emit("solver_failure", t, agent=a + 1, solve="assigned", status=m.status,
                                     fallback="the best plan to the new point is flown")
        self.events.emit("reallocated", t, changes=changes, kept=kept,
                         closed=sorted(k + 1 for k in self.closed))
        self.record.append({"t": t, "changes": changes, "kept": kept})
        if self.replanning and new and len(p.airborne) > 1:
            low = {a for a in p.airborne if p.states[a][2] - self.z_f < self.replan_floor_m}
            fresh = new - low - silent - set(coord.noncooperative)
            coord.separation.replan(sorted(p.airborne), t, fresh, lambda calls: coord._map_in_flight(t, calls))

    def _why_kept(self, a: int, silent: set) -> str:
        """Why airborne agent ``a`` was not re-allocated."""
        if a in silent:
            return "silent: keeps its point"
        if a in self.coord.noncooperative:
            return "non-cooperative: keeps its point"
        return "not re-allocated: keeps its point"

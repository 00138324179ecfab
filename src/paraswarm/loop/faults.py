"""The scenario's injected faults as the simulated world applies them (beyond the paper).

The ``[[fault]]`` tables (:mod:`~paraswarm.scenario.faults`) act on the truth side of
the closed loop, never inside the agents or the coordinator: the vehicle faults
(``controls-stuck``, ``canopy``) in the truth simulator
(:class:`~paraswarm.sim.vehicle_faults.VehicleFaults`); the agent's computer off
(``agent-off``: the loop asks it nothing); and, in :class:`FaultyLink`, the transport
between coordinator and agents, which loses, corrupts or delays the agents' replies in
flight (``link-drop``, ``garbage``, ``link-delay``) and makes their NMPC solves longer on
the loop's clock (``solver-slow``). :class:`FaultInjector` says which faults act when
and records every start and end as a ``fault`` event.

The coordinator's answer (:mod:`~paraswarm.coordination.declarations`) sees only what a
real one would: replies that are missing, late or invalid, and every vehicle's measured
position and velocity, which reach it independently of its agent (as ADS-B does).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..coordination.events import EventLog
from ..coordination.messages import DeadlineMissed
from ..coordination.transport import AgentError, Transport, Undelivered
from ..scenario.faults import FaultSpec

__all__ = ["FaultInjector", "FaultyLink", "corrupted"]


class FaultInjector:
    """The faults of one run.

    Parameters
    ----------
    faults : sequence of FaultSpec
    seed : int
        The run's seed (the message losses of ``link-drop`` draw from it).
    events : EventLog
    """

    def __init__(self, faults, seed: int, events: EventLog):
        self.faults: tuple[FaultSpec, ...] = tuple(faults)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
        self.events = events
        self._started: set[int] = set()
        self._ended: set[int] = set()

    def __bool__(self) -> bool:
        return bool(self.faults)

    def _active(self, kind: str, agent: int, t: float) -> list[FaultSpec]:
        return [f for f in self.faults if f.kind == kind and f.hits(agent) and f.active(t)]

    def tick(self, t: float) -> None:
        """At control time ``t``: emit the ``fault`` events of the faults starting or
        ending now."""
        for k, f in enumerate(self.faults):
            if k not in self._started and t >= f.t_start_s - 1e-9:
                self._started.add(k)
                self.events.emit("fault", t, **f.to_dict(), phase="start")
            if k in self._started and k not in self._ended and t >= f.t_end_s - 1e-9:
                self._ended.add(k)
                self.events.emit("fault", t, **f.to_dict(), phase="end")

    def silent(self, agent: int, t: float) -> bool:
        """The agent's computer is off at ``t``."""
        return bool(self._active("agent-off", agent, t))

    def extra_solve_s(self, agent: int, t: float) -> float:
        """How much longer each solve of the agent takes at ``t`` (``solver-slow``), s."""
        return float(sum(f.param("extra_s") for f in self._active("solver-slow", agent, t)))

    def delay_s(self, agent: int, t: float) -> float:
        """How late the agent's replies reach the coordinator at ``t`` (``link-delay``), s."""
        return float(sum(f.param("delay_s") for f in self._active("link-delay", agent, t)))

    def fate(self, agent: int, t: float) -> str:
        """What happens to a reply of the agent sent at ``t``: ``"ok"``, ``"dropped"``
        (``link-drop``, one draw per message from the run's seed) or ``"garbage"``."""
        p = [f.param("drop_probability") for f in self._active("link-drop", agent, t)]
        if p and self.rng.random() < 1.0 - math.prod(1.0 - q for q in p):
            return "dropped"
        if self._active("garbage", agent, t):
            return "garbage"
        return "ok"


def corrupted(msg):
    """Trajectory message ``msg`` with its trajectory's values replaced by NaN (a garbage
    message)."""
    tr = msg.solution.trajectory
    bad = dataclasses.replace(tr, nodes=np.full_like(np.asarray(tr.nodes, dtype=float), np.nan))
    return dataclasses.replace(msg, solution=dataclasses.replace(msg.solution, trajectory=bad))


class FaultyLink(Transport):
    """The transport ``inner`` as the faults of ``injector`` make it (beyond the paper).

    The replies to the guidance and avoidance re-plans sent in flight (requests at
    ``t > 0``; the plan at ``t_0`` is made over a sound link) meet the link faults, one
    :meth:`FaultInjector.fate` per reply in the order sent: a lost reply is an
    :class:`~paraswarm.coordination.transport.Undelivered` in its place; a garbage one
    arrives corrupted (:func:`corrupted`); a delayed one is an ``Undelivered`` with its
    delay and arrives then (:meth:`arrivals`). An NMPC solve of an agent slowed by
    ``solver-slow`` takes the fault's ``extra_s`` longer on the loop's clock: when it
    then ends after the control period ``period_s`` its command came too late, the agent
    is told so (:class:`~paraswarm.coordination.messages.DeadlineMissed`: the shifted
    previous solution flies) and the reply says ``late``.

    Parameters
    ----------
    inner : Transport
    injector : FaultInjector
    period_s : float
        The control period ``T_track``, s.
    """

    def __init__(self, inner: Transport, injector: FaultInjector, period_s: float):
        self.inner, self.injector, self.period_s = inner, injector, float(period_s)
        self.n, self.workers = inner.n, inner.workers
        self.name = getattr(inner, "name", type(inner).__name__)
        self.setup_time_s = inner.setup_time_s
        self._held: list[tuple[float, object]] = []  # (arrival time, reply) on their way

    def map(self, calls, errors: str = "raise"):
        replies = self.inner.map(calls, errors)
        out, missed = [], []
        for (a, method, msg), r in zip(calls, replies):
            if isinstance(r, AgentError):
                pass
            elif method == "control":
                extra = self.injector.extra_solve_s(a, float(msg.t))
                if extra > 0 and r.solve_time_s + extra > self.period_s:
                    missed.append((a, "overrun", DeadlineMissed(agent=a, t=float(msg.t))))
                    r = dataclasses.replace(r, late=True)
            elif method in ("guidance", "replan") and float(msg.t) > 0.0:
                t = float(msg.t)
                fate = self.injector.fate(a, t)
                late = self.injector.delay_s(a, t)
                if fate == "dropped":
                    r = Undelivered(agent=a, method=method)
                elif fate == "garbage":
                    r = corrupted(r)
                elif late > 0:
                    self._held.append((t + late, r))
                    r = Undelivered(agent=a, method=method, delay_s=late)
            out.append(r)
        if missed:
            self.inner.map(missed)
        return out

    def arrivals(self, t: float) -> list:
        ready = [m for when, m in self._held if when <= t + 1e-9]
        self._held = [(when, m) for when, m in self._held if when > t + 1e-9]
        return ready

    def close(self) -> None:
        self.inner.close()

"""The scenario's injected faults as the closed loop meets them, and the swarm's answer
(beyond the paper).

:class:`FaultInjector` applies the ``[[fault]]`` tables (:mod:`~paraswarm.scenario.faults`)
where they act: the truth simulator's controls and canopy (``controls-stuck``,
``canopy``), the agent's silence (``agent-off``), the messages between agent and
coordinator (``link-drop``, ``link-delay``, ``garbage``) and the solve times on the
loop's clock (``solver-slow``). Every start and end is a ``fault`` event.

The coordinator's answer (:meth:`Coordinator.declare_noncooperative
<paraswarm.coordination.coordinator.Coordinator.declare_noncooperative>`, driven by the
loop): every vehicle's measured position and velocity reach it independently of its
agent (as ADS-B does), so a vehicle whose agent has been silent for
``run.silent_periods`` guidance periods, or whose measured position departs from its
plan by more than ``run.departure_m``, is declared
non-cooperative: from then on its plan is the glide its beacon predicts (holding its
controls: its air track turning at the beacon's recent rate,
:func:`~paraswarm.planning.trajectory.turning_trajectory`), refreshed every control
period, frozen for the others' replanning, and it is never asked to re-solve.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..coordination.events import EventLog
from ..models.params import ParafoilParams
from ..scenario.faults import FaultSpec

__all__ = ["FaultInjector", "canopy_params"]


def canopy_params(params: ParafoilParams, sink_factor: float, brake: float = 0.25) -> ParafoilParams:
    """A partly open canopy: the canopy area reduced so that the straight glide at
    ``brake`` sinks ``sink_factor`` times faster than with ``params`` (the area found by
    a root search on the 6-DOF trim), and no moments from the asymmetric deflection (it
    does not steer)."""
    from scipy.optimize import brentq

    from ..models.trim import glide

    base = glide(params, brake).sink_rate
    if sink_factor == 1.0:
        area = params.S_p
    else:
        def excess(scale):
            return glide(dataclasses.replace(params, S_p=params.S_p * scale), brake).sink_rate - sink_factor * base
        area = params.S_p * brentq(excess, 0.5 / sink_factor ** 2, 1.0, xtol=1e-6)
    return dataclasses.replace(params, S_p=area, C_ldeltaa=0.0, C_ndeltaa=0.0)


class FaultInjector:
    """The faults of one run.

    Parameters
    ----------
    faults : sequence of FaultSpec
    seed : int
        The run's seed (the message losses of ``link-drop`` draw from it).
    events : EventLog
    brake : float
        The trim brake at which a ``canopy`` fault's sink factor holds.
    """

    def __init__(self, faults, seed: int, events: EventLog, brake: float = 0.25):
        self.faults: tuple[FaultSpec, ...] = tuple(faults)
        self.brake = float(brake)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
        self.events = events
        self._started: set[int] = set()
        self._ended: set[int] = set()
        self._healthy_params: dict[int, object] = {}  # a torn canopy's vehicle: its parameters before

    def __bool__(self) -> bool:
        return bool(self.faults)

    def _active(self, kind: str, agent: int, t: float) -> list[FaultSpec]:
        return [f for f in self.faults if f.kind == kind and f.hits(agent) and f.active(t)]

    def tick(self, t: float, sim, flown) -> None:
        """At control time ``t``: emit the ``fault`` events of the faults starting or
        ending now and give a ``canopy`` fault's vehicle its degraded canopy (and its
        healthy one back when it ends)."""
        for k, f in enumerate(self.faults):
            if k not in self._started and t >= f.t_start_s - 1e-9:
                self._started.add(k)
                self.events.emit("fault", t, **f.to_dict(), phase="start")
                if f.kind == "canopy" and f.agent in flown:
                    i = flown.index(f.agent)
                    self._healthy_params[i] = sim.params[i]
                    sim.set_params(i, canopy_params(sim.params[i], f.param("sink_factor"), self.brake))
            if k in self._started and k not in self._ended and t >= f.t_end_s - 1e-9:
                self._ended.add(k)
                self.events.emit("fault", t, **f.to_dict(), phase="end")
                if f.kind == "canopy" and f.agent in flown:
                    i = flown.index(f.agent)
                    sim.set_params(i, self._healthy_params.pop(i))

    def silent(self, agent: int, t: float) -> bool:
        """The agent's computer is off at ``t``."""
        return bool(self._active("agent-off", agent, t))

    def controls(self, agent: int, t: float, u_lr) -> np.ndarray:
        """The deflections the vehicle flies at ``t`` when commanded ``u_lr``: stuck lines
        fly theirs; a partly open canopy flies the symmetric part only."""
        u = np.asarray(u_lr, dtype=float).copy()
        for f in self._active("controls-stuck", agent, t):
            u = np.array([f.param("delta_l"), f.param("delta_r")])
        if self._active("canopy", agent, t):
            u[:] = u.min()
        return u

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

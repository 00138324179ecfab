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
from ..models.trim import glide, yaw_rate_gain
from ..scenario.faults import FaultSpec

__all__ = ["FaultInjector", "SteeringMonitor", "canopy_params"]


def canopy_params(params: ParafoilParams, sink_factor: float, brake: float = 0.25) -> ParafoilParams:
    """A partly open canopy: the canopy area reduced so that the straight glide at
    ``brake`` sinks ``sink_factor`` times faster than with ``params`` (the area found by
    a root search on the 6-DOF trim), and no moments from the asymmetric deflection (it
    does not steer)."""
    from scipy.optimize import brentq

    base = glide(params, brake).sink_rate
    if sink_factor == 1.0:
        area = params.S_p
    else:
        def excess(scale):
            return glide(dataclasses.replace(params, S_p=params.S_p * scale), brake).sink_rate - sink_factor * base
        area = params.S_p * brentq(excess, 0.5 / sink_factor ** 2, 1.0, xtol=1e-6)
    return dataclasses.replace(params, S_p=area, C_ldeltaa=0.0, C_ndeltaa=0.0)


class SteeringMonitor:
    """Each vehicle's steering, checked on board against its own commands (beyond the
    paper).

    The agent knows the deflections it commanded and its navigation measures the yaw
    rate they produced one control period later (the paper vehicle's yaw rate settles
    to within 5 % of a steady turn's in 0.4 s, so the pairing holds while the control
    period less the navigation latency is at least that). Over a window of ``n`` periods the
    vehicle's steering effectiveness is the least-squares ratio

        rho = sum_k r_k rhat_k / sum_k rhat_k^2,   rhat_k = g(delta_s,k) delta_a,k,

    ``g`` the nominal vehicle's steady-turn yaw rate per unit ``delta_a``
    (:func:`~paraswarm.models.trim.yaw_rate_gain`), ``r_k`` the yaw rate measured at the end of period ``k``.
    A vehicle that steers as modelled has ``rho`` near 1 whatever the turbulence; one
    that does not steer (a torn canopy) near 0; one whose lines are stuck at a turn
    its commands fight, negative. A window whose commanded rates' RMS is below
    ``excitation`` (a straight glide) is not judged.

    Parameters
    ----------
    params : ParafoilParams or None
        The vehicle the agents believe they fly (nominal when None).
    periods : int
        The window, control periods.
    excitation : float
        Least RMS of ``rhat`` over a window that is judged, rad/s.
    """

    def __init__(self, params: ParafoilParams | None, periods: int, excitation: float):
        self.brakes, self.gains = yaw_rate_gain(params)
        self.periods = max(int(periods), 1)
        self.excitation = float(excitation)
        self._command: dict[int, float] = {}  # agent -> rhat of the command in force
        self._pairs: dict[int, list[tuple[float, float]]] = {}  # agent -> (r measured, rhat), last periods

    def expected(self, u_lr) -> float:
        """The steady-turn yaw rate ``g(delta_s) delta_a`` of deflections ``u_lr =
        (delta_l, delta_r)`` for the nominal vehicle, rad/s."""
        dl, dr = float(u_lr[0]), float(u_lr[1])
        return float(np.interp(min(dl, dr), self.brakes, self.gains)) * (dr - dl)

    def command(self, agent: int, u_lr) -> None:
        """The agent commands ``u_lr`` for the coming period."""
        self._command[agent] = self.expected(u_lr)

    def forget(self, agent: int) -> None:
        """The agent is silent: nothing it commanded is known from now on."""
        self._command.pop(agent, None)
        self._pairs.pop(agent, None)

    def measure(self, agent: int, r: float) -> float | None:
        """The yaw rate ``r`` (rad/s) measured at the end of the period the agent's last
        command was in force; returns ``rho`` over the window once it is full and
        excited, else None."""
        if agent not in self._command:
            return None
        pairs = self._pairs.setdefault(agent, [])
        pairs.append((float(r), self._command.pop(agent)))
        del pairs[:-self.periods]
        if len(pairs) < self.periods:
            return None
        meas, exp = np.array(pairs).T
        energy = float(np.dot(exp, exp))
        if energy <= 0.0 or np.sqrt(energy / exp.size) < self.excitation:
            return None
        return float(np.dot(meas, exp) / energy)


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

"""The coordinator's declarations of non-cooperative vehicles (beyond the paper).

Every vehicle's measured position and velocity reach the coordinator independently of
its agent (as ADS-B does). A vehicle above the ground is declared non-cooperative
(:meth:`Coordinator.declare_noncooperative
<paraswarm.coordination.coordinator.Coordinator.declare_noncooperative>`) when its agent
has sent no valid guidance reply for ``run.silent_periods`` guidance periods, when it is
measured more than ``run.departure_m`` from its plan (:func:`declare_silent_or_departed`),
or when its steering no longer follows its commands (:class:`SteeringMonitor`,
:func:`declare_steering`). From then on its plan is the glide its beacon predicts
(holding its controls: its air track turning at the beacon's recent rate,
:func:`~paraswarm.planning.trajectory.turning_trajectory`), refreshed every control
period, frozen for the others' replanning, and it is never asked to re-solve.
"""

from __future__ import annotations

import numpy as np

from ..models.params import ParafoilParams
from ..models.trim import yaw_rate_gain
from ..planning.trajectory import turning_trajectory
from .events import EventLog
from .separation import PlanBook

__all__ = ["BEACON_PERIODS", "BeaconTracks", "Declarations", "SteeringMonitor", "declare_silent_or_departed",
           "declare_steering"]

#: The beacon's turn rate is its air track's mean over this many control periods.
BEACON_PERIODS = 5


class Declarations:
    """Which agents the coordinator has declared non-cooperative, and what it has heard.

    Parameters
    ----------
    plans : PlanBook
        The coordinator's plans (a declared vehicle's is its beacon's prediction).
    events : EventLog
        ``noncooperative`` events go here.
    """

    def __init__(self, plans: PlanBook, events: EventLog):
        self.plans = plans
        self.events = events
        #: The agents declared non-cooperative and when, s; when each agent's last valid
        #: guidance reply came, s.
        self.noncooperative: dict[int, float] = {}
        self.last_heard: dict[int, float] = {}
        #: When each agent started after ``t_0`` (a vehicle released later, or through an
        #: opening phase; beyond the paper), s.
        self.started: dict[int, float] = {}
        #: Every vehicle's air track as its beacon shows it (the declared ones' turn rates).
        self.tracks = BeaconTracks()

    def heard(self, a: int, t: float) -> None:
        """A valid guidance reply of agent ``a`` came at ``t``."""
        self.last_heard[a] = float(t)

    def start(self, a: int, t: float) -> None:
        """Agent ``a`` starts at ``t`` (after its release and opening phase): its silence
        counts from then."""
        self.started[a] = float(t)

    def silent_for(self, a: int, t: float) -> float:
        """How long agent ``a`` has sent no valid guidance reply, s (since its plan at t0,
        or since it started, :meth:`start`)."""
        return float(t - max(self.last_heard.get(a, 0.0), self.started.get(a, 0.0)))

    def declare(self, a: int, t: float, reason: str) -> None:
        """From ``t`` agent ``a`` is non-cooperative: its plan is its beacon's prediction
        (:meth:`beacon`), frozen for the others, and it never re-solves for separation."""
        if a in self.noncooperative:
            return
        self.noncooperative[a] = float(t)
        self.events.emit("noncooperative", t, agent=a + 1, reason=reason)

    def beacon(self, a: int, t: float, position, velocity, z_f: float, wind=(0.0, 0.0),
               turn_rate: float = 0.0) -> None:
        """A non-cooperative vehicle's plan from its beacon at ``t``: the glide of a vehicle
        holding its controls (:func:`~paraswarm.planning.trajectory.turning_trajectory`)
        from its measured ``position`` and ground ``velocity``, its velocity over the air
        (less the known horizontal ``wind``) turning at ``turn_rate`` (rad/s, as the
        beacon's last seconds show), down to ``z_f`` (a sink of at least 0.5 m/s is
        assumed)."""
        v = np.array(velocity, dtype=float)
        v[2] = min(v[2], -0.5)
        basis = self.plans.trajs[a].basis
        self.plans.trajs[a] = turning_trajectory(t, position, v, z_f, basis, wind=wind, turn_rate=turn_rate)


class BeaconTracks:
    """Each vehicle's track over the air as its beacon shows it, over the last
    :data:`BEACON_PERIODS` control periods (its turn rate for :meth:`Declarations.beacon`)."""

    def __init__(self):
        self._tracks: dict[int, list[float]] = {}

    def add(self, a: int, heading: float) -> None:
        """Vehicle ``a``'s air track at this control period, rad."""
        track = self._tracks.setdefault(a, [])
        track.append(float(heading))
        del track[:-(BEACON_PERIODS + 1)]

    def turn_rate(self, a: int, period_s: float) -> float:
        """Vehicle ``a``'s mean turn rate over its recorded track (control period
        ``period_s``), rad/s."""
        changes = heading_changes(self._tracks[a])
        return float(np.sum(changes)) / (period_s * max(changes.size, 1))


def heading_changes(track) -> np.ndarray:
    """The changes (rad) between consecutive headings ``track`` (rad), each the shorter
    way round."""
    return np.angle(np.exp(1j * np.diff(np.asarray(track, dtype=float))))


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


def declare_steering(coord, t: float, airborne, above, silent, states, r_index: int,
              monitor: SteeringMonitor, settings) -> None:
    """Declare non-cooperative (beyond the paper) every vehicle above the ground whose
    steering effectiveness over the last ``run.steering_window_s`` (its measured yaw
    rates against those its commands give the nominal vehicle,
    :class:`SteeringMonitor`) is below
    ``run.steering_effectiveness_min``: stuck lines, a canopy that does not steer. Its
    agent still re-plans from where the vehicle is, so its distance from its plan
    stays small and ``run.departure_m`` does not see it."""
    for a in airborne:
        if a in silent:
            monitor.forget(a)
            continue
        rho = monitor.measure(a, float(states[a][r_index]))
        if rho is None or a in coord.noncooperative or a not in above or a not in coord.trajs:
            continue
        if rho < settings.steering_effectiveness_min:
            coord.declare_noncooperative(a, t, f"its yaw rate follows {rho:+.2f} of its commands' over "
                                               f"{settings.steering_window_s:.0f} s")


def declare_silent_or_departed(coord, t: float, airborne, above, pos, settings, Tg: float) -> None:
    """Declare non-cooperative (beyond the paper) every vehicle above the ground whose
    agent has sent no valid guidance reply for ``run.silent_periods`` guidance periods,
    or which is measured (``pos``, row per ``airborne`` agent) more than
    ``run.departure_m`` from its plan."""
    for j, a in enumerate(airborne):
        if a in coord.noncooperative or a not in above or a not in coord.trajs:
            continue
        quiet = coord.silent_for(a, t)
        if quiet >= settings.silent_periods * Tg - 1e-9:
            coord.declare_noncooperative(a, t, f"no valid guidance reply for {quiet:.0f} s")
            continue
        if settings.departure_m > 0:
            off = float(np.linalg.norm(pos[j] - coord.trajs[a].state(t)[0, :3]))
            if off > settings.departure_m:
                coord.declare_noncooperative(a, t, f"{off:.0f} m from its plan")

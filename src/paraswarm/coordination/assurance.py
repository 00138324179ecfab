"""Separation assurance in flight: intents, conflict prediction, coordinated resolution.

Beyond the paper, whose separation is planned (eq. 22-25) and re-planned at the 0.1 Hz
guidance rounds. Every control period (``assurance.*`` settings):

**Intents.** Each agent broadcasts its predicted trajectory with its command (the
NMPC's horizon under the controls it solved, extended along its reference; as the
committed trajectories of MADER/RMADER are shared). The monitor keeps the latest of
each vehicle. A vehicle whose intent is older than one control period (a lost or late
link, a silent computer, a vehicle declared non-cooperative) is predicted from its
beacon instead: the straight line of its measured position and ground velocity, with an
uncertainty that grows at ``stale_growth_mps`` with the prediction's age. An intent is
anchored on the latest measurement (shifted so that it starts at the measured position
plus a period of the measured velocity: it was predicted a period earlier). Before its
first intent (the release, the first period after an opening) a vehicle is predicted
along its planned trajectory, the reference its NMPC is about to track (anchored on its
measured position as an intent is), or without one straight at the trim from its state.

**Conflict prediction.** Over the look-ahead (``lookahead_s``, on the control clock) a pair
is in conflict when its predicted distance comes within ``d_s + buffer_m`` plus a margin
that grows with the look-ahead up to ``margin_horizon_s``: ``margin_sigma`` standard
deviations of the pair's relative turbulent drift along their line of sight at their distance
(:func:`~paraswarm.wind.drift.relative_drift_std`: independent gusts in the per-vehicle
world, the shared field's correlation in the shared one), capped at ``margin_max_m``, plus
the stale uncertainties.

**Two horizons.** A conflict predicted to begin later than ``resolve_s`` is left to the
re-planning (the guidance rounds' eq. 25 and the proximity re-plans, which re-plan whole
trajectories); one predicted to begin sooner is resolved by manoeuvres, as a resolution
advisory follows a traffic advisory.

**Coordinated resolution.** A pair in conflict gets complementary manoeuvres: each
cooperative member's candidates are its intent and the full-authority manoeuvres of
:func:`~paraswarm.control.manoeuvres.manoeuvres`, each simulated on the nominal 6-DOF
model from its measured state (:class:`~paraswarm.control.manoeuvres.ManoeuvrePredictor`);
every combination of the two is scored by its least predicted distance less the
conflict distance over the look-ahead, counting every other vehicle's prediction too (a
manoeuvre must not turn a member into a third vehicle), and the best is taken. The rule
is deterministic and joint (one decision for the pair, the candidates' order and then the
lower agent id breaking ties), so the two never dodge into each other, as the
coordinated resolution advisories of TCAS / ACAS X. A member that cannot manoeuvre (non-
cooperative, silent) keeps its prediction and the other does all. Pairs are resolved in
order of the earliest predicted violation; a vehicle given a manoeuvre keeps it for the
later pairs of the period (clusters). Of the combinations predicted clear the least
disruptive is flown (:meth:`SeparationAssurance.disruption`: the intent, then straight
flight, then half turns and brake changes, then full turns), as a resolution advisory asks
for the least change that resolves, else the one predicted farthest apart. A pair under an
advisory keeps its manoeuvres while they are predicted clear or within :data:`KEEP_M` of
the best combination (no reversals for little), else takes the one predicted farthest apart.

**Enforcement.** A member with a manoeuvre flies it through its NMPC
(:meth:`~paraswarm.control.nmpc.NMPCTracker.solve_advisory`): the landing tracking is
overridden by the manoeuvre's command, and the distance to each threat's prediction is a
constraint with a penalised slack (the QP stays feasible), as a control barrier
function's constraint keeps a safe set. Each candidate is held over the NMPC's horizon,
then straight flight at the trim. The advisory ends when the pair is farther apart than
``d_s + buffer_m + clear_m`` and its members' tracking intents (each member's NMPC also
solves its landing tracking beside the advisory's) are predicted clear of the conflict
distance over ``resolve_s``;
then both re-plan from where they are (an off-schedule guidance re-plan) and track again.

Events: ``separation_advisory`` (pair, predicted least distance and its time, each
member's manoeuvre; again when the manoeuvres change) and ``separation_clear``
(duration, the least measured distance under the advisory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control.manoeuvres import ManoeuvrePredictor, manoeuvres
from ..settings import AssuranceSettings
from ..wind.drift import relative_drift_std
from .events import EventLog

__all__ = ["Advisory", "PairAdvisory", "SeparationAssurance"]

#: An advisory names at most this many threats to a member's NMPC (the nearest).
MAX_THREATS = 4
#: Manoeuvres in force predicted no longer clear are kept unless another combination is
#: predicted this much farther apart, m (no reversals for little).
KEEP_M = 10.0


@dataclass(frozen=True)
class Advisory:
    """What a member of a resolution is told (with its control request).

    Attributes
    ----------
    manoeuvre : str
        The manoeuvre's name.
    u : (2,) ndarray
        Its command ``(delta_s, delta_a)``.
    threats : (K, N, 3) ndarray
        The other vehicles' predicted positions at the NMPC horizon's times
        ``t + (l + 1) T``, l = 1..N, m.
    required : (K, N) ndarray
        The distance to keep from each there, m.
    """

    manoeuvre: str
    u: np.ndarray
    threats: np.ndarray
    required: np.ndarray


@dataclass
class PairAdvisory:
    """An advisory in force for the pair ``(a, b)`` (agent ids, ``a < b``)."""

    a: int
    b: int
    start: float
    choice: tuple[str, str]
    closest_m: float = math.inf  # least measured distance while in force


@dataclass
class _Paths:
    """Every airborne vehicle's prediction on the look-ahead grid ``t + l T``, l = 1..S."""

    agents: list
    pos: np.ndarray          # (n, S, 3)
    unc: np.ndarray          # (n, S) uncertainty added to the conflict distance, m
    index: dict = field(default_factory=dict)


class SeparationAssurance:
    """The monitor and resolver of the module's rules, run by the loop every control period.

    Parameters
    ----------
    settings : AssuranceSettings
    d_s : float
        The safety distance, m.
    period_s : float
        The control period ``T``, s.
    horizon : int
        The NMPC's intervals ``N`` (an advisory's threats are given on them).
    trim_brake : float
        The glide trim (the ``straight`` manoeuvre).
    turbulence, field : str
        The forecast turbulence level and the turbulence world (``per-vehicle`` or ``shared``).
    airspeed : float
        The nominal airspeed, m/s (the drift's correlation times).
    events : EventLog
    predictor : ManoeuvrePredictor, optional
        Built from the nominal vehicle when not given.
    """

    def __init__(self, settings: AssuranceSettings, d_s: float, period_s: float, horizon: int, trim_brake: float,
                 turbulence: str, field: str, airspeed: float, events: EventLog,
                 predictor: ManoeuvrePredictor | None = None):
        self.settings = s = settings
        self.d_s, self.T, self.N = float(d_s), float(period_s), int(horizon)
        self.S = max(int(round(s.lookahead_s / self.T)), self.N + 1)
        self.turbulence, self.field, self.airspeed = str(turbulence), str(field), float(airspeed)
        self.events = events
        self.candidates = manoeuvres(trim_brake)
        self.predictor = predictor or ManoeuvrePredictor(period_s=self.T, steps=self.S,
                                                         candidates=len(self.candidates), hold=self.N,
                                                         after=self.candidates[0].u)
        self.tau = self.T * np.arange(1, self.S + 1)
        self.intents: dict[int, tuple[float, np.ndarray]] = {}   # agent -> (t made, (M, 3) at t + (l + 1) T)
        self.tracking: dict[int, tuple[float, np.ndarray]] = {}  # the same of the landing tracking
        self.commands: dict[int, np.ndarray] = {}                 # agent -> (delta_s, delta_a) in force next
        self.active: dict[tuple[int, int], PairAdvisory] = {}
        self.replan: set[int] = set()  # agents to re-plan off schedule (advisories ended)
        #: Onsets, pair-seconds under advisory and the least measured distance under one.
        self.count, self.seconds, self.closest_m = 0, 0.0, math.inf

    # ------------------------------------------------------------------ intents
    def take(self, agent: int, t: float, intent, u_next, tracking=None) -> None:
        """Agent ``agent``'s reply at control time ``t``: its intent (``(M, 3)`` positions
        at ``t + (l + 1) T``, l = 1..M; ``None`` when its solve had none), the command
        ``(delta_s, delta_a)`` it flies from ``t + T`` and the intent of its landing
        tracking (under an advisory; default the intent)."""
        if intent is not None and np.all(np.isfinite(intent)):
            self.intents[agent] = (float(t), np.asarray(intent, float).reshape(-1, 3))
            tr = intent if tracking is None or not np.all(np.isfinite(tracking)) else tracking
            self.tracking[agent] = (float(t), np.asarray(tr, float).reshape(-1, 3))
        if u_next is not None:
            self.commands[agent] = np.asarray(u_next, float).ravel()[:2]

    def _path(self, a: int, t: float, pos, vel, first, stale: bool, source=None) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle ``a``'s prediction ``(S, 3)`` on the grid and its uncertainty ``(S,)``
        (from :attr:`intents`, or ``source``)."""
        times = t + self.tau
        made = (self.intents if source is None else source).get(a)
        if made is not None and not stale and t - made[0] <= self.T + 1e-6:
            tm, P = made
            tp = tm + self.T * np.arange(2, len(P) + 2)
            out = np.column_stack([np.interp(times, tp, P[:, c]) for c in range(3)])
            beyond = times > tp[-1]
            if beyond.any() and len(P) > 1:
                v = (P[-1] - P[-2]) / self.T
                out[beyond] = P[-1] + (times[beyond] - tp[-1])[:, None] * v
            # anchored on the measurement: the intent was predicted a period before it
            return out + (np.asarray(pos) + self.T * np.asarray(vel) - out[0]), np.zeros(self.S)
        if made is None and not stale and first is not None:  # before the first intent: straight on
            return first, np.zeros(self.S)
        age = t - made[0] if made is not None else 0.0
        return np.asarray(pos) + self.tau[:, None] * np.asarray(vel), self.settings.stale_growth_mps * (self.tau + age)

    def _paths(self, t, agents, states, pos, vel, stale, plans=None) -> _Paths:
        first = {}
        plans = plans or {}
        times = t + self.tau
        for j, a in enumerate(agents):  # before a vehicle's first intent: its plan, else straight on
            if a in self.intents or a in stale:
                continue
            plan = plans.get(a)
            if plan is not None and plan.t0 - 1e-9 <= t < plan.t_final:
                P = plan.state(np.concatenate([[t], times]))[:, :3]
                first[a] = P[1:] + (np.asarray(pos[j], float) - P[0])
            else:
                first[a] = self.predictor.predict(states[a], self._in_force(a), [self.candidates[0].u],
                                                  self._wind(a))[0]
        P, U = zip(*(self._path(a, t, pos[j], vel[j], first.get(a), a in stale) for j, a in enumerate(agents)))
        return _Paths(agents=list(agents), pos=np.array(P), unc=np.array(U), index={a: j for j, a in enumerate(agents)})

    # ------------------------------------------------------------------ conflict distance
    def required(self, pa, pb, height_m: float, unc=0.0) -> np.ndarray:
        """The conflict distance on the grid between two predictions ``(S, 3)``, m."""
        s = self.settings
        los = pa - pb
        d = np.linalg.norm(los, axis=-1)
        tau = np.minimum(self.tau, s.margin_horizon_s)
        sigma = relative_drift_std(tau, los, d, height_m, self.airspeed, self.turbulence, self.field)
        return self.d_s + s.buffer_m + np.minimum(s.margin_max_m, s.margin_sigma * sigma) + unc

    def _slack(self, pa, pb, height_m, unc) -> np.ndarray:
        """Predicted distance less the conflict distance on the grid, m."""
        return np.linalg.norm(pa - pb, axis=-1) - self.required(pa, pb, height_m, unc)

    # ------------------------------------------------------------------ the period
    def step(self, t: float, agents, states: dict, pos, vel, heights: dict, winds: dict, stale=(),
             fixed=(), radius: float = math.inf, plans: dict | None = None) -> tuple[dict, dict]:
        """Predict, resolve and hold the advisories at control time ``t``.

        Parameters
        ----------
        t : float
        agents : list of int
            The airborne vehicles above the ground (their rows in ``pos``, ``vel``).
        states : dict
            Each one's measured 12-state.
        pos, vel : (n, 3)
            Measured positions and ground velocities, m and m/s.
        heights : dict
            Heights above the landing area, m.
        winds : dict
            The known wind at each vehicle (3,), m/s (the manoeuvres' prediction).
        stale : collection of int
            Vehicles known only by their beacon (silent, declared non-cooperative).
        fixed : collection of int
            Vehicles that cannot be given a manoeuvre (they keep their prediction).
        radius : float
            The neighbour predictions returned are of the vehicles within this distance, m.
        plans : dict, optional
            Each vehicle's planned trajectory (:class:`~paraswarm.planning.trajectory.KinematicTrajectory`,
            positions ``(x, y, h)``): its prediction before its first intent.

        Returns
        -------
        (dict, dict)
            Per agent its :class:`Advisory` (members with a manoeuvre only), and per agent
            the others' predictions at its NMPC horizon's times ``(K, N, 3)`` (for the
            NMPC's separation term; agents with none near are absent).
        """
        s = self.settings
        agents = list(agents)
        self._winds, self._t, self._pos = winds, float(t), np.asarray(pos, float)
        if len(agents) < 2:
            for key in list(self.active):
                self._end(key, t, "landed")
            return {}, {}
        stale = set(stale)
        paths = self._paths(t, agents, states, pos, vel, stale, plans)
        n = len(agents)
        D = np.linalg.norm(paths.pos[:, None] - paths.pos[None], axis=3)  # (n, n, S)
        now = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        for key, adv in self.active.items():  # the measured distances under advisory
            ia, ib = paths.index.get(key[0]), paths.index.get(key[1])
            if ia is not None and ib is not None:
                adv.closest_m = min(adv.closest_m, float(now[ia, ib]))
                self.closest_m = min(self.closest_m, float(now[ia, ib]))
        self.seconds += self.T * len(self.active)
        # screening: pairs that could come within the largest conflict distance
        reach = self.d_s + s.buffer_m + s.margin_max_m + paths.unc.max(initial=0.0) * 2
        cand = [(i, j) for i in range(n) for j in range(i + 1, n) if D[i, j].min() < reach]
        h = np.array([heights[a] for a in agents])
        conflicts = []
        for i, j in cand:
            sl = self._slack(paths.pos[i], paths.pos[j], 0.5 * (h[i] + h[j]), paths.unc[i] + paths.unc[j])
            if sl.min() < 0:
                conflicts.append((int(np.argmax(sl < 0)), agents[i], agents[j], float(D[i, j].min()),
                                  float(self.tau[int(np.argmin(D[i, j]))])))
        conflicts.sort()
        # conflicts that begin beyond resolve_s are the re-planning's (the guidance rounds and the
        # proximity re-plans); nearer ones get manoeuvres
        near_k = int(round(s.resolve_s / self.T))
        conflicts = [c for c in conflicts if c[0] < near_k or (c[1], c[2]) in self.active]
        # the advisories in force that can end now
        for key in list(self.active):
            a, b = key
            if a not in paths.index or b not in paths.index:
                self._end(key, t, "landed")
                continue
            if any(c[1:3] == key for c in conflicts):
                continue
            if self._clear(paths, a, b, now, vel, h):
                self._end(key, t, "clear")
        chosen: dict[int, int] = {}   # agent -> candidate index (-1: its intent)
        rollouts: dict[int, np.ndarray] = {}
        for _, a, b, dmin, tmin in conflicts:
            key = (a, b)
            options = {}
            for v in (a, b):
                if v in chosen:
                    options[v] = [chosen[v]]
                elif v in fixed or v in stale:
                    options[v] = [-1]
                else:
                    options[v] = [-1] + list(range(len(self.candidates)))
                    if v not in rollouts:
                        rollouts[v] = self._rollouts(v, states[v])
            scored = []
            current = self.active.get(key)
            for ca in options[a]:
                pa = paths.pos[paths.index[a]] if ca < 0 else rollouts[a][ca]
                for cb in options[b]:
                    pb = paths.pos[paths.index[b]] if cb < 0 else rollouts[b][cb]
                    scored.append((self._score(paths, a, b, pa, pb, h, chosen, rollouts), (ca, cb)))
            best, score = self._choose(scored, current)
            if best == (-1, -1):
                continue  # nothing predicted better than the intents: no manoeuvre to give
            chosen[a], chosen[b] = best
            names = (self._name(best[0]), self._name(best[1]))
            if current is None or current.choice != names:
                if current is None:
                    self.count += 1
                    self.active[key] = PairAdvisory(a, b, t, names, float(now[paths.index[a], paths.index[b]]))
                else:
                    current.choice = names
                self.events.emit("separation_advisory", t, pair=[a + 1, b + 1], predicted_distance_m=dmin,
                                 predicted_time_s=tmin, manoeuvres={str(a + 1): names[0], str(b + 1): names[1]},
                                 predicted_margin_m=float(score), change=current is not None)
        # members of advisories kept from before fly their manoeuvre on
        for key, adv in self.active.items():
            for v, nm in zip(key, adv.choice):
                if v not in chosen and nm != "intent" and v in paths.index and v not in fixed:
                    if v not in rollouts:
                        rollouts[v] = self._rollouts(v, states[v])
                    chosen[v] = self._index(nm)
        return self._advisories(paths, chosen, rollouts, h), self._neighbour_paths(paths, chosen, rollouts, now,
                                                                                       radius)

    def _choose(self, scored, current):
        """The combination to fly of ``scored`` ``[(score m, (ca, cb))]``. A pair under an
        advisory keeps its manoeuvres while they are predicted clear (score >= 0) or within
        :data:`KEEP_M` of the best, else takes the combination predicted farthest apart
        (no reversal for little). A new advisory takes the least disruptive of the
        combinations predicted clear by ``clear_m`` (:meth:`disruption`, then the larger
        score), else the largest score."""
        names = {c: self._name(c) for _, pair in scored for c in pair}
        best_sc, best = max(scored, key=lambda x: x[0])
        if current is not None:
            for sc, pair in scored:
                if (names[pair[0]], names[pair[1]]) == current.choice and (sc >= 0.0 or sc >= best_sc - KEEP_M):
                    return pair, sc
            return best, best_sc
        clear = [(self.disruption(p[0]) + self.disruption(p[1]), -sc, p) for sc, p in scored
                 if sc >= self.settings.clear_m]
        if clear:
            _, neg, pair = min(clear)
            return pair, -neg
        return best, best_sc

    def disruption(self, c: int) -> int:
        """How far candidate ``c`` departs from the landing (the intent 0, straight flight
        1, half turns and brakes 2, turns with brake 3, full turns 4)."""
        if c < 0:
            return 0
        return {"straight": 1, "half-right": 2, "half-left": 2, "full-brake": 2, "no-brake": 2,
                "brake-right": 3, "brake-left": 3}.get(self.candidates[c].name, 4)

    def _in_force(self, v: int) -> np.ndarray:
        """The command vehicle ``v`` flies over the next period (its last ``u_next``; before
        its first reply the straight glide at the trim)."""
        return self.commands.get(v, np.array(self.candidates[0].u, float))

    def _rollouts(self, v: int, state) -> np.ndarray:
        """Vehicle ``v``'s predictions ``(M, S, 3)`` under every candidate from ``state``."""
        return self.predictor.predict(state, self._in_force(v), [m.u for m in self.candidates], self._wind(v))

    def _index(self, name: str) -> int:
        """The candidate index of a manoeuvre's name (-1: the intent)."""
        return -1 if name == "intent" else [m.name for m in self.candidates].index(name)

    def _name(self, c: int) -> str:
        return "intent" if c < 0 else self.candidates[c].name

    def _wind(self, a: int) -> np.ndarray:
        """The known wind at vehicle ``a`` this period (3,), m/s."""
        return np.asarray(self._winds[a], float)

    def _score(self, paths, a, b, pa, pb, h, chosen, rollouts) -> float:
        """The least predicted distance over the conflict distance of a combination, m:
        the pair's, and each member's against every other vehicle's prediction."""
        ia, ib = paths.index[a], paths.index[b]
        score = float(self._slack(pa, pb, 0.5 * (h[ia] + h[ib]), paths.unc[ia] + paths.unc[ib]).min())
        for v, pv, iv in ((a, pa, ia), (b, pb, ib)):
            for j, c in enumerate(paths.agents):
                if c in (a, b):
                    continue
                pc = rollouts[c][chosen[c]] if chosen.get(c, -1) >= 0 else paths.pos[j]
                if np.min(np.linalg.norm(pv - pc, axis=1)) > self.d_s + self.settings.buffer_m + \
                        self.settings.margin_max_m + 2 * paths.unc.max(initial=0.0):
                    continue
                score = min(score, float(self._slack(pv, pc, 0.5 * (h[iv] + h[j]), paths.unc[iv] + paths.unc[j]).min()))
        return score

    def _clear(self, paths, a, b, now, vel, h) -> bool:
        """Whether the advisory of ``(a, b)`` can end (the module's rule)."""
        s = self.settings
        ia, ib = paths.index[a], paths.index[b]
        if now[ia, ib] < self.d_s + s.buffer_m + s.clear_m:
            return False
        pa = self._path(a, self._t, self._pos[ia], vel[ia], None, False, self.tracking)[0]
        pb = self._path(b, self._t, self._pos[ib], vel[ib], None, False, self.tracking)[0]
        # tracking again is predicted clear of the conflict distance over the resolution window
        near = max(int(round(s.resolve_s / self.T)), 1)
        return float(self._slack(pa, pb, 0.5 * (h[ia] + h[ib]), 0.0)[:near].min()) >= 0.0

    def _advisories(self, paths, chosen, rollouts, h) -> dict:
        out = {}
        N = self.N
        for v, c in chosen.items():
            if c < 0:
                continue
            iv = paths.index[v]
            pv = rollouts[v][c]
            others = []
            for j, o in enumerate(paths.agents):
                if o == v:
                    continue
                po = rollouts[o][chosen[o]] if chosen.get(o, -1) >= 0 else paths.pos[j]
                req = self.required(pv, po, 0.5 * (h[iv] + h[j]), paths.unc[iv] + paths.unc[j])
                others.append((float(np.min(np.linalg.norm(pv - po, axis=1) - req)), po, req))
            others.sort(key=lambda x: x[0])
            near = others[:MAX_THREATS]
            out[v] = Advisory(manoeuvre=self.candidates[c].name, u=np.array(self.candidates[c].u, float),
                              threats=np.array([o[1][1:N + 1] for o in near]).reshape(-1, N, 3),
                              required=np.array([o[2][1:N + 1] for o in near]).reshape(-1, N))
        return out

    def _neighbour_paths(self, paths, chosen, rollouts, now, radius: float) -> dict:
        """Per agent, the predictions ``(K, N, 3)`` of the others within ``radius`` at its
        NMPC horizon's times (the manoeuvres given this period where there are)."""
        N = self.N
        P = np.array([rollouts[a][chosen[a]] if chosen.get(a, -1) >= 0 else paths.pos[j]
                      for j, a in enumerate(paths.agents)])[:, 1:N + 1]
        out = {}
        for j, a in enumerate(paths.agents):
            near = np.flatnonzero((now[j] < radius) & (np.arange(len(paths.agents)) != j))
            if near.size:
                out[a] = P[near]
        return out

    def _end(self, key, t: float, why: str) -> None:
        adv = self.active.pop(key)
        self.replan.update(v for v in key)
        self.events.emit("separation_clear", t, pair=[key[0] + 1, key[1] + 1], duration_s=t - adv.start,
                         closest_m=adv.closest_m if math.isfinite(adv.closest_m) else None, reason=why)

    def take_replans(self) -> list[int]:
        """The agents whose advisories ended (to re-plan from where they are), once."""
        out, self.replan = sorted(self.replan), set()
        return out

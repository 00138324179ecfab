"""The escape oracle: could the two vehicles of an unsafe pair have kept ``d_s``?

Beyond the paper. The swarm promises that no two parafoils come within the safety
distance ``d_s`` (``landing.safety_distance``); a run where a pair did is either a miss
of the guidance (some manoeuvre open to both vehicles would have kept ``d_s``) or a
physical floor (none would). The oracle tells the two apart after the flight, knowing
what no vehicle knew in flight: the truth turbulence the run flew.

For every pair that came within ``d_s`` it takes start times: the first time the pair
was predicted in conflict (the run's ``conflict`` and ``separation_advisory`` events naming
the pair and its ``proximity`` events naming both vehicles, at or before the closest approach) and given
numbers of seconds before the flown closest approach. From each start it flies both
vehicles of the pair, from their logged states, under every combination of a set of
open-loop full-authority manoeuvres (:data:`MANOEUVRES`: each vehicle's deflections
``(delta_l, delta_r)`` held from the start, or for a while and then the trim brake), on
the truth 6-DOF model (:class:`~paraswarm.sim.simulator.TruthSimulator` with each
vehicle's own dispersed parameters) in the run's own truth wind, and takes each
combination's least 3-D distance while both are airborne. Both vehicles act at once:
the combinations are the coordinated manoeuvres, as the resolution advisories of
TCAS / ACAS X are complementary manoeuvres of both aircraft. A start has an escape when
the best combination keeps ``d_s``; a pair has one when some start has; a run is a
*miss* when some pair within ``d_s`` had an escape and a *floor* when none had.

The truth wind at the start. A vehicle's Dryden turbulence is its own random stream
stepped through a filter whose scale lengths and intensities follow the vehicle's
altitude and airspeed (:class:`~paraswarm.wind.dryden.DrydenTurbulence`); the stream
does not depend on the other vehicles. So the oracle flies, per vehicle of the pair, one
simulator of as many copies of the vehicle as there are (start, manoeuvre) pairs, in one
field of as many copies of the vehicle's own stream (:func:`truth_wind`: the seed, the
stream index, the field kind, the forecast error and the profile as the loop builds the
run's). Every copy flies the logged controls from the release to its start, meeting the
same realisation and arriving in the same state, filter state included; from its start
it flies its manoeuvre, and the filter responds to the altitude and airspeed the
manoeuvre flies. In the shared field (a frozen field carried by the mean wind) the
copies sample the same field at their own positions. The replay of the logged controls
from the start is one of the manoeuvres (``flown``): the largest distance of the copies
flying the logged controls from the logged trajectory, :attr:`StartEscape.replay_error_m`,
shows it is the same realisation (about 1e-9 m when the run is in memory; about 1e-6 m
from a run directory's 9-digit CSV).

What the oracle does not say. The manoeuvres are open loop and finitely many: a start
without an escape among them may still have one under a control the set lacks (a floor
is a floor of this set). A pair is judged alone: an escape of one pair may bring one of
its vehicles to a third one. Distances are sampled on the simulator's clock
(``sim.wind_dt``, 0.1 s), as the run's own separation record is.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..loop.coordinated import RunResult, fly
from ..scenario import load_scenario
from ..settings import Settings
from ..sim.simulator import SimConfig, TruthSimulator
from ..wind.field import WindField

__all__ = ["MANOEUVRES", "Flight", "Manoeuvre", "PairEscape", "RunEscape", "StartEscape", "campaign_escapes",
           "escape_run", "flight_from_directory", "flight_from_result", "flight_from_simulator", "truth_wind"]

DEFAULT_LOOKAHEAD_S = 30.0  #: how long each manoeuvre is flown from its start (at least to the flown closest approach), s
DEFAULT_STARTS = ("first", 10.0, 20.0)  #: the first predicted conflict, and 10 s and 20 s before the closest approach


@dataclass(frozen=True)
class Manoeuvre:
    """One vehicle's open-loop manoeuvre from a start time.

    Attributes
    ----------
    name : str
    kind : str
        ``flown`` (the logged controls, window by window: the flight as it was),
        ``hold`` (the logged deflections at the start, held) or ``fixed``
        (:attr:`u`, held).
    u : (float, float)
        ``(delta_l, delta_r)`` of a ``fixed`` manoeuvre, in [0, 1]; ``(0, 1)`` turns
        right (the heading grows toward +y), ``(1, 0)`` left.
    switch_s : float
        After this long (s from the start) the vehicle flies straight at the trim brake
        (``vehicle.trim_brake`` on both sides); infinite: :attr:`u` to the end.
    """

    name: str
    kind: str = "fixed"
    u: tuple = (0.0, 0.0)
    switch_s: float = math.inf

    def controls(self, since_s: float, logged_start, trim_brake: float) -> np.ndarray:
        """Deflections ``(1, 2)`` over the window starting ``since_s`` s after the start
        (not for ``flown``, which follows the log)."""
        if since_s >= self.switch_s - 1e-9:
            return np.array([[trim_brake, trim_brake]], float)
        if self.kind == "hold":
            return np.asarray(logged_start, float).reshape(1, 2)
        return np.array([self.u], float)


#: The default candidate set of each vehicle: the flight, its controls at the start held,
#: full turns either way with no brake, with half brake and half turns, full brake, no
#: brake, trim, and full turns of 5 s and 10 s then straight at trim.
MANOEUVRES = (
    Manoeuvre("flown", "flown"),
    Manoeuvre("hold", "hold"),
    Manoeuvre("left", u=(1.0, 0.0)),
    Manoeuvre("right", u=(0.0, 1.0)),
    Manoeuvre("left+brake", u=(1.0, 0.5)),
    Manoeuvre("right+brake", u=(0.5, 1.0)),
    Manoeuvre("half-left", u=(0.5, 0.0)),
    Manoeuvre("half-right", u=(0.0, 0.5)),
    Manoeuvre("brake", u=(1.0, 1.0)),
    Manoeuvre("no-brake", u=(0.0, 0.0)),
    Manoeuvre("trim", switch_s=0.0),
    Manoeuvre("left-5s", u=(1.0, 0.0), switch_s=5.0),
    Manoeuvre("right-5s", u=(0.0, 1.0), switch_s=5.0),
    Manoeuvre("left-10s", u=(1.0, 0.0), switch_s=10.0),
    Manoeuvre("right-10s", u=(0.0, 1.0), switch_s=10.0),
)


def truth_wind(sc, seed: int, ids: Sequence[int], settings: Settings | None = None) -> WindField:
    """The truth wind of scenario ``sc``'s vehicles ``ids`` (0-based) in a run of ``seed``:
    the field :func:`~paraswarm.loop.coordinated.fly` flies them in (the same seed, stream
    indices, field kind, forecast error and profile, and ``run.turbulence_band_m``)."""
    tree = settings or Settings()
    return sc.wind_field(seed, ids=ids, turbulence_band_m=tree.run.turbulence_band_m)


@dataclass
class Flight:
    """What the oracle needs of one flown run (plain data).

    Attributes
    ----------
    label : str
        The run's name in the tables.
    ids : list of int
        The flown vehicles' ids (0-based; reported 1-based).
    params : list of ParafoilParams
        Each flown vehicle's parameters.
    x0 : ndarray (F, 12)
        Their states at release.
    wind : callable
        ``wind(k, copies)``: a fresh truth field (:class:`WindField`, at ``t = 0``) of
        ``copies`` copies of flown vehicle ``k`` (each the vehicle's own realisation).
    config : SimConfig
        The truth simulator's integration settings.
    trim_brake : float
        The symmetric deflection of the straight legs of switched manoeuvres.
    t : ndarray (K,)
        The log's times (the start of every wind window), s.
    x : ndarray (K, F, 12)
        Logged states (NaN once landed).
    u : ndarray (K, F, 2)
        Logged deflections held over the window starting there.
    touchdown_time : ndarray (F,)
    touchdown_state : ndarray (F, 12)
    events : list of dict
        The run's events (``events.jsonl``).
    d_s : float
        The safety distance, m.
    seed : int or None
    """

    label: str
    ids: list
    params: list
    x0: np.ndarray
    wind: Callable[[int, int], WindField]
    config: SimConfig
    trim_brake: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    touchdown_time: np.ndarray
    touchdown_state: np.ndarray
    events: list
    d_s: float
    seed: int | None = None

    def track(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Flown vehicle ``k``'s logged positions: ``(t (m,), xyz (m, 3))`` with its touchdown last."""
        ok = np.all(np.isfinite(self.x[:, k, :3]), axis=1)
        t, p = self.t[ok], self.x[ok, k, :3]
        if np.isfinite(self.touchdown_time[k]):
            t = np.append(t, self.touchdown_time[k])
            p = np.vstack([p, self.touchdown_state[k, :3]])
        return t, p

    def separation(self, i: int, j: int) -> np.ndarray:
        """3-D distance of flown vehicles ``i`` and ``j`` at every log time (NaN unless both airborne), m."""
        return np.linalg.norm(self.x[:, i, :3] - self.x[:, j, :3], axis=1)


@dataclass
class StartEscape:
    """One start time of one pair.

    Attributes
    ----------
    label : str
        ``first`` or ``-N s`` (N seconds before the flown closest approach).
    t_start, t_end : float
        The window the manoeuvres are flown over, s (the start snapped to the log).
    event : dict or None
        The event of a ``first`` start.
    manoeuvres : list of str
        The candidate names (rows: the pair's first vehicle, columns: its second).
    closest_m : ndarray (M, M)
        Least 3-D distance over the window of each combination, m (``inf``: never both airborne).
    flown_closest_m : float
        The logged flight's least distance over the window, m.
    replay_error_m : float
        Largest distance between the replayed and the logged positions of the two
        vehicles, from release to ``t_end`` under the logged controls, m.
    d_s : float
    """

    label: str
    t_start: float
    t_end: float
    event: dict | None
    manoeuvres: list
    closest_m: np.ndarray
    flown_closest_m: float
    replay_error_m: float
    d_s: float

    @property
    def best(self) -> tuple[str, str]:
        """The combination that keeps the pair farthest apart (first vehicle's, second's)."""
        i, j = np.unravel_index(int(np.argmax(self.closest_m)), self.closest_m.shape)
        return self.manoeuvres[i], self.manoeuvres[j]

    @property
    def best_closest_m(self) -> float:
        return float(np.max(self.closest_m))

    @property
    def escape(self) -> bool:
        """True when some combination keeps ``d_s``."""
        return self.best_closest_m >= self.d_s

    @property
    def best_alone(self) -> tuple[str, str, float]:
        """The best combination in which one vehicle flies as it flew: ``(A's, B's, closest m)``."""
        k = self.manoeuvres.index("flown") if "flown" in self.manoeuvres else None
        if k is None:
            return "", "", math.nan
        row, col = self.closest_m[k], self.closest_m[:, k]
        if row.max() >= col.max():
            return "flown", self.manoeuvres[int(np.argmax(row))], float(row.max())
        return self.manoeuvres[int(np.argmax(col))], "flown", float(col.max())


@dataclass
class PairEscape:
    """One pair that came within ``d_s``.

    Attributes
    ----------
    pair : (int, int)
        The vehicles' ids, 1-based.
    closest_m : float
        Their least logged distance over the flight, m.
    t_closest_s : float
        When, s.
    starts : list of StartEscape
    """

    pair: tuple
    closest_m: float
    t_closest_s: float
    starts: list = field(default_factory=list)

    @property
    def escape(self) -> bool:
        """True when some start had an escape."""
        return any(s.escape for s in self.starts)


@dataclass
class RunEscape:
    """The oracle over one run.

    Attributes
    ----------
    label : str
    seed : int or None
    d_s : float
    pairs : list of PairEscape
        Every pair that came within ``d_s``.
    note : str
        What the oracle could not take as given (a re-flown campaign run that no longer
        matches its stored row).
    """

    label: str
    seed: int | None
    d_s: float
    pairs: list = field(default_factory=list)
    note: str = ""

    @property
    def verdict(self) -> str:
        """``safe`` (no pair within ``d_s``), ``miss`` (some pair had an escape) or
        ``floor`` (no pair had one)."""
        if not self.pairs:
            return "safe"
        return "miss" if any(p.escape for p in self.pairs) else "floor"

    def to_dict(self) -> dict:
        """Plain JSON-ready data (every combination's closest approach included)."""
        return {"run": self.label, "seed": self.seed, "d_s": self.d_s, "verdict": self.verdict, "note": self.note,
                "pairs": [{"pair": list(p.pair), "closest_m": p.closest_m, "t_closest_s": p.t_closest_s,
                           "escape": p.escape,
                           "starts": [{"label": s.label, "t_start": s.t_start, "t_end": s.t_end, "event": s.event,
                                       "flown_closest_m": s.flown_closest_m, "replay_error_m": s.replay_error_m,
                                       "best": list(s.best), "best_closest_m": s.best_closest_m,
                                       "escape": s.escape, "manoeuvres": list(s.manoeuvres),
                                       "closest_m": np.where(np.isfinite(s.closest_m), s.closest_m, None).tolist()}
                                      for s in p.starts]}
                          for p in self.pairs]}


# ------------------------------------------------------------------ flights
def _check_replayable(faults) -> None:
    from ..sim.vehicle_faults import VEHICLE_KINDS

    for f in faults or ():
        if getattr(f, "kind", "") in VEHICLE_KINDS:
            raise ValueError(f"a run with a {f.kind} fault flies a vehicle the truth changes in flight (its "
                             "parameters or its controls); the escape oracle replays healthy vehicles only")


def flight_from_result(res: RunResult, sc, settings: Settings | None = None, label: str | None = None) -> Flight:
    """The :class:`Flight` of ``res`` (:func:`~paraswarm.loop.coordinated.fly` of
    scenario ``sc`` with the settings tree ``settings``)."""
    _check_replayable(res.faults)
    tree = settings or Settings()
    ids = list(res.flown)
    params = list(res.sim.params)
    t, x, u, _ = res.sim.log.arrays()
    x0 = sc.initial_states()[ids]
    seed = int(res.seed)
    return Flight(label=label or f"{res.scenario} seed {seed}", ids=ids, params=params, x0=x0,
                  wind=lambda k, copies=1: truth_wind(sc, seed, [ids[k]] * copies, tree), config=res.sim.config,
                  trim_brake=float(sc.vehicle.trim_brake), t=t, x=x, u=u,
                  touchdown_time=res.sim.touchdown_time.copy(), touchdown_state=res.sim.touchdown_state.copy(),
                  events=list(res.events), d_s=float(res.d_s), seed=seed)


def flight_from_simulator(sim: TruthSimulator, wind: Callable[[int, int], WindField], d_s: float, *, trim_brake: float,
                          ids=None, events=(), label: str = "flight") -> Flight:
    """The :class:`Flight` of a :class:`TruthSimulator` already flown from ``t = 0``
    (its log's first row is the release); ``wind(k, copies)`` must build ``copies``
    copies of vehicle ``k``'s truth field as ``sim``'s was built (:attr:`Flight.wind`)."""
    t, x, u, _ = sim.log.arrays()
    if len(t) == 0 or t[0] != 0.0:
        raise ValueError("the simulator must have been flown from t = 0")
    return Flight(label=label, ids=list(range(sim.n)) if ids is None else list(ids), params=list(sim.params),
                  x0=x[0].copy(), wind=wind, config=sim.config, trim_brake=float(trim_brake), t=t, x=x, u=u,
                  touchdown_time=sim.touchdown_time.copy(), touchdown_state=sim.touchdown_state.copy(),
                  events=list(events), d_s=float(d_s))


def flight_from_directory(path: "str | Path", scenario: "str | Path | None" = None) -> Flight:
    """The :class:`Flight` of a ``paraswarm run`` output directory (``summary.json``,
    ``trajectories.csv``, ``events.jsonl``).

    The scenario is ``summary.json``'s (a built-in name) unless ``scenario`` (a name or a
    file) is given; the controls come from the CSV (9 significant digits), so the replay
    reproduces the flight to about 1e-6 m rather than to round-off.

    Raises
    ------
    ValueError
        A file is missing or the scenario cannot be loaded.
    """
    d = Path(path)
    for name in ("summary.json", "trajectories.csv"):
        if not (d / name).is_file():
            raise ValueError(f"{d}: no {name}; give a paraswarm run output directory")
    summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    try:
        sc = load_scenario(str(scenario or summary["scenario"]))
    except Exception as exc:  # noqa: BLE001 - one line naming what to give instead
        raise ValueError(f"{d}: cannot load scenario {scenario or summary.get('scenario')!r} ({exc}); "
                         "pass the scenario file with --scenario") from None
    tree = Settings.from_dict(summary["settings"], str(d / "summary.json")) if "settings" in summary else sc.settings
    seed = int(summary["seed"])
    rows = np.loadtxt(d / "trajectories.csv", delimiter=",", skiprows=1, ndmin=2)
    ids = sorted({int(i) - 1 for i in rows[:, 1]})
    per = [rows[rows[:, 1] == a + 1] for a in ids]
    times = np.unique(np.round(np.concatenate([r[:-1, 0] for r in per]), 6))
    F, K = len(ids), len(times)
    x = np.full((K, F, 12), np.nan)
    u = np.zeros((K, F, 2))
    td_t, td_x = np.full(F, np.nan), np.full((F, 12), np.nan)
    for k, r in enumerate(per):
        idx = np.searchsorted(times, np.round(r[:-1, 0], 6))
        x[idx, k] = r[:-1, 2:14]
        u[idx, k] = r[:-1, 14:16]
        td_t[k], td_x[k] = r[-1, 0], r[-1, 2:14]
    events = []
    if (d / "events.jsonl").is_file():
        events = [json.loads(line) for line in (d / "events.jsonl").read_text(encoding="utf-8").splitlines() if line]
    _check_replayable(sc.faults)
    params_all = sc.vehicle_params(seed)
    d_s = float(sc.landing.safety_distance)
    return Flight(label=f"{d.name} ({summary['scenario']} seed {seed})", ids=ids, params=[params_all[a] for a in ids],
                  x0=sc.initial_states()[ids], wind=lambda k, copies=1: truth_wind(sc, seed, [ids[k]] * copies, tree),
                  config=sc.sim_config(tree.sim), trim_brake=float(sc.vehicle.trim_brake), t=times, x=x, u=u,
                  touchdown_time=td_t, touchdown_state=td_x, events=events, d_s=d_s, seed=seed)


# ------------------------------------------------------------------ the oracle
def _unsafe_pairs(flight: Flight) -> list[tuple[int, int, float, float]]:
    """``(i, j, closest m, at s)`` of every flown pair whose logged distance fell below ``d_s``."""
    out = []
    F = len(flight.ids)
    for i in range(F):
        for j in range(i + 1, F):
            d = flight.separation(i, j)
            if np.any(np.isfinite(d)):
                k = int(np.nanargmin(d))
                if d[k] < flight.d_s:
                    out.append((i, j, float(d[k]), float(flight.t[k])))
    return out


def _first_prediction(events, a: int, b: int, t_max: float) -> dict | None:
    """The earliest ``conflict`` or ``separation_advisory`` event naming vehicles ``a``,
    ``b`` (1-based) or ``proximity`` event naming both, at or before ``t_max``."""
    hits = []
    for e in events:
        kind, t = e.get("type"), float(e.get("t", math.inf))
        if t > t_max + 1e-9:
            continue
        if kind in ("conflict", "separation_advisory") and sorted(e.get("pair", ())) == sorted((a, b)):
            hits.append(e)
        elif kind == "proximity" and {a, b} <= set(e.get("agents", ())):
            hits.append(e)
    return min(hits, key=lambda e: float(e["t"])) if hits else None


def _fly_vehicle(flight: Flight, k: int, windows: list[tuple[int, float]], manoeuvres) -> tuple[list, float]:
    """Vehicle ``k`` under every manoeuvre from every start, in one simulator.

    ``windows``: ``(log index of the start, t_end)`` per start. The simulator flies one
    copy of the vehicle per (start, manoeuvre), all from the release in one truth field
    of as many copies of the vehicle's own stream: every copy meets the same
    realisation and, flying the logged controls up to its start, arrives there in the
    same state; from its start each copy flies its manoeuvre.

    Returns per start the tracks ``(t, xyz)`` of its manoeuvres (from the start to its
    ``t_end`` or the touchdown, which comes last), and the largest distance between the
    logged positions and those of the copies while they fly the logged controls, m.
    """
    cfg = flight.config
    t_log, U, X = flight.t, flight.u[:, k], flight.x[:, k, :3]
    S, M = len(windows), len(manoeuvres)
    n = S * M
    ks = np.repeat([w[0] for w in windows], M)
    t_end = np.repeat([w[1] for w in windows], M)
    flown = np.tile([m.kind == "flown" for m in manoeuvres], S)
    sim = TruthSimulator([flight.params[k]] * n, np.repeat(flight.x0[k:k + 1], n, axis=0), flight.wind(k, n), cfg)
    t_stop = float(t_end.max())
    err, i = 0.0, 0
    u_now = np.empty((n, 2))
    while not sim.all_landed and sim.t < t_stop - 1e-9:
        logged = i + 1 < len(t_log)
        tau = t_log[i + 1] - t_log[i] if logged else cfg.wind_dt
        ul = U[min(i, len(t_log) - 1)]
        for c in range(n):
            if i < ks[c] or flown[c]:
                u_now[c] = ul
            else:
                u_now[c] = manoeuvres[c % M].controls(sim.t - t_log[ks[c]], U[ks[c]], flight.trim_brake)[0]
        sim.advance(tau, u_now)
        i += 1
        if logged and np.all(np.isfinite(X[i])):
            on_log = sim.airborne & ((i <= ks) | flown)
            if np.any(on_log):
                err = max(err, float(np.max(np.linalg.norm(sim.x[on_log, :3] - X[i], axis=1))))
    if np.isfinite(flight.touchdown_time[k]):
        landed = flown & ~sim.airborne
        if np.any(landed):
            err = max(err, float(np.max(np.linalg.norm(sim.touchdown_state[landed, :3]
                                                       - flight.touchdown_state[k, :3], axis=1))))
    lt, lx, _, _ = sim.log.arrays()
    out = [[] for _ in range(S)]
    for c in range(n):
        t0 = t_log[ks[c]]
        keep = (lt >= t0 - 1e-9) & (lt <= t_end[c] + 1e-9) & np.all(np.isfinite(lx[:, c, :3]), axis=1)
        tt, pp = lt[keep], lx[keep, c, :3]
        if not sim.airborne[c]:
            tt, pp = np.append(tt, sim.touchdown_time[c]), np.vstack([pp, sim.touchdown_state[c:c + 1, :3]])
        elif sim.t <= t_end[c] + 1e-9:
            tt, pp = np.append(tt, sim.t), np.vstack([pp, sim.x[c:c + 1, :3]])
        out[c // M].append((tt, pp))
    return out, err


def _on_grid(track, grid: np.ndarray) -> np.ndarray:
    """Positions ``(G, 3)`` of ``track`` at ``grid`` times, linear between samples, NaN outside."""
    t, p = track
    out = np.full((grid.size, 3), np.nan)
    ok = (grid >= t[0] - 1e-9) & (grid <= t[-1] + 1e-9)
    for c in range(3):
        out[ok, c] = np.interp(grid[ok], t, p[:, c])
    return out


def _closest(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Least distance per combination of ``A (M, G, 3)`` and ``B (N, G, 3)`` where both are
    defined (``inf`` where never)."""
    d = np.linalg.norm(A[:, None] - B[None], axis=-1)
    d = np.where(np.isfinite(d), d, np.inf)
    return d.min(axis=-1)


def _start_label(s) -> str:
    return "first" if s == "first" else f"-{float(s):g} s"


def escape_run(flight: Flight, lookahead_s: float = DEFAULT_LOOKAHEAD_S, starts=DEFAULT_STARTS,
               manoeuvres=MANOEUVRES, pairs=None) -> RunEscape:
    """The escape oracle over one flight.

    Parameters
    ----------
    flight : Flight
    lookahead_s : float
        How long the manoeuvres are flown from each start, s; the window always reaches
        the flown closest approach (a first prediction long before it) and ends at the
        touchdowns (or where the log ends, for a vehicle it leaves airborne).
    starts : sequence
        ``"first"`` (the first prediction of the pair's conflict, when the events hold
        one) and numbers of seconds before the flown closest approach (clipped to the
        release).
    manoeuvres : sequence of Manoeuvre
        Each vehicle's candidates; include ``flown`` for the replay check.
    pairs : sequence of (int, int), optional
        Flown-vehicle indices (0-based into ``flight.ids``) to examine; default every
        pair that came within ``d_s``.

    Returns
    -------
    RunEscape
    """
    if not lookahead_s > 0:
        raise ValueError(f"lookahead must be a positive number of seconds, got {lookahead_s!r}")
    manoeuvres = list(manoeuvres)
    names = [m.name for m in manoeuvres]
    dt = flight.config.wind_dt
    result = RunEscape(label=flight.label, seed=flight.seed, d_s=flight.d_s)
    if pairs is None:
        found = _unsafe_pairs(flight)
    else:
        found = []
        for i, j in pairs:
            d = flight.separation(i, j)
            k = int(np.nanargmin(d))
            found.append((i, j, float(d[k]), float(flight.t[k])))
    for i, j, closest, t_ca in found:
        a, b = flight.ids[i] + 1, flight.ids[j] + 1
        pe = PairEscape(pair=(a, b), closest_m=closest, t_closest_s=t_ca)
        chosen = []  # (label, log index, event)
        for s in starts:
            if s == "first":
                ev = _first_prediction(flight.events, a, b, t_ca)
                if ev is None:
                    continue
                t0 = float(ev["t"])
            else:
                ev, t0 = None, max(t_ca - float(s), 0.0)
            ks = int(np.searchsorted(flight.t, t0 + 1e-9) - 1)
            chosen.append((_start_label(s), max(ks, 0), ev))
        if not chosen:
            result.pairs.append(pe)
            continue
        order = sorted(range(len(chosen)), key=lambda q: chosen[q][1])
        last = math.inf
        if not (np.isfinite(flight.touchdown_time[i]) and np.isfinite(flight.touchdown_time[j])):
            last = float(flight.t[-1])  # a flight the log leaves airborne ends where the log does
        windows = [(chosen[q][1], min(max(flight.t[chosen[q][1]] + lookahead_s, t_ca + dt), last)) for q in order]
        tracks_i, err_i = _fly_vehicle(flight, i, windows, manoeuvres)
        tracks_j, err_j = _fly_vehicle(flight, j, windows, manoeuvres)
        log_i, log_j = flight.track(i), flight.track(j)
        per_start = {}
        for w, q in enumerate(order):
            label, ks, ev = chosen[q]
            t0, t_end = float(flight.t[ks]), windows[w][1]
            grid = t0 + dt * np.arange(int(math.ceil((t_end - t0) / dt - 1e-9)) + 1)
            A = np.stack([_on_grid(tr, grid) for tr in tracks_i[w]])
            B = np.stack([_on_grid(tr, grid) for tr in tracks_j[w]])
            flown = float(_closest(_on_grid(log_i, grid)[None], _on_grid(log_j, grid)[None])[0, 0])
            per_start[q] = StartEscape(label=label, t_start=t0, t_end=float(t_end), event=ev, manoeuvres=names,
                                       closest_m=_closest(A, B), flown_closest_m=flown,
                                       replay_error_m=max(err_i, err_j), d_s=flight.d_s)
        pe.starts = [per_start[q] for q in range(len(chosen))]
        result.pairs.append(pe)
    return result


# ------------------------------------------------------------------ campaigns
def campaign_escapes(directory: "str | Path", lookahead_s: float = DEFAULT_LOOKAHEAD_S, starts=DEFAULT_STARTS,
                     manoeuvres=MANOEUVRES, progress=None) -> list[RunEscape]:
    """The oracle over every run of a campaign directory stored with a pair within ``d_s``.

    Each such run of the campaign as last run (the manifest's run ids; ``runs/`` rows with
    ``status = ok`` and ``separation_violations > 0``) is flown again, waiting for its
    compiled code as a campaign's runs do, with :func:`~paraswarm.loop.coordinated.fly` from the directory's
    ``campaign.toml`` (its scenario, the variant's settings and the seed), then judged;
    a re-flown run whose pairs within ``d_s`` no longer match the stored count says so in
    its :attr:`RunEscape.note`. ``progress(message)`` is called before each flight.
    """
    import os
    from types import SimpleNamespace

    from ..campaign.engine import ResultStore
    from ..campaign.execute import flight_inputs
    from ..campaign.report import read_manifest
    from ..campaign.spec import load_campaign

    d = Path(directory)
    if not (d / "runs").is_dir() or not (d / "campaign.toml").is_file():
        raise ValueError(f"{d}: not a campaign directory (runs/ and campaign.toml)")
    planned = set(read_manifest(d)["run_ids"])
    stored, _ = ResultStore(d).read()
    rows = sorted((SimpleNamespace(**r) for r in stored if r["run_id"] in planned and r["status"] == "ok"
                   and r["separation_violations"] > 0), key=lambda r: (r.scenario, r.variant, r.seed))
    specs = {(r.scenario, r.variant, int(r.seed)): r for r in load_campaign(d / "campaign.toml").runs()}
    os.environ.setdefault("PARASWARM_CODEGEN_WAIT", "1")  # as campaign.execute.fly_run: the same flights
    out = []
    for row in rows:
        key = (row.scenario, row.variant, int(row.seed))
        label = f"{row.scenario}/{row.variant} seed {int(row.seed)}"
        spec = specs.get(key)
        if spec is None:
            out.append(RunEscape(label=label, seed=int(row.seed), d_s=float(row.d_s),
                                 note="not in the directory's campaign.toml any more: not flown"))
            continue
        if progress is not None:
            progress(f"flying {label}")
        sc, tree, only = flight_inputs(spec)
        res = fly(sc, spec.seed, tree, only=only)
        r = escape_run(flight_from_result(res, sc, tree, label=label), lookahead_s, starts, manoeuvres)
        if len(r.pairs) != int(row.separation_violations):
            r.note = (f"re-flown with {len(r.pairs)} pair(s) within d_s; the stored run had "
                      f"{int(row.separation_violations)}")
        out.append(r)
    return out

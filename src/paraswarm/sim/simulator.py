"""The truth simulator: the "real world" every closed loop flies in.

N parafoils, each with its own (dispersed) parameters and its own Dryden realisation,
integrated together on the one symbolic 6-DOF model (eq. 1-2). Controls are held
between updates (zero-order hold at whatever rate the caller advances); the wind is
sampled at every ``wind_dt`` from each vehicle's own altitude and airspeed and held over
that window. Each window is integrated by classical fourth-order Runge-Kutta with
``wind_dt / dt`` sub-steps inside one compiled, vectorised CasADi call (``map`` over
the airborne vehicles), so many vehicles cost little more than one call each window.

Touchdown is the crossing of the landing altitude: within the window where it happens,
the altitude is interpolated by the cubic Hermite polynomial through both window ends
(values and derivatives), its root gives the touchdown time, and the full state is
interpolated there the same way. A landed vehicle leaves the integration.

A vehicle may be released later than ``t = 0`` (its ``release_s``; beyond the paper,
which releases every vehicle at once): before it is released it is not in the air (not
integrated, neither airborne nor landed) and its state is held at its release state; it
appears there at the first wind window starting at or after its release time. The
flight ends once every vehicle has been released and has landed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from ..codegen import Evaluator, compiled
from ..models.params import PARAM_NAMES, ParafoilParams
from ..models.sixdof import N_STATE, check_controls_lr, dynamics_functions, rk4_steps, sixdof_terms
from ..wind.field import WindField
from .vehicle_faults import VehicleFaults

__all__ = ["SimConfig", "TruthSimulator", "SimLog", "rk4_window_function"]


@dataclass(frozen=True)
class SimConfig:
    """Integration settings of the truth simulator.

    Attributes
    ----------
    dt : float
        Runge-Kutta step, s.
    wind_dt : float
        Wind sample-and-hold period, s (rounded to a whole number of ``dt``); also the
        recording period of the log.
    landing_altitude : float
        Touchdown when the altitude ``h`` falls to this value, m.
    max_time : float
        A vehicle still airborne at this time stops the run with an error, s.
    """

    dt: float = 0.05
    wind_dt: float = 0.1
    landing_altitude: float = 0.0
    max_time: float = 3600.0

    def __post_init__(self):
        for name in ("dt", "wind_dt", "max_time"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SimConfig.{name} must be a positive number of seconds, got {v!r}")
        if self.dt > self.wind_dt + 1e-12:
            raise ValueError(f"SimConfig.dt ({self.dt} s) must not exceed wind_dt ({self.wind_dt} s)")

    @property
    def substeps(self) -> int:
        """Runge-Kutta steps per wind window."""
        return max(1, int(round(self.wind_dt / self.dt)))


@lru_cache(maxsize=8)
def rk4_window_function(substeps: int) -> ca.Function:
    """One wind window: ``substeps`` RK4 steps of size ``h`` with held control and wind.

    Signature ``(x[12], u_lr[2], wind[3], p, h) -> x_next[12]``; compiled to C when a
    compiler is available, in the background on a cache miss (see :mod:`paraswarm.codegen`).
    """
    f = dynamics_functions().f_lr
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 3)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    h = ca.SX.sym("h")
    xk = rk4_steps(f, x, u, w, p, h, substeps)
    fun = ca.Function(f"paraswarm_rk4_window_{substeps}", [x, u, w, p, h], [xk])
    return compiled(fun, background=True)


@lru_cache(maxsize=1)
def _airspeed_function() -> ca.Function:
    x = ca.SX.sym("x", N_STATE)
    w = ca.SX.sym("w", 3)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    V = sixdof_terms(x, 0.0, 0.0, w, p)["V"]
    return compiled(ca.Function("paraswarm_airspeed", [x, w, p], [V]), background=True)


@dataclass
class SimLog:
    """Everything recorded: one sample per vehicle per wind window, plus touchdowns.

    Attributes
    ----------
    t : list of float
        Sample times, s.
    x : list of ndarray (N, 12)
        States at those times (NaN rows for vehicles already landed).
    u : list of ndarray (N, 2)
        Deflections ``(delta_l, delta_r)`` held over the window that starts there.
    wind : list of ndarray (N, 3)
        Total wind (ground axes) held over the window that starts there.
    """

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    u: list = field(default_factory=list)
    wind: list = field(default_factory=list)

    def arrays(self):
        """``(t (K,), x (K, N, 12), u (K, N, 2), wind (K, N, 3))`` as NumPy arrays."""
        return np.array(self.t), np.array(self.x), np.array(self.u), np.array(self.wind)


class TruthSimulator:
    """Fly N parafoils with their own parameters and wind realisations.

    Parameters
    ----------
    params : sequence of ParafoilParams
        One per vehicle (dispersed vehicles differ here).
    x0 : array_like, shape (N, 12)
        Initial states.
    wind : WindField
        The wind, with one turbulence realisation per vehicle.
    config : SimConfig, optional
        Integration settings.
    faults : VehicleFaults, optional
        Injected vehicle faults (beyond the paper): stuck lines and torn canopies
        (:mod:`~paraswarm.sim.vehicle_faults`), applied at the start of each
        :meth:`advance` at the time the advances so far add up to.
    release_s : array_like, shape (N,), optional
        Each vehicle's release time, s (beyond the paper; default every one at ``t =
        0``): until then it is :attr:`pending` at its initial state ``x0``, and it
        appears at the first wind window starting at or after it.

    Attributes
    ----------
    airborne : ndarray of bool (N,)
        Released and not yet landed.
    pending : ndarray of bool (N,)
        Not yet released.
    release_time : ndarray (N,)
        When each vehicle appeared (the start of its first window), s; NaN while pending.
    """

    def __init__(self, params, x0, wind: WindField, config: SimConfig | None = None,
                 faults: VehicleFaults | None = None, release_s=None):
        self.params = list(params)
        self.n = len(self.params)
        if self.n == 0:
            raise ValueError("the simulator needs at least one parafoil")
        x0 = np.array(x0, dtype=float).reshape(self.n, N_STATE)
        if not np.all(np.isfinite(x0)):
            raise ValueError("initial states must be finite")
        if wind.n != self.n:
            raise ValueError(f"wind field has {wind.n} realisations for {self.n} parafoils")
        self.config = config or SimConfig()
        self.wind = wind
        self.P = np.array([p.to_vector() for p in self.params])  # (N, np)
        self.t = 0.0
        #: The sum of the durations :meth:`advance` was asked for (the caller's clock, on
        #: which the faults act; the integration's ``t`` may differ from it by rounding).
        self.t_advanced = 0.0
        self.faults = faults
        self.x = x0.copy()
        self.u = np.zeros((self.n, 2))
        self.last_wind = wind.mean_at(x0[:, 2] - self.config.landing_altitude)
        rel = np.zeros(self.n) if release_s is None else np.array(release_s, dtype=float).reshape(self.n)
        if not np.all(np.isfinite(rel) & (rel >= 0.0)):
            raise ValueError(f"release times must be finite and >= 0 s, got {rel.tolist()}")
        self.release_s = rel
        self.pending = np.ones(self.n, dtype=bool)
        self.release_time = np.full(self.n, np.nan)
        self.airborne = np.zeros(self.n, dtype=bool)
        self.touchdown_time = np.full(self.n, np.nan)
        self.touchdown_state = np.full((self.n, N_STATE), np.nan)
        self._release()
        self.log = SimLog()
        self._step = rk4_window_function(self.config.substeps)
        self._vfun = _airspeed_function()
        self._f = dynamics_functions().f_lr
        self._maps: dict[tuple[str, int], Evaluator] = {}

    # ------------------------------------------------------------------ API
    @property
    def all_landed(self) -> bool:
        """True once every vehicle has been released and has touched down."""
        return not bool(np.any(self.airborne) or np.any(self.pending))

    def set_params(self, k: int, params) -> None:
        """Vehicle ``k`` (0-based) flies with ``params`` from now on (a degraded canopy)."""
        self.params[k] = params
        self.P[k] = params.to_vector()

    def set_controls(self, u_lr) -> None:
        """Deflections ``(N, 2)`` held from now on; bounds are checked, never clipped."""
        u = check_controls_lr(np.asarray(u_lr, dtype=float).reshape(self.n, 2), "simulator controls")
        self.u = u.copy()

    def advance(self, duration: float, u_lr=None) -> None:
        """Integrate all airborne vehicles for ``duration`` seconds (or until all land).

        Parameters
        ----------
        duration : float
            Time to advance, s.
        u_lr : array_like (N, 2), optional
            New deflections, held over the whole interval (zero-order hold); an
            airborne vehicle with a vehicle fault flies what the fault leaves of them.
        """
        t_now, self.t_advanced = self.t_advanced, self.t_advanced + float(duration)
        if self.faults:
            self.faults.update(t_now, self)
            u_lr = np.array(self.u if u_lr is None else u_lr, dtype=float).reshape(self.n, 2)
            for k in np.flatnonzero(self.airborne):
                u_lr[k] = self.faults.controls(self.faults.ids[k], t_now, u_lr[k])
        if u_lr is not None:
            self.set_controls(u_lr)
        t_end = self.t + float(duration)
        cfg = self.config
        while self.t < t_end - 1e-9 and not self.all_landed:
            if self.t > cfg.max_time:
                raise RuntimeError(
                    f"parafoils {np.flatnonzero(self.airborne) + 1} still airborne after max_time = {cfg.max_time} s"
                )
            tau = min(cfg.wind_dt, t_end - self.t)
            self._window(tau)

    def run_open_loop(self, u_lr, progress=None) -> None:
        """Hold deflections ``u_lr`` (N, 2) until every vehicle has landed.

        ``progress``, when given, is called after each simulated second with the
        simulator itself.
        """
        self.set_controls(u_lr)
        while not self.all_landed:
            self.advance(1.0)
            if progress is not None:
                progress(self)

    # ------------------------------------------------------------ internals
    def _mapped(self, kind: str, n: int) -> Evaluator:
        key = (kind, n)
        if key not in self._maps:
            base = {"step": self._step, "V": self._vfun, "f": self._f}[kind]
            self._maps[key] = Evaluator(base.map(n))
        return self._maps[key]

    def _release(self) -> None:
        """The pending vehicles whose release time has come (``release_s <= t``) appear at
        their held state: airborne, or landed there at once if it is not above the
        landing altitude."""
        due = self.pending & (self.release_s <= self.t + 1e-9)
        if not np.any(due):
            return
        self.pending[due] = False
        self.release_time[due] = self.t
        up = due & (self.x[:, 2] > self.config.landing_altitude)
        self.airborne[up] = True
        down = due & ~up
        self.touchdown_time[down] = self.t
        self.touchdown_state[down] = self.x[down]

    def _record(self) -> None:
        xs = np.where(self.airborne[:, None], self.x, np.nan)
        self.log.t.append(self.t)
        self.log.x.append(xs)
        self.log.u.append(self.u.copy())
        self.log.wind.append(self.last_wind.copy())

    def _window(self, tau: float) -> None:
        cfg = self.config
        idx = np.flatnonzero(self.airborne)
        n = idx.size
        if n == 0:  # every vehicle released so far has landed and more are to come
            self.wind.step(self.x[:, 2] - cfg.landing_altitude, np.zeros(self.n), tau, active=self.airborne,
                           position=self.x[:, :2])
            self._record()
            self.t += tau
            self._release()
            return
        X = self.x[idx].T
        P = self.P[idx].T
        # Airspeed through the frozen field: relative to the wind of the last window.
        V = np.asarray(self._mapped("V", n)(X, self.last_wind[idx].T, P)).ravel()
        Vfull = np.zeros(self.n)
        Vfull[idx] = V
        # Dryden's scale lengths and intensities are functions of the height above the ground.
        w = self.wind.step(self.x[:, 2] - cfg.landing_altitude, Vfull, tau, active=self.airborne,
                           position=self.x[:, :2])
        self.last_wind[idx] = w[idx]
        self._record()
        U = self.u[idx].T
        W = w[idx].T
        X1 = np.asarray(self._mapped("step", n)(X, U, W, P, tau / cfg.substeps)).T
        if not np.all(np.isfinite(X1)):
            bad = idx[~np.all(np.isfinite(X1), axis=1)] + 1
            raise FloatingPointError(f"integration produced non-finite states for parafoils {bad.tolist()}")
        h_land = cfg.landing_altitude
        crossed = X1[:, 2] <= h_land
        if np.any(crossed):
            ci = np.flatnonzero(crossed)
            self._touchdown(idx[ci], X[:, ci].T, X1[ci], U[:, ci], W[:, ci], P[:, ci], tau)
        self.x[idx] = X1
        self.t += tau
        self._release()

    def _touchdown(self, ids, x0, x1, U, W, P, tau) -> None:
        """Cubic-Hermite interpolation of the landing-altitude crossing in a window."""
        f = self._mapped("f", len(ids))
        d0 = np.asarray(f(x0.T, U, W, P)).T * tau
        d1 = np.asarray(f(x1.T, U, W, P)).T * tau
        h_land = self.config.landing_altitude
        for k, i in enumerate(ids):
            s = _hermite_root(x0[k, 2] - h_land, d0[k, 2], x1[k, 2] - h_land, d1[k, 2])
            self.touchdown_time[i] = self.t + s * tau
            self.touchdown_state[i] = _hermite(s, x0[k], d0[k], x1[k], d1[k])
            self.touchdown_state[i, 2] = h_land
            self.airborne[i] = False


def _hermite(s, y0, d0, y1, d1):
    """Cubic Hermite interpolant on [0, 1] (derivatives already scaled by the interval)."""
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * y0 + h10 * d0 + h01 * y1 + h11 * d1


def _hermite_root(y0, d0, y1, d1) -> float:
    """Root in [0, 1] of the cubic Hermite through (0, y0) and (1, y1); y0 > 0 >= y1."""
    # Coefficients of a s^3 + b s^2 + c s + d.
    a = 2 * y0 + d0 - 2 * y1 + d1
    b = -3 * y0 - 2 * d0 + 3 * y1 - d1
    c = d0
    d = y0
    roots = np.roots([a, b, c, d]) if abs(a) > 1e-14 * max(1.0, abs(y0)) else np.roots([b, c, d])
    real = [r.real for r in roots if abs(r.imag) < 1e-9 and -1e-9 <= r.real <= 1 + 1e-9]
    if real:
        return float(np.clip(min(real), 0.0, 1.0))
    return float(y0 / (y0 - y1))  # linear fallback (cannot miss: y0 > 0 >= y1)

"""An agent's guidance policy: when it re-plans, with which model, and the model
correction (eq. 26) between re-plans.

Everything here takes and returns plain values (the measured kinematic state's height
above the landing area, times, a :class:`~paraswarm.models.kinematic.KinematicModel`,
the settings) and calls no NLP solver:

* the phases (``phases.*``, beyond the paper, whose guidance has one phase): the terminal
  phase below ``phases.terminal_m``, entered early by the look-ahead
  (:func:`terminal_phase`), and the next scheduled guidance time
  (:func:`next_guidance_time`);
* the planning model of a re-plan (eq. 10-11; :func:`planning_model`): the agent's
  corrected model with its horizontal speed shortened by the range reserve, tapered to
  0 over the descent (:func:`reserve_taper`), its turn rate scaled in the terminal
  phase, and below a ceiling the wind the observer expects (:func:`planning_wind`); all
  beyond the paper;
* the NMPC's reference between re-plans (eq. 27): the plan continued past touchdown
  (:func:`reference_states`) and sampled where its altitude is the vehicle's
  (:func:`reference_time`, beyond the paper);
* the model correction (eq. 26; :class:`ModelCorrection`): which measurements form a
  window (:func:`correction_window`), the glide at the brake actually held
  (:func:`brake_offsets`, beyond the paper), and how the windows' estimates combine (the
  fixed filter :func:`fixed_filter`; beyond the paper).

:class:`GuidancePolicy` binds the settings and one agent's constants to the functions.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from ..control.correction import correct_model
from ..models.kinematic import KinematicModel
from ..models.trim import kinematic_speeds
from ..planning.landing import LandingSolution
from ..settings import CorrectionSettings, GuidanceSettings, PhaseSchedule, Settings
from ..wind.dryden import intensities

__all__ = ["CorrectionStep", "GuidancePolicy", "ModelCorrection", "brake_offsets", "correction_window",
           "fixed_filter", "glide_table", "held_brakes", "next_guidance_time", "planning_model", "planning_wind",
           "reference_states", "reference_time", "reserve_taper", "reach_margin",
           "REACH_FINAL_M", "terminal_phase"]


# ---------------------------------------------------------------------------- phases
def terminal_phase(height_m: float, sink_mps: float, period_s: float, settings: Settings) -> bool:
    """Whether the agent is in the terminal phase (beyond the paper).

    Below ``phases.terminal_m``; with ``guidance.terminal_lookahead``, as soon as the next
    regular re-plan, ``period_s`` later at ``sink_mps``, would come below it.

    Parameters
    ----------
    height_m : float
        Measured height above the landing area, m.
    sink_mps : float
        The model's sink rate ``v_d + lambda_d``, m/s.
    period_s : float
        The regular guidance period, s.
    settings : Settings

    Returns
    -------
    bool
    """
    ahead = sink_mps * period_s if settings.guidance.terminal_lookahead else 0.0
    return height_m - ahead < settings.phases.terminal_m


def next_guidance_time(t: float, terminal: bool, period_s: float, settings: GuidanceSettings) -> float:
    """The next scheduled re-plan after one at ``t`` (s): ``terminal_period_s`` later in
    the terminal phase, ``period_s`` (the regular guidance period) otherwise."""
    return t + (settings.terminal_period_s if terminal else period_s)


# ---------------------------------------------------------------------------- planning model
#: The reach margin grows from 0 at this height above the landing area, m
#: (:func:`reach_margin`): the final below it keeps none.
REACH_FINAL_M = 200.0


def reserve_taper(height_m: float, phases: PhaseSchedule) -> float:
    """The fraction of the range reserve in force at ``height_m`` (m above the landing
    area): 1 above ``reserve_full_m``, 0 below ``terminal_m``, linear in between."""
    above = height_m - phases.terminal_m
    return float(np.clip(above / max(phases.reserve_full_m - phases.terminal_m, 1e-9), 0.0, 1.0))


def reach_margin(heights_m, sink_mps: float, turbulence: str, settings: Settings) -> np.ndarray:
    """The range a plan keeps in hand at each of ``heights_m`` (m above the landing area),
    m (beyond the paper: energy management; :attr:`LandingProblem.reach
    <paraswarm.planning.landing.LandingProblem.reach>`).

    ``M(h) = k / v_d * integral_{h_f}^{h} sigma_u(h') dh'`` with ``k``
    ``guidance.reach_margin_sigma``, ``h_f`` :data:`REACH_FINAL_M` (0 below it),
    ``sigma_u`` Dryden's at level ``turbulence`` and ``v_d`` ``sink_mps``: ``k`` times the
    along-wind distance a steady gust of one ``sigma_u`` at each height would cost over
    the descent from ``h`` to ``h_f``. Zeros without turbulence or with ``k = 0``.
    """
    h = np.maximum(np.atleast_1d(np.asarray(heights_m, dtype=float)), 0.0)
    k = settings.guidance.reach_margin_sigma
    if not k > 0 or str(turbulence) == "none":
        return np.zeros_like(h)
    h_f = REACH_FINAL_M
    grid = np.linspace(h_f, max(float(h.max()), h_f) + 1.0, 256)
    sigma = np.asarray(intensities(grid, turbulence)[0], dtype=float)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(grid))])
    return k * np.interp(h, grid, integral, left=0.0) / max(float(sink_mps), 1e-6)


def planning_model(model: KinematicModel, height_m: float, terminal: bool, settings: Settings,
                   alone: bool = False, wind=None) -> KinematicModel:
    """The kinematic model (eq. 10) a guidance re-plan (eq. 11) poses (beyond the paper).

    Parameters
    ----------
    model : KinematicModel
        The agent's model (corrected by eq. 26).
    height_m : float
        Measured height above the landing area, m.
    terminal : bool
        In the terminal phase (:func:`terminal_phase`): ``psi_dot_max`` is scaled by
        ``guidance.terminal_turn_factor``.
    settings : Settings
    alone : bool, optional
        The vehicle flies alone: no range reserve (it makes no detours, and a reserve
        released late is surplus found too late).
    wind : (2,) array_like, optional
        The horizontal wind to plan in (:func:`planning_wind`), m/s; default the model's.

    Returns
    -------
    KinematicModel
        ``model`` with ``v_h`` times ``1 - reserve * taper`` (:func:`reserve_taper`), the
        terminal turn rate and the wind.
    """
    g = settings.guidance
    taper = reserve_taper(height_m, settings.phases)
    reserve = 0.0 if alone else g.range_reserve
    plan = dataclasses.replace(model, v_h=model.v_h * (1.0 - reserve * taper))
    if terminal and g.terminal_turn_factor != 1.0:
        plan = dataclasses.replace(plan, psi_dot_max=plan.psi_dot_max * g.terminal_turn_factor)
    if wind is not None:
        plan = dataclasses.replace(plan, w_x=wind[0], w_y=wind[1])
    return plan


def planning_wind(height_m: float, sink_mps: float, known_wind, estimate, gust_tau_s,
                  settings: Settings, base=None) -> np.ndarray | None:
    """The horizontal wind over the rest of the flight expected from the wind observer
    (beyond the paper).

    The estimate's deviation ``g`` from the known wind, decaying at the correlation times
    ``tau``, averaged over the time left to the ground ``s = height / sink``:
    ``w + g tau / s (1 - exp(-s / tau))``. The correlation times are the ones at the
    current height (they shorten during the descent). With the correction on, its
    lambda and this wind may both carry part of the same model error.

    Parameters
    ----------
    height_m : float
        Measured height above the landing area, m.
    sink_mps : float
        The model's sink rate, m/s.
    known_wind : (3,) ndarray
        The known constant wind, m/s.
    estimate : (3,) ndarray or None
        The observer's estimate, m/s; ``None`` before its first.
    gust_tau_s : (3,) ndarray
        Dryden's correlation times at ``height_m``, s
        (:func:`~paraswarm.control.observer.gust_times`).
    settings : Settings
    base : (2,) array_like, optional
        The known wind averaged over the rest of the descent, where it varies with height
        (:class:`~paraswarm.wind.estimation.EstimatedProfile`); default ``known_wind``,
        the known wind at ``height_m``.

    Returns
    -------
    (2,) ndarray or None
        ``None`` (plan in ``base``, the model's wind when it is not given) with the
        observer off, without an estimate, or at or above ``phases.planning_wind_ceiling_m``.
    """
    rest = np.asarray(known_wind if base is None else base, dtype=float)[:2]
    if not settings.nmpc.wind_observer_s > 0 or height_m >= settings.phases.planning_wind_ceiling_m \
            or estimate is None:
        return None if base is None else rest
    g = (estimate - known_wind)[:2]
    left = max(height_m, 0.0) / max(sink_mps, 1e-6)
    tau = gust_tau_s[:2]
    mean = g * tau / left * (1.0 - np.exp(-left / tau)) if left > 0 else g
    return rest + mean


# ---------------------------------------------------------------------------- the NMPC's reference
def reference_states(sol: LandingSolution, times, close_altitude: bool = False) -> np.ndarray:
    """The plan's kinematic states at ``times``, continued past its touchdown along its
    final heading (eq. 10 with zero turn rate): a reference that stopped at the landing
    point would make the controller brake in the last seconds and float past the point.

    Parameters
    ----------
    sol : LandingSolution
    times : float or array_like
        Absolute times, s.
    close_altitude : bool, optional
        Spread the plan's terminal altitude miss (a point out of reach at the planned
        glide ends the plan above or below the ground) linearly over the plan's span,
        so the reference reaches the ground at the plan's end (beyond the paper).

    Returns
    -------
    (len(times), 4) ndarray
        ``(x, y, h, psi)``.
    """
    tr = sol.trajectory
    times = np.atleast_1d(np.asarray(times, dtype=float))
    out = tr.state(times)
    late = times > tr.t_final
    if np.any(late):
        end = tr.state(tr.t_final)[0]
        model = sol.problem.model
        out[late] = [model.propagate(end, 0.0, dt) for dt in times[late] - tr.t_final]
    if close_altitude:
        frac = np.clip((times - tr.t0) / max(tr.duration, 1e-9), 0.0, 1.0)
        out[:, 2] -= sol.terminal_miss[2] * frac
    return out


def reference_time(sol: LandingSolution, t_next: float, h_pred: float, settings: GuidanceSettings) -> float:
    """The reference time the NMPC's horizon starts from for the state predicted at
    ``t_next`` (s).

    ``t_next`` itself, as the paper samples (``t_n + l T``); with
    ``guidance.altitude_sync`` (beyond the paper), the time at which the reference's
    altitude (:func:`reference_states`) equals the predicted ``h_pred`` (m), to first
    order at the plan's sink rate, and not before the plan's start (``t_next`` when
    ``h_pred`` is not finite).
    """
    if not settings.altitude_sync or not np.isfinite(h_pred):  # no altitude to synchronise on
        return t_next
    h_ref = reference_states(sol, t_next, settings.close_altitude)[0, 2]
    sink = sol.problem.model.v_d + sol.problem.model.lambda_d
    return float(max(t_next + (h_ref - h_pred) / sink, sol.trajectory.t0))


# ---------------------------------------------------------------------------- eq. 26
@functools.lru_cache(maxsize=8)
def glide_table(points: int = 12):
    """The nominal straight glide's ``v_h``, ``v_d`` (m/s) against the symmetric brake
    ``0 .. 0.95`` at ``points`` values, for :func:`numpy.interp`: ``(brakes, v_h, v_d)``."""
    b = np.linspace(0.0, 0.95, points)
    sp = [kinematic_speeds(None, float(x)) for x in b]
    return b, np.array([q.v_h for q in sp]), np.array([q.v_d for q in sp])


def correction_window(meas, settings: CorrectionSettings, release_s: float = 0.0):
    """The measurements eq. 26 is solved on: the last ``horizon + 1`` at or after
    ``start_s`` from the vehicle's release.

    Parameters
    ----------
    meas : list of (float, (4,) ndarray)
        ``(t, (x, y, h, psi))`` in time order.
    settings : CorrectionSettings
    release_s : float
        The vehicle's release time, s (beyond the paper: a staggered release; its release
        transient follows it).

    Returns
    -------
    list of (float, ndarray) or None
        ``None`` with fewer than 3 usable measurements.
    """
    usable = [(tm, m) for (tm, m) in meas if tm >= release_s + settings.start_s - 1e-9]
    if len(usable) < 3:
        return None
    return usable[-(settings.horizon + 1):]


def held_brakes(times, applied: dict, trim_brake: float) -> list[float]:
    """The symmetric brake held from each of ``times`` (s): ``applied[round(t, 6)]``, the
    planning trim ``trim_brake`` where none was recorded."""
    return [applied.get(round(tm, 6), trim_brake) for tm in times]


def brake_offsets(brakes, nominal: KinematicModel) -> np.ndarray:
    """The nominal glide's speeds at each held brake less ``nominal``'s (beyond the
    paper): ``(K, 2)`` changes of ``(v_h, v_d)``, m/s, the ``speed_offsets`` of
    :func:`~paraswarm.control.correction.correct_model` (:func:`glide_table`,
    interpolated)."""
    b, vh, vd = glide_table()
    ds = np.array(brakes)
    return np.column_stack([np.interp(ds, b, vh) - nominal.v_h, np.interp(ds, b, vd) - nominal.v_d])


def fixed_filter(in_use: float, window: float, gain: float) -> float:
    """The fixed filter across windows: ``in_use + gain (window - in_use)`` (gain 1: each
    window alone, the paper's eq. 26; below 1 beyond the paper)."""
    return in_use + gain * (window - in_use)


@dataclass(frozen=True)
class CorrectionStep:
    """One model correction (eq. 26 and the filter across windows).

    Attributes
    ----------
    t : float
        The last measurement's time, s.
    lambda_h, lambda_d : float
        The corrections in use after it, m/s.
    model : KinematicModel
        The corrected model.
    solve_time_s : float
        Eq. 26's wall time, s.
    """

    t: float
    lambda_h: float
    lambda_d: float
    model: KinematicModel
    solve_time_s: float


class ModelCorrection:
    """The moving-horizon correction of an agent's kinematic model (eq. 26) and the
    fixed filter its windows' estimates pass (``correction.gain``).

    Parameters
    ----------
    settings : Settings
        ``correction`` and ``phases.correction_floor_m``.
    nominal : KinematicModel
        The uncorrected model (eq. 26's corrections are with respect to it).
    period_s : float
        ``T_track``, the measurements' spacing, s.
    trim_brake : float
        The planning trim's symmetric brake (held where no command was recorded).
    release_s : float
        The vehicle's release time, s (:func:`correction_window`; beyond the paper).
    """

    def __init__(self, settings: Settings, nominal: KinematicModel, period_s: float, trim_brake: float,
                 release_s: float = 0.0):
        self.settings = settings
        self.nominal = nominal
        self.period_s = period_s
        self.trim_brake = trim_brake
        self.release_s = float(release_s)

    def correct(self, model: KinematicModel, meas, height_m: float, applied: dict,
                wind=None) -> CorrectionStep | None:
        """Eq. 26 on the last window of measurements, filtered across windows.

        Parameters
        ----------
        model : KinematicModel
            The model in use (the fixed filter moves its corrections).
        meas : list of (float, (4,) ndarray)
            Every measurement ``(t, (x, y, h, psi))`` so far, in time order.
        height_m : float
            The last measurement's height above the landing area, m.
        applied : dict
            Symmetric brake held from each control time (``round(t, 6)``).
        wind : (2,) array_like, optional
            The known wind over the window where it varies with height (beyond the paper),
            m/s; default the nominal model's.

        Returns
        -------
        CorrectionStep or None
            ``None`` (the model stays) with the correction off, below
            ``phases.correction_floor_m``, or without a window (:func:`correction_window`).
        """
        c = self.settings.correction
        if not c.enabled or height_m < self.settings.phases.correction_floor_m:
            return None
        recent = correction_window(meas, c, self.release_s)
        if recent is None:
            return None
        window = np.array([m for _, m in recent])
        offsets = None
        if c.brake_aware:
            offsets = brake_offsets(held_brakes([tm for tm, _ in recent[:-1]], applied, self.trim_brake),
                                    self.nominal)
        nominal = self.nominal if wind is None else dataclasses.replace(self.nominal, w_x=float(wind[0]),
                                                                        w_y=float(wind[1]))
        corr = correct_model(nominal, window, self.period_s, c, speed_offsets=offsets)
        t = meas[-1][0]
        lam_h = fixed_filter(model.lambda_h, corr.lambda_h, c.gain)
        lam_d = fixed_filter(model.lambda_d, corr.lambda_d, c.gain)
        return CorrectionStep(t=t, lambda_h=lam_h, lambda_d=lam_d,
                              model=dataclasses.replace(corr.model, lambda_h=lam_h, lambda_d=lam_d),
                              solve_time_s=corr.solve_time_s)


@dataclass(frozen=True)
class GuidancePolicy:
    """One agent's guidance policy: the functions above with its settings and constants.

    Parameters
    ----------
    settings : Settings
    period_s : float
        The regular guidance period, s.
    alone : bool, optional
        The vehicle flies alone (no range reserve, :func:`planning_model`).
    turbulence : str, optional
        The scenario's Dryden level (the reach margin's size, :func:`reach_margin`).
    """

    settings: Settings
    period_s: float
    alone: bool = False
    turbulence: str = "none"

    def terminal(self, height_m: float, sink_mps: float) -> bool:
        """:func:`terminal_phase`."""
        return terminal_phase(height_m, sink_mps, self.period_s, self.settings)

    def next_guidance_time(self, t: float, terminal: bool) -> float:
        """:func:`next_guidance_time`."""
        return next_guidance_time(t, terminal, self.period_s, self.settings.guidance)

    def planning_wind(self, height_m: float, sink_mps: float, known_wind, estimate, gust_tau_s, base=None):
        """:func:`planning_wind`."""
        return planning_wind(height_m, sink_mps, known_wind, estimate, gust_tau_s, self.settings, base)

    def planning_model(self, model: KinematicModel, height_m: float, terminal: bool, wind=None) -> KinematicModel:
        """:func:`planning_model`."""
        return planning_model(model, height_m, terminal, self.settings, self.alone, wind)

    def reach_margin(self, heights_m, sink_mps: float) -> np.ndarray:
        """:func:`reach_margin`."""
        return reach_margin(heights_m, sink_mps, self.turbulence, self.settings)

    def reference_time(self, sol: LandingSolution, t_next: float, h_pred: float) -> float:
        """:func:`reference_time`."""
        return reference_time(sol, t_next, h_pred, self.settings.guidance)

    def reference_states(self, sol: LandingSolution, times) -> np.ndarray:
        """:func:`reference_states` with ``guidance.close_altitude``."""
        return reference_states(sol, times, self.settings.guidance.close_altitude)

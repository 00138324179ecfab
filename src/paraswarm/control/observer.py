"""The NMPC's wind observer (beyond the paper).

At each control period the wind that explains the last interval's measurement on the
nominal model (:meth:`~paraswarm.control.nmpc.NMPCTracker.explained_wind`) is filtered
with time constant ``NMPCSettings.wind_observer_s``, its horizontal components
(:data:`OBSERVED_AXES`; the vertical gust decorrelates within seconds near the ground):

    w_hat <- w_hat + (1 - exp(-T / tau_obs)) (w - w_hat).

Below ``PhaseSchedule.observer_ceiling_m`` the NMPC predicts with the estimate's
deviation from the known wind as a gust decaying at Dryden's correlation times ``L / V``
at the vehicle's height (nominal airspeed ``V``; :func:`gust_times`): over the next
period (the prediction of ``x(t + T)``) and from the horizon's start on (the NMPC's
solve). The decay is counted from the last interval's middle (``t - T/2``: lags ``T``
for the next period, ``3T/2`` to the horizon's start), as if the filtered estimate were
that interval's gust.

:class:`WindObserver` holds the state (the estimate, the last control) as plain arrays;
the explained wind comes from a function passed to :meth:`WindObserver.update`, so the
observer itself needs no solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..settings import NMPCSettings

#: Wind components the observer estimates: the horizontal two.
OBSERVED_AXES = 2
from ..wind.dryden import scale_lengths

__all__ = ["WindForecast", "WindObserver", "filter_gain", "gust_times"]


def gust_times(height_m: float, turbulence: str, airspeed: float) -> np.ndarray:
    """Dryden's correlation times of the three gust components at a height.

    Parameters
    ----------
    height_m : float
        Height above the landing area, m (clipped at 0).
    turbulence : str
        Dryden level (``none``, ``light``, ``moderate``, ``severe``).
    airspeed : float
        Airspeed ``V``, m/s.

    Returns
    -------
    (3,) ndarray
        ``(L_u, L_v, L_w) / V``, s.
    """
    return np.array(scale_lengths(max(height_m, 0.0), turbulence)) / airspeed


def filter_gain(period_s: float, tau_s: float) -> float:
    """The observer's gain per period, ``1 - exp(-T / tau_obs)``.

    Parameters
    ----------
    period_s : float
        ``T``, the control period, s.
    tau_s : float
        ``tau_obs``, the filter's time constant, s (> 0).

    Returns
    -------
    float
    """
    return 1.0 - math.exp(-period_s / tau_s)


@dataclass(frozen=True)
class WindForecast:
    """What the observer hands the NMPC at one control time.

    Attributes
    ----------
    wind : (3,) ndarray
        The wind over the next period, for the prediction of ``x(t + T)``, m/s.
    gust : (3,) ndarray
        The gust (deviation from the known wind) at the horizon's start, m/s.
    tau_s : (3,) ndarray
        The correlation times it decays at over the horizon, s (``inf``: held).
    """

    wind: np.ndarray
    gust: np.ndarray
    tau_s: np.ndarray


class WindObserver:
    """The filtered wind estimate of one vehicle (beyond the paper).

    Parameters
    ----------
    settings : NMPCSettings
        ``wind_observer_s`` (0: off).
    known_wind : (3,) array_like
        The known constant wind (ground frame), m/s: the estimate's start.
    period_s : float
        ``T``, the control period, s.
    airspeed : float
        The nominal airspeed for the correlation times, m/s.
    turbulence : str, optional
        Dryden level for the scale lengths.
    ceiling_m : float, optional
        The forecast is given below this height, m (``PhaseSchedule.observer_ceiling_m``).

    Attributes
    ----------
    estimate : (3,) ndarray
        The filtered wind, m/s.
    last : (float, ndarray, ndarray) or None
        The last control time, its measured state and the ``(delta_s, delta_a)`` held
        from it.
    updates : int
        Estimates made so far.
    """

    def __init__(self, settings: NMPCSettings, known_wind, period_s: float, airspeed: float,
                 turbulence: str = "none", ceiling_m: float = math.inf):
        self.settings = settings
        self.known = np.array(known_wind, dtype=float)
        self.period_s = period_s
        self.airspeed = airspeed
        self.turbulence = turbulence
        self.ceiling_m = ceiling_m
        self.estimate = self.known.copy()
        self.last: tuple[float, np.ndarray, np.ndarray] | None = None
        self.updates = 0

    @property
    def enabled(self) -> bool:
        """The observer runs (``NMPCSettings.wind_observer_s > 0``)."""
        return self.settings.wind_observer_s > 0

    def gust_times(self, height_m: float) -> np.ndarray:
        """:func:`gust_times` at ``height_m`` (m above the landing area) for this vehicle, s."""
        return gust_times(height_m, self.turbulence, self.airspeed)

    def update(self, t: float, x, u_sa, explained_wind: Callable) -> np.ndarray | None:
        """Take the measurement at a control time and remember the command held from it.

        When the last control time was one period before ``t``, the estimate moves by
        :func:`filter_gain` towards the wind explaining that interval.

        Parameters
        ----------
        t : float
            The control time, s.
        x : (12,) array_like
            The measured state at ``t``.
        u_sa : (2,) array_like
            ``(delta_s, delta_a)`` held from ``t``.
        explained_wind : callable
            ``explained_wind(x_prev, u_prev, x, start, axes) -> (3,)``, the wind over the
            last interval (:meth:`~paraswarm.control.nmpc.NMPCTracker.explained_wind`).

        Returns
        -------
        (3,) ndarray or None
            The new estimate, m/s; ``None`` when none was made (the observer off, no
            control one period before).
        """
        s = self.settings
        if not s.wind_observer_s > 0:
            return None
        x = np.asarray(x, dtype=float)
        last, made = self.last, None
        if last is not None and abs(t - last[0] - self.period_s) < 1e-6:
            w = explained_wind(last[1], last[2], x, self.estimate, OBSERVED_AXES)
            self.estimate = self.estimate + (1.0 - math.exp(-self.period_s / s.wind_observer_s)) * (
                w - self.estimate)
            self.updates += 1
            made = self.estimate
        self.last = (t, x.copy(), np.array(u_sa, dtype=float))
        return made

    def forecast(self, height_m: float) -> WindForecast | None:
        """The wind and gust for the NMPC at ``height_m`` (m above the landing area):
        the estimate's deviation ``g`` from the known wind decayed over ``T`` (the next
        period) and ``3T/2`` (the horizon's start) at :meth:`gust_times`; ``None`` with
        the observer off or at or above the ceiling."""
        s = self.settings
        if not s.wind_observer_s > 0 or height_m >= self.ceiling_m:
            return None
        g = self.estimate - self.known
        tau = self.gust_times(height_m)
        T = self.period_s
        return WindForecast(self.known + g * np.exp(-T / tau), g * np.exp(-1.5 * T / tau), tau)

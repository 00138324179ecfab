"""Forecast error: the true mean wind differs from the known one (beyond the seed paper).

The seed's mean wind is known exactly. Here the truth's mean wind at height ``h`` is the
known (forecast) wind turned by a direction error and stretched by a speed error that
both vary with height::

    w(h) = max(U(h) + e_s(h), 0) (cos(a(h) + e_d(h)), sin(a(h) + e_d(h)))

with ``U(h)``, ``a(h)`` the forecast's speed and direction at ``h``
(:class:`.profile.WindProfile`).
``e_s`` and ``e_d`` are independent stationary Gaussian processes in height with
standard deviations ``speed_std`` and ``direction_std`` and the exponential correlation
``exp(-|dh| / layer_m)`` (a first-order Gauss-Markov process in height: layers about
``layer_m`` thick carry their own error), drawn once per drop from its seed. The
guidance, NMPC and correction know the forecast only (and what they estimate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fields import declare
from .profile import WindProfile

__all__ = ["ForecastError", "ErrorProfile"]

_TOP_M = 6000.0  # heights sampled, m above the landing area
_STEP_M = 5.0


@dataclass(frozen=True)
class ForecastError:
    """How far the truth's mean wind is from the forecast (``[wind.forecast_error]``).

    Attributes
    ----------
    speed_std : float
        Standard deviation of the speed error, m/s.
    direction_std_deg : float
        Standard deviation of the direction error, deg.
    layer_m : float
        Correlation height of both errors, m.
    """

    speed_std: float = declare(0.0, "standard deviation of the speed error", "m/s", ge=0.0)
    direction_std_deg: float = declare(0.0, "standard deviation of the direction error", "deg", ge=0.0)
    layer_m: float = declare(300.0, "correlation height of both errors", "m", gt=0.0)

    def __post_init__(self):
        for name in ("speed_std", "direction_std_deg"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"forecast_error.{name} must be a finite number >= 0, got {v!r}")
        if not (np.isfinite(self.layer_m) and self.layer_m > 0):
            raise ValueError(f"forecast_error.layer_m must be a positive height in m, got {self.layer_m!r}")

    @property
    def zero(self) -> bool:
        """True when the forecast is exact."""
        return self.speed_std == 0.0 and self.direction_std_deg == 0.0

    def draw(self, seed: int) -> "ErrorProfile":
        """The error of one drop, from its seed."""
        return ErrorProfile(self, int(seed))


class ErrorProfile:
    """One drop's forecast error as functions of height (see :class:`ForecastError`)."""

    def __init__(self, spec: ForecastError, seed: int):
        self.spec = spec
        self.heights = np.arange(0.0, _TOP_M + _STEP_M, _STEP_M)
        rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
        rho = np.exp(-_STEP_M / spec.layer_m)
        xi = rng.standard_normal((self.heights.size, 2))
        e = np.empty_like(xi)
        e[0] = xi[0]
        q = np.sqrt(1.0 - rho * rho)
        for k in range(1, e.shape[0]):  # exact discretisation of the Gauss-Markov process
            e[k] = rho * e[k - 1] + q * xi[k]
        self.speed = e[:, 0] * spec.speed_std
        self.direction = e[:, 1] * np.deg2rad(spec.direction_std_deg)

    def errors(self, altitude_m):
        """Speed error (m/s) and direction error (rad) at height(s) ``altitude_m``."""
        h = np.clip(np.asarray(altitude_m, dtype=float), 0.0, _TOP_M)
        return np.interp(h, self.heights, self.speed), np.interp(h, self.heights, self.direction)

    def mean(self, forecast: WindProfile, altitude_m) -> np.ndarray:
        """True mean wind ``(m, 3)`` (ground axes, no vertical) at heights ``altitude_m``:
        the ``forecast`` there with its speed and direction errors."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        f = forecast.at(h)
        ds, dd = self.errors(h)
        s = np.hypot(f[:, 0], f[:, 1])
        a = np.where(s > 0, np.arctan2(f[:, 1], f[:, 0]), forecast.direction(h)) + dd
        s = np.maximum(s + ds, 0.0)  # a speed error larger than the speed leaves calm, not a reversed wind
        return np.column_stack([s * np.cos(a), s * np.sin(a), np.zeros_like(s)])

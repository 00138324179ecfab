"""The forecast's mean wind by height (beyond the seed paper, whose wind is constant).

Three shapes (``[wind] profile``):

* ``constant``: ``speed`` toward ``direction_deg`` at every height (the paper's, with
  direction 0: along ``+x``);
* ``power``: the power law ``speed(h) = speed (h / reference_height_m) ** shear_exponent``
  toward ``direction_deg``;
* ``table``: rows ``(height m, speed m/s, direction deg)``, speed and direction linear in
  height between rows (the direction the shorter way round) and held beyond the first
  and the last.

Directions are the direction the wind blows toward, counter-clockwise from ``+x`` in the
ground frame. :meth:`WindProfile.mean_between` is the height average of the wind vector:
the wind a vehicle sinking at a constant rate meets on average between two heights, so
a planner that holds the wind constant and uses this mean drifts exactly as far as the
profile carries it over the descent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["WindProfile", "PROFILES"]

PROFILES = ("constant", "power", "table")  #: the profile shapes
_TOP_M = 6000.0
_STEP_M = 2.0


@dataclass(frozen=True)
class WindProfile:
    """The forecast's horizontal mean wind as a function of height above the landing area.

    Attributes
    ----------
    kind : str
        ``constant``, ``power`` or ``table``.
    speed : float
        Speed (constant) or speed at ``reference_height_m`` (power), m/s.
    direction_deg : float
        Direction the wind blows toward, deg from ``+x`` (constant, power).
    shear_exponent : float
        Power-law exponent (power).
    reference_height_m : float
        Reference height of the power law, m.
    table : tuple of (float, float, float)
        ``(height m, speed m/s, direction deg)`` rows with increasing heights (table).
    """

    kind: str = "constant"
    speed: float = 3.0
    direction_deg: float = 0.0
    shear_exponent: float = 0.14
    reference_height_m: float = 10.0
    table: tuple = ()

    def __post_init__(self):
        if self.kind not in PROFILES:
            raise ValueError(f"wind profile must be one of {', '.join(PROFILES)}; got {self.kind!r}")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"wind speed must be a finite number >= 0, got {self.speed!r}")
        if self.kind == "table":
            rows = np.asarray(self.table, dtype=float)
            if rows.ndim != 2 or rows.shape[1] != 3 or rows.shape[0] < 1:
                raise ValueError("wind table must be rows [height m, speed m/s, direction deg]")
            if not np.all(np.isfinite(rows)) or np.any(rows[:, 1] < 0) or np.any(np.diff(rows[:, 0]) <= 0):
                raise ValueError("wind table rows need finite values, speeds >= 0 and increasing heights")

    @property
    def uniform(self) -> bool:
        """The same wind at every height."""
        return self.kind == "constant"

    def at(self, altitude_m) -> np.ndarray:
        """The wind ``(m, 2)`` (ground frame, m/s) at heights ``altitude_m`` (m above the landing area)."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        if self.kind == "constant":
            a = math.radians(self.direction_deg)
            return np.tile([self.speed * math.cos(a), self.speed * math.sin(a)], (h.size, 1))
        if self.kind == "power":
            s = self.speed * (np.maximum(h, 0.0) / self.reference_height_m) ** self.shear_exponent
            a = math.radians(self.direction_deg)
            return np.column_stack([s * math.cos(a), s * math.sin(a)])
        rows = np.asarray(self.table, dtype=float)
        s = np.interp(h, rows[:, 0], rows[:, 1])
        a = np.interp(h, rows[:, 0], np.unwrap(np.deg2rad(rows[:, 2])))  # the shorter way round
        return np.column_stack([s * np.cos(a), s * np.sin(a)])

    def direction(self, altitude_m) -> np.ndarray:
        """The direction the forecast blows toward at heights ``altitude_m``, rad from ``+x``
        (a table's where its speed is zero too)."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        if self.kind != "table":
            return np.full(h.size, math.radians(self.direction_deg))
        rows = np.asarray(self.table, dtype=float)
        return np.interp(h, rows[:, 0], np.unwrap(np.deg2rad(rows[:, 2])))

    @cached_property
    def _cumulative(self):
        grid = np.arange(0.0, _TOP_M + _STEP_M, _STEP_M)
        w = self.at(grid)
        c = np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (w[1:] + w[:-1]) * _STEP_M, axis=0)])
        return grid, c

    def integral(self, altitude_m) -> np.ndarray:
        """``integral_0^h w(h') dh'`` ``(m, 2)``, m^2/s (the power law's in closed form;
        a table's by the trapezoidal rule on a 2 m grid, and held beyond 6000 m)."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        if self.kind == "power":  # closed form
            a = math.radians(self.direction_deg)
            e = self.shear_exponent
            m = self.speed * np.maximum(h, 0.0) ** (1.0 + e) / (self.reference_height_m**e * (1.0 + e))
            return np.column_stack([m * math.cos(a), m * math.sin(a)])
        grid, c = self._cumulative
        hc = np.clip(h, 0.0, grid[-1])
        out = np.column_stack([np.interp(hc, grid, c[:, 0]), np.interp(hc, grid, c[:, 1])])
        return out + (h - hc)[:, None] * self.at(grid[-1:])

    def mean_between(self, low_m: float, high_m: float) -> np.ndarray:
        """The height average ``(2,)`` of the wind between two heights, m/s (the wind
        at ``low_m`` when they meet)."""
        lo, hi = float(min(low_m, high_m)), float(max(low_m, high_m))
        if self.kind == "constant" or hi - lo < 1e-6:
            return self.at(lo)[0]
        i = self.integral([lo, hi])
        return (i[1] - i[0]) / (hi - lo)

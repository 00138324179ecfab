"""The wind a vehicle flies in: the known constant wind ``w_c`` plus Dryden ``w_d``.

The ground frame's x axis points along the known constant wind (seed paper, Sec. II.A),
so the constant wind is ``(speed, 0, 0)``; the turbulence is generated in mean-wind axes,
which here coincide with the ground axes (x along the wind, y, z down).

Two turbulence worlds: ``per-vehicle`` (the seed's: every vehicle its own Dryden
realisation, :class:`.dryden.DrydenTurbulence`) and ``shared`` (beyond the paper: one
frozen field carried by the mean wind that every vehicle samples at its position,
:class:`.shared.SharedTurbulence`).
"""

from __future__ import annotations

import numpy as np

from .dryden import DrydenTurbulence, Intensity
from .forecast import ForecastError
from .profile import WindProfile
from .shared import SharedTurbulence

__all__ = ["WindField", "check_band", "TURBULENCE_FIELDS"]

TURBULENCE_FIELDS = ("per-vehicle", "shared")  #: the turbulence worlds
STATION_STREAM = 1_000_000  #: the per-vehicle world's stream index of a ground station's gusts
SONDE_STREAM = 1_000_001  #: the per-vehicle world's stream index of a dropsonde's gusts
SONDE_FALL_MPS = 11.0  #: a dropsonde's fall speed under its parachute, m/s


class WindField:
    """Constant wind along +x plus Dryden turbulence, per vehicle or shared.

    Parameters
    ----------
    speed : float
        Known constant wind speed along +x, m/s.
    turbulence : str or Intensity
        ``none``, ``light``, ``moderate`` or ``severe``.
    n : int
        Number of vehicles (one independent realisation each).
    seed : int
        Seed of the realisations.
    ids : sequence of int, optional
        Stream index of each vehicle (default ``0 .. n-1``): a vehicle flown alone with
        ``ids=[i]`` meets the same turbulence as vehicle ``i`` of a swarm.
    turbulence_band_m : (float, float)
        The heights (m above the landing area, low and high) between which the
        turbulence blows, ``low <= h < high``; outside the band only the constant wind
        does. A diagnostic (``bench/error_budget.py``: how much of the landing error the
        gusts of the last metres make): the turbulence filters step at every altitude,
        so inside the band a vehicle meets exactly the realisation it meets without a
        band. Default: every altitude.
    field : str
        ``per-vehicle`` (the seed's independent realisations; ``ids`` selects them) or
        ``shared`` (one frozen field carried by the mean wind; :meth:`step` then needs the
        vehicles' ground positions, and a vehicle meets the same air whoever else flies).
    """

    def __init__(self, speed: float, turbulence: "str | Intensity", n: int, seed: int = 0, ids=None,
                 turbulence_band_m: tuple[float, float] = (0.0, np.inf), field: str = "per-vehicle",
                 forecast_error: ForecastError | None = None, profile: WindProfile | None = None):
        if not np.isfinite(speed):
            raise ValueError(f"wind speed must be finite, got {speed!r}")
        if field not in TURBULENCE_FIELDS:
            raise ValueError(f"turbulence field must be one of {', '.join(TURBULENCE_FIELDS)}; got {field!r}")
        lo, hi = check_band(turbulence_band_m, "turbulence_band_m")
        self.speed = float(speed)
        self.profile = WindProfile(speed=self.speed) if profile is None else profile
        self.level = Intensity.parse(turbulence)
        self.n = int(n)
        self.field = field
        if field == "shared":
            self.turbulence = SharedTurbulence(self.level, self.n, seed)
        else:
            self.turbulence = DrydenTurbulence(self.level, self.n, seed, ids)
        self.band = (lo, hi)
        self.t = 0.0  # the shared field's clock: how far the mean wind has carried it, s
        err = forecast_error if forecast_error is not None and not forecast_error.zero else None
        self.error = None if err is None else err.draw(seed)

    def station(self, height_m: float, dt: float, position=(0.0, 0.0)) -> np.ndarray:
        """The total wind ``(3,)`` a fixed anemometer ``height_m`` up at ground
        ``position`` measures now, then ``dt`` s on (its own Dryden stream in the
        per-vehicle world, the frozen field blowing past it in the shared one; beyond
        the paper)."""
        h = np.array([float(height_m)])
        mean = self.mean_at(h)
        if self.field == "shared":
            gust = self.turbulence.at(self._air_mass(np.array([position], float), h, mean), h)[0]
        else:
            if not hasattr(self, "_station"):
                self._station = DrydenTurbulence(self.level, 1, self.turbulence.seed, ids=[STATION_STREAM])
            gust = self._station.step(h[0], max(float(np.hypot(*mean[0, :2])), 0.5), dt)[0]
        return mean[0] + gust

    def sonde(self, heights_m, position=(0.0, 0.0)) -> np.ndarray:
        """The total wind ``(m, 3)`` a dropsonde falling at :data:`SONDE_FALL_MPS` over
        ground ``position`` measures at ``heights_m`` (descending) from now (beyond the
        paper): in the shared world the frozen field in the column above ``position``
        (the fall is short against the field's advection), in the per-vehicle world a
        Dryden stream of its own stepped down the column."""
        h = np.asarray(heights_m, dtype=float).ravel()
        mean = self.mean_at(h)
        if self.field == "shared":
            pos = np.tile(np.asarray(position, dtype=float)[:2], (h.size, 1))
            return mean + self.turbulence.at(self._air_mass(pos, h, mean), h)
        stream = DrydenTurbulence(self.level, 1, self.turbulence.seed, ids=[SONDE_STREAM])
        gusts = np.zeros((h.size, 3))
        prev = h[0] if h.size else 0.0
        for i, hi in enumerate(h):
            dt = max(abs(prev - hi) / SONDE_FALL_MPS, 1e-3)
            gusts[i] = stream.step(hi, SONDE_FALL_MPS, dt)[0]
            prev = hi
        return mean + gusts

    def _air_mass(self, position, h, mean) -> np.ndarray:
        """Air-mass coordinates ``(m, 3)`` (x, y, z down) of ground ``position`` ``(m, 2)`` at
        heights ``h`` where the mean wind is ``mean`` ``(m, 3)``: each height's air has moved
        with its mean wind since the field was frozen (:attr:`t`)."""
        carried = mean[:, :2] * self.t
        return np.column_stack([position[:, 0] - carried[:, 0], position[:, 1] - carried[:, 1], -h])

    @property
    def banded(self) -> bool:
        """True when :attr:`band` leaves some height without turbulence."""
        return self.band[0] > 0.0 or self.band[1] < np.inf

    @property
    def mean(self) -> np.ndarray:
        """Known constant wind in ground axes, m/s (the profile's at the ground)."""
        if self.profile.uniform:
            w = self.profile.at(0.0)[0]
            return np.array([w[0], w[1], 0.0])
        return self.mean_at(0.0)[0]

    def mean_at(self, altitude_m) -> np.ndarray:
        """The truth's mean wind ``(m, 3)`` in ground axes at heights ``altitude_m`` (m
        above the landing area): the forecast profile, with the forecast error if any."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        if self.error is None:
            w = self.profile.at(h)
            return np.column_stack([w, np.zeros(h.size)])
        return self.error.mean(self.profile, h)

    def step(self, altitude_m, airspeed, dt: float, active=None, position=None) -> np.ndarray:
        """Total wind ``(n, 3)`` in ground axes held over the next ``dt`` seconds.

        ``altitude_m``: each vehicle's height above the landing area, m; ``position``
        ``(n, 2)``: ground positions ``(x, y)``, m (needed by the shared field).
        """
        h = np.broadcast_to(np.asarray(altitude_m, dtype=float), (self.n,))
        mean = self.mean_at(h)
        if self.field == "shared":
            if position is None:
                raise ValueError("the shared turbulence field needs the vehicles' ground positions (position=)")
            if not dt > 0:
                raise ValueError(f"turbulence step dt must be positive, got {dt}")
            xi = self._air_mass(np.asarray(position, dtype=float).reshape(self.n, -1), h, mean)
            gust = np.zeros((self.n, 3))
            act = np.ones(self.n, bool) if active is None else np.asarray(active, bool)
            if np.any(act):
                gust[act] = self.turbulence.at(xi[act], h[act])
            self.t += float(dt)
        else:
            gust = self.turbulence.step(altitude_m, airspeed, dt, active)
        if self.banded:
            gust = np.where(((h >= self.band[0]) & (h < self.band[1]))[:, None], gust, 0.0)
        return mean + gust


def check_band(band, name: str) -> tuple[float, float]:
    """Validate a height band ``(low, high)`` in m: ``0 <= low < high``."""
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two heights (low, high) in m above the landing area, e.g. (0, 150); "
                         f"got {band!r}") from None
    if not (lo >= 0.0 and hi > lo):
        raise ValueError(f"{name} must satisfy 0 <= low < high (m above the landing area), got ({lo:g}, {hi:g})")
    return lo, hi

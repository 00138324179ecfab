"""The wind a vehicle flies in: the known constant wind ``w_c`` plus Dryden ``w_d``.

The ground frame's x axis points along the known constant wind (seed paper, Sec. II.A),
so the constant wind is ``(speed, 0, 0)``; the turbulence is generated in mean-wind axes,
which here coincide with the ground axes (x along the wind, y, z down).
"""

from __future__ import annotations

import numpy as np

from .dryden import DrydenTurbulence, Intensity

__all__ = ["WindField"]


class WindField:
    """Constant wind along +x plus independent Dryden turbulence per vehicle.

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
    """

    def __init__(self, speed: float, turbulence: "str | Intensity", n: int, seed: int = 0, ids=None):
        if not np.isfinite(speed):
            raise ValueError(f"wind speed must be finite, got {speed!r}")
        self.speed = float(speed)
        self.level = Intensity.parse(turbulence)
        self.n = int(n)
        self.turbulence = DrydenTurbulence(self.level, self.n, seed, ids)

    @property
    def mean(self) -> np.ndarray:
        """Known constant wind in ground axes, m/s."""
        return np.array([self.speed, 0.0, 0.0])

    def step(self, altitude_m, airspeed, dt: float, active=None) -> np.ndarray:
        """Total wind ``(n, 3)`` in ground axes held over the next ``dt`` seconds."""
        return self.mean[None, :] + self.turbulence.step(altitude_m, airspeed, dt, active)

"""What the agents and the coordinator measure of each vehicle (beyond the seed paper,
whose agents know their state exactly): the truth with white Gaussian errors per
measurement, and late (``[navigation]``, :class:`~paraswarm.scenario.schema.NavigationSpec`).

Each control period every airborne vehicle's measured 12-state is its truth state
``latency_s`` earlier (from the simulator's log, one sample per ``sim.wind_dt``) plus
independent errors: ``position_std_m`` on ``x, y, h``, ``attitude_std_deg`` on the Euler
angles and ``velocity_std_mps`` on the body velocity (an isotropic ground-velocity
error has the same distribution in body axes); the body rates are exact. The errors are
drawn from each vehicle's own stream ``(seed, 13, id)``, so a vehicle meets the same
errors whoever else flies (as the turbulence's streams). The separation reported is
always the truth's.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Navigation"]


class Navigation:
    """The measurement of the flown vehicles' states.

    Parameters
    ----------
    spec : NavigationSpec
    seed : int
        The run's seed.
    ids : sequence of int
        The flown vehicles' ids, in the simulator's order (each its own error stream).
    wind_dt : float
        The simulator's log period, s (``latency_s`` must be a multiple:
        :meth:`NavigationSpec.latency_steps <paraswarm.scenario.schema.NavigationSpec.latency_steps>`).
    """

    def __init__(self, spec, seed: int, ids=(), wind_dt: float = 0.1):
        self.spec = spec
        self.exact = spec.exact
        self.lag = spec.latency_steps(wind_dt)
        self.ids = [int(i) for i in ids]
        self.rngs = [np.random.default_rng(np.random.SeedSequence([int(seed), 13, i])) for i in self.ids]
        self.std = np.zeros(12)
        self.std[0:3] = spec.position_std_m
        self.std[3:6] = math.radians(spec.attitude_std_deg)
        self.std[6:9] = spec.velocity_std_mps

    def measure(self, sim, idx: np.ndarray) -> np.ndarray:
        """Measured states ``(len(idx), 12)`` of the simulator's vehicles ``idx`` now."""
        if self.exact:
            return sim.x[idx].copy()
        x = sim.x[idx].copy()
        lag = self.lag
        if lag > 0 and len(sim.log.x) >= lag:
            old = sim.log.x[-lag][idx]
            ok = np.all(np.isfinite(old), axis=1)
            x[ok] = old[ok]
        for j, k in enumerate(idx):
            x[j] += self.rngs[k].standard_normal(12) * self.std
        return x

"""The mean wind by height estimated from measurements (beyond the seed paper).

The truth's mean wind departs from the forecast by an error that varies with height
(:mod:`.forecast`). :class:`ProfileEstimator` estimates that deviation
``d(h) = w(h) - w_forecast(h)`` (each horizontal component) from samples
``(h_i, d_i)``, the wind a vehicle's observer explains at height ``h_i`` less the
forecast there, by Gaussian-process regression with the prior the forecast error has:
zero mean and the exponential covariance ``s_p^2 exp(-|h - h'| / layer_m)`` (a
first-order Gauss-Markov process in height, whose conditional mean is exact for that
prior). A sample's noise is the turbulence it also carries (``s_n``, its Dryden
``sigma_u`` at that height and a model-error floor). Samples are pooled in height bins
(``bin_m``): a bin's mean, with the noise variance divided by the number of vehicles
that sampled it, is one observation; so the cost is bounded by the number of bins.

:class:`EstimatedProfile` is the forecast plus the posterior mean: the profile the
guidance plans in (its height average below the vehicle, :meth:`mean_between`) and the
NMPC predicts in (at the vehicle's height, :meth:`at`). Below the lowest sample the
estimate decays to the forecast over ``layer_m``, as the prior says.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from .profile import WindProfile

__all__ = ["ProfileEstimator", "EstimatedProfile", "GRID_STEP_M"]

GRID_STEP_M = 10.0  #: spacing of the heights an estimate is given on, m


class EstimatedProfile:
    """The forecast plus an estimated deviation on a height grid.

    Parameters
    ----------
    forecast : WindProfile
    table : (K, 3) array_like or None
        Rows ``(height m, d_x, d_y)`` (m/s) with increasing heights, linear between rows
        and held beyond them; ``None``: the forecast itself.
    """

    def __init__(self, forecast: WindProfile, table=None):
        self.forecast = forecast
        self.table = None if table is None else np.asarray(table, dtype=float).reshape(-1, 3)
        self.kind = "estimate" if self.table is not None else forecast.kind
        self._cum = None

    @property
    def uniform(self) -> bool:
        """The same wind at every height."""
        return self.table is None and self.forecast.uniform

    def deviation(self, altitude_m) -> np.ndarray:
        """The estimated deviation ``(m, 2)`` from the forecast at heights ``altitude_m``, m/s."""
        h = np.atleast_1d(np.asarray(altitude_m, dtype=float))
        if self.table is None:
            return np.zeros((h.size, 2))
        tb = self.table
        return np.column_stack([np.interp(h, tb[:, 0], tb[:, 1]), np.interp(h, tb[:, 0], tb[:, 2])])

    def at(self, altitude_m) -> np.ndarray:
        """The wind ``(m, 2)`` at heights ``altitude_m``, m/s."""
        return self.forecast.at(altitude_m) + self.deviation(altitude_m)

    def mean_between(self, low_m: float, high_m: float) -> np.ndarray:
        """The height average ``(2,)`` of the wind between two heights, m/s."""
        base = self.forecast.mean_between(low_m, high_m)
        if self.table is None:
            return base
        lo, hi = float(min(low_m, high_m)), float(max(low_m, high_m))
        if hi - lo < 1e-6:
            return base + self.deviation(lo)[0]
        grid = np.linspace(lo, hi, max(int(np.ceil((hi - lo) / 2.0)) + 1, 2))
        d = self.deviation(grid)
        area = np.sum(0.5 * (d[1:] + d[:-1]) * np.diff(grid)[:, None], axis=0)  # trapezoidal
        return base + area / (hi - lo)


class ProfileEstimator:
    """Gaussian-process regression of the forecast's deviation in height.

    Parameters
    ----------
    prior_std_mps : float
        ``s_p``, the prior standard deviation of each component of the deviation, m/s.
    layer_m : float
        The prior's correlation height, m.
    bin_m : float
        Height bin of the pooled samples, m.
    """

    def __init__(self, prior_std_mps: float, layer_m: float, bin_m: float = 25.0):
        if not prior_std_mps > 0 or not layer_m > 0 or not bin_m > 0:
            raise ValueError("ProfileEstimator needs a positive prior_std_mps, layer_m and bin_m")
        self.prior_var = float(prior_std_mps) ** 2
        self.layer_m = float(layer_m)
        self.bin_m = float(bin_m)
        # bin -> source -> [sum of d (2,), count, noise variance sum]
        self._bins: dict[int, dict] = defaultdict(dict)
        self.samples = 0

    def add(self, source, height_m: float, deviation, noise_std_mps: float) -> None:
        """One sample: ``deviation`` (2,) m/s measured by ``source`` (a vehicle id, or a
        station's name) at ``height_m`` with noise ``noise_std_mps``."""
        d = np.asarray(deviation, dtype=float)[:2]
        if not (np.all(np.isfinite(d)) and np.isfinite(height_m) and noise_std_mps > 0):
            return
        b = int(np.floor(max(height_m, 0.0) / self.bin_m))
        acc = self._bins[b].setdefault(source, [np.zeros(2), 0, 0.0])
        acc[0] += d
        acc[1] += 1
        acc[2] += noise_std_mps**2
        self.samples += 1

    def observations(self):
        """The pooled observations: heights (n,), values (n, 2), noise variances (n,)."""
        hs, ys, vs = [], [], []
        for b in sorted(self._bins):
            srcs = self._bins[b]
            means = [acc[0] / acc[1] for acc in srcs.values()]
            var = [acc[2] / acc[1] for acc in srcs.values()]
            k = len(means)
            hs.append((b + 0.5) * self.bin_m)
            ys.append(np.mean(means, axis=0))
            vs.append(float(np.mean(var)) / k)  # independent sources average their noise down
        return np.array(hs), np.array(ys).reshape(-1, 2), np.array(vs)

    def deviation(self, heights) -> np.ndarray:
        """Posterior mean ``(m, 2)`` of the deviation at ``heights`` (zero without samples)."""
        q = np.atleast_1d(np.asarray(heights, dtype=float))
        h, y, v = self.observations()
        if h.size == 0:
            return np.zeros((q.size, 2))
        K = self.prior_var * np.exp(-np.abs(h[:, None] - h[None, :]) / self.layer_m) + np.diag(v)
        ks = self.prior_var * np.exp(-np.abs(q[:, None] - h[None, :]) / self.layer_m)
        alpha = np.linalg.solve(K, y)
        return ks @ alpha

    def table(self, top_m: float) -> np.ndarray:
        """The posterior mean on a grid from 0 to ``top_m``: rows ``(height, d_x, d_y)``."""
        grid = np.arange(0.0, max(top_m, GRID_STEP_M) + GRID_STEP_M, GRID_STEP_M)
        return np.column_stack([grid, self.deviation(grid)])

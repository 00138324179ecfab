"""The swarm as a distributed wind sensor: the coordinator's wind profile (beyond the
seed paper).

With ``estimation.wind = "shared"`` every agent's control reply carries its observer's
wind at its height (:attr:`~.messages.Command.wind_sample`); :class:`WindSensing` pools
them, a ground station's readings with ``estimation.ground_station`` and a dropsonde's
profile before the drop with ``estimation.dropsonde``, in one
:class:`~paraswarm.wind.estimation.ProfileEstimator`, and the coordinator sends the
estimated deviation from the forecast with each guidance request, so the vehicles that
come later fly in what the earlier ones measured below them. With ``"truth"`` it sends
the true mean profile's deviation (an oracle, the bound the estimate is measured
against); with ``"none"`` and ``"own"`` nothing.
"""

from __future__ import annotations

import numpy as np

from ..settings import EstimationSettings
from ..wind.dryden import intensities
from ..wind.estimation import GRID_STEP_M, ProfileEstimator
from ..wind.profile import WindProfile

__all__ = ["WindSensing", "STATION_HEIGHT_M", "STATION_PERIOD_S"]

STATION_HEIGHT_M = 10.0  #: the ground station's anemometer height, m
STATION_PERIOD_S = 1.0  #: its reporting period, s
_TRUTH_TOP_M = 6000.0


class WindSensing:
    """The coordinator's wind by height, fed by the agents' samples.

    Parameters
    ----------
    settings : EstimationSettings
    forecast : WindProfile
        What the guidance knows before any measurement.
    turbulence : str
        The Dryden level (a station sample's noise).
    center : (float, float)
        The landing-area centre, where the ground station stands, m.

    Attributes
    ----------
    snapshots : list of (float, ndarray)
        ``(t, table)``: the profile sent at each guidance round where it changed
        (rows ``(height m, d_x, d_y)``).
    """

    def __init__(self, settings: EstimationSettings, forecast: WindProfile, turbulence: str = "none",
                 center=(0.0, 0.0)):
        self.settings = settings
        self.center = tuple(float(c) for c in center)
        self.forecast = forecast
        self.turbulence = turbulence
        self.mode = settings.wind
        self.estimator = ProfileEstimator(settings.prior_std_mps, settings.layer_m, settings.bin_m) \
            if self.mode == "shared" else None
        self.truth: np.ndarray | None = None
        self.snapshots: list[tuple[float, np.ndarray]] = []
        self._next_station = 0.0
        self._dirty = True

    @property
    def sends(self) -> bool:
        """The coordinator sends a profile with its requests (shared or truth)."""
        return self.mode in ("shared", "truth")

    def set_truth(self, wind_field) -> None:
        """The oracle's table from the truth's mean wind (``wind_field.mean_at``)."""
        grid = np.arange(0.0, _TRUTH_TOP_M + GRID_STEP_M, GRID_STEP_M)
        self.truth = np.column_stack([grid, wind_field.mean_at(grid)[:, :2] - self.forecast.at(grid)])

    def take(self, agent: int, sample) -> None:
        """An agent's sample ``(height m, w_x, w_y, noise std m/s)`` (``None``: none)."""
        if self.estimator is None or sample is None:
            return
        h, wx, wy, noise = sample
        self.estimator.add(int(agent), h, np.array([wx, wy]) - self.forecast.at(h)[0], noise)
        self._dirty = True

    def station(self, t: float, wind_field) -> None:
        """The ground station's readings due by ``t`` (``estimation.ground_station``)."""
        if self.estimator is None or not self.settings.ground_station:
            return
        while self._next_station <= t + 1e-9:
            w = wind_field.station(STATION_HEIGHT_M, STATION_PERIOD_S, self.center)
            noise = float(self._reading_noise(STATION_HEIGHT_M)[0])
            self.estimator.add("station", STATION_HEIGHT_M, w[:2] - self.forecast.at(STATION_HEIGHT_M)[0], noise)
            self._next_station += STATION_PERIOD_S
            self._dirty = True

    def sonde(self, wind_field, top_m: float) -> None:
        """A dropsonde's profile over the landing area before the drop
        (``estimation.dropsonde``): one reading per ``bin_m`` from ``top_m`` down to the
        ground (:meth:`WindField.sonde <paraswarm.wind.field.WindField.sonde>`), each a
        sample of the mean wind with the turbulence at its point and the model error as
        its noise."""
        if self.estimator is None or not self.settings.dropsonde:
            return
        step = self.settings.bin_m
        heights = (np.arange(max(int(np.ceil(float(top_m) / step)), 1), 0, -1) - 0.5) * step  # bin centres
        w = wind_field.sonde(heights, self.center)
        dev = w[:, :2] - self.forecast.at(heights)
        for h, d, noise in zip(heights, dev, self._reading_noise(heights)):
            self.estimator.add("sonde", float(h), d, float(noise))
        self._dirty = True

    def _reading_noise(self, heights) -> np.ndarray:
        """A fixed sensor's reading noise at ``heights`` (m): the turbulence there (Dryden's
        sigma_u) and the model error, m/s."""
        h = np.atleast_1d(np.asarray(heights, dtype=float))
        sigma = np.asarray(intensities(h, self.turbulence)[0], dtype=float) * np.ones_like(h)
        return np.hypot(sigma, self.settings.model_std_mps)

    def table(self, t: float, top_m: float) -> np.ndarray | None:
        """The deviation table to send at ``t`` for vehicles up to ``top_m``; ``None``
        when nothing is sent (none, own; shared before any sample)."""
        if self.mode == "truth":
            if self.truth is not None and not self.snapshots:
                self.snapshots.append((float(t), self.truth))
            return self.truth
        if self.estimator is None or not self.estimator.samples:
            return None
        if self._dirty:
            tb = self.estimator.table(top_m)
            self.snapshots.append((float(t), tb))
            self._dirty = False
        return self.snapshots[-1][1]

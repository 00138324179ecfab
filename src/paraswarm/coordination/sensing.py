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

A dropsonde's profile read from a file (the scenario's ``[wind.sonde]``) reaches the
coordinator at its ``time_s``: from then on it is what the coordinator knows of the mean
wind in place of the forecast. With ``"none"`` and ``"own"`` the coordinator sends its
deviation from the forecast; with ``"shared"`` it becomes the estimate's prior mean, its
error (``speed_std``, ``direction_std_deg``, ``layer_m``) the prior's spread and
correlation height, and the samples taken so far and later are regressed about it.
"""

from __future__ import annotations

import math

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
    sonde : SondeSpec, optional
        A dropsonde's profile from a file and the time it arrives (``[wind.sonde]``).

    Attributes
    ----------
    snapshots : list of (float, ndarray)
        ``(t, table)``: the profile sent at each guidance round where it changed
        (rows ``(height m, d_x, d_y)``).
    """

    def __init__(self, settings: EstimationSettings, forecast: WindProfile, turbulence: str = "none",
                 center=(0.0, 0.0), sonde=None):
        self.settings = settings
        self.center = tuple(float(c) for c in center)
        self.forecast = forecast
        self.turbulence = turbulence
        self.mode = settings.wind
        self.estimator = ProfileEstimator(settings.prior_std_mps, settings.layer_m, settings.bin_m) \
            if self.mode == "shared" else None
        self.truth: np.ndarray | None = None
        self.snapshots: list[tuple[float, np.ndarray]] = []
        self.sonde_spec = sonde if sonde is not None and sonde.given else None
        #: When the dropsonde's profile arrived (``None``: not yet, or none), s.
        self.sonde_arrived: float | None = None
        self._samples: list[tuple] = []  # (source, height, w_x, w_y, noise): re-based when the sonde arrives
        self._next_station = 0.0
        self._dirty = True

    @property
    def sends(self) -> bool:
        """The coordinator sends a profile with its requests (shared or truth, or a dropsonde's
        profile from a file once it has arrived)."""
        return self.mode in ("shared", "truth") or self.sonde_spec is not None

    def base(self, heights) -> np.ndarray:
        """The prior mean wind ``(m, 2)`` at ``heights``: the dropsonde's profile once it
        has arrived, else the forecast."""
        return (self.sonde_spec.profile if self.sonde_arrived is not None else self.forecast).at(heights)

    def _add(self, source, height_m: float, w, noise: float) -> None:
        if self.sonde_spec is not None and self.sonde_arrived is None:  # kept to be re-based on its arrival
            self._samples.append((source, float(height_m), float(w[0]), float(w[1]), float(noise)))
        self.estimator.add(source, height_m, np.asarray(w[:2], float) - self.base(height_m)[0], noise)
        self._dirty = True

    def arrive(self, t: float) -> bool:
        """Take the dropsonde's profile in when it is due by ``t``; True when it arrived now.

        With ``shared`` the estimate is rebuilt about it: the prior's spread the sonde's
        error (the speed error and the direction error at the profile's mean speed, each
        component's share), its correlation height the sonde's, the samples so far again
        as deviations from the profile."""
        if self.sonde_spec is None or self.sonde_arrived is not None or t < self.sonde_spec.time_s - 1e-9:
            return False
        self.sonde_arrived = float(t)
        if self.estimator is not None:
            sd = self.sonde_spec
            speed = float(np.mean([row[1] for row in sd.table]))  # the profile's mean speed over its rows
            std = math.hypot(sd.speed_std, speed * math.radians(sd.direction_std_deg)) / math.sqrt(2.0)
            self.estimator = ProfileEstimator(max(std, 1e-3), sd.layer_m, self.settings.bin_m)
            samples, self._samples = self._samples, []
            for source, h, wx, wy, noise in samples:
                self._add(source, h, (wx, wy), noise)
        self._dirty = True
        return True

    def set_truth(self, wind_field) -> None:
        """The oracle's table from the truth's mean wind (``wind_field.mean_at``)."""
        grid = np.arange(0.0, _TRUTH_TOP_M + GRID_STEP_M, GRID_STEP_M)
        self.truth = np.column_stack([grid, wind_field.mean_at(grid)[:, :2] - self.forecast.at(grid)])

    def take(self, agent: int, sample) -> None:
        """An agent's sample ``(height m, w_x, w_y, noise std m/s)`` (``None``: none)."""
        if self.estimator is None or sample is None:
            return
        h, wx, wy, noise = sample
        self._add(int(agent), h, (wx, wy), noise)

    def station(self, t: float, wind_field) -> None:
        """The ground station's readings due by ``t`` (``estimation.ground_station``)."""
        if self.estimator is None or not self.settings.ground_station:
            return
        while self._next_station <= t + 1e-9:
            w = wind_field.station(STATION_HEIGHT_M, STATION_PERIOD_S, self.center)
            noise = float(self._reading_noise(STATION_HEIGHT_M)[0])
            self._add("station", STATION_HEIGHT_M, w[:2], noise)
            self._next_station += STATION_PERIOD_S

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
        for h, wh, noise in zip(heights, w, self._reading_noise(heights)):
            self._add("sonde", float(h), wh[:2], float(noise))

    def _reading_noise(self, heights) -> np.ndarray:
        """A fixed sensor's reading noise at ``heights`` (m): the turbulence there (Dryden's
        sigma_u) and the model error, m/s."""
        h = np.atleast_1d(np.asarray(heights, dtype=float))
        sigma = np.asarray(intensities(h, self.turbulence)[0], dtype=float) * np.ones_like(h)
        return np.hypot(sigma, self.settings.model_std_mps)

    def table(self, t: float, top_m: float) -> np.ndarray | None:
        """The deviation from the forecast to send at ``t`` for vehicles up to ``top_m``
        (rows ``(height m, d_x, d_y)``); ``None`` when nothing is sent (none, own without a
        dropsonde's profile or before it arrives; shared before any sample or profile)."""
        if self.mode == "truth":
            if self.truth is not None and not self.snapshots:
                self.snapshots.append((float(t), self.truth))
            return self.truth
        self.arrive(t)
        sampled = self.estimator is not None and self.estimator.samples > 0
        if not sampled and self.sonde_arrived is None:
            return None
        if self._dirty or not self.snapshots:
            if self.sonde_arrived is not None:  # the profile is known to its top, whoever is airborne now
                top_m = max(top_m, self.sonde_spec.table[-1][0])
            grid = np.arange(0.0, max(top_m, GRID_STEP_M) + GRID_STEP_M, GRID_STEP_M)
            dev = self.base(grid) - self.forecast.at(grid)
            if sampled:
                dev = dev + self.estimator.deviation(grid)
            self.snapshots.append((float(t), np.column_stack([grid, dev])))
            self._dirty = False
        return self.snapshots[-1][1]

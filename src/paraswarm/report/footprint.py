"""The failure footprint of a flight: where each vehicle would land if its computer died.

Beyond the paper. Planners of a drop show beside the plan, for each vehicle along its
flight, where it would come down if its guidance stopped at that moment. Here a
vehicle whose computer dies keeps the deflections in force then (the actuators hold
their last command) and glides open loop to the ground. For each flown vehicle, every
``every_s`` seconds of its logged flight (by default the guidance period), the
footprint is the touchdown of that open-loop glide:

* from the logged state at that time (position, attitude, body velocity and rates);
* with the logged deflections ``(delta_l, delta_r)`` of the window starting then, held;
* on the nominal 6-DOF model (eq. 1-2, :class:`~paraswarm.models.params.ParafoilParams`
  at its defaults, not the vehicle's dispersed parameters);
* in the forecast's mean wind by height (the scenario's
  :attr:`~paraswarm.scenario.schema.WindSpec.forecast` profile, no forecast error, no
  turbulence): what a planner knows before the drop;
* to the landing altitude, on the truth simulator's integration (RK4 at ``sim.dt``, the
  touchdown interpolated within its ``sim.wind_dt`` window).

All samples of all vehicles fly at once, as copies in one
:class:`~paraswarm.sim.simulator.TruthSimulator` (vectorised over the copies). The
footprint is a nominal prediction: a real vehicle's own parameters, the forecast's
error and the gusts move its touchdown from it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..loop.coordinated import RunResult
from ..models.params import ParafoilParams
from ..models.sixdof import N_STATE
from ..sim.simulator import SimConfig, TruthSimulator
from ..wind.field import WindField
from ..wind.profile import WindProfile

__all__ = ["FOOTPRINT_COLUMNS", "FOOTPRINT_GEODETIC_COLUMNS", "Footprint", "footprint_lines", "footprints",
           "run_footprints", "write_footprints_csv"]

#: The columns of ``footprints.csv``.
FOOTPRINT_COLUMNS = ("agent", "t", "x", "y", "h", "footprint_x", "footprint_y", "time_to_ground_s")
#: The columns a scenario on the map adds (WGS-84): the state's and the footprint's latitude and longitude.
FOOTPRINT_GEODETIC_COLUMNS = ("lat_deg", "lon_deg", "footprint_lat_deg", "footprint_lon_deg")


@dataclass
class Footprint:
    """One vehicle's failure footprint along its flight (plain data).

    Attributes
    ----------
    agent : int
        The vehicle's id (0-based; reported 1-based).
    t : ndarray (S,)
        The sample times, s.
    position : ndarray (S, 3)
        The logged position ``(x, y, h)`` at each sample, m.
    controls : ndarray (S, 2)
        The deflections ``(delta_l, delta_r)`` in force at each sample, held in the glide.
    touchdown : ndarray (S, 2)
        The footprint: the touchdown ``(x, y)`` of each sample's open-loop glide, m.
    time_to_ground_s : ndarray (S,)
        How long each glide takes to the landing altitude, s.
    """

    agent: int
    t: np.ndarray
    position: np.ndarray
    controls: np.ndarray
    touchdown: np.ndarray
    time_to_ground_s: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def _sample_indices(t: np.ndarray, every_s: float) -> np.ndarray:
    """The log indices nearest to ``0, every_s, 2 every_s, ...`` (each within half the
    log's spacing of its time)."""
    if len(t) == 0:
        return np.zeros(0, int)
    half = 0.5 * float(np.min(np.diff(t))) if len(t) > 1 else np.inf
    targets = np.arange(0.0, float(t[-1]) + min(half, every_s) + 1e-9, every_s)
    k = np.clip(np.searchsorted(t, targets), 0, len(t) - 1)
    k = np.where((k > 0) & (np.abs(t[np.maximum(k - 1, 0)] - targets) <= np.abs(t[k] - targets)), k - 1, k)
    keep = np.abs(t[k] - targets) <= min(half, 0.5 * every_s) + 1e-9
    return np.unique(k[keep])


def footprints(t, x, u, profile: WindProfile, landing_altitude: float = 0.0, every_s: float = 10.0,
               ids=None, config: SimConfig | None = None, params: ParafoilParams | None = None) -> list[Footprint]:
    """The failure footprint of each vehicle of a logged flight.

    Parameters
    ----------
    t : array_like (K,)
        The log's sample times, s (:meth:`~paraswarm.sim.simulator.SimLog.arrays`).
    x : array_like (K, F, 12)
        The logged states (NaN rows once a vehicle has landed).
    u : array_like (K, F, 2)
        The deflections held over the window starting at each sample.
    profile : WindProfile
        The forecast's wind by height the glides fly in (no turbulence).
    landing_altitude : float
        The glides end when ``h`` falls to it, m.
    every_s : float
        Sample period along each flight, s: the log samples nearest to ``0, every_s,
        2 every_s, ...`` at which the vehicle is airborne.
    ids : sequence of int, optional
        The vehicles' ids (0-based; default ``0 .. F-1``).
    config : SimConfig, optional
        The glides' integration (default :class:`SimConfig` at ``landing_altitude``);
        its ``landing_altitude`` is replaced by ``landing_altitude``.
    params : ParafoilParams, optional
        The model the glides fly (default the nominal vehicle).

    Returns
    -------
    list of Footprint
        One per vehicle, in the log's order (empty arrays for a vehicle with no
        airborne sample).
    """
    if not (np.isfinite(every_s) and every_s > 0):
        raise ValueError(f"every_s must be a positive number of seconds, got {every_s!r}")
    t = np.asarray(t, dtype=float).ravel()
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.ndim != 3 or x.shape[0] != t.size or x.shape[2] != N_STATE or u.shape != x.shape[:2] + (2,):
        raise ValueError(f"footprints: need t (K,), x (K, F, 12), u (K, F, 2); got {t.shape}, {x.shape}, {u.shape}")
    F = x.shape[1]
    ids = list(range(F)) if ids is None else [int(i) for i in ids]
    if len(ids) != F:
        raise ValueError(f"footprints: {len(ids)} ids for {F} vehicles")
    k = _sample_indices(t, float(every_s))
    owner, rows = [], []  # (vehicle, log index) of every glide
    for i in range(F):
        for kk in k:
            if np.all(np.isfinite(x[kk, i])) and x[kk, i, 2] > landing_altitude:
                owner.append(i)
                rows.append(kk)
    owner, rows = np.asarray(owner, int), np.asarray(rows, int)
    land = np.full((owner.size, 2), np.nan)
    tg = np.full(owner.size, np.nan)
    if owner.size:
        base = config or SimConfig()
        cfg = SimConfig(dt=base.dt, wind_dt=base.wind_dt, landing_altitude=float(landing_altitude),
                        max_time=base.max_time)
        m = owner.size
        speed = float(np.hypot(*profile.at(0.0)[0]))
        wind = WindField(speed, "none", m, profile=profile)
        sim = TruthSimulator([params or ParafoilParams()] * m, x[rows, owner], wind, cfg)
        sim.run_open_loop(u[rows, owner])
        land = sim.touchdown_state[:, :2].copy()
        tg = sim.touchdown_time.copy()
    out = []
    for i in range(F):
        sel = owner == i
        out.append(Footprint(agent=ids[i], t=t[rows[sel]], position=x[rows[sel], i, :3].reshape(-1, 3),
                             controls=u[rows[sel], i].reshape(-1, 2), touchdown=land[sel].reshape(-1, 2),
                             time_to_ground_s=tg[sel]))
    return out


def run_footprints(res: RunResult, sc, every_s: float | None = None) -> list[Footprint]:
    """The failure footprints of a flown run ``res`` of scenario ``sc``
    (:func:`footprints`): every ``every_s`` s (default the guidance period,
    ``1 / rates.guidance_hz``), in the wind ``sc`` knows at release (its forecast, or a
    dropsonde's profile that arrives before the drop) to its landing altitude, on the
    run's own integration settings."""
    every = 1.0 / sc.rates.guidance_hz if every_s is None else float(every_s)
    t, x, u, _ = res.sim.log.arrays()
    F = len(res.flown)
    if len(t) == 0:
        x, u = np.zeros((0, F, N_STATE)), np.zeros((0, F, 2))
    return footprints(t, x, u, sc.wind.at_release[0], sc.landing.altitude, every, ids=res.flown,
                      config=res.sim.config)


def footprint_lines(fps: list[Footprint]) -> list[tuple]:
    """``(parafoil id (1-based), x, y)`` of each vehicle's footprint points, the
    touchdowns of the glides that landed (:func:`~.maps.map_features`' ``footprints``)."""
    out = []
    for f in fps:
        ok = np.all(np.isfinite(f.touchdown), axis=1)
        out.append((f.agent + 1, f.touchdown[ok, 0], f.touchdown[ok, 1]))
    return out


def write_footprints_csv(path: "str | Path", fps: list[Footprint], origin=None) -> None:
    """Write ``footprints.csv``: one row per sample of :data:`FOOTPRINT_COLUMNS`
    (``agent`` 1-based), by vehicle then time; with ``origin`` (a scenario on the map)
    each row ends with :data:`FOOTPRINT_GEODETIC_COLUMNS` to 1e-9 deg."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    head = FOOTPRINT_COLUMNS + (FOOTPRINT_GEODETIC_COLUMNS if origin is not None else ())
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(",".join(head) + "\n")
        for f in fps:
            geo = None
            if origin is not None and len(f):
                lat, lon, _ = origin.to_geodetic(f.position[:, 0], f.position[:, 1])
                flat, flon, _ = origin.to_geodetic(f.touchdown[:, 0], f.touchdown[:, 1])
                geo = np.column_stack([lat, lon, flat, flon])
            for s in range(len(f)):
                vals = [*f.position[s], *f.touchdown[s], f.time_to_ground_s[s]]
                line = f"{f.agent + 1},{f.t[s]:.4f}," + ",".join(f"{v:.9g}" for v in vals)
                if geo is not None:
                    line += "," + ",".join(f"{v:.9f}" for v in geo[s])
                fh.write(line + "\n")
    os.replace(tmp, path)

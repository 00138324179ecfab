"""Plain-data outputs of a flight: trajectory tables and summaries on disk."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..jsonutil import clean_json

__all__ = ["TRAJECTORY_COLUMNS", "GEODETIC_COLUMNS", "clean_json", "trajectory_rows", "write_json",
           "write_trajectories_csv", "latlon"]

TRAJECTORY_COLUMNS = (
    "t", "id", "x", "y", "h", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r", "delta_l", "delta_r",
)
#: The columns a scenario on the map adds after :data:`TRAJECTORY_COLUMNS` (WGS-84, beyond the paper).
GEODETIC_COLUMNS = ("lat_deg", "lon_deg", "alt_msl_m")


def latlon(origin, points) -> list:
    """``[[lat_deg, lon_deg], ...]`` of local points ``[[x, y], ...]`` (m) on the map of
    ``origin`` (:class:`~paraswarm.scenario.geodetic.OriginSpec`); ``None`` for a point
    with a NaN (a vehicle that did not land)."""
    xy = np.asarray(points, dtype=float).reshape(-1, 2)
    lat, lon, _ = origin.to_geodetic(xy[:, 0], xy[:, 1])
    return [[float(a), float(b)] if np.isfinite(a) and np.isfinite(b) else None for a, b in zip(lat, lon)]


def trajectory_rows(t, x, u, touchdown_time, touchdown_state, touchdown_u) -> np.ndarray:
    """Rows of :data:`TRAJECTORY_COLUMNS`: each airborne sample, then each touchdown.

    Parameters
    ----------
    t : (K,) sample times; x : (K, N, 12) states (NaN once landed); u : (K, N, 2).
    touchdown_time : (N,) (NaN if not landed); touchdown_state : (N, 12); touchdown_u : (N, 2).

    Returns
    -------
    ndarray (R, 16), sorted by vehicle then time; the last row of a landed vehicle is
    its touchdown.
    """
    K, N = x.shape[0], x.shape[1]
    blocks = []
    for i in range(N):
        ok = np.isfinite(x[:, i, 0])
        if np.isfinite(touchdown_time[i]):
            ok &= t < touchdown_time[i] - 1e-9
        rows = np.column_stack([t[ok], np.full(ok.sum(), i + 1), x[ok, i, :], u[ok, i, :]])
        blocks.append(rows)
        if np.isfinite(touchdown_time[i]):
            blocks.append(np.concatenate([[touchdown_time[i], i + 1], touchdown_state[i], touchdown_u[i]])[None, :])
    return np.vstack(blocks) if blocks else np.empty((0, len(TRAJECTORY_COLUMNS)))


def write_trajectories_csv(path: "str | Path", rows: np.ndarray, origin=None) -> None:
    """Write trajectory rows as CSV (``id`` as an integer, other columns full precision).

    With ``origin`` (a scenario on the map), each row ends with :data:`GEODETIC_COLUMNS`:
    latitude and longitude to 1e-9 deg (0.1 mm) and the altitude above mean sea level.
    """
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    geo = None
    if origin is not None and len(rows):
        geo = np.column_stack(origin.to_geodetic(rows[:, 2], rows[:, 3], rows[:, 4]))
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(",".join(TRAJECTORY_COLUMNS + (GEODETIC_COLUMNS if origin is not None else ())) + "\n")
        for k, r in enumerate(rows):
            tail = "" if geo is None else f",{geo[k, 0]:.9f},{geo[k, 1]:.9f},{geo[k, 2]:.9g}"
            fh.write(f"{r[0]:.4f},{int(r[1])}," + ",".join(f"{v:.9g}" for v in r[2:]) + tail + "\n")
    os.replace(tmp, path)


def write_json(path: "str | Path", data: dict) -> None:
    """Write JSON atomically; NaN and infinities become ``null``."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(clean_json(data), fh, indent=2)
        fh.write("\n")
    os.replace(tmp, path)

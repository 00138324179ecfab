"""Plain-data outputs of a flight: trajectory tables and summaries on disk."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..jsonutil import clean_json

__all__ = ["TRAJECTORY_COLUMNS", "clean_json", "trajectory_rows", "write_json", "write_trajectories_csv"]

TRAJECTORY_COLUMNS = (
    "t", "id", "x", "y", "h", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r", "delta_l", "delta_r",
)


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


def write_trajectories_csv(path: "str | Path", rows: np.ndarray) -> None:
    """Write trajectory rows as CSV (``id`` as an integer, other columns full precision)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for r in rows:
            fh.write(f"{r[0]:.4f},{int(r[1])}," + ",".join(f"{v:.9g}" for v in r[2:]) + "\n")
    os.replace(tmp, path)


def write_json(path: "str | Path", data: dict) -> None:
    """Write JSON atomically; NaN and infinities become ``null``."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(clean_json(data), fh, indent=2)
        fh.write("\n")
    os.replace(tmp, path)

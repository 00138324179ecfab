"""Collision detection over reference trajectories (seed paper eq. 22-23).

All trajectories are sampled on one common ABSOLUTE clock (multiples of ``dt``, 0.1 s by
default). A parafoil is airborne on ``[t0, t_final]`` of its trajectory; a pair is in
conflict when both are airborne at a clock time and their 3-D distance (eq. 4) is below
the safety distance ``d_s``. The set ``N_c`` of parafoils in a conflict (eq. 22) is
returned sorted by ascending control energy ``R`` (eq. 23).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .trajectory import KinematicTrajectory

__all__ = ["Conflict", "ConflictReport", "SeparationHistory", "detect_conflicts", "min_distances_to", "separation_history"]


@dataclass(frozen=True)
class Conflict:
    """One pair closer than ``d_s`` while both airborne (ids are 0-based indices)."""

    i: int
    j: int
    min_distance_m: float
    time_s: float

    def to_dict(self) -> dict:
        return {"pair": [self.i + 1, self.j + 1], "min_distance_m": self.min_distance_m, "time_s": self.time_s}


@dataclass
class SeparationHistory:
    """Pairwise distances on the common clock (NaN where the pair is not both airborne).

    Attributes
    ----------
    t : ndarray (T,)
        Absolute clock times, s.
    pairs : list of (i, j)
    distance : ndarray (P, T)
        3-D distance of each pair, m.
    """

    t: np.ndarray
    pairs: list[tuple[int, int]]
    distance: np.ndarray

    def minimum(self) -> tuple[float, tuple[int, int] | None, float]:
        """Smallest airborne distance, its pair and its time (inf, None, nan if none)."""
        if not self.pairs or np.all(np.isnan(self.distance)):
            return float("inf"), None, float("nan")
        flat = np.nanargmin(self.distance)
        p, k = np.unravel_index(flat, self.distance.shape)
        return float(self.distance[p, k]), self.pairs[p], float(self.t[k])


@dataclass
class ConflictReport:
    """Result of :func:`detect_conflicts`.

    Attributes
    ----------
    conflicts : list of Conflict
        Every pair below ``d_s``, with its minimum distance and when it occurs.
    involved : list of int
        ``N_c`` sorted by ascending control energy (eq. 23); by index when no costs.
    min_separation_m : float
        Smallest airborne distance over all pairs (inf for fewer than two parafoils).
    min_separation_pair : tuple or None
    d_s : float
    """

    conflicts: list[Conflict]
    involved: list[int]
    min_separation_m: float
    min_separation_pair: tuple[int, int] | None
    d_s: float
    history: SeparationHistory | None = field(default=None, repr=False)

    @property
    def clean(self) -> bool:
        return not self.conflicts


def _clock(trajectories: list[KinematicTrajectory], dt: float, t_start: float | None) -> np.ndarray:
    t_lo = min(tr.t0 for tr in trajectories) if t_start is None else t_start
    t_hi = max(tr.t_final for tr in trajectories)
    k0 = int(np.ceil(t_lo / dt - 1e-9))
    k1 = int(np.floor(t_hi / dt + 1e-9))
    return np.arange(k0, k1 + 1) * dt


def separation_history(trajectories: list[KinematicTrajectory], dt: float = 0.1,
                       t_start: float | None = None) -> SeparationHistory:
    """Distances of every pair on the absolute clock ``k dt`` (eq. 4's left side).

    Parameters
    ----------
    trajectories : list of KinematicTrajectory
    dt : float
        Clock period, s.
    t_start : float, optional
        First clock time considered (default: the earliest trajectory start).
    """
    if not dt > 0:
        raise ValueError(f"separation_history: dt must be positive, got {dt}")
    n = len(trajectories)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    if n < 2:
        return SeparationHistory(np.zeros(0), pairs, np.zeros((0, 0)))
    t = _clock(trajectories, dt, t_start)
    pos = np.full((n, t.size, 3), np.nan)
    for i, tr in enumerate(trajectories):
        air = (t >= tr.t0 - 1e-9) & (t <= tr.t_final + 1e-9)
        if np.any(air):
            pos[i, air] = tr.state(t[air])[:, :3]
    I = np.array([p[0] for p in pairs])
    J = np.array([p[1] for p in pairs])
    dist = np.linalg.norm(pos[I] - pos[J], axis=2)
    return SeparationHistory(t, pairs, dist)


def detect_conflicts(trajectories: list[KinematicTrajectory], d_s: float, dt: float = 0.1,
                     costs=None, t_start: float | None = None) -> ConflictReport:
    """Pairs closer than ``d_s`` while both airborne, and ``N_c`` sorted by cost (eq. 22-23).

    Parameters
    ----------
    trajectories : list of KinematicTrajectory
        One reference per parafoil (index = parafoil).
    d_s : float
        Safety distance, m.
    dt : float
        Common absolute clock period, s.
    costs : array_like, optional
        Control energy ``R`` per parafoil, for the ascending order of eq. 23.
    t_start : float, optional
        Ignore clock times before this (e.g. the current time in the closed loop).
    """
    if not d_s > 0:
        raise ValueError(f"detect_conflicts: d_s must be positive, got {d_s}")
    hist = separation_history(trajectories, dt, t_start)
    conflicts: list[Conflict] = []
    for p, (i, j) in enumerate(hist.pairs):
        row = hist.distance[p]
        if np.all(np.isnan(row)):
            continue
        k = int(np.nanargmin(row))
        if row[k] < d_s:
            conflicts.append(Conflict(i, j, float(row[k]), float(hist.t[k])))
    members = sorted({m for c in conflicts for m in (c.i, c.j)})
    if costs is not None:
        costs = np.asarray(costs, dtype=float)
        members.sort(key=lambda m: (costs[m], m))
    dmin, pair, _ = hist.minimum()
    return ConflictReport(conflicts=conflicts, involved=members, min_separation_m=dmin, min_separation_pair=pair,
                          d_s=float(d_s), history=hist)


def min_distances_to(trajectories: list[KinematicTrajectory], i: int, dt: float = 0.1) -> np.ndarray:
    """Smallest airborne distance of parafoil ``i`` to every other on the clock ``k dt``.

    Returns an array with ``inf`` for ``i`` itself and for parafoils never airborne at
    the same time as ``i``.
    """
    tri = trajectories[i]
    t = _clock([tri], dt, None)
    out = np.full(len(trajectories), np.inf)
    if t.size == 0:
        return out
    ri = tri.state(t)[:, :3]
    for j, tr in enumerate(trajectories):
        if j == i:
            continue
        air = (t >= tr.t0 - 1e-9) & (t <= tr.t_final + 1e-9)
        if np.any(air):
            out[j] = float(np.min(np.linalg.norm(ri[air] - tr.state(t[air])[:, :3], axis=1)))
    return out

"""Collision detection over reference trajectories (seed paper eq. 22-23).

All trajectories are sampled on one common ABSOLUTE clock (multiples of ``dt``, 0.1 s by
default). A parafoil is airborne on ``[t0, t_final]`` of its trajectory; a pair is in
conflict when both are airborne at a clock time and their 3-D distance (eq. 4) is below
the safety distance ``d_s``. The set ``N_c`` of parafoils in a conflict (eq. 22) is
returned sorted by ascending control energy ``R`` (eq. 23).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .trajectory import KinematicTrajectory

__all__ = ["WINDOW_TICKS", "Conflict", "ConflictReport", "SeparationHistory", "close_pairs", "common_ticks",
           "detect_conflicts", "min_distances_to", "separation_history"]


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

    @property
    def clean(self) -> bool:
        return not self.conflicts


def _clock(trajectories: list[KinematicTrajectory], dt: float, t_start: float | None) -> np.ndarray:
    k0, k1 = _tick_range(trajectories, dt, t_start)
    return np.arange(k0, k1 + 1) * dt


def _tick_range(trajectories: list[KinematicTrajectory], dt: float, t_start: float | None) -> tuple[int, int]:
    """First and last tick index of the common clock over ``trajectories``."""
    t_lo = min(tr.t0 for tr in trajectories) if t_start is None else t_start
    t_hi = max(tr.t_final for tr in trajectories)
    return int(np.ceil(t_lo / dt - 1e-9)), int(np.floor(t_hi / dt + 1e-9))


def _positions(trajectories: list[KinematicTrajectory], dt: float, t_start: float | None,
               pad_to: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Clock times ``t`` (T,) and positions (n, T', 3) on them, NaN where not airborne;
    ``T'`` is ``T`` rounded up to a multiple of ``pad_to`` (the padding is NaN)."""
    k0, k1 = _tick_range(trajectories, dt, t_start)
    n_t = max(0, k1 - k0 + 1)
    width = -(-n_t // pad_to) * pad_to if n_t else 0
    pos = np.full((len(trajectories), width, 3), np.nan)
    for i, tr in enumerate(trajectories):
        ka, p = tr.on_clock(dt)
        a, b = max(ka, k0), min(ka + len(p) - 1, k1)
        if b >= a:
            pos[i, a - k0:b - k0 + 1] = p[a - ka:b - ka + 1]
    return np.arange(k0, k0 + n_t) * dt, pos


def separation_history(trajectories: list[KinematicTrajectory], dt: float = 0.1,
                       t_start: float | None = None) -> SeparationHistory:
    """Distances of every pair on the absolute clock ``k dt`` (eq. 4's left side).

    Every pair at every tick (for figures and reports; :func:`detect_conflicts` does
    not need the whole history).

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
    t, pos = _positions(trajectories, dt, t_start)
    I = np.array([p[0] for p in pairs])
    J = np.array([p[1] for p in pairs])
    dist = np.linalg.norm(pos[I] - pos[J], axis=2)
    return SeparationHistory(t, pairs, dist)


#: Clock ticks per window of the broad phase (3.2 s at the default 0.1 s clock).
WINDOW_TICKS = 32


def close_pairs(trajectories: list[KinematicTrajectory], radius: float, dt: float = 0.1,
                t_start: float | None = None, window: int = WINDOW_TICKS):
    """Every pair that comes closer than ``radius`` while both airborne, with its
    smallest distance and the clock time of it (the first such tick).

    Distances are 3-D (eq. 4).

    Exact on the clock ``k dt`` without testing every pair at every tick: a broad
    phase bounds each trajectory per window of ``window`` ticks by an axis-aligned box
    and finds the pairs of boxes nearer than ``radius`` by sort and sweep along x
    (O(N log N + candidates) per window); only those pairs' ticks in those windows are
    measured. A pair within ``radius`` at some tick has boxes within ``radius`` in that
    tick's window, so none is missed.

    Returns
    -------
    pairs : ndarray (P, 2) of int, sorted
    distance : ndarray (P,)
        Smallest airborne distance of each pair, m (< radius).
    time : ndarray (P,)
        Absolute clock time of that distance, s.
    """
    n = len(trajectories)
    empty = (np.zeros((0, 2), dtype=int), np.zeros(0), np.zeros(0))
    if n < 2:
        return empty
    t, pos = _positions(trajectories, dt, t_start, pad_to=window)
    if t.size == 0:
        return empty
    n_w = pos.shape[1] // window
    blocks = pos.reshape(n, n_w, window, 3)
    alive = ~np.isnan(blocks[..., 0])
    active = alive.any(axis=2)  # (n, n_w)
    with warnings.catch_warnings():  # windows where a trajectory is not airborne are all NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        lo = np.nanmin(blocks, axis=2)  # (n, n_w, 3)
        hi = np.nanmax(blocks, axis=2)
    cand_i, cand_j, cand_w = [], [], []
    for w in range(n_w):
        ids = np.flatnonzero(active[:, w])
        if ids.size < 2:
            continue
        order = ids[np.argsort(lo[ids, w, 0], kind="stable")]
        xlo, xhi = lo[order, w, 0], hi[order, w, 0]
        # box q (after p in x order) can be within radius of p only if xlo_q < xhi_p + radius
        end = np.searchsorted(xlo, xhi + radius, side="left")
        start = np.arange(order.size) + 1
        count = np.maximum(end - start, 0)
        if not count.any():
            continue
        p = np.repeat(np.arange(order.size), count)
        q = np.concatenate([np.arange(a, b) for a, b in zip(start, end) if b > a])
        pa, pb = order[p], order[q]
        gap = np.maximum(np.maximum(lo[pa, w] - hi[pb, w], lo[pb, w] - hi[pa, w]), 0.0)
        keep = np.einsum("ij,ij->i", gap, gap) < radius * radius
        if keep.any():
            pa, pb = pa[keep], pb[keep]
            cand_i.append(np.minimum(pa, pb))
            cand_j.append(np.maximum(pa, pb))
            cand_w.append(np.full(pa.size, w))
    if not cand_i:
        return empty
    I, J, W = np.concatenate(cand_i), np.concatenate(cand_j), np.concatenate(cand_w)
    d = np.linalg.norm(blocks[I, W] - blocks[J, W], axis=2)  # (K, window), NaN unless both airborne
    with np.errstate(invalid="ignore"):
        d_fill = np.where(np.isnan(d), np.inf, d)
    k_min = np.argmin(d_fill, axis=1)
    d_min = d_fill[np.arange(len(I)), k_min]
    tick = W * window + k_min
    keep = d_min < radius
    I, J, d_min, tick = I[keep], J[keep], d_min[keep], tick[keep]
    if I.size == 0:
        return empty
    # one row per pair: its smallest distance, the earliest tick among equal ones
    rows = np.lexsort((tick, d_min, J, I))
    I, J, d_min, tick = I[rows], J[rows], d_min[rows], tick[rows]
    first = np.ones(I.size, dtype=bool)
    first[1:] = (I[1:] != I[:-1]) | (J[1:] != J[:-1])
    return np.c_[I[first], J[first]], d_min[first], t[tick[first]]


def _min_separation(trajectories, radius, dt, t_start, found) -> tuple[float, tuple[int, int] | None, float]:
    """The smallest airborne distance of any pair, its pair and time, exactly: from the
    pairs already ``found`` within ``radius`` if there are any, else widening the radius."""
    pairs, dist, tm = found
    none = (float("inf"), None, float("nan"))
    if pairs.size == 0:
        t, pos = _positions(trajectories, dt, t_start)
        if t.size == 0:
            return none
        with np.errstate(invalid="ignore"):
            span = np.nanmax(pos.reshape(-1, 3), axis=0) - np.nanmin(pos.reshape(-1, 3), axis=0)
        if not np.all(np.isfinite(span)):
            return none
        diameter = float(np.linalg.norm(span))
    r = radius
    while pairs.size == 0:
        if r > diameter:  # every simultaneous pair would have been found
            return none
        r *= 2.0
        pairs, dist, tm = close_pairs(trajectories, r, dt, t_start)
    k = int(np.lexsort((tm, pairs[:, 1], pairs[:, 0], dist))[0])  # the first pair, as row-major order
    return float(dist[k]), (int(pairs[k, 0]), int(pairs[k, 1])), float(tm[k])


def detect_conflicts(trajectories: list[KinematicTrajectory], d_s: float, dt: float = 0.1,
                     costs=None, t_start: float | None = None) -> ConflictReport:
    """Pairs closer than ``d_s`` while both airborne, and ``N_c`` sorted by cost (eq. 22-23).

    The same conflicts as testing every pair at every tick of the clock, found by
    :func:`close_pairs`'s broad phase (beyond the paper, which does not say how).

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
    if not dt > 0:
        raise ValueError(f"detect_conflicts: dt must be positive, got {dt}")
    found = close_pairs(trajectories, d_s, dt, t_start)
    pairs, dist, tm = found
    conflicts = [Conflict(int(i), int(j), float(d), float(t)) for (i, j), d, t in zip(pairs, dist, tm)]
    members = sorted({m for c in conflicts for m in (c.i, c.j)})
    if costs is not None:
        costs = np.asarray(costs, dtype=float)
        members.sort(key=lambda m: (costs[m], m))
    dmin, pair, _ = _min_separation(trajectories, d_s, dt, t_start, found)
    return ConflictReport(conflicts=conflicts, involved=members, min_separation_m=dmin, min_separation_pair=pair,
                          d_s=float(d_s))


def common_ticks(k0: int, r: np.ndarray, k1: int, q: np.ndarray) -> tuple[int, int, np.ndarray, np.ndarray]:
    """Two trajectories' samples on one clock (first tick ``k0``, rows ``r``; ``k1``,
    ``q``: as :meth:`KinematicTrajectory.on_clock` gives them) at the ticks both have:
    ``(a, b, r[a - k0:b - k0], q[a - k1:b - k1])``, ticks ``a <= k < b`` (none where
    ``b <= a``)."""
    a = max(k0, k1)
    b = max(a, min(k0 + len(r), k1 + len(q)))
    return a, b, r[a - k0:b - k0], q[a - k1:b - k1]


def min_distances_to(trajectories: list[KinematicTrajectory], i: int, dt: float = 0.1) -> np.ndarray:
    """Smallest airborne distance of parafoil ``i`` to every other on the clock ``k dt``.

    Returns an array with ``inf`` for ``i`` itself and for parafoils never airborne at
    the same time as ``i``.
    """
    out = np.full(len(trajectories), np.inf)
    ki, ri = trajectories[i].on_clock(dt)
    k0, k1 = _tick_range([trajectories[i]], dt, None)  # the clock of parafoil i
    a, b = max(ki, k0), min(ki + len(ri) - 1, k1)
    ri, ki = ri[a - ki:b - ki + 1], a
    if ri.shape[0] == 0:
        return out
    for j, tr in enumerate(trajectories):
        if j == i:
            continue
        a, b, mine, theirs = common_ticks(ki, ri, *tr.on_clock(dt))
        if b > a:
            out[j] = float(np.min(np.linalg.norm(mine - theirs, axis=1)))
    return out

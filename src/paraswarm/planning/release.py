"""Release planning for a drop (beyond the paper, whose releases are given): each vehicle's
launch acceptability region (LAR), the release window along an aircraft's run-in and the
computed air release point (CARP).

The region (the kinematic model of eq. 10 at its trim glide, in the known wind):

* Released at height ``H`` above the landing altitude ``z_f`` with heading ``psi_0`` (the
  run-in heading), a vehicle sinks at ``v_d`` for ``T = H / v_d`` seconds (eq. 11's
  terminal altitude fixes ``t_f = T``) and flies exactly ``L = v_h T`` metres through
  the air, with its heading rate within ``psi_dot_max`` (turn radius ``r = v_h /
  psi_dot_max``). The wind moves the air by the drift ``D = T wbar`` (``wbar`` the
  forecast's mean over the descent: with a constant sink the drift does not depend on
  the path), so in the air the landing point ``theta`` is at ``c = theta - D``.
* The landing point is reachable from the release ``P`` with the terminal heading
  ``psi_f`` iff the shortest curvature-bounded path from ``(P, psi_0)`` to ``(c,
  psi_f)`` (Dubins' path, closed form: :func:`dubins_length`) is at most ``L``: a
  shorter path is lengthened by S-turns to exactly ``L``. Without the turn-rate limit
  this is the disc ``|P - c| <= L`` (the drift-shifted glide disc); the turn authority
  cuts it where the vehicle must turn round, by up to about ``2 pi r``.
* The forecast-error margin ``M`` (m): the LAR is the reach region eroded by ``M``, the
  releases from which every drift error up to ``M`` in any direction still leaves the
  point reachable. A release's margin is its distance inside the reach region less
  ``M`` (positive: inside the LAR).

:class:`ReachShape` holds the region of one height and heading as the set of offsets
``q = P - c`` (the same for every vehicle of a stick: one trim, one height); its
boundary is the level-0 contour of ``dubins_length - L`` on a grid, the distances to it
exact to the grid's interpolation. :func:`verify_region` re-solves eq. 11
(:class:`~.landing.LandingOCP`) from just inside and just outside it.

The run-in (:func:`plan_release`): a straight line at heading ``chi`` flown at ground
speed ``V``; the ``N`` vehicles of a stick exit ``dt`` apart, vehicle ``k`` (0-based, the
scenario's order) at ``s + k V dt`` along the line from the first exit ``s``. The
landing points are assigned to the vehicles by the bottleneck assignment on the margins
(the largest worst margin; ties among its assignments broken by the Hungarian algorithm
of eq. 18 on the total margin, :func:`~.allocation.allocate`). The window is the
interval of first-exit positions ``s`` on the line where every vehicle's margin is
``>= 0``; the CARP is the first exit ``(s, across-track offset)`` with the largest worst
margin, searched over the line's offset as well.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

from ..models.kinematic import KinematicModel
from ..settings import LandingSettings
from .allocation import allocate
from .landing import LandingOCP, LandingProblem

__all__ = ["EXIT_INTERVAL_S", "GlideReach", "ReachShape", "ReleasePlan", "NoWindow", "dubins_length",
           "bottleneck_assignment", "plan_release", "best_margin", "Openings", "what_opens", "verify_region"]

#: Default time between exits, s: the 5-second rule of thumb between solo exits on a
#: skydiving jump run (about 200 m at a 40 m/s ground speed; USPA asks at least 1,000 ft,
#: 300 m, of ground separation between solo jumpers in freefall, who open lower).
EXIT_INTERVAL_S = 5.0

_TWO_PI = 2.0 * math.pi


def _mod(a):
    return np.mod(a, _TWO_PI)


def dubins_length(dx, dy, psi0, psi1, radius: float) -> np.ndarray:
    """The length of the shortest path of curvature at most ``1 / radius`` from the
    origin with heading ``psi0`` to ``(dx, dy)`` with heading ``psi1`` (Dubins' path; the
    six words LSL, RSR, LSR, RSL, RLR, LRL in closed form), m. Headings in rad,
    counter-clockwise from ``+x`` (eq. 10's ``psi``); arrays broadcast.

    The kinematic model of eq. 10 in still air at constant speed with ``|u_psi| <=
    psi_dot_max`` is Dubins' car with ``radius = v_h / psi_dot_max``."""
    dx, dy, psi0, psi1 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (dx, dy, psi0, psi1)))
    d = np.hypot(dx, dy) / radius
    phi = np.arctan2(dy, dx)
    a, b = _mod(psi0 - phi), _mod(psi1 - phi)
    sa, sb, ca, cb = np.sin(a), np.sin(b), np.cos(a), np.cos(b)
    cab = np.cos(a - b)
    out = np.full(d.shape, np.inf)
    with np.errstate(invalid="ignore"):
        # LSL
        p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
        th = np.arctan2(cb - ca, d + sa - sb)
        out = np.where(p2 >= 0, np.minimum(out, _mod(-a + th) + np.sqrt(np.maximum(p2, 0)) + _mod(b - th)), out)
        # RSR
        p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
        th = np.arctan2(ca - cb, d - sa + sb)
        out = np.where(p2 >= 0, np.minimum(out, _mod(a - th) + np.sqrt(np.maximum(p2, 0)) + _mod(-b + th)), out)
        # LSR
        p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0))
        th = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out = np.where(p2 >= 0, np.minimum(out, _mod(-a + th) + p + _mod(-b + th)), out)
        # RSL
        p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0))
        th = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out = np.where(p2 >= 0, np.minimum(out, _mod(a - th) + p + _mod(b - th)), out)
        # RLR
        c = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8
        p = _mod(_TWO_PI - np.arccos(np.clip(c, -1, 1)))
        t = _mod(a - np.arctan2(ca - cb, d - sa + sb) + p / 2)
        out = np.where(np.abs(c) <= 1, np.minimum(out, t + p + _mod(a - b - t + p)), out)
        # LRL
        c = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8
        p = _mod(_TWO_PI - np.arccos(np.clip(c, -1, 1)))
        t = _mod(-a - np.arctan2(ca - cb, d + sa - sb) + p / 2)
        out = np.where(np.abs(c) <= 1, np.minimum(out, t + p + _mod(b - a - t + p)), out)
    return out * radius


@dataclass(frozen=True)
class GlideReach:
    """What a release at one height and heading can reach (eq. 10 at the trim glide).

    Attributes
    ----------
    model : KinematicModel
        The planning model (its ``v_h``, ``v_d``, ``psi_dot_max``; its wind is ignored:
        ``wind`` is the descent's).
    height_m : float
        Release height above the landing altitude, m.
    wind : (float, float)
        The forecast's mean wind over the descent, m/s.
    psi0 : float
        Heading at release, rad (counter-clockwise from ``+x``).
    psi_f : float
        Terminal heading, rad.
    opening_s : float
        The opening phase, s: from its release the vehicle glides straight at ``psi0``
        for this long (uncontrolled, at the trim glide) before it can turn; the path's
        first ``v_h opening_s`` metres are that straight (``vehicle.opening_s``; 0: none).
    """

    model: KinematicModel
    height_m: float
    wind: tuple[float, float]
    psi0: float
    psi_f: float
    opening_s: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.height_m) and self.height_m > 0):
            raise ValueError(f"GlideReach: height_m must be a positive height above the landing altitude, got "
                             f"{self.height_m!r}")
        if not (np.isfinite(self.opening_s) and 0.0 <= self.opening_s < self.duration):
            raise ValueError(f"GlideReach: opening_s must lie in [0, {self.duration:.1f}) s (the descent from "
                             f"{self.height_m:g} m), got {self.opening_s!r}")

    @property
    def opening_m(self) -> float:
        """``v_h opening_s``, the straight air path of the opening phase, m."""
        return self.model.v_h * self.opening_s

    @property
    def opened_height_m(self) -> float:
        """``H - v_d opening_s``, the height above the landing altitude where the opening
        phase ends, m."""
        return self.height_m - self.model.v_d * self.opening_s

    def after_opening(self, release, wind=None) -> tuple[np.ndarray, float]:
        """Where a vehicle released at ``release`` (..., 2) is when its opening ends: the
        ground position (the straight glide at ``psi0`` plus ``wind``'s drift, default
        the descent's mean) and its height above the landing altitude, m."""
        w = np.asarray(self.wind if wind is None else wind, dtype=float)
        e = np.array([math.cos(self.psi0), math.sin(self.psi0)])
        P = np.asarray(release, dtype=float) + self.opening_s * (self.model.v_h * e + w)
        return P, self.opened_height_m

    @property
    def duration(self) -> float:
        """``T = H / v_d``, s."""
        return self.height_m / self.model.v_d

    @property
    def path_length(self) -> float:
        """``L = v_h T``, the air path flown, m."""
        return self.model.v_h * self.duration

    @property
    def radius(self) -> float:
        """``r = v_h / psi_dot_max``, the tightest turn's radius, m."""
        return self.model.v_h / self.model.psi_dot_max

    @property
    def drift(self) -> np.ndarray:
        """``D = T wbar`` (2,), m."""
        return self.duration * np.asarray(self.wind, dtype=float)

    def excess(self, q) -> np.ndarray:
        """``dubins_length - L`` (m) from the release offsets ``q`` (..., 2) ``= P - c``
        (``c`` the landing point less the drift): ``<= 0`` where the point is reachable.
        With an opening phase the Dubins path starts where the opening's straight ends,
        ``q + opening_m (cos psi0, sin psi0)`` in the air, and has ``L - opening_m`` left."""
        q = np.asarray(q, dtype=float)
        o = self.opening_m
        qx, qy = q[..., 0] + o * math.cos(self.psi0), q[..., 1] + o * math.sin(self.psi0)
        return dubins_length(-qx, -qy, self.psi0, self.psi_f, self.radius) - (self.path_length - o)

    def reachable(self, release, target) -> np.ndarray:
        """Whether ``target`` (2,) is reachable from the releases ``release`` (..., 2)."""
        c = np.asarray(target, dtype=float) - self.drift
        return self.excess(np.asarray(release, dtype=float) - c) <= 0.0

    def at(self, height_m: float | None = None, psi0: float | None = None, wind=None) -> "GlideReach":
        """This reach at another height, heading or mean wind."""
        return dataclasses.replace(self, height_m=self.height_m if height_m is None else float(height_m),
                                   psi0=self.psi0 if psi0 is None else float(psi0),
                                   wind=self.wind if wind is None else tuple(float(v) for v in wind))


class ReachShape:
    """The reach region of a :class:`GlideReach` as offsets ``q = P - c`` and its LAR
    (the region eroded by ``margin_m``).

    The excess ``dubins_length - L`` is sampled on a square grid of spacing
    ``spacing_m`` covering ``|q| <= L``; the region's boundary is its level-0 contour
    (linear interpolation, contourpy), a release's distance inside it the exact
    distance to that polyline with the sign from the closed form. A raster of the
    same signed distance (Euclidean distance transform, half a cell corrected) serves
    the searches.

    Parameters
    ----------
    reach : GlideReach
    margin_m : float
        The forecast-error margin ``M``, m (>= 0).
    spacing_m : float, optional
        Grid spacing, m; default ``L / 400`` (at least 2 m).
    """

    def __init__(self, reach: GlideReach, margin_m: float, spacing_m: float | None = None):
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise ValueError(f"ReachShape: margin_m must be >= 0 m, got {margin_m!r}")
        self.reach = reach
        self.margin_m = float(margin_m)
        L = reach.path_length
        h = float(spacing_m) if spacing_m is not None else max(L / 400.0, 2.0)
        self.spacing_m = h
        g = np.arange(-L - 3 * h, L + 3 * h + 0.5 * h, h)
        self.grid = g
        X, Y = np.meshgrid(g, g)  # rows: y, columns: x
        self.excess_grid = reach.excess(np.stack([X, Y], axis=-1))
        inside = self.excess_grid <= 0.0
        self.inside = inside
        d_in = ndimage.distance_transform_edt(inside, sampling=h)
        d_out = ndimage.distance_transform_edt(~inside, sampling=h)
        self.sd_grid = np.where(inside, d_in - 0.5 * h, -(d_out - 0.5 * h))

    # ------------------------------------------------------------------ geometry
    @cached_property
    def boundary(self) -> list[np.ndarray]:
        """The reach region's boundary: closed polylines ``(k, 2)`` of offsets ``q``, m
        (the outer one first)."""
        import contourpy

        lines = contourpy.contour_generator(self.grid, self.grid, self.excess_grid).lines(0.0)
        return sorted((np.asarray(p) for p in lines), key=len, reverse=True)

    @cached_property
    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.concatenate([p[:-1] for p in self.boundary])
        b = np.concatenate([p[1:] for p in self.boundary])
        return a, b - a

    def region_polygon(self) -> np.ndarray:
        """The LAR's boundary ``(k, 2)`` (offsets ``q``, m): the outer level-``M`` contour of
        the signed-distance raster (within half a grid cell); empty where the margin
        leaves no region."""
        import contourpy

        if self.margin_m == 0.0:
            return self.boundary[0] if self.boundary else np.zeros((0, 2))
        lines = contourpy.contour_generator(self.grid, self.grid, self.sd_grid).lines(self.margin_m)
        return max((np.asarray(p) for p in lines), key=len) if lines else np.zeros((0, 2))

    @cached_property
    def centroid(self) -> np.ndarray:
        """The reach region's centroid (offsets ``q``), m (of the grid cells inside)."""
        X, Y = np.meshgrid(self.grid, self.grid)
        return np.array([X[self.inside].mean(), Y[self.inside].mean()])

    @property
    def extent_m(self) -> float:
        """Half the grid's side, m: no reachable offset lies farther from ``c``."""
        return float(self.grid[-1])

    # ------------------------------------------------------------------ distances
    def signed_distance(self, q) -> np.ndarray:
        """The distance (m) of the offsets ``q`` (..., 2) inside the reach region (negative
        outside): to its boundary polyline, signed by the closed-form reach."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, 2)
        a, ab = self._segments
        dist = np.empty(len(flat))
        den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        for i in range(0, len(flat), 256):
            p = flat[i:i + 256, None, :] - a[None, :, :]
            t = np.clip(np.einsum("pij,ij->pi", p, ab) / den, 0.0, 1.0)
            dist[i:i + 256] = np.sqrt(np.min(np.sum((p - t[..., None] * ab) ** 2, axis=-1), axis=1))
        sign = np.where(self.reach.excess(flat) <= 0.0, 1.0, -1.0)
        return (sign * dist).reshape(q.shape[:-1])

    def raster_distance(self, q) -> np.ndarray:
        """:meth:`signed_distance` from the raster (bilinear; within about a grid cell),
        for the searches."""
        q = np.asarray(q, dtype=float)
        g0, h, n = self.grid[0], self.spacing_m, len(self.grid)
        cols = ((q[..., 0] - g0) / h).ravel()
        rows = ((q[..., 1] - g0) / h).ravel()
        outside = (cols < 0) | (rows < 0) | (cols > n - 1) | (rows > n - 1)
        c0 = np.clip(np.floor(cols), 0, n - 2).astype(int)
        r0 = np.clip(np.floor(rows), 0, n - 2).astype(int)
        fc, fr = np.clip(cols - c0, 0.0, 1.0), np.clip(rows - r0, 0.0, 1.0)
        sd = self.sd_grid
        out = ((1 - fr) * ((1 - fc) * sd[r0, c0] + fc * sd[r0, c0 + 1])
               + fr * ((1 - fc) * sd[r0 + 1, c0] + fc * sd[r0 + 1, c0 + 1]))
        if outside.any():  # beyond the grid: at least this far out
            far = self.extent_m - np.hypot(q[..., 0], q[..., 1]).ravel()
            out = np.where(outside, np.minimum(far, -h), out)
        return out.reshape(q.shape[:-1])

    def margins(self, q, exact: bool = True) -> np.ndarray:
        """The margin (m) of the offsets ``q``: the distance inside less ``M``."""
        return (self.signed_distance(q) if exact else self.raster_distance(q)) - self.margin_m


# ---------------------------------------------------------------------------- assignment
def bottleneck_assignment(margins) -> tuple[float, list[int]]:
    """The assignment of columns (landing points) to rows (vehicles) with the largest
    smallest ``margins[i, j]``, ties broken by the largest total (the Hungarian
    algorithm, :func:`~.allocation.allocate`, on the margins of the pairs at or above
    the bottleneck): ``(worst margin, column of each row)``."""
    m = np.asarray(margins, dtype=float)
    vals = np.unique(m)
    lo, hi = 0, len(vals) - 1  # vals[lo] is always feasible (the smallest entry)

    def feasible(t: float) -> bool:
        cost = (m < t).astype(float)
        r, c = linear_sum_assignment(cost)
        return cost[r, c].sum() == 0.0

    while lo < hi:
        mid = (lo + hi + 1) // 2
        if feasible(vals[mid]):
            lo = mid
        else:
            hi = mid - 1
    t = vals[lo]
    span = float(np.ptp(m)) + 1.0
    cost = np.where(m >= t, -m, -m + 1e3 * span * m.shape[0])
    return float(t), allocate(cost - cost.min())


# ---------------------------------------------------------------------------- the run-in
class NoWindow(Exception):
    """The run-in opens no window: ``shortfall_m`` is the best worst margin's shortfall
    (m) and ``best`` the release plan that comes closest."""

    def __init__(self, shortfall_m: float, best: "ReleasePlan"):
        super().__init__(f"no release window: the worst vehicle is {shortfall_m:.1f} m short of its region")
        self.shortfall_m = float(shortfall_m)
        self.best = best


@dataclass
class ReleasePlan:
    """A run-in's release window and CARP.

    Attributes
    ----------
    heading : float
        Run-in heading ``chi``, rad (counter-clockwise from ``+x``).
    spacing_m : float
        ``V dt``, the distance between exits, m.
    along : (2,) ndarray
        Unit vector along the run-in.
    carp : (2,) ndarray
        The computed air release point: the first exit, m.
    offset_m : float
        The run-in's across-track offset (left of the track positive) from the line
        through the landing points' reach centroid, m.
    window : (float, float)
        Start and end of the window, m along the run-in from the CARP (start <= 0 <= end);
        NaN without a window.
    releases : (N, 2) ndarray
        Each vehicle's release point at the CARP, m.
    assignment : list of int
        Each vehicle's landing point (0-based).
    margins : (N,) ndarray
        Each vehicle's margin at its release, m (exact distances).
    worst_margin_m : float
        The smallest of ``margins``.
    targets : (M, 2) ndarray
        The landing points.
    shape : ReachShape
    """

    heading: float
    spacing_m: float
    along: np.ndarray
    carp: np.ndarray
    offset_m: float
    window: tuple[float, float]
    releases: np.ndarray
    assignment: list[int]
    margins: np.ndarray
    worst_margin_m: float
    targets: np.ndarray
    shape: ReachShape = field(repr=False)

    @property
    def window_length_m(self) -> float:
        """The window's length, m (0 without one)."""
        s, e = self.window
        return float(e - s) if np.isfinite(s) and np.isfinite(e) else 0.0

    @property
    def window_points(self) -> np.ndarray:
        """``(2, 2)``: the first exit at the window's start and at its end, m."""
        return np.array([self.carp + self.window[0] * self.along, self.carp + self.window[1] * self.along])

    def region(self, point: int) -> np.ndarray:
        """The LAR of landing point ``point`` (0-based) as a polygon ``(k, 2)``, m."""
        c = self.targets[point] - self.shape.reach.drift
        return c + self.shape.region_polygon()

    def run_in_line(self, lead_m: float = 1000.0) -> np.ndarray:
        """``(2, 2)``: the run-in from ``lead_m`` before the window's (or the CARP's)
        first exit to ``lead_m`` beyond the last exit at the window's end, m."""
        s, e = (self.window if np.isfinite(self.window[0]) else (0.0, 0.0))
        n = len(self.releases)
        return np.array([self.carp + (s - lead_m) * self.along,
                         self.carp + (e + (n - 1) * self.spacing_m + lead_m) * self.along])


def _frame(heading: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([math.cos(heading), math.sin(heading)])
    return a, np.array([-a[1], a[0]])


def _stick_margins(shape: ReachShape, centres: np.ndarray, first: np.ndarray, along: np.ndarray, n: int,
                   spacing: float, exact: bool) -> np.ndarray:
    """``(S, n, M)``: margins of vehicle ``k`` of a stick whose first exits are ``first``
    ``(S, 2)`` to each drift-shifted landing point ``centres`` ``(M, 2)``."""
    k = np.arange(n) * spacing
    P = first[:, None, :] + k[None, :, None] * along[None, None, :]
    q = P[:, :, None, :] - centres[None, None, :, :]
    return shape.margins(q, exact=exact)


def _worst(m: np.ndarray) -> float:
    return bottleneck_assignment(m)[0]


def plan_release(shape: ReachShape, targets, n: int, heading: float, spacing_m: float,
                 step_m: float | None = None, offsets: bool = True, refine: bool = True) -> ReleasePlan:
    """The window and CARP of a stick of ``n`` vehicles on a run-in at ``heading`` (rad).

    Parameters
    ----------
    shape : ReachShape
        The region at the release height and heading ``heading``.
    targets : array_like (M, 2)
        The landing points, M >= n.
    n : int
        Vehicles in the stick.
    heading : float
        Run-in heading, rad.
    spacing_m : float
        Distance between exits, m (ground speed times exit interval).
    step_m : float, optional
        Step of the search grid along and across the run-in, m (default the region's
        grid spacing, and four times that across); the CARP and the window's ends are
        then refined on the exact distances (the ends to 0.5 m).
    offsets : bool
        Search the run-in's across-track offset (False: the line through the reach
        centroid of the landing points).
    refine : bool
        Refine the CARP and measure the margins on the exact distances (False: the
        raster's, within about a grid cell, and no window's ends).

    Returns
    -------
    ReleasePlan

    Raises
    ------
    NoWindow
        No first exit puts every vehicle inside its region; carries the closest plan.
    """
    T = np.asarray(targets, dtype=float).reshape(-1, 2)
    if abs(math.remainder(heading - shape.reach.psi0, _TWO_PI)) > 1e-9:
        raise ValueError("plan_release: the shape's release heading must be the run-in heading")
    if len(T) < n:
        raise ValueError(f"plan_release: {len(T)} landing points for {n} vehicles")
    centres = T - shape.reach.drift
    along, across = _frame(heading)
    ref = centres.mean(axis=0) + shape.centroid
    h = float(step_m) if step_m is not None else shape.spacing_m
    ext = shape.extent_m + float(np.max(np.linalg.norm(centres - centres.mean(axis=0), axis=1)))
    s_grid = np.arange(-ext - (n - 1) * spacing_m, ext + h, h)
    o_grid = np.arange(-ext, ext + 4 * h, 4 * h) if offsets else np.zeros(1)

    # Coarse: the raster margins, an upper bound per first exit (each vehicle's best
    # point), the exact bottleneck in decreasing order of the bound.
    cands = []
    kd = np.arange(n) * spacing_m
    x = np.arange(s_grid[0], s_grid[-1] + kd[-1] + 2 * h, h)
    for o in o_grid:
        # each landing point's raster margin along the line, then each vehicle's by
        # interpolation at its exit
        line = ref[None, :] + x[:, None] * along[None, :] + o * across[None, :]
        mj = shape.margins(line[:, None, :] - centres[None, :, :], exact=False)  # (x, M)
        pos = s_grid[:, None] + kd[None, :]
        m = np.stack([np.interp(pos, x, mj[:, j]) for j in range(len(centres))], axis=-1)
        ub = m.max(axis=2).min(axis=1)
        cands.extend(zip(ub.tolist(), s_grid.tolist(), [float(o)] * len(s_grid)))
    cands.sort(key=lambda c: -c[0])
    best = (-np.inf, 0.0, 0.0)
    for ub, s, o in cands:
        if ub <= best[0]:
            break
        first = (ref + s * along + o * across)[None, :]
        w = _worst(_stick_margins(shape, centres, first, along, n, spacing_m, exact=False)[0])
        if w > best[0]:
            best = (w, s, o)

    def exact_worst(s: float, o: float) -> float:
        first = (ref + s * along + o * across)[None, :]
        return _worst(_stick_margins(shape, centres, first, along, n, spacing_m, exact=True)[0])

    # Refine the CARP on the exact distances: a local grid about the coarse best.
    w_best, s_best, o_best = best
    if refine:
        fine = [(exact_worst(s_best + a, o_best + b), s_best + a, o_best + b)
                for a in np.linspace(-h, h, 3) for b in (np.linspace(-4 * h, 4 * h, 5) if offsets else [0.0])]
        w_best, s_best, o_best = max(fine)
    carp = ref + s_best * along + o_best * across
    m = _stick_margins(shape, centres, carp[None, :], along, n, spacing_m, exact=refine)[0]
    worst, assignment = bottleneck_assignment(m)
    margins = m[np.arange(n), assignment]

    window = (float("nan"), float("nan"))
    if worst >= 0.0 and refine:
        window = _window(shape, centres, ref + o_best * across, along, n, spacing_m, s_best, h)
    plan = ReleasePlan(heading=float(heading), spacing_m=float(spacing_m), along=along, carp=carp,
                       offset_m=float(o_best), window=window,
                       releases=carp[None, :] + np.arange(n)[:, None] * spacing_m * along[None, :],
                       assignment=[int(j) for j in assignment], margins=margins, worst_margin_m=float(worst),
                       targets=T, shape=shape)
    if worst < 0.0:
        raise NoWindow(-worst, plan)
    return plan


def _window(shape, centres, base, along, n, spacing, s_best, h) -> tuple[float, float]:
    """The interval of first exits ``base + s along`` about ``s_best`` where every margin
    is ``>= 0`` (raster scan of step ``h``, ends bisected on the exact distances to
    0.5 m), m from ``s_best``."""
    def worst(s, exact=True):
        first = (base + s * along)[None, :]
        return _worst(_stick_margins(shape, centres, first, along, n, spacing, exact)[0])

    g = shape.spacing_m
    ends = []
    for sign in (-1.0, 1.0):
        inside, out = s_best, s_best + sign * h
        while abs(out - s_best) < 4 * shape.extent_m:  # walk out on the raster
            w = worst(out, exact=False)
            if w < -2.0 * g:
                break
            if w > 2.0 * g:
                inside = out
            out += sign * h
        while abs(out - inside) > 0.5:
            mid = 0.5 * (inside + out)
            if worst(mid) >= 0.0:
                inside = mid
            else:
                out = mid
        ends.append(inside - s_best)
    return float(ends[0]), float(ends[1])


def best_margin(shape: ReachShape, targets, n: int, heading: float, spacing_m: float) -> float:
    """The largest worst margin (m) a run-in at ``heading`` reaches (negative: no window;
    the raster search alone, within about two grid cells)."""
    try:
        return plan_release(shape, targets, n, heading, spacing_m, step_m=2.0 * shape.spacing_m,
                            refine=False).worst_margin_m
    except NoWindow as exc:
        return -exc.shortfall_m


@dataclass(frozen=True)
class Openings:
    """What would open a window on a run-in that has none (:func:`what_opens`).

    Attributes
    ----------
    height_m : float or None
        The lowest release height (m above the landing altitude, to ``tolerance_m``)
        at which the same run-in opens one; None: none up to the search's ceiling.
    ceiling_m : float
        The highest height searched, m.
    heading : float
        The run-in heading (rad, of eight evenly spaced) with the largest worst margin
        at the given height.
    heading_margin_m : float
        That worst margin, m (>= 0: it opens a window).
    per_pass : int
        The most vehicles of the stick (its first ones) a pass can release with a
        window (0: not even one).
    """

    height_m: float | None
    ceiling_m: float
    heading: float
    heading_margin_m: float
    per_pass: int


def what_opens(reach: GlideReach, margin_at, wind_at, targets, n: int, spacing_m: float,
               ceiling_m: float | None = None, tolerance_m: float = 25.0) -> Openings:
    """Search what would open a window on a run-in without one: a higher release (the
    same heading; heights ``H + 100 * 2^i`` until one opens, then bisection to
    ``tolerance_m``, the worst margin taken as growing with the height), another of
    eight headings (every 45 deg), fewer vehicles per pass (bisection on the stick's
    first vehicles). ``margin_at(height) -> M`` (m) and ``wind_at(height) -> (2,)``
    (the descent's mean wind, m/s) give the margin and the drift at another height;
    the searches use the raster (:func:`best_margin`) on grids of ``L / 150``."""
    H = reach.height_m
    ceiling = float(ceiling_m) if ceiling_m is not None else max(4.0 * H, H + 3000.0)

    def margin(height: float, heading: float, count: int) -> float:
        r = reach.at(height_m=height, psi0=heading, wind=wind_at(height))
        shape = ReachShape(r, margin_at(height), spacing_m=max(r.path_length / 150.0, 4.0))
        return best_margin(shape, targets, count, heading, spacing_m)

    found, lo, step = None, H, 100.0
    while lo < ceiling:
        hi = min(H + step, ceiling)
        if margin(hi, reach.psi0, n) >= 0.0:
            found = hi
            break
        lo, step = hi, 2.0 * step
    if found is not None:
        while found - lo > tolerance_m:
            mid = 0.5 * (lo + found)
            if margin(mid, reach.psi0, n) >= 0.0:
                found = mid
            else:
                lo = mid
    headings = [reach.psi0 + k * math.pi / 4.0 for k in range(1, 8)]
    scores = [margin(H, psi, n) for psi in headings]
    k = int(np.argmax(scores))
    ok, bad = 0, n
    while bad - ok > 1:
        mid = (ok + bad) // 2
        if margin(H, reach.psi0, mid) >= 0.0:
            ok = mid
        else:
            bad = mid
    return Openings(height_m=found, ceiling_m=ceiling, heading=float(math.remainder(headings[k], _TWO_PI)),
                    heading_margin_m=float(scores[k]), per_pass=ok)


# ---------------------------------------------------------------------------- verification
def verify_region(reach: GlideReach, target, z_f: float, directions, inside_m: float, outside_m: float,
                  ocp: LandingOCP | None = None, shape: ReachShape | None = None) -> list[dict]:
    """Re-solve eq. 11 from just inside and just outside the reach region's boundary.

    For each direction ``phi`` (rad) from the drift-shifted point ``c``, the boundary's
    outermost point along the ray ``c + rho u(phi)`` (bisection on the closed form to
    0.01 m), then eq. 11 (:meth:`LandingOCP.solve_best_branch
    <.landing.LandingOCP.solve_best_branch>`, the model in the mean wind) from
    ``rho - inside_m`` and ``rho + outside_m`` (posed where the opening phase ends, if
    the reach has one: :meth:`GlideReach.after_opening`). The default ``ocp`` accepts a solve
    whose terminal conditions hold to 1 m and 1 deg (the closed form's are exact; the
    planner's default 5 deg lets a plan reach about ``r`` times that farther).

    Returns
    -------
    list of dict
        ``phi_deg``, ``rho_m``, ``inside_success``, ``outside_success`` and the
        solves' horizontal and heading misses.
    """
    ocp = ocp or LandingOCP(LandingSettings(terminal_tolerance_m=1.0, terminal_tolerance_deg=1.0))
    target = np.asarray(target, dtype=float)
    c = target - reach.drift
    model = dataclasses.replace(reach.model, w_x=float(reach.wind[0]), w_y=float(reach.wind[1]))
    out = []
    for phi in np.atleast_1d(np.asarray(directions, dtype=float)):
        u = np.array([math.cos(phi), math.sin(phi)])
        rho = _ray_boundary(reach, u)
        row = {"phi_deg": float(np.degrees(phi)), "rho_m": rho}
        for key, r in (("inside", rho - inside_m), ("outside", rho + outside_m)):
            P, h = reach.after_opening(c + r * u)
            prob = LandingProblem(x0=(float(P[0]), float(P[1]), z_f + h, reach.psi0), model=model,
                                  target=(float(target[0]), float(target[1])), z_f=z_f, psi_f=reach.psi_f)
            sol = ocp.solve_best_branch(prob)
            row[f"{key}_success"] = bool(sol.success)
            row[f"{key}_miss_m"] = float(np.hypot(*sol.terminal_miss[:2]))
            row[f"{key}_heading_miss_deg"] = float(np.degrees(sol.terminal_miss[3]))
        out.append(row)
    return out


def _ray_boundary(reach: GlideReach, u: np.ndarray) -> float:
    """The outermost reachable distance along the ray ``u`` from ``c``, m (scan of 2 m,
    then bisection to 0.01 m)."""
    L = reach.path_length
    rho = np.arange(0.0, L + 2.0, 2.0)
    ok = np.nonzero(reach.excess(rho[:, None] * u[None, :]) <= 0.0)[0]
    if not len(ok):
        return 0.0
    lo = float(rho[ok[-1]])
    hi = lo + 2.0
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        if reach.excess(mid * u) <= 0.0:
            lo = mid
        else:
            hi = mid
    return lo

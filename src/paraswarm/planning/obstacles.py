"""Frozen trajectories as moving obstacles of one parafoil's landing problem (seed paper eq. 24-25).

Eq. 25 is the landing problem (eq. 11, terminal conditions l1-penalised) of one parafoil
with the other parafoils' current trajectories ``r_s(t)`` frozen, and the separation of
eq. 24,

    ||r(t) - r_s(t)||^2 - d_s^2 >= 0,

imposed against each of them at check times on the common absolute clock.

What is posed, on trajectories and independent of any transcription (functions of this
module):

* :func:`obstacle_positions`: where a frozen parafoil is at a time; after its touchdown
  it is dropped far below the ground (a landed parafoil is no conflict, eq. 22);
* :func:`required_distance`: the distance demanded at a check point so that ``d_s``
  holds between check points, with the bounded-rate recovery of a pair already too
  close (beyond the paper);
* :func:`halfspace_rows`: eq. 24's horizontal half-space form about the current
  trajectory (beyond the paper; ``"ball"`` is eq. 24 as written);
* :func:`ball_separation` and :func:`halfspace_separation`: eq. 24's rows, in either
  form, of an offset from the obstacle and a demanded distance (symbolic or numeric),
  the one expression of eq. 24 that eq. 25 (:class:`MovingObstacles`) and the
  centralized eq. 8 (:func:`~.centralized.plan_centralized`) both impose;
  :func:`separation_shortfall_m` reads them back in metres.

How it is transcribed on the Radau collocation of :class:`~.landing.LandingOCP`
(classes of this module):

* :class:`CheckPoints`: the times of each element where eq. 24 is enforced and the
  positions there, linear in the element's node states;
* :class:`TrustRegion`: the final time ``T`` is free, so the check times ``tau_j T``
  move; within ``|T - T_c| <= W`` the frozen trajectories are interpolated in ``T``,
  and the problem is solved again about a new centre while that bound binds (beyond
  the paper);
* :class:`MovingObstacles`: the obstacle parameters (their layout and values), the
  separation rows, their elastic and buffer slacks and cost (beyond the paper; weight
  0 gives eq. 25's hard rows), the start of those slacks and the shortfall report.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..settings import LandingSettings
from .collocation import RadauBasis
from .layout import VectorLayout
from .trajectory import KinematicTrajectory
from .transcription import POSITION

__all__ = ["HALFSPACE_SCALE_M", "LANDED_DROP", "UNUSED_SLOT_ALTITUDE_M", "CheckPoints", "MovingObstacles",
           "ObstacleRows", "TrustRegion", "ball_separation", "demanded_distance", "halfspace_rows",
           "halfspace_separation", "obstacle_positions", "pair", "relative_velocity", "required_distance",
           "separation_shortfall_m"]

#: How far below its touchdown point a landed obstacle is put, in units of ``d_s``: a
#: parafoil on the ground is no longer airborne and imposes no constraint (eq. 22).
LANDED_DROP = 10.0
#: Length (m) by which the half-space rows of eq. 24 are divided.
HALFSPACE_SCALE_M = 50.0
#: Altitude (m) of an unused obstacle slot's samples: far below the ground, no constraint.
UNUSED_SLOT_ALTITUDE_M = -1e3


# ================================================================ what is posed
def relative_velocity(current: KinematicTrajectory, other: KinematicTrajectory, times,
                      e: float = 0.05) -> np.ndarray:
    """Velocity of ``current`` relative to ``other`` at ``times``, (n, 3) in m/s.

    Central differences of the relative position over ``+-e`` s.
    """
    rel = lambda t: current.state(t)[:, :3] - other.state(t)[:, :3]
    return (rel(times + e) - rel(times - e)) / (2 * e)


def obstacle_positions(tr: KinematicTrajectory, times, d_s: float) -> np.ndarray:
    """A frozen trajectory's positions at ``times`` (any shape), ``(*times.shape, 3)``.

    Before its start the frozen parafoil is at its first state; after its touchdown it
    is ``LANDED_DROP * d_s`` below its touchdown point (eq. 22: a landed parafoil is no
    conflict).
    """
    times = np.asarray(times, dtype=float)
    r = tr.state(times.ravel())[:, :3].reshape(times.shape + (3,))
    r[..., 2] -= np.where(times > tr.t_final, LANDED_DROP * d_s, 0.0)
    return r


def pair(current: KinematicTrajectory, tr: KinematicTrajectory, times, d_s: float):
    """A pair on its current trajectories at ``times``.

    Returns
    -------
    diff : ndarray (n, 3)
        ``current``'s offset from the obstacle ``tr`` as eq. 24 sees it
        (:func:`obstacle_positions`), m.
    v_rel : ndarray (n, 3)
        ``current``'s velocity relative to ``tr`` (:func:`relative_velocity`), m/s.
    """
    diff = current.state(times)[:, :3] - obstacle_positions(tr, times, d_s)
    return diff, relative_velocity(current, tr, times)


def required_distance(diff, v_rel, t_rel, d_s: float, margin_m: float, recovery_mps2: float) -> np.ndarray:
    """Distance to demand at each check point so that ``d_s`` holds between them.

    Beyond the paper, whose eq. 24 demands ``d_s`` at the points themselves. With
    relative velocity ``v`` (from the current trajectories) and check points ``dt``
    apart, the closest approach lies within ``dt / 2`` of a check point, where straight
    relative motion gives ``d_check^2 <= d_min^2 + (v dt / 2)^2``: demanding
    ``sqrt(d_s^2 + (v dt / 2)^2) + margin_m`` keeps ``d_min >= d_s`` between check
    points for crossing traffic too.

    Recovery bound (beyond the paper): the start is fixed, so a pair already closer than
    that on its current trajectories can only be opened at a bounded rate; at ``t``
    seconds after the start it is demanded at most ``d_current(t) + a t^2 / 2``,
    ``a = recovery_mps2``.

    Parameters
    ----------
    diff, v_rel : ndarray (n, 3)
        :func:`pair` at the check times.
    t_rel : ndarray (n,)
        The check times, s after the problem's start (increasing).
    d_s : float
        Safety distance, m.
    margin_m : float
        Added to the demand (the curvature between check points), m.
    recovery_mps2 : float
        The recovery rate ``a``, m/s^2.
    """
    dt = np.diff(np.concatenate([[0.0], t_rel]))
    v = np.linalg.norm(v_rel, axis=1)
    need = np.sqrt(d_s ** 2 + (v * dt / 2) ** 2) + margin_m
    d_cur = np.linalg.norm(diff, axis=1)
    return np.minimum(need, d_cur + 0.5 * recovery_mps2 * t_rel ** 2)


def halfspace_rows(diff, v_rel, t_rel, d_req, recovery_mps2: float):
    """Normals and demanded distances of eq. 24's half-space form, in the horizontal plane.

    Beyond the paper. The kinematic model sinks at a constant rate (eq. 10), so at each
    check time the vertical separation ``dz`` of the pair is fixed by the clock,
    whatever the heading rates: only the horizontal separation can be planned. Eq. 24,
    ``||r - r_s|| >= d``, is then ``||r_h - r_s,h|| >= d_h = sqrt(d^2 - dz^2)``, and each
    row is a tangent half-space of that horizontal disk, ``n . (r_h - r_s,h) >= d_h``
    (inside eq. 24 for any unit ``n``). Where ``|dz| >= d`` the row is inactive (normal
    along ``dz``, demand ``|dz| / 2``).

    ``n`` is the horizontal direction from the obstacle to the current trajectory where
    that passes wide enough (``d_h,current >= d_h``); where it does not, the horizontal
    perpendicular to the pair's relative velocity (pass, don't stop), on ONE side for
    all those rows, the side of their summed miss vectors (the miss vector of a
    near-collision flips sign along the encounter, and normals that follow it would
    demand both sides at once); ties pass on the left of the relative velocity.
    Near-term rows are capped at what the vehicle can open from the current trajectory,
    ``n . r_current + a t^2 / 2`` (the recovery bound of :func:`required_distance`).

    Parameters
    ----------
    diff, v_rel : ndarray (n, 3)
        :func:`pair` at the check times.
    t_rel : ndarray (n,)
        The check times, s after the problem's start.
    d_req : ndarray (n,)
        The distances demanded (:func:`required_distance`), m.
    recovery_mps2 : float
        The recovery rate ``a``, m/s^2.

    Returns
    -------
    normals : ndarray (3 n,)
        Unit normals, check point by check point.
    need : ndarray (n,)
        Demanded distances along them, m.
    """
    dz = diff[:, 2]
    dh_vec = diff[:, :2]
    dh = np.linalg.norm(dh_vec, axis=1)
    need = np.sqrt(np.maximum(np.asarray(d_req, dtype=float) ** 2 - dz ** 2, 0.0))
    active = need >= 1.0
    n = np.zeros((len(dz), 3))
    radial = dh > 1e-6
    n[radial, :2] = dh_vec[radial] / dh[radial, None]
    n[~radial, 0] = 1.0
    close = np.flatnonzero(active & (dh < need))
    if close.size:
        v = v_rel[close, :2]
        vn = np.linalg.norm(v, axis=1)
        left = np.stack([-v[:, 1], v[:, 0]], axis=1) / np.maximum(vn, 1e-12)[:, None]
        moving = vn > 1e-3
        # a tie (a head-on pair, miss vectors at round-off level) passes on the left
        side = -1.0 if float(np.sum(dh_vec[close] * left)) < -1e-6 * close.size else 1.0
        n[close[moving], :2] = side * left[moving]
    proj = np.sum(n[:, :2] * dh_vec, axis=1)
    need = np.minimum(need, proj + 0.5 * recovery_mps2 * np.asarray(t_rel) ** 2)
    inactive = ~active
    n[inactive] = 0.0
    n[inactive, 2] = np.where(dz[inactive] >= 0, 1.0, -1.0)  # a placeholder row, always met as planned
    need = np.where(inactive, np.maximum(np.abs(dz), 1e-3) / 2.0, need)
    return n.ravel(), need


def demanded_distance(current: KinematicTrajectory, other: KinematicTrajectory, times, t_rel, d_s: float,
                      settings: LandingSettings) -> np.ndarray:
    """:func:`required_distance` of the pair ``current``, ``other`` (:func:`pair`) at the
    absolute ``times`` (``t_rel`` s after the problem's start), with the settings'
    ``avoidance_margin_m`` and ``avoidance_recovery_mps2``."""
    return required_distance(*pair(current, other, times, d_s), t_rel, d_s, settings.avoidance_margin_m,
                             settings.avoidance_recovery_mps2)


def ball_separation(diff, d):
    """Eq. 24 as written, scaled: ``||r - r_s||^2 / d^2 - 1 >= 0`` per check point.

    ``diff`` is ``r - r_s`` ``(3, n)`` (CasADi or NumPy), ``d`` the demanded distances
    (a scalar or ``(n,)``); the rows are ``(n, 1)``. A shortfall of ``x`` metres reads
    about ``2 x / d``.
    """
    return ca.sum1(diff ** 2).T / d ** 2 - 1.0


def halfspace_separation(normals, diff, d):
    """Eq. 24's half-space form (beyond the paper; :func:`halfspace_rows`),
    ``(n . (r - r_s) - d) / HALFSPACE_SCALE_M >= 0`` per check point: inside eq. 24's
    feasible set, linear in ``r``.

    ``normals`` and ``diff`` are ``(3, n)``, ``d`` ``(n,)``. Scaled by a fixed length, not
    by ``d``: a near-term row's demand can be small or negative (the recovery bound), and
    dividing by it would make the row's gradient arbitrarily large.
    """
    return (ca.sum1(normals * diff).T - d) / HALFSPACE_SCALE_M


def separation_shortfall_m(rows: np.ndarray, d: np.ndarray, form: str) -> float:
    """The largest shortfall (m) of eq. 24 in the values ``rows`` of
    :func:`ball_separation` (``form`` ``"ball"``, demanded distances ``d``) or of
    :func:`halfspace_separation` (``"halfspace"``); 0 where every row holds."""
    rows = np.asarray(rows).ravel()
    if form == "halfspace":
        return float(max(0.0, -rows.min(initial=0.0)) * HALFSPACE_SCALE_M)
    # ball rows ||r - r_s||^2 / d^2 - 1: the distance is d sqrt(1 + row)
    return float(max(0.0, np.max(d * (1.0 - np.sqrt(np.maximum(1.0 + rows, 0.0))))))


# ============================================================ how it is transcribed
class CheckPoints:
    """The points where eq. 24 is enforced on a Radau collocation.

    The paper poses eq. 24 at the collocation times; these check points are beyond it.
    Each of the ``elements`` equal elements of ``[0, T]`` has ``per_element`` check points
    uniformly spaced in time, its end included (the start is excluded: it is fixed, a
    violation there cannot be planned away).

    Parameters
    ----------
    basis : RadauBasis
    elements : int
    per_element : int
    """

    def __init__(self, basis: RadauBasis, elements: int, per_element: int):
        self.basis = basis
        self.elements = int(elements)
        self.per_element = int(per_element)
        #: Number of check points.
        self.size = self.elements * self.per_element

    def times(self, T: float) -> np.ndarray:
        """Check times (from the start) for duration ``T``, ``(size,)``."""
        K, c = self.elements, self.per_element
        return (np.arange(K)[:, None] + np.arange(1, c + 1)[None, :] / c).ravel() * T / K

    def positions(self, X):
        """Positions ``(3, size)`` at the check times of the node states ``X`` (4, nodes).

        Each element's collocation polynomial, linear in ``X`` (symbolic or numeric).
        """
        c = self.per_element
        L = ca.DM(self.basis.weights(np.arange(1, c + 1) / c)).T  # (d+1, c)
        return ca.horzcat(*[ca.mtimes(X[POSITION, self.basis.element_nodes(k)], L) for k in range(self.elements)])


def _lagrange(s, m: int, M: int):
    """The Lagrange basis polynomial of node ``m`` on the nodes ``0..M-1``, at ``s``."""
    out = 1.0
    for k in range(M):
        if k != m:
            out = out * (s - k) / (m - k)
    return out


class TrustRegion:
    """The trust region ``|T - T_c| <= W`` on the final time of eq. 25 (beyond the paper).

    The check times ``tau_j T`` move with the free final time ``T``, so the frozen
    trajectories are needed at variable times; :class:`MovingObstacles` interpolates
    them in ``T`` across the region about a centre ``T_c``. The region is an artefact of
    that interpolation: :meth:`recentre` solves again about the new ``T`` while the
    solution ends on the region's edge, so that the region does not bind.

    Parameters
    ----------
    window : float
        Half-width ``W``, s.
    rounds : int
        Largest number of solves.
    """

    def __init__(self, window: float, rounds: int = 4):
        self.window = float(window)
        self.rounds = int(rounds)

    def bounds(self, T_c: float, lower: float, upper: float) -> tuple[float, float]:
        """Bounds on ``T`` within the region about ``T_c`` and the problem's ``[lower, upper]``."""
        return max(lower, T_c - self.window), min(upper, T_c + self.window)

    @staticmethod
    def binds(T: float, lo: float, hi: float, lower: float, upper: float) -> bool:
        """``T`` ends on an edge of the region ``[lo, hi]`` that is not the problem's own bound."""
        return (T - lo < 1e-6 and lo > lower) or (hi - T < 1e-6 and hi < upper)

    def recentre(self, solve_within: Callable[[float, float, float], tuple[float, bool]], T_start: float,
                 lower: float, upper: float) -> None:
        """Solve within the region about ``T_start``, and again about each new ``T`` while
        the region binds a converged solution.

        Parameters
        ----------
        solve_within : callable
            ``solve_within(T_c, lo, hi) -> (T, converged)``: one solve with the centre
            ``T_c`` and ``lo <= T <= hi``, returning its final time and convergence.
        T_start : float
            First centre (the start's final time), s.
        lower, upper : float
            The problem's bounds on ``T``, s.
        """
        T_c = T_start
        for _ in range(self.rounds):
            T_c = float(np.clip(T_c, lower, upper))
            lo, hi = self.bounds(T_c, lower, upper)
            T, converged = solve_within(T_c, lo, hi)
            if not (converged and self.binds(T, lo, hi, lower, upper)):
                break
            T_c = T


@dataclass
class ObstacleRows:
    """The transcribed eq. 24 rows of :meth:`MovingObstacles.transcribe` (CasADi MX).

    Attributes
    ----------
    rows : MX
        The separation rows, ``>= 0`` where eq. 24 holds.
    constraints : MX
        The rows with their elastic and buffer slacks added (the rows themselves when
        hard), constrained ``>= 0``.
    cost : MX or None
        The slacks' l1 cost, to be added to the objective (None when hard).
    slacks : dict of str to MX
        The slack decision variables by block name (empty when hard).
    """

    rows: object
    constraints: object
    cost: object
    slacks: dict


class MovingObstacles:
    """Eq. 24 against ``n_obstacles`` frozen trajectories, transcribed on the collocation.

    Parameters (the obstacle part of the NLP's ``P``, :attr:`parameters`): the trust
    region ``T_c``, ``W``, then per obstacle slot ``o`` its frozen positions
    ``samples[o]`` ``(M, n, 3)`` (at the check times of ``M`` final times uniformly
    covering the trust region), the half-space normals ``normals[o]`` ``(n, 3)`` and the
    demanded distances ``demand[o]`` ``(n,)`` at the ``n`` check points.

    Rows: ``"ball"``, eq. 24 as written, scaled, ``||r - r_s||^2 / d^2 - 1 >= 0``
    (:func:`ball_separation`); ``"halfspace"`` (beyond the paper),
    ``(n . (r - r_s) - d) / HALFSPACE_SCALE_M >= 0`` (:func:`halfspace_separation`).
    Obstacle by obstacle, check point by check point.

    Decision blocks (:attr:`slack_blocks`, with ``avoidance_elastic_weight > 0`` and the
    half-space form; beyond the paper): an elastic slack ``elastic`` and a buffer slack
    ``buffer`` per row, with rows ``g + elastic + buffer >= 0``, both
    ``>= 0``, an l1 cost of ``avoidance_elastic_weight`` and ``avoidance_buffer_weight``
    per metre, and the buffer bounded by the planning buffer ``soft_m``
    (:meth:`slack_bounds`).

    Parameters
    ----------
    settings : LandingSettings
    n_obstacles : int
        Obstacle slots (at least 1).
    checks : CheckPoints
    """

    def __init__(self, settings: LandingSettings, n_obstacles: int, checks: CheckPoints):
        if n_obstacles < 1:
            raise ValueError(f"MovingObstacles: n_obstacles must be >= 1, got {n_obstacles}")
        self.settings = settings
        self.n_obstacles = int(n_obstacles)
        self.checks = checks
        n, M = checks.size, settings.avoidance_window_samples
        self.parameters = VectorLayout(
            [("T_c", ()), ("W", ())]
            + [block for o in range(self.n_obstacles)
               for block in ((f"samples[{o}]", (M, n, 3)), (f"normals[{o}]", (n, 3)), (f"demand[{o}]", (n,)))])
        self.trust_region = TrustRegion(settings.avoidance_window_s)
        #: Number of separation rows.
        self.n_rows = self.n_obstacles * n
        #: The rows carry elastic and buffer slacks.
        self.elastic = bool(settings.avoidance_elastic_weight > 0 and settings.avoidance_form == "halfspace")

    @property
    def slack_blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        """The decision blocks of the slacks (none when the rows are hard)."""
        return [("elastic", (self.n_rows,)), ("buffer", (self.n_rows,))] if self.elastic else []

    def slack_bounds(self, soft_m: float = 0.0) -> dict[str, tuple[float, float]]:
        """``(lower, upper)`` bounds of each slack block, with a planning buffer of
        ``soft_m`` metres (0 closes the buffer tier)."""
        if not self.elastic:
            return {}
        return {"elastic": (0.0, np.inf), "buffer": (0.0, float(soft_m) / HALFSPACE_SCALE_M)}

    # ------------------------------------------------------------- symbolic
    def rows(self, X, T, p):
        """Eq. 24 at the check points of the node states ``X`` (4, nodes), final time ``T``
        and obstacle parameters ``p``.

        Within the trust region each check point's obstacle position is the polynomial
        interpolant (Lagrange, degree ``M - 1``), in ``T``, of the frozen positions at
        the ``M`` sampled final times: exact at the samples and smooth in ``T``; one
        weight vector of ``T`` shared by every check point and obstacle, and a
        matrix-vector product per obstacle.
        """
        lay = self.parameters
        M = self.settings.avoidance_window_samples
        Xc = self.checks.positions(X)
        n = Xc.size2()
        Tc, W = p[lay.index("T_c")], p[lay.index("W")]
        s = (T - Tc + W) / (2 * W) * (M - 1)  # position on the window grid, 0..M-1
        hats = ca.vertcat(*[_lagrange(s, m, M) for m in range(M)])
        out = []
        for o in range(self.n_obstacles):
            Q = ca.reshape(p[lay.slice(f"samples[{o}]")], 3 * n, M)
            r_s = ca.reshape(ca.mtimes(Q, hats), 3, n)
            d_eff = p[lay.slice(f"demand[{o}]")]  # per check point, m
            if self.settings.avoidance_form == "ball":
                out.append(ball_separation(Xc - r_s, d_eff))
            else:
                out.append(halfspace_separation(ca.reshape(p[lay.slice(f"normals[{o}]")], 3, n), Xc - r_s, d_eff))
        return ca.vertcat(*out)

    def transcribe(self, X, T, p) -> ObstacleRows:
        """The rows (:meth:`rows`), their slacks, constraints and cost."""
        s = self.settings
        sep = self.rows(X, T, p)
        if not self.elastic:
            return ObstacleRows(rows=sep, constraints=sep, cost=None, slacks={})
        E = ca.MX.sym("E", self.n_rows)
        B = ca.MX.sym("B", self.n_rows)
        g_sep = sep + E + B
        cost = HALFSPACE_SCALE_M * (s.avoidance_elastic_weight * ca.sum1(E) + s.avoidance_buffer_weight * ca.sum1(B))
        return ObstacleRows(rows=sep, constraints=g_sep, cost=cost, slacks={"elastic": E, "buffer": B})

    # -------------------------------------------------------------- numeric
    def required_distance(self, diff, v_rel, t_rel, d_s: float) -> np.ndarray:
        """:func:`required_distance` with the settings' margin and recovery rate."""
        return required_distance(diff, v_rel, t_rel, d_s, self.settings.avoidance_margin_m,
                                 self.settings.avoidance_recovery_mps2)

    def halfspace_rows(self, diff, v_rel, t_rel, d_req):
        """:func:`halfspace_rows` with the settings' recovery rate."""
        return halfspace_rows(diff, v_rel, t_rel, d_req, self.settings.avoidance_recovery_mps2)

    def parameter_values(self, frozen: list[KinematicTrajectory], t0: float, d_s: float, T_center: float,
                         window: float, current: KinematicTrajectory | None = None) -> np.ndarray:
        """The obstacle parameters (:attr:`parameters`) for ``frozen`` trajectories.

        ``frozen`` may hold fewer trajectories than ``n_obstacles``; the other slots are
        placed far below the ground (no constraint). A frozen parafoil's positions are
        :func:`obstacle_positions`. The half-space normals and demands are linearised
        about ``current`` (the parafoil's present trajectory) at the check times for
        duration ``T_center`` (:func:`required_distance`, :func:`halfspace_rows`);
        without ``current`` the normals are vertical placeholders and the demand ``d_s``
        plus the margin.

        Parameters
        ----------
        frozen : list of KinematicTrajectory
        t0 : float
            Absolute start time of the problem, s.
        d_s : float
            Safety distance, m.
        T_center, window : float
            The trust region's centre ``T_c`` and half-width ``W``, s.
        current : KinematicTrajectory, optional
        """
        if len(frozen) > self.n_obstacles:
            raise ValueError(f"{len(frozen)} frozen trajectories for a problem built for {self.n_obstacles}")
        M = self.settings.avoidance_window_samples
        margin = self.settings.avoidance_margin_m
        tau = self.checks.times(1.0)
        Tm = T_center + np.linspace(-window, window, M)
        times = t0 + np.outer(tau, Tm)  # (n, M) absolute
        t_now = t0 + tau * T_center
        up = np.tile([0.0, 0.0, 1.0], len(tau))
        values = {"T_c": T_center, "W": window}
        for o, tr in enumerate(frozen):
            r = obstacle_positions(tr, times, d_s)  # (n, M, 3)
            values[f"samples[{o}]"] = np.transpose(r, (1, 0, 2))  # (M, n, 3)
            normals = up  # the ball form does not read them
            if current is None:
                d_req = np.full_like(t_now, d_s + margin)
            else:
                diff, v_rel = pair(current, tr, t_now, d_s)
                d_req = self.required_distance(diff, v_rel, tau * T_center, d_s)
                if self.settings.avoidance_form == "halfspace":
                    normals, d_req = self.halfspace_rows(diff, v_rel, tau * T_center, d_req)
            values[f"normals[{o}]"] = normals
            values[f"demand[{o}]"] = d_req
        far = np.zeros((M, len(tau), 3))
        far[..., 2] = UNUSED_SLOT_ALTITUDE_M
        for o in range(len(frozen), self.n_obstacles):
            values[f"samples[{o}]"] = far
            values[f"normals[{o}]"] = up
            values[f"demand[{o}]"] = np.full(len(tau), d_s + margin)
        return self.parameters.pack(values)

    def slack_start(self, rows: np.ndarray, soft_m: float) -> dict[str, np.ndarray]:
        """Slack values that make a start with separation ``rows`` feasible.

        The buffer slacks take each row's shortfall up to the planning buffer, the
        elastic slacks the rest.
        """
        soft = float(soft_m) / HALFSPACE_SCALE_M
        short = np.maximum(-np.asarray(rows).ravel(), 0.0)
        b = np.minimum(short, soft)
        return {"buffer": b, "elastic": np.maximum(short - b, 0.0)}

    def shortfall_m(self, rows: np.ndarray, p: np.ndarray) -> float:
        """The largest shortfall (m) of eq. 24 in separation ``rows`` (0 if all hold),
        with the obstacle parameters ``p`` the rows were evaluated with."""
        if self.settings.avoidance_form == "halfspace":
            return separation_shortfall_m(rows, None, "halfspace")
        d = np.concatenate([p[self.parameters.slice(f"demand[{o}]")] for o in range(self.n_obstacles)])
        return separation_shortfall_m(rows, d, "ball")

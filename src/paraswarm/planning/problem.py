"""What eq. 11 poses, apart from its transcription: the problem and its result.

A :class:`LandingProblem` is one instance of the landing problem of the seed paper's
eq. 11 (a parafoil's start, its kinematic model of eq. 10, its landing point, terminal
altitude and heading), with its NLP parameters ``P`` laid out as
:data:`LANDING_PARAMETERS`; a :class:`LandingSolution` is the plain-data result of one
solve of eq. 11 or eq. 25. Their transcription and solve are
:class:`~.landing.LandingOCP`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..models.kinematic import KIN_PARAM_NAMES, KinematicModel
from .layout import VectorLayout
from .trajectory import KinematicTrajectory

__all__ = ["LANDING_PARAMETERS", "WIND_KNOTS", "LandingProblem", "LandingSolution", "knot_fractions"]

#: Heights at which a wind varying with height enters eq. 10 (beyond the paper).
WIND_KNOTS = 16

#: The parameters ``P`` of eq. 11: the landing point ``theta = (x_f, y_f)`` (m), the
#: initial state ``x0 = (x, y, h, psi)``, the kinematic parameters ``kin`` (ordered as
#: :data:`~paraswarm.models.kinematic.KIN_PARAM_NAMES`), the landing altitude ``z_f``
#: (m), the terminal heading ``psi_f`` (rad, the branch targeted) and, beyond the paper,
#: the wind's deviation from ``kin``'s ``(w_x, w_y)`` at :data:`WIND_KNOTS` heights
#: (:attr:`LandingProblem.wind`; zero: the paper's constant wind) and the reach margin
#: at the same heights (:attr:`LandingProblem.reach`, m; used by the reach rows only).
LANDING_PARAMETERS = VectorLayout([("theta", (2,)), ("x0", (4,)), ("kin", (len(KIN_PARAM_NAMES),)),
                                   ("z_f", ()), ("psi_f", ()), ("wind", (WIND_KNOTS, 2)),
                                   ("reach", (WIND_KNOTS,))])

def knot_fractions() -> np.ndarray:
    """The wind knots' height fractions of the descent, ``(j / (WIND_KNOTS - 1))^2``."""
    return (np.arange(WIND_KNOTS) / (WIND_KNOTS - 1)) ** 2


@dataclass(frozen=True)
class LandingProblem:
    """One instance of eq. 11: a parafoil, its start, its model and its landing point.

    Attributes
    ----------
    x0 : tuple
        Initial kinematic state ``(x, y, h, psi)`` (m, rad).
    model : KinematicModel
        The (possibly corrected) kinematic model.
    target : tuple
        Landing point ``theta = (x_f, y_f)``, m.
    z_f : float
        Landing altitude, m.
    psi_f : float
        Terminal heading, rad (pi = into the wind).
    t0 : float
        Absolute time of ``x0``, s (the trajectory is expressed on that clock).
    wind : tuple of (float, float)
        Beyond the paper: the wind's deviation from the model's ``(w_x, w_y)`` at the
        :attr:`knot_heights` (m/s), :data:`WIND_KNOTS` rows; empty: none (the paper's
        constant wind). The collocation meets it linearly interpolated at each node's
        height on the descent at the model's constant sink (node time ``t`` at
        ``h0 - (h0 - z_f) t / t_f``).
    reach : tuple of float
        Beyond the paper (energy management): the range margin ``M`` (m) the plan keeps
        at the :attr:`knot_heights`, :data:`WIND_KNOTS` values; empty: none. With the
        reach rows of :class:`~.terms.ReachRows` (``LandingSettings.reach_weight``), the landing
        point stays within the reach disc shrunk by ``M`` at every element boundary.
    """

    x0: tuple[float, float, float, float]
    model: KinematicModel
    target: tuple[float, float]
    z_f: float = 0.0
    psi_f: float = math.pi
    t0: float = 0.0
    wind: tuple = ()
    reach: tuple = ()

    def __post_init__(self):
        if not self.x0[2] > self.z_f:
            raise ValueError(f"LandingProblem: start altitude {self.x0[2]} m must be above z_f = {self.z_f} m")
        if self.wind and np.shape(self.wind) != (WIND_KNOTS, 2):
            raise ValueError(f"LandingProblem: wind must be {WIND_KNOTS} rows (d_x, d_y), got shape "
                             f"{np.shape(self.wind)}")
        if self.reach and np.shape(self.reach) != (WIND_KNOTS,):
            raise ValueError(f"LandingProblem: reach must be {WIND_KNOTS} margins (m), got shape "
                             f"{np.shape(self.reach)}")

    @property
    def knot_heights(self) -> np.ndarray:
        """The :data:`WIND_KNOTS` heights of :attr:`wind`, from ``z_f`` to the start's,
        m: at the height fractions :func:`knot_fractions` (denser near the ground, where
        the wind changes fastest with height)."""
        return self.z_f + (self.x0[2] - self.z_f) * knot_fractions()

    def with_profile(self, wind_at, base=None) -> "LandingProblem":
        """This problem in the wind ``wind_at(heights) -> (m, 2)`` (m/s; heights above
        ``z_f``) less ``base`` (2,) about the model's ``(w_x, w_y)``: the wind at a knot
        is ``(w_x, w_y) + wind_at(h) - base``; default ``base`` the model's wind (the
        profile itself)."""
        h = self.knot_heights
        ref = [self.model.w_x, self.model.w_y] if base is None else np.asarray(base, dtype=float)[:2]
        dev = np.asarray(wind_at(h - self.z_f), dtype=float) - ref
        return dataclasses.replace(self, wind=tuple(tuple(float(v) for v in row) for row in dev))

    def with_reach(self, margin_at) -> "LandingProblem":
        """This problem with the reach margin ``margin_at(heights) -> (m,)`` (m; heights
        above ``z_f``) at the :attr:`knot_heights` (beyond the paper)."""
        m = np.asarray(margin_at(self.knot_heights - self.z_f), dtype=float).reshape(WIND_KNOTS)
        if not np.all(np.isfinite(m) & (m >= 0)):
            raise ValueError(f"LandingProblem.with_reach: margins must be finite and >= 0 m, got {m}")
        return dataclasses.replace(self, reach=tuple(float(v) for v in m))

    @property
    def nearest_branch(self) -> int:
        """The branch ``k`` whose target ``psi_f + 2 pi k`` is nearest the start heading."""
        return round((self.x0[3] - self.psi_f) / (2 * math.pi))

    def branch_target(self, k: int | None = None) -> float:
        """Terminal heading ``psi_f + 2 pi k``; default ``k``: :attr:`nearest_branch`."""
        return self.psi_f + 2 * math.pi * (self.nearest_branch if k is None else k)

    def heading_reachable(self, psi_target: float) -> bool:
        """Whether a plan can meet the terminal heading ``psi_target`` at the landing
        altitude: under eq. 10 the vehicle sinks at ``v_d + lambda_d`` and turns at most
        ``psi_dot_max``, so by ``z_f`` its heading has changed by at most ``psi_dot_max
        (h_0 - z_f) / (v_d + lambda_d)`` (a branch beyond that cannot be a success)."""
        m = self.model
        turn = m.psi_dot_max * (self.x0[2] - self.z_f) / (m.v_d + m.lambda_d)
        return bool(abs(psi_target - self.x0[3]) <= turn)

    def parameter_blocks(self, psi_target: float) -> dict:
        """The blocks of :data:`LANDING_PARAMETERS` for the terminal heading ``psi_target``."""
        return {"theta": self.target, "x0": self.x0, "kin": self.model.theta, "z_f": self.z_f, "psi_f": psi_target,
                "wind": self.wind if self.wind else 0.0, "reach": self.reach if self.reach else 0.0}

    def parameters(self, psi_target: float) -> np.ndarray:
        """The parameters ``P`` of eq. 11 (:data:`LANDING_PARAMETERS`) for the terminal
        heading ``psi_target``."""
        return LANDING_PARAMETERS.pack(self.parameter_blocks(psi_target))

    @property
    def nominal_duration(self) -> float:
        """Time to descend to ``z_f`` at the model's sink rate, s."""
        return (self.x0[2] - self.z_f) / (self.model.v_d + self.model.lambda_d)


@dataclass
class LandingSolution:
    """Result of one solve of eq. 11 or eq. 25 (plain data).

    Attributes
    ----------
    success : bool
        IPOPT converged and, for eq. 11, the terminal conditions hold within
        ``LandingSettings.terminal_tolerance_m`` / ``terminal_tolerance_deg`` (the l1
        penalty of eq. 11 lets IPOPT converge to a plan that misses them: a local
        optimum on the wrong heading branch, or an unreachable condition). For eq. 25,
        whose elastic rows may trade landing miss for separation, IPOPT's verdict.
        Reach rows (beyond the paper) are elastic: their shortfall is reported
        (``reach_shortfall_m``), not a failure.
    status : str
        IPOPT's return status; ``Terminal_Miss`` when it converged but missed.
    iterations : int
    solve_time : float
        Wall time of the solve, s.
    control_energy : float
        ``R = integral u_psi^2 dt``.
    objective : float
        ``R`` plus the l1 penalty.
    terminal_miss : ndarray (4,)
        ``p - n``: x, y (m), h (m), psi (rad) misses of the terminal conditions.
    terminal_multipliers : ndarray (4,)
        Multipliers of the four terminal equalities.
    beta_ok : bool
        ``beta > ||lambda||_inf`` as the paper requires for an exact penalty: False when
        a terminal multiplier saturates at ``beta`` with a nonzero miss (remedy: raise
        ``LandingSettings.beta``; if the miss persists the point is unreachable).
    trajectory : KinematicTrajectory
    w, lam_w, lam_g, lam_p : ndarray
        Primal and dual solution (for warm starts and sensitivities).
    psi_target : float
        The heading branch targeted, rad.
    problem : LandingProblem
        The problem solved.
    separation_shortfall_m : float
        Eq. 25: the largest shortfall of eq. 24 at a check point, m (0 where eq. 24
        holds; always 0 for eq. 11).
    converged : bool
        IPOPT reported convergence (whatever the terminal miss).
    reach_shortfall_m : float
        With reach rows, the largest distance by which a node leaves the landing point's
        reach disc shrunk by the margin, m (0: every node keeps its margin).
    """

    success: bool
    status: str
    iterations: int
    solve_time: float
    control_energy: float
    objective: float
    terminal_miss: np.ndarray
    terminal_multipliers: np.ndarray
    beta_ok: bool
    trajectory: KinematicTrajectory
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    lam_p: np.ndarray
    psi_target: float
    problem: LandingProblem | None = field(default=None, repr=False)
    separation_shortfall_m: float = 0.0
    converged: bool = False
    reach_shortfall_m: float = 0.0

    @property
    def rank(self) -> tuple:
        """Order of preference among solves of one problem (larger is better): a success,
        then a converged solve, then the lower objective."""
        return (self.success, self.converged, -self.objective if np.isfinite(self.objective) else -np.inf)

    def short_of_range(self, tolerance_m: float) -> bool:
        """The plan converged onto the landing point (across, within ``tolerance_m``) but
        reaches it more than ``tolerance_m`` below the landing altitude, on the heading
        branch of the shortest turn (``|psi_target - psi_0| <= pi``): the point is beyond
        the planning model's glide from this start. Another branch (a longer turn, a
        longer path) cannot bring it within reach (beyond the paper; the guidance does not
        retry such a plan on the neighbouring branches)."""
        m = self.terminal_miss
        if not self.converged or self.problem is None or not np.all(np.isfinite(m)):
            return False
        turn = abs(self.psi_target - float(self.problem.x0[3]))
        return bool(np.hypot(m[0], m[1]) <= tolerance_m and m[2] < -tolerance_m and turn <= math.pi)

    @property
    def reachable(self) -> bool:
        """True when the landing point is met to within 1 m and the heading to 1 deg."""
        m = self.terminal_miss
        return bool(np.hypot(m[0], m[1]) < 1.0 and abs(m[2]) < 1.0 and abs(m[3]) < math.radians(1.0))

    def stats(self) -> dict:
        """Solver statistics as plain data."""
        return {"success": self.success, "converged": self.converged, "status": self.status,
                "iterations": self.iterations,
                "solve_time_s": self.solve_time, "beta_ok": self.beta_ok,
                "terminal_multipliers_inf": float(np.max(np.abs(self.terminal_multipliers)))}

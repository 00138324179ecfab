"""The messages between the coordinator and the agents (Algorithms 1-2 of the seed).

Agents and the coordinator share no objects: everything they exchange is one of these
plain, picklable dataclasses, so the same code runs in one process or across processes
(:mod:`paraswarm.coordination.transport`). Ids are 0-based; times are absolute
simulation times, s; states are the measured 12-state ``x`` of the truth simulator.

Agent -> coordinator: :class:`CostRow` (Algorithm 2 line 1), :class:`TrajectoryMsg`
(lines 2, 4, 6), :class:`Command` (the NMPC's output, to the vehicle), and
:class:`AgentReport` at the end. Coordinator -> agent: :class:`PriceRequest`,
:class:`LandingPointMsg` (Algorithm 1 line 2), :class:`GuidanceRequest`,
:class:`ReplanRequest` (the frozen trajectories, Algorithm 1 line 8),
:class:`ControlRequest`, and :class:`TrajectoryMsg` when the coordinator imposes a plan
(the centralized baseline).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..planning.landing import LandingSolution
from ..planning.trajectory import KinematicTrajectory

__all__ = ["AgentReport", "Command", "ControlRequest", "CostRow", "GuidanceRequest", "LandingPointMsg",
           "PriceRequest", "ReplanRequest", "TrajectoryMsg"]


@dataclass(frozen=True)
class PriceRequest:
    """Solve eq. 11 to the area centre and price ``points`` by sensitivity (eq. 12-17).

    ``verify``: also re-solve every point (for the pricing-vs-re-solve figures; timed
    apart from the pricing).
    """

    t: float
    x: np.ndarray
    points: np.ndarray
    verify: bool = False


@dataclass(frozen=True)
class CostRow:
    """One row of the cost matrix (eq. 19): second- and first-order estimates of R."""

    agent: int
    second_order: np.ndarray
    first_order: np.ndarray
    resolved: np.ndarray | None
    reference_ok: bool
    reference_time_s: float
    pricing_time_s: float
    resolve_time_s: float
    reference: KinematicTrajectory | None = None
    resolved_trajectories: list[KinematicTrajectory] | None = None


@dataclass(frozen=True)
class LandingPointMsg:
    """The landing point assigned to an agent (index ``k`` and its coordinates)."""

    agent: int
    k: int
    point: tuple[float, float]


@dataclass(frozen=True)
class TrajectoryMsg:
    """An agent's current reference (or, coordinator -> agent, one imposed on it).

    ``solution`` carries the NLP solution (primal, duals, problem) for warm starts and
    for the centralized baseline; ``success`` False means the agent kept its previous
    reference (which ``solution`` then is) and ``status`` says why.
    """

    agent: int
    t: float
    kind: str  # "assigned" | "guidance" | "replan" | "imposed"
    solution: LandingSolution
    success: bool
    status: str
    solve_time_s: float
    iterations: int = 0
    next_guidance_s: float = float("inf")

    @property
    def trajectory(self) -> KinematicTrajectory:
        return self.solution.trajectory

    @property
    def control_energy(self) -> float:
        return float(self.solution.control_energy)


@dataclass(frozen=True)
class GuidanceRequest:
    """Re-plan from the measured state (Algorithm 2 lines 4 and 8: eq. 26, then eq. 11).

    ``scheduled`` False: an extra update the coordinator asked for (a pair closing in
    between rounds); the agent's own schedule stays as it was.
    """

    t: float
    x: np.ndarray
    scheduled: bool = True


@dataclass(frozen=True)
class ReplanRequest:
    """Re-solve with the others' trajectories frozen (eq. 25; Algorithm 1 lines 7-8).

    ``d_s``: the separation demanded, m; its last ``soft_m`` metres are the planning
    buffer (weighted below the landing accuracy, see
    :attr:`~paraswarm.planning.landing.LandingSettings.avoidance_buffer_weight`).
    """

    agent: int
    t: float
    frozen: list[KinematicTrajectory]
    obstacles: list[int]
    d_s: float
    pass_index: int = 0
    soft_m: float = 0.0


@dataclass(frozen=True)
class ControlRequest:
    """The measured state at ``t``: the agent returns the command for ``t + T_track``.

    ``neighbours``: the other airborne vehicles' measured positions and ground
    velocities at ``t``, (K, 6) ``(x, y, h, x', y', h')`` (m, m/s), for the NMPC's
    separation term; ``None``: none near.
    """

    t: float
    x: np.ndarray
    neighbours: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """Deflections ``(delta_l, delta_r)`` to hold over ``[t_apply, t_apply + T_track]``
    (eq. 3, 30-31): solved one period earlier from the predicted ``x(t_apply)``, as the
    paper's timing has it (the solve made with this reply is for the next period)."""

    agent: int
    t_apply: float
    u_lr: np.ndarray
    solve_time_s: float
    success: bool
    late: bool


@dataclass
class AgentReport:
    """What an agent measured over the flight (plain data)."""

    agent: int
    nmpc_times_s: list[float] = field(default_factory=list)
    correction_times_s: list[float] = field(default_factory=list)
    guidance_times_s: list[float] = field(default_factory=list)
    replan_times_s: list[float] = field(default_factory=list)
    nmpc_t: list[float] = field(default_factory=list)        # when each of those solves ran, s
    correction_t: list[float] = field(default_factory=list)
    guidance_t: list[float] = field(default_factory=list)
    replan_t: list[float] = field(default_factory=list)
    corrections: list[tuple[float, float, float]] = field(default_factory=list)  # (t, lambda_h, lambda_d)
    tracking: list[tuple[float, float, float]] = field(default_factory=list)  # (t, cross-track m, altitude m)
    wind_estimates: list[tuple[float, float, float, float]] = field(default_factory=list)  # (t, w_x, w_y, w_z) m/s
    references: list[tuple[float, str, KinematicTrajectory]] = field(default_factory=list)  # (t, kind, ref)
    nmpc_failures: int = 0
    late_solves: int = 0
    guidance_failures: int = 0
    replan_failures: int = 0

"""The messages between the coordinator and the agents (Algorithms 1-2 of the seed).

Agents and the coordinator share no objects: everything they exchange is one of these
plain, picklable dataclasses, so the same code runs in one process or across processes
(:mod:`paraswarm.coordination.transport`). Ids are 0-based; times are absolute
simulation times, s; states are the measured 12-state ``x`` of the truth simulator.

Agent -> coordinator: :class:`CostRow` (Algorithm 2 line 1), :class:`TrajectoryMsg`
(lines 2, 4, 6), :class:`Command` (the NMPC's output, to the vehicle), and
:class:`AgentReport` at the end (the agent's
:class:`~paraswarm.coordination.recorder.Recorder`). Coordinator -> agent:
:class:`PriceRequest`, :class:`LandingPointMsg` (Algorithm 1 line 2), :class:`GuidanceRequest`,
:class:`ReplanRequest` (the frozen trajectories, Algorithm 1 line 8),
:class:`ControlRequest`, and :class:`TrajectoryMsg` when the coordinator imposes a plan
(the centralized baseline), and :class:`DeadlineMissed` when a command came too late.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..planning.landing import LandingSolution
from ..planning.trajectory import KinematicTrajectory
from .recorder import Recorder

__all__ = ["AGENT_CHANNELS", "AgentReport", "Command", "ControlRequest", "CostRow", "DeadlineMissed", "FAULT_STATUSES", "GlideRequest",
           "GuidanceRequest", "LandingPointMsg", "PriceRequest", "ReplanRequest", "TrajectoryMsg", "valid_reply"]

#: Statuses of a reply that the coordinator stands in for (the agent's previous
#: reference kept) because of a fault rather than a solver: an exception in the agent, a
#: message lost, rejected or not yet delivered.
FAULT_STATUSES = ("agent_error", "message_lost", "message_rejected", "message_delayed")
#: A reply's trajectory may start this far from where the previous plan had the vehicle
#: at the same time before it is taken for a jump (garbage), m.
JUMP_M = 500.0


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
    wind: np.ndarray | None = None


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
    reference_stats: dict = field(default_factory=dict)  # the reference solve's LandingSolution.stats()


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
    between rounds); the agent's own schedule stays as it was. ``wind``: the estimated
    deviation of the wind from the forecast by height, rows ``(height m, d_x, d_y)``
    (``estimation.wind`` shared or truth; beyond the paper), or ``None``.
    """

    t: float
    x: np.ndarray
    scheduled: bool = True
    wind: np.ndarray | None = None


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
class GlideRequest:
    """Fly the glide of symmetric brake ``brake`` (beyond the paper): the agent's planning
    model, NMPC trim and model correction are rebuilt about that trim, and it plans
    from its last measured state to its landing point (eq. 11) with it."""

    agent: int
    t: float
    brake: float


@dataclass(frozen=True)
class ControlRequest:
    """The measured state at ``t``: the agent returns the command for ``t + T_track``.

    ``neighbours``: the other airborne vehicles' measured positions and ground
    velocities at ``t``, (K, 6) ``(x, y, h, x', y', h')`` (m, m/s), for the NMPC's
    separation term, extrapolated along straight lines; ``None``: none near.
    ``neighbour_paths``: instead, their predictions (K, N, 3) at the NMPC horizon's times
    ``t + (l + 1) T`` (their intents, :mod:`.assurance`; beyond the paper).
    ``advisory``: a separation advisory to fly
    (:class:`~paraswarm.coordination.assurance.Advisory`), or ``None``.
    """

    t: float
    x: np.ndarray
    neighbours: np.ndarray | None = None
    neighbour_paths: np.ndarray | None = None
    advisory: object = None


@dataclass(frozen=True)
class DeadlineMissed:
    """The command the agent solved at control time ``t`` reached the vehicle after its
    slot (``t + T_track``; beyond the paper): the shifted previous solution flies in its
    place, and the solve counts as late."""

    agent: int
    t: float


@dataclass(frozen=True)
class Command:
    """Deflections ``(delta_l, delta_r)`` to hold over ``[t_apply, t_apply + T_track]``
    (eq. 3, 30-31): solved one period earlier from the predicted ``x(t_apply)``, as the
    paper's timing has it (the solve made with this reply is for the next period).
    ``wind_sample``: the agent's observed wind ``(height m, w_x, w_y, noise std m/s)``
    for the coordinator's wind profile (beyond the paper), or ``None``. ``intent``: its
    predicted positions (M, 3) at ``t_apply + (l + 1) T``, l = 1..M (the solve's horizon,
    extended along its reference), ``tracking_intent`` the same of the landing tracking it
    would fly were an advisory in force to end (the intent itself without one), and
    ``u_next`` the ``(delta_s, delta_a)`` it solved for ``t_apply + T`` (the separation
    assurance's; beyond the paper)."""

    agent: int
    t_apply: float
    u_lr: np.ndarray
    solve_time_s: float
    success: bool
    late: bool
    wind_sample: tuple | None = None
    intent: np.ndarray | None = None
    tracking_intent: np.ndarray | None = None
    u_next: np.ndarray | None = None


#: The channels of an agent's :class:`~paraswarm.coordination.recorder.Recorder`
#: (``t`` implied, s): one record per NMPC solve (eq. 31), guidance re-plan (eq. 11),
#: avoidance re-plan (eq. 25), model correction (eq. 26; the corrections in use after
#: it, m/s), tracking error at a control time (m), wind observer estimate (m/s) and
#: reference adopted (``kind``: assigned, guidance, replan or imposed).
AGENT_CHANNELS: dict[str, tuple[str, ...]] = {
    "nmpc": ("solve_time_s", "success", "late"),
    "guidance": ("solve_time_s", "success", "scheduled"),
    "replan": ("solve_time_s", "success"),
    "correction": ("solve_time_s", "lambda_h", "lambda_d"),
    "tracking": ("cross_track_m", "altitude_m"),
    "wind": ("w_x", "w_y", "w_z"),
    "reference": ("kind", "trajectory"),
}


def _agent_recorder() -> Recorder:
    return Recorder(AGENT_CHANNELS)


@dataclass
class AgentReport:
    """What an agent measured over the flight: its :class:`Recorder` (plain, picklable
    data; channels :data:`AGENT_CHANNELS`).

    The attributes below are read-only views of the recorder, new lists on each access.

    Attributes
    ----------
    agent : int
        0-based id.
    recorder : Recorder
    nmpc_times_s, nmpc_t : list of float
        Each NMPC solve's wall time and the control time it ran at, s.
    guidance_times_s, guidance_t : list of float
        Each guidance re-plan's (eq. 11) wall time and time, s.
    replan_times_s, replan_t : list of float
        Each avoidance re-plan's (eq. 25) wall time and time, s.
    correction_times_s, correction_t : list of float
        Each model correction's (eq. 26) wall time and time, s.
    corrections : list of (float, float, float)
        ``(t, lambda_h, lambda_d)``: the corrections in use after each eq. 26, s, m/s.
    tracking : list of (float, float, float)
        ``(t, cross-track, altitude)`` errors to the reference at each control time, s, m.
    wind_estimates : list of (float, float, float, float)
        ``(t, w_x, w_y, w_z)``: the NMPC's wind observer after each update, s, m/s.
    references : list of (float, str, KinematicTrajectory)
        ``(t, kind, reference)`` for each reference adopted.
    nmpc_failures, late_solves, guidance_failures, replan_failures : int
        Failed NMPC solves, NMPC solves longer than the control period, failed guidance
        and avoidance re-plans.
    """

    agent: int
    recorder: Recorder = field(default_factory=_agent_recorder)

    def _col(self, channel: str, name: str) -> list:
        return self.recorder.column(channel, name)

    def _failures(self, channel: str) -> int:
        return int(sum(not s for s in self._col(channel, "success")))

    nmpc_times_s = property(lambda self: self._col("nmpc", "solve_time_s"))
    nmpc_t = property(lambda self: self._col("nmpc", "t"))
    correction_times_s = property(lambda self: self._col("correction", "solve_time_s"))
    correction_t = property(lambda self: self._col("correction", "t"))
    guidance_times_s = property(lambda self: self._col("guidance", "solve_time_s"))
    guidance_t = property(lambda self: self._col("guidance", "t"))
    replan_times_s = property(lambda self: self._col("replan", "solve_time_s"))
    replan_t = property(lambda self: self._col("replan", "t"))
    corrections = property(lambda self: self.recorder.rows("correction", "t", "lambda_h", "lambda_d"))
    tracking = property(lambda self: self.recorder.rows("tracking", "t", "cross_track_m", "altitude_m"))
    wind_estimates = property(lambda self: self.recorder.rows("wind", "t", "w_x", "w_y", "w_z"))
    references = property(lambda self: self.recorder.rows("reference", "t", "kind", "trajectory"))
    nmpc_failures = property(lambda self: self._failures("nmpc"))
    late_solves = property(lambda self: int(sum(bool(v) for v in self._col("nmpc", "late"))))
    guidance_failures = property(lambda self: self._failures("guidance"))
    replan_failures = property(lambda self: self._failures("replan"))


def valid_reply(msg, t: float, previous: LandingSolution | None = None) -> str:
    """Why the coordinator rejects a reply at time ``t`` (``""``: it does not): not a
    trajectory message, a trajectory of the wrong shape or with non-finite values, times
    out of order (from the future, or no duration), or a start more than :data:`JUMP_M`
    from the ``previous`` plan's position at that time (beyond the paper)."""
    if not isinstance(msg, TrajectoryMsg) or not isinstance(getattr(msg, "solution", None), LandingSolution):
        return "not a trajectory message"
    tr = msg.solution.trajectory
    nodes = np.asarray(getattr(tr, "nodes", None), dtype=float)
    if nodes.ndim != 2 or nodes.shape[1] != 4:
        return f"trajectory nodes of shape {nodes.shape}, expected (K, 4)"
    if not (np.all(np.isfinite(nodes)) and np.isfinite(tr.t0) and np.isfinite(tr.duration)):
        return "non-finite trajectory"
    if not tr.duration > 0 or tr.t0 > t + 1e-6 or msg.t > t + 1e-6:
        return "times out of order"
    if previous is not None:
        jump = float(np.linalg.norm(tr.state(tr.t0)[0, :3] - previous.trajectory.state(tr.t0)[0, :3]))
        if jump > JUMP_M:
            return f"the trajectory jumps {jump:.0f} m from the previous plan"
    return ""


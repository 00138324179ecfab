"""Sequential collision-free replanning with frozen trajectories (seed paper eq. 22-25).

Conflicts are detected on the common absolute clock (eq. 22); the parafoils involved are
ordered (eq. 23: ascending control energy, the paper's rule; descending, by id and random
are offered for comparison) and each in turn re-solves its landing problem with the other
parafoils' current trajectories frozen as moving obstacles (eq. 24-25: hard separation at
the check times on the absolute clock, terminal conditions l1-penalised). Its new
trajectory replaces the old one for those that follow. After a pass the dense clock is
checked again (the constraint is enforced at discrete times only) and passes repeat, up
to a bound, until no conflict remains.

Two refinements over the paper, both settings: a parafoil whose conflicts were already
removed by the replans before it in the pass is skipped (its re-solve would have no
active separation constraint), and only the others that come within
``relevance_radius_m`` of its current trajectory are frozen into its problem (the
others cannot become active in one solve; the dense check after the pass sees any that
do). A failed sub-problem keeps the parafoil's previous trajectory, is recorded with its
IPOPT status, and the pass goes on.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..settings import ORDERS, ReplanSettings
from .conflicts import ConflictReport, common_ticks, detect_conflicts, min_distances_to
from .landing import LandingOCP, LandingSettings, LandingSolution
from .trajectory import KinematicTrajectory

__all__ = ["ORDERS", "AvoidanceSolver", "PassResult", "ReplanRecord", "ReplanResult", "ReplanSettings",
           "SequentialReplanner", "independent_groups", "replan_order", "replan_passes"]

@dataclass
class ReplanRecord:
    """One sub-problem of a pass (ids 0-based)."""

    parafoil: int
    pass_index: int
    obstacles: list[int]
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    control_energy_before: float
    control_energy_after: float
    kept_previous: bool
    skipped: bool = False
    shortfall_m: float = 0.0

    def to_dict(self) -> dict:
        return {"parafoil": self.parafoil + 1, "pass": self.pass_index + 1,
                "obstacles": [o + 1 for o in self.obstacles], "success": self.success, "status": self.status,
                "iterations": self.iterations, "solve_time_s": self.solve_time_s,
                "control_energy_before": self.control_energy_before,
                "control_energy_after": self.control_energy_after, "kept_previous": self.kept_previous,
                "skipped": self.skipped, "shortfall_m": self.shortfall_m}


@dataclass
class ReplanResult:
    """Result of :meth:`SequentialReplanner.replan` (plain data)."""

    solutions: list[LandingSolution]
    conflicts_before: ConflictReport
    conflicts_after: ConflictReport
    replanned: list[int]
    records: list[ReplanRecord]
    passes: int
    time_s: float
    setup_time_s: float = 0.0

    @property
    def failures(self) -> list[ReplanRecord]:
        """Sub-problems that failed (their parafoils kept the previous trajectory)."""
        return [r for r in self.records if not r.success and not r.skipped]

    @property
    def total_control_energy(self) -> float:
        return float(sum(s.control_energy for s in self.solutions))

    @property
    def clean(self) -> bool:
        return self.conflicts_after.clean


def replan_order(members: list[int], costs, order: str, rng: np.random.Generator | None = None) -> list[int]:
    """Order the parafoils in conflict (eq. 23 for ``ascending``)."""
    costs = np.asarray(costs, dtype=float)
    if order == "ascending":
        return sorted(members, key=lambda m: (costs[m], m))
    if order == "descending":
        return sorted(members, key=lambda m: (-costs[m], m))
    if order == "id":
        return sorted(members)
    if order == "random":
        rng = rng or np.random.default_rng(0)
        return [members[k] for k in rng.permutation(len(members))]
    raise ValueError(f"order must be one of {', '.join(ORDERS)}; got {order!r}")


class AvoidanceSolver:
    """Solve one parafoil's eq. 25 problem, with the problems cached per obstacle count.

    One eq. 25 problem is built per (obstacle count, constraint form), on first use, and
    kept (building costs 0.1-0.3 s), so that each solve has exactly its obstacles' rows.
    This is the agent's side of the replanning: the coordinator only sends
    the frozen trajectories (Algorithm 2, line 6).

    Parameters
    ----------
    landing : LandingSettings, optional
    """

    def __init__(self, landing: LandingSettings | None = None):
        self.landing = landing or LandingSettings()
        self._ocps: dict[tuple[int, str], LandingOCP] = {}
        self._plain: LandingOCP | None = None
        self.setup_time_s = 0.0

    def ocp(self, n_obstacles: int, form: str | None = None) -> LandingOCP:
        """The eq. 25 problem for ``n_obstacles`` frozen trajectories (constraint ``form``:
        the settings' by default)."""
        size = max(1, int(n_obstacles))
        form = form or self.landing.avoidance_form
        key = (size, form)
        if key not in self._ocps:
            t0 = time.perf_counter()
            settings = dataclasses.replace(self.landing, avoidance_form=form)
            ocp = LandingOCP(settings, n_obstacles=size)
            # Build now (set-up, not solve time) the IPOPT instance solve() starts with:
            # the half-space form from the previous solution (primal and dual), the
            # ball retry from its primal point; the other is built if ever needed.
            ocp.warm_solver if form == "halfspace" else ocp.solver  # noqa: B018
            self._ocps[key] = ocp
            self.setup_time_s += time.perf_counter() - t0
        return self._ocps[key]

    def solve(self, prev: LandingSolution, frozen: list[KinematicTrajectory], d_s: float, soft_m: float = 0.0
              ) -> tuple[LandingSolution, float, int]:
        """Re-solve ``prev``'s problem with ``frozen`` as moving obstacles (eq. 25).

        ``d_s`` is the distance demanded (m), its last ``soft_m`` metres a planning
        buffer (see :meth:`LandingOCP.solve`).

        Returns the solution (``success`` False if both forms failed), the total solve
        time (s) and the total IPOPT iterations.
        """
        sol = self.ocp(len(frozen)).solve(prev.problem, warm=prev, psi_target=prev.psi_target, frozen=frozen,
                                          d_s=d_s, soft_m=soft_m)
        time_s, iters = sol.solve_time, sol.iterations
        other = "ball" if self.landing.avoidance_form == "halfspace" else None
        if other and (not sol.success or sol.separation_shortfall_m > soft_m + 1.0):
            # The half-space form fixes each encounter's side from the current plan; where
            # it fails, or falls short of the safety distance itself (between two
            # obstacles, or on the wrong side of one), retry eq. 24 as written, which
            # chooses the side itself, from the primal point; keep the better plan.
            retry = self.ocp(len(frozen), other).solve(prev.problem, warm=prev.w, psi_target=prev.psi_target,
                                                       frozen=frozen, d_s=d_s, soft_m=soft_m)
            time_s += retry.solve_time
            iters += retry.iterations
            if retry.success and (not sol.success
                                  or retry.separation_shortfall_m < sol.separation_shortfall_m - 1.0):
                sol = retry
        if self.landing.avoidance_restart and (not sol.success or sol.separation_shortfall_m > soft_m + 1.0):
            # Both starts so far are the current plan, which fixes on which side of each
            # obstacle the vehicle passes (a vehicle beside a non-cooperative one keeps
            # fleeing along its path). Start again from the plans that ignore the
            # obstacles, whose encounters pick the sides anew; every candidate is scored
            # on one yardstick, its intrusion into d_s on the dense clock.
            safety = d_s - soft_m
            scored = [(intrusion_ms(sol.trajectory, frozen, safety), sol)] if sol.success else []
            for start, cost_s, cost_iters in self._restarts(prev, frozen, d_s, soft_m):
                time_s += cost_s
                iters += cost_iters
                if start is not None and start.success:
                    scored.append((intrusion_ms(start.trajectory, frozen, safety), start))
                    if scored[-1][0] == 0.0:
                        break
            if scored:
                least = min(score for score, _ in scored)
                sol = min((c for score, c in scored if score <= least + RESTART_TOLERANCE_MS),
                          key=lambda c: landing_cost(c, self.landing.beta))
        return sol, time_s, iters

    def plain_ocp(self) -> LandingOCP:
        """Eq. 11 (no obstacles), the restarts' start plans."""
        if self._plain is None:
            t0 = time.perf_counter()
            self._plain = LandingOCP(self.landing)
            self._plain.solver  # noqa: B018
            self.setup_time_s += time.perf_counter() - t0
        return self._plain

    def _restarts(self, prev: LandingSolution, frozen: list[KinematicTrajectory], d_s: float, soft_m: float):
        """Eq. 25 solved from the plans of eq. 11 (no obstacles) on the current
        terminal-heading branch and its two neighbours (turning the other way round), in
        the half-space form and the ball form: a generator of ``(solution, time_s,
        iterations)``, the time and iterations it cost (its start plan's counted with
        the first from it; ``solution`` None where the start plan did not converge)."""
        n = len(frozen)
        for dk in (0, -1, 1):
            psi = prev.psi_target + 2 * math.pi * dk
            plain = self.plain_ocp().solve(prev.problem, warm=prev.w if dk == 0 else None, psi_target=psi)
            extra = (plain.solve_time, plain.iterations)
            if not plain.converged:
                yield None, *extra
                continue
            for form in ("halfspace", "ball"):
                sol = self.ocp(n, form).solve(prev.problem, warm=plain.w, psi_target=psi, frozen=frozen, d_s=d_s,
                                              soft_m=soft_m)
                yield sol, sol.solve_time + extra[0], sol.iterations + extra[1]
                extra = (0.0, 0)


#: Intrusions into d_s (m s) within which two restarted eq. 25 plans count as equally
#: safe, and the lower landing cost decides.
RESTART_TOLERANCE_MS = 1.0


def intrusion_ms(tr: KinematicTrajectory, frozen: list[KinematicTrajectory], d: float, dt: float = 0.25) -> float:
    """The integral over ``tr``'s flight of its intrusion ``max(0, d - distance)`` into
    the distance ``d`` of each of ``frozen`` while both are airborne, on the clock
    ``k dt`` (m s; 0 where ``d`` holds throughout)."""
    k0, r = tr.on_clock(dt)
    total = 0.0
    for other in frozen:
        a, b, mine, theirs = common_ticks(k0, r, *other.on_clock(dt))
        if b > a:
            dist = np.linalg.norm(mine - theirs, axis=1)
            total += float(np.sum(np.maximum(d - dist, 0.0)) * dt)
    return total


def landing_cost(sol: LandingSolution, beta: float) -> float:
    """Eq. 11's cost of a solution's plan: control energy plus ``beta`` times the
    terminal misses (``sum(p + n)``; without eq. 25's separation terms, whose scale
    depends on the form)."""
    return float(sol.control_energy + beta * np.sum(np.abs(sol.terminal_miss)))


#: ``solve_one(b, obstacles, pass_index)`` of :func:`replan_passes`: re-solve parafoil
#: ``b`` against the frozen ``obstacles``; returns its record and, on success, the new
#: trajectory and control energy (``None`` keeps the previous one).
SolveOne = Callable[[int, list, int], "tuple[ReplanRecord, KinematicTrajectory | None, float]"]


@dataclass
class PassResult:
    """Result of :func:`replan_passes` (ids 0-based)."""

    conflicts_before: ConflictReport
    conflicts_after: ConflictReport
    replanned: list[int]
    records: list[ReplanRecord]
    passes: int


#: ``solve_batch([(b, obstacles, pass_index), ...])`` of :func:`replan_passes`: the
#: sub-problems of one wave (independent of each other), solved together (in parallel
#: where the transport has several workers); returns :data:`SolveOne`'s replies in order.
SolveBatch = Callable[[list], list]


def independent_groups(trajs: list[KinematicTrajectory], members: list[int], radius: float,
                       dt: float) -> list[list[int]]:
    """``members`` split into groups whose trajectories never come within ``radius`` of
    another group's (connected components of the "within ``radius``" graph), each in
    the order of ``members``, the groups in the order of their first member."""
    parent = {m: m for m in members}

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    pos = {m: k for k, m in enumerate(members)}
    for m in members:
        near = min_distances_to(trajs, m, dt)
        for o in members:
            if o != m and near[o] < radius:
                ra, rb = root(m), root(o)
                if ra != rb:
                    parent[max(ra, rb, key=pos.get)] = min(ra, rb, key=pos.get)
    groups: dict[int, list[int]] = {}
    for m in members:
        groups.setdefault(root(m), []).append(m)
    return sorted(groups.values(), key=lambda g: pos[g[0]])


def replan_passes(trajs: list[KinematicTrajectory], costs: list[float], settings: ReplanSettings,
                  solve_one: SolveOne, t_start: float | None = None, replannable=None,
                  solve_batch: SolveBatch | None = None) -> PassResult:
    """The coordinator's side of eq. 22-25 (Algorithm 1, lines 4-10).

    Detect conflicts on the absolute clock, order the parafoils involved (eq. 23), and
    have each in turn re-solve against the others' current trajectories frozen
    (``solve_one``); repeat passes until clean or ``settings.max_passes``. A parafoil
    whose obstacles are still the plans it last solved against in this round is not
    posed the same sub-problem again. ``trajs`` and ``costs`` are updated in place.

    The members of a pass fall into independent groups (beyond the paper): parafoils
    whose trajectories never come within ``relevance_radius_m`` of another group's,
    so that no group's sub-problems see another group's plans. Each group is replanned
    in eq. 23's order; the groups proceed together, in waves of one member per group,
    each wave solved as one batch (``solve_batch``, in parallel across the agents'
    workers). With one group this is the sequential pass itself; the waves do not
    depend on the number of workers.

    Parameters
    ----------
    trajs, costs : each parafoil's current trajectory and control energy.
    settings : ReplanSettings
    solve_one : SolveOne
        Runs one sub-problem (locally, or through an agent's transport).
    t_start : float, optional
        Ignore conflicts before this absolute time (the present, in the closed loop).
    replannable : set of int, optional
        Only these may re-solve (in the closed loop: those whose start state is the
        present); the others stay frozen. Default: all.
    solve_batch : SolveBatch, optional
        Runs one wave's sub-problems together; default: ``solve_one`` on each in turn.
    """
    s = settings
    d = s.d_plan
    rng = np.random.default_rng(s.seed)
    before = detect_conflicts(trajs, d, s.clock_dt, costs, t_start)
    report = before
    records: list[ReplanRecord] = []
    replanned: list[int] = []
    passes = 0
    failed: set[int] = set()  # a sub-problem that failed (or fell short) is not posed again
    posed: dict[int, tuple] = {}  # each parafoil's last sub-problem: its obstacles and their trajectories
    batch = solve_batch or (lambda jobs: [solve_one(*job) for job in jobs])
    while not report.clean and passes < s.max_passes:
        members = [b for b in report.involved if (replannable is None or b in replannable) and b not in failed]
        if not members:
            break
        ordered = replan_order(members, costs, s.order, rng)
        queues = independent_groups(trajs, ordered, s.relevance_radius_m, s.clock_dt) \
            if len(ordered) > 1 else [ordered]
        while any(queues):
            wave = [q.pop(0) for q in queues if q]
            jobs = []
            for b in wave:
                dmin = min_distances_to(trajs, b, s.clock_dt)
                if s.skip_resolved and np.all(dmin >= d):
                    records.append(_skipped(b, passes, [], costs[b], "no conflict left"))
                    continue
                obstacles = [int(j) for j in np.flatnonzero(dmin < s.relevance_radius_m)]
                last = posed.get(b)
                if last is not None and last[0] == obstacles and all(_same_trajectory(a, trajs[j])
                                                                     for a, j in zip(last[1], obstacles)):
                    # Its own problem and every obstacle as when it last solved in this round
                    # (a pair at a fixed point returns equal trajectories each pass): the same
                    # sub-problem, whose answer it already holds.
                    records.append(_skipped(b, passes, obstacles, costs[b], "unchanged sub-problem"))
                    continue
                posed[b] = (obstacles, [trajs[j] for j in obstacles])
                jobs.append((b, obstacles, passes))
            for (b, _, _), (rec, traj, cost) in zip(jobs, batch(jobs) if jobs else []):
                if traj is not None:
                    trajs[b], costs[b] = traj, cost
                if traj is None or rec.shortfall_m > s.shortfall_tolerance_m:
                    failed.add(b)
                records.append(rec)
                replanned.append(b)
        passes += 1
        report = detect_conflicts(trajs, d, s.clock_dt, costs, t_start)
    return PassResult(before, report, replanned, records, passes)


def _skipped(b: int, pass_index: int, obstacles: list[int], cost: float, why: str) -> ReplanRecord:
    """The record of a sub-problem not posed (its plan kept as it is)."""
    return ReplanRecord(b, pass_index, obstacles, True, f"skipped: {why}", 0, 0.0, cost, cost, True, True)


def _same_trajectory(a: KinematicTrajectory, b: KinematicTrajectory, tol_m: float = 1e-3) -> bool:
    """``a`` and ``b`` are the same plan (the same object, or equal start, span and node
    states within ``tol_m``)."""
    if a is b:
        return True
    return (abs(a.t0 - b.t0) < 1e-9 and abs(a.duration - b.duration) < 1e-6 and a.nodes.shape == b.nodes.shape
            and float(np.max(np.abs(a.nodes - b.nodes))) < tol_m)


class SequentialReplanner:
    """The sequential replanning of eq. 22-25, run in one process.

    :func:`replan_passes` (the coordinator) with an :class:`AvoidanceSolver` (the
    agents' side) called directly.

    Parameters
    ----------
    landing : LandingSettings, optional
    settings : ReplanSettings, optional
    """

    def __init__(self, landing: LandingSettings | None = None, settings: ReplanSettings | None = None):
        self.avoidance = AvoidanceSolver(landing)
        self.landing = self.avoidance.landing
        self.settings = settings or ReplanSettings()

    @property
    def setup_time_s(self) -> float:
        return self.avoidance.setup_time_s

    def ocp(self, n_obstacles: int, form: str | None = None) -> LandingOCP:
        """See :meth:`AvoidanceSolver.ocp`."""
        return self.avoidance.ocp(n_obstacles, form)

    def replan(self, solutions: list[LandingSolution], t_start: float | None = None) -> ReplanResult:
        """Detect conflicts among ``solutions`` and replan until clean or ``max_passes``.

        Parameters
        ----------
        solutions : list of LandingSolution
            Current reference of each parafoil (with its problem).
        t_start : float, optional
            Ignore conflicts before this absolute time (the present, in the closed loop).
        """
        t_begin = time.perf_counter()
        setup0 = self.setup_time_s
        current = list(solutions)
        trajs = [sol.trajectory for sol in current]
        costs = [sol.control_energy for sol in current]

        def solve_one(b, obstacles, pass_index):
            prev = current[b]
            sol, time_s, iters = self.avoidance.solve(prev, [trajs[j] for j in obstacles], self.settings.d_request,
                                                      self.settings.soft_m)
            if sol.success:
                current[b] = sol
            rec = ReplanRecord(parafoil=b, pass_index=pass_index, obstacles=obstacles, success=sol.success,
                               status=sol.status, iterations=iters, solve_time_s=time_s,
                               control_energy_before=prev.control_energy,
                               control_energy_after=current[b].control_energy, kept_previous=not sol.success,
                               shortfall_m=sol.separation_shortfall_m if sol.success else float("nan"))
            return rec, (sol.trajectory if sol.success else None), current[b].control_energy

        res = replan_passes(trajs, costs, self.settings, solve_one, t_start)
        elapsed = time.perf_counter() - t_begin - (self.setup_time_s - setup0)
        return ReplanResult(solutions=current, conflicts_before=res.conflicts_before,
                            conflicts_after=res.conflicts_after, replanned=res.replanned, records=res.records,
                            passes=res.passes, time_s=elapsed, setup_time_s=self.setup_time_s - setup0)

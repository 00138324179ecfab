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
import time
from dataclasses import dataclass

import numpy as np

from .conflicts import ConflictReport, detect_conflicts, min_distances_to
from .landing import LandingOCP, LandingSettings, LandingSolution

__all__ = ["ORDERS", "ReplanSettings", "ReplanRecord", "ReplanResult", "SequentialReplanner", "replan_order"]

#: Replanning orders: the paper's ascending control energy, and alternatives.
ORDERS = ("ascending", "descending", "id", "random")


@dataclass(frozen=True)
class ReplanSettings:
    """Settings of the sequential replanning.

    Attributes
    ----------
    d_s : float
        Safety distance, m.
    clock_dt : float
        Period of the dense absolute clock of the conflict checks, s.
    max_passes : int
        Bound on the replanning passes.
    order : str
        One of :data:`ORDERS`.
    seed : int
        Seed of the ``random`` order.
    relevance_radius_m : float
        Others farther than this from a parafoil's current trajectory at all common
        times are not frozen into its problem.
    skip_resolved : bool
        Skip a parafoil whose conflicts were removed by earlier replans in the pass.
    """

    d_s: float = 50.0
    clock_dt: float = 0.1
    max_passes: int = 3
    order: str = "ascending"
    seed: int = 0
    relevance_radius_m: float = 100.0
    skip_resolved: bool = True

    def __post_init__(self):
        if not self.d_s > 0:
            raise ValueError(f"ReplanSettings.d_s must be positive (m), got {self.d_s}")
        if not self.clock_dt > 0:
            raise ValueError(f"ReplanSettings.clock_dt must be positive (s), got {self.clock_dt}")
        if self.max_passes < 1:
            raise ValueError(f"ReplanSettings.max_passes must be at least 1, got {self.max_passes}")
        if self.order not in ORDERS:
            raise ValueError(f"ReplanSettings.order must be one of {', '.join(ORDERS)}; got {self.order!r}")
        if not self.relevance_radius_m > self.d_s:
            raise ValueError(f"ReplanSettings.relevance_radius_m ({self.relevance_radius_m} m) must exceed "
                             f"d_s ({self.d_s} m)")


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

    def to_dict(self) -> dict:
        return {"parafoil": self.parafoil + 1, "pass": self.pass_index + 1,
                "obstacles": [o + 1 for o in self.obstacles], "success": self.success, "status": self.status,
                "iterations": self.iterations, "solve_time_s": self.solve_time_s,
                "control_energy_before": self.control_energy_before,
                "control_energy_after": self.control_energy_after, "kept_previous": self.kept_previous,
                "skipped": self.skipped}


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


class SequentialReplanner:
    """The sequential replanning of eq. 22-25, with its collision-avoidance problems cached.

    One eq. 25 problem is built per obstacle count, on first use, and kept (building
    costs 0.1-1 s; dummy slots would cost every solve their inactive rows instead).

    Parameters
    ----------
    landing : LandingSettings, optional
    settings : ReplanSettings, optional
    """

    def __init__(self, landing: LandingSettings | None = None, settings: ReplanSettings | None = None):
        self.landing = landing or LandingSettings()
        self.settings = settings or ReplanSettings()
        self._ocps: dict[tuple[int, str], LandingOCP] = {}
        self.setup_time_s = 0.0

    def ocp(self, n_obstacles: int, form: str | None = None) -> LandingOCP:
        """The eq. 25 problem for ``n_obstacles`` frozen trajectories (constraint ``form``:
        the settings' by default)."""
        size = max(1, int(n_obstacles))
        form = form or self.landing.avoidance_form
        key = (size, form)
        if key not in self._ocps:
            t0 = time.perf_counter()
            settings = self.landing if form == self.landing.avoidance_form else \
                dataclasses.replace(self.landing, avoidance_form=form)
            ocp = LandingOCP(settings, n_obstacles=size)
            ocp.solver, ocp.warm_solver  # noqa: B018 - build both IPOPT instances now
            self._ocps[key] = ocp
            self.setup_time_s += time.perf_counter() - t0
        return self._ocps[key]

    def replan(self, solutions: list[LandingSolution], t_start: float | None = None) -> ReplanResult:
        """Detect conflicts among ``solutions`` and replan until clean or ``max_passes``.

        Parameters
        ----------
        solutions : list of LandingSolution
            Current reference of each parafoil (with its problem).
        t_start : float, optional
            Ignore conflicts before this absolute time (the present, in the closed loop).
        """
        s = self.settings
        t_begin = time.perf_counter()
        setup0 = self.setup_time_s
        current = list(solutions)
        trajs = [sol.trajectory for sol in current]
        rng = np.random.default_rng(s.seed)
        before = detect_conflicts(trajs, s.d_s, s.clock_dt, [c.control_energy for c in current], t_start)
        report = before
        records: list[ReplanRecord] = []
        replanned: list[int] = []
        passes = 0
        while not report.clean and passes < s.max_passes:
            order = replan_order(report.involved, [c.control_energy for c in current], s.order, rng)
            for b in order:
                dmin = min_distances_to(trajs, b, s.clock_dt)
                if s.skip_resolved and np.all(dmin >= s.d_s):
                    records.append(ReplanRecord(b, passes, [], True, "skipped: no conflict left", 0, 0.0,
                                                current[b].control_energy, current[b].control_energy, True, True))
                    continue
                obstacles = [int(j) for j in np.flatnonzero(dmin < s.relevance_radius_m)]
                rec = self._solve_one(b, passes, current, trajs, obstacles)
                records.append(rec)
                replanned.append(b)
            passes += 1
            report = detect_conflicts(trajs, s.d_s, s.clock_dt, [c.control_energy for c in current], t_start)
        elapsed = time.perf_counter() - t_begin - (self.setup_time_s - setup0)
        return ReplanResult(solutions=current, conflicts_before=before, conflicts_after=report, replanned=replanned,
                            records=records, passes=passes, time_s=elapsed,
                            setup_time_s=self.setup_time_s - setup0)

    def _solve_one(self, b, pass_index, current, trajs, obstacles) -> ReplanRecord:
        ocp = self.ocp(len(obstacles))
        prev = current[b]
        frozen = [trajs[j] for j in obstacles]
        sol = ocp.solve(prev.problem, warm=prev, psi_target=prev.psi_target, frozen=frozen, d_s=self.settings.d_s)
        time_s, iters = sol.solve_time, sol.iterations
        if not sol.success:
            # The half-space form can be infeasible where the ball is not (a parafoil
            # between two obstacles closer than 2 d_s); retry with eq. 24 as written, from
            # the primal point with IPOPT's default barrier start.
            other = "ball" if self.landing.avoidance_form == "halfspace" else self.landing.avoidance_form
            retry = self.ocp(len(obstacles), other).solve(prev.problem, warm=prev.w, psi_target=prev.psi_target,
                                                          frozen=frozen, d_s=self.settings.d_s)
            time_s += retry.solve_time
            iters += retry.iterations
            if retry.success:
                sol = retry
        kept = not sol.success
        if not kept:
            current[b] = sol
            trajs[b] = sol.trajectory
        return ReplanRecord(parafoil=b, pass_index=pass_index, obstacles=obstacles, success=sol.success,
                            status=sol.status, iterations=iters, solve_time_s=time_s,
                            control_energy_before=prev.control_energy,
                            control_energy_after=current[b].control_energy, kept_previous=kept)

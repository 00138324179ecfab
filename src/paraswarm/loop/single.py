"""One parafoil's closed loop: Algorithm 2 of the seed paper without coordination.

Every parafoil of the scenario prices the landing points and the points are allocated
(eq. 11-21), then only parafoil ``parafoil`` flies: the coordinated loop of
:mod:`paraswarm.loop.coordinated` with one vehicle in the air, so there is nothing to
coordinate and the run is Algorithm 2 alone (NMPC on the nominal model, eq. 27-31;
eq. 26 corrections; guidance re-plans from the measured state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..planning.trajectory import KinematicTrajectory
from ..sim.simulator import TruthSimulator
from ..settings import Settings
from .coordinated import fly

__all__ = ["SingleRun", "fly_single"]


@dataclass
class SingleRun:
    """Result of :func:`fly_single` (plain data)."""

    parafoil: int
    landing_point: np.ndarray
    touchdown: np.ndarray
    touchdown_time_s: float
    landing_error_m: float
    nmpc_times_s: list[float]
    correction_times_s: list[float]
    guidance_times_s: list[float]
    corrections: list[tuple[float, float, float]]  # (t, lambda_h, lambda_d)
    tracking: list[tuple[float, float, float]]     # (t, cross-track m, altitude m) errors to the reference
    wind_estimates: list[tuple[float, float, float, float]]  # (t, w_x, w_y, w_z) the NMPC's wind observer, m/s
    nmpc_failures: int
    late_solves: int
    guidance_failures: int
    sim: TruthSimulator
    references: list[tuple[float, str, KinematicTrajectory]]
    complete: bool = True


def fly_single(sc, parafoil: int, seed: int | None = None, settings: Settings | None = None,
               progress=None) -> SingleRun:
    """Fly parafoil ``parafoil`` (0-based) of scenario ``sc`` alone through the closed loop.

    ``settings`` is the settings tree (default: the defaults); ``progress(t, h,
    nmpc_solve_s)`` is called after each control period.
    """
    if not 0 <= parafoil < sc.n:
        raise ValueError(f"parafoil index {parafoil + 1} is outside 1..{sc.n}")
    cb = None
    if progress is not None:
        def cb(t, airborne, info):
            progress(t, info["altitude_m"].get(parafoil, sc.landing.altitude), info.get("nmpc_max_s", math.nan))
    run = fly(sc, seed, settings, only=(parafoil,), progress=cb)
    rep = run.reports[parafoil] if run.reports else None
    err = float(run.landing_error_m[0])
    return SingleRun(parafoil=parafoil, landing_point=run.assigned_points[0], touchdown=run.touchdown[0],
                     touchdown_time_s=float(run.touchdown_time_s[0]), landing_error_m=err,
                     nmpc_times_s=rep.nmpc_times_s if rep else [],
                     correction_times_s=rep.correction_times_s if rep else [],
                     guidance_times_s=rep.guidance_times_s if rep else [],
                     corrections=rep.corrections if rep else [], tracking=rep.tracking if rep else [],
                     wind_estimates=rep.wind_estimates if rep else [],
                     nmpc_failures=rep.nmpc_failures if rep else 0, late_solves=rep.late_solves if rep else 0,
                     guidance_failures=rep.guidance_failures if rep else 0, sim=run.sim,
                     references=rep.references if rep else [], complete=run.complete)

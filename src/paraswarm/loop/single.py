"""One parafoil's closed loop: Algorithm 2 of the seed paper without the coordinator.

Plan to the parafoil's assigned landing point (pricing and allocation over the whole
scenario, eq. 11-21), then fly the truth simulator (its own dispersed coefficients and
its own Dryden turbulence) under NMPC (eq. 27-31, nominal model, known wind only) at
``T_track``; every guidance period re-plan eq. 11 from the measured state with the
kinematic model corrected by eq. 26 (switchable), until touchdown.

Timing as in the paper: at ``t_n - T_track`` the state at ``t_n`` is predicted with the
nominal model and the command in force, the NMPC solves, and its first command is
applied at ``t_n``. A solve longer than ``T_track`` is counted as late; a failed solve
applies the shifted previous solution and is counted.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..control.correction import CorrectionSettings, correct_model
from ..control.nmpc import NMPCSettings, NMPCTracker
from ..models.kinematic import KinematicModel
from ..models.params import ParafoilParams
from ..models.sixdof import controls_sa_to_lr
from ..planning.landing import LandingOCP, LandingProblem, LandingSettings, LandingSolution
from ..planning.plan import plan_landing
from ..sim.simulator import TruthSimulator
from ..wind.field import WindField

__all__ = ["LoopSettings", "SingleRun", "fly_single"]


@dataclass(frozen=True)
class LoopSettings:
    """Settings of the closed loop.

    Attributes
    ----------
    guidance_period_s : float
        Re-planning period (1 / f_guide), s; ``None`` takes the scenario's.
    terminal_altitude_m, terminal_period_s : float
        Below this altitude the guidance re-plans every ``terminal_period_s`` instead
        (beyond the paper: the last seconds decide the landing error, and a 10 s old
        plan has absorbed up to 10 s of gusts).
    altitude_sync : bool
        Sample the reference for the NMPC at the times where its altitude equals the
        vehicle's (the kinematic altitude is linear in time, so the reference is as
        much a function of altitude): a gust that changes the sink rate then shifts
        the vehicle along its path instead of making it chase a clock (beyond the
        paper, which samples at ``t_n + l T``).
    range_reserve : float
        Fraction by which the guidance re-plans shorten the horizontal speed of the
        (corrected) kinematic model (beyond the paper). A plan that reaches the point
        exactly has no reserve, and a gust that costs range makes the point unreachable
        for good; a plan with a reserve turns it into path (S-turns) as the re-plans
        come, and the reserve shrinks with the remaining range. It tapers linearly from
        ``reserve_full_altitude_m`` to zero at ``terminal_altitude_m`` (a surplus left
        for the last seconds cannot be turned away at the planner's turn radius).
    correction : bool
        Apply eq. 26 before each re-plan.
    correction_start_s : float
        Measurements before this time (the release transient, where the vehicle settles
        into its glide in the wind) are not used by eq. 26.
    correction_gain : float
        Each window's estimate moves the correction in use by this fraction (1: the
        paper, each window alone; the default 0.1 is an exponential filter across
        windows with a ~100 s memory, against gusts correlated over ~30 s).
    correction_floor_m : float
        Below this altitude the last correction is kept: the final manoeuvres (turns
        flown partly with less brake, which sinks faster) are not the steady glide
        eq. 26 fits, and their windows mislead it.
    nmpc, moving_horizon, landing : settings of the layers.
    """

    guidance_period_s: float | None = None
    terminal_altitude_m: float = 150.0
    terminal_period_s: float = 2.0
    altitude_sync: bool = True
    range_reserve: float = 0.08
    reserve_full_altitude_m: float = 400.0
    correction: bool = True
    correction_start_s: float = 15.0
    correction_floor_m: float = 400.0
    correction_gain: float = 0.1
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)
    moving_horizon: CorrectionSettings = field(default_factory=CorrectionSettings)
    landing: LandingSettings = field(default_factory=LandingSettings)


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
    nmpc_failures: int
    late_solves: int
    guidance_failures: int
    sim: TruthSimulator
    references: list[tuple[float, LandingSolution]]
    complete: bool = True


def _reference(sol: LandingSolution, times) -> np.ndarray:
    """The reference at ``times``, continued past its touchdown along its final heading
    (eq. 10 with zero turn rate): a reference that stopped at the landing point would
    make the controller brake in the last seconds and float past the point."""
    tr = sol.trajectory
    times = np.atleast_1d(np.asarray(times, dtype=float))
    out = tr.state(times)
    late = times > tr.t_final
    if np.any(late):
        end = tr.state(tr.t_final)[0]
        model = sol.problem.model
        out[late] = [model.propagate(end, 0.0, dt) for dt in times[late] - tr.t_final]
    return out


def _kin_state(x) -> np.ndarray:
    return np.array([x[0], x[1], x[2], x[5]])


def fly_single(sc, parafoil: int, seed: int | None = None, settings: LoopSettings | None = None,
               progress=None) -> SingleRun:
    """Fly parafoil ``parafoil`` (0-based) of scenario ``sc`` alone through the closed loop."""
    settings = settings or LoopSettings()
    seed = sc.seed if seed is None else int(seed)
    if not 0 <= parafoil < sc.n:
        raise ValueError(f"parafoil index {parafoil + 1} is outside 1..{sc.n}")
    T = 1.0 / sc.rates.control_hz
    Tg = settings.guidance_period_s or 1.0 / sc.rates.guidance_hz
    x_all = sc.initial_states()
    km0 = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    ocp = LandingOCP(settings.landing)
    plan = plan_landing(x_all[:, [0, 1, 2, 5]], [km0] * sc.n, sc.landing.points_array(), center=sc.landing.center,
                        z_f=sc.landing.altitude, psi_f=sc.landing.heading, ocp=ocp)
    ref = plan.solutions[parafoil]
    point = sc.landing.points_array()[plan.assignment[parafoil]]
    params = sc.vehicle_params(seed)[parafoil]
    wind = WindField(sc.wind.speed, sc.wind.turbulence, 1, seed=seed, ids=[parafoil])
    sim = TruthSimulator([params], x_all[parafoil][None], wind, sc.sim_config())
    nmpc_settings = dataclasses.replace(settings.nmpc, trim_brake=sc.vehicle.trim_brake, period_s=T)
    nmpc = NMPCTracker(nmpc_settings, ParafoilParams(), wind=(sc.wind.speed, 0.0, 0.0))
    N = settings.nmpc.horizon
    u_sa = nmpc.control_reference([ref.trajectory.control(0.0)[0]])[0]
    meas = [_kin_state(sim.x[0])]
    model = km0
    out = SingleRun(parafoil=parafoil, landing_point=point, touchdown=np.full(2, np.nan), touchdown_time_s=math.nan,
                    landing_error_m=math.nan, nmpc_times_s=[], correction_times_s=[], guidance_times_s=[],
                    corrections=[], tracking=[], nmpc_failures=0, late_solves=0, guidance_failures=0, sim=sim,
                    references=[(0.0, ref)])
    try:
        _loop(sc, settings, sim, nmpc, ocp, km0, ref, point, meas, model, out, T, Tg, N, u_sa, progress)
    except KeyboardInterrupt:
        out.complete = False
    td = sim.touchdown_state[0]
    if np.all(np.isfinite(td)):
        out.touchdown = td[:2].copy()
        out.touchdown_time_s = float(sim.touchdown_time[0])
        out.landing_error_m = float(np.hypot(*(td[:2] - point)))
    return out


def _loop(sc, settings, sim, nmpc, ocp, km0, ref, point, meas, model, out, T, Tg, N, u_sa, progress) -> None:
    """Algorithm 2 for one parafoil until touchdown (fills ``out``)."""
    t, next_guidance = 0.0, Tg
    while sim.airborne[0]:
        x = sim.x[0].copy()
        z = _kin_state(x)
        rs = ref.trajectory.state(t)[0]
        cross = -(z[0] - rs[0]) * math.sin(rs[3]) + (z[1] - rs[1]) * math.cos(rs[3])
        out.tracking.append((t, float(cross), float(z[2] - rs[2])))
        if t >= next_guidance - 1e-9 and z[2] > sc.landing.altitude + 1.0:
            low = z[2] - sc.landing.altitude < settings.terminal_altitude_m
            next_guidance = t + (settings.terminal_period_s if low else Tg)
            usable = meas[int(math.ceil(settings.correction_start_s / T)):]
            frozen = z[2] - sc.landing.altitude < settings.correction_floor_m
            if settings.correction and len(usable) >= 3 and not frozen:
                window = np.array(usable[-(settings.moving_horizon.horizon + 1):])
                corr = correct_model(km0, window, T, settings.moving_horizon)
                out.correction_times_s.append(corr.solve_time_s)
                g = settings.correction_gain  # filter across windows (1 = each window alone)
                lam_h = model.lambda_h + g * (corr.lambda_h - model.lambda_h)
                lam_d = model.lambda_d + g * (corr.lambda_d - model.lambda_d)
                model = dataclasses.replace(corr.model, lambda_h=lam_h, lambda_d=lam_d)
                out.corrections.append((t, lam_h, lam_d))
            t0 = time.perf_counter()
            above = z[2] - sc.landing.altitude - settings.terminal_altitude_m
            taper = float(np.clip(above / max(settings.reserve_full_altitude_m - settings.terminal_altitude_m, 1e-9),
                                  0.0, 1.0))
            plan_model = dataclasses.replace(model, v_h=model.v_h * (1.0 - settings.range_reserve * taper))
            prob = LandingProblem(x0=tuple(z), model=plan_model, target=tuple(point), z_f=sc.landing.altitude,
                                  psi_f=sc.landing.heading, t0=t)
            branch = ref.psi_target + 2 * math.pi * round((z[3] - rs[3]) / (2 * math.pi))
            new = ocp.solve(prob, psi_target=branch)
            out.guidance_times_s.append(time.perf_counter() - t0)
            if new.success:
                ref = new
                out.references.append((t, ref))
            else:
                out.guidance_failures += 1
        # Predict x(t + T) under the command in force, solve for the command applied at t + T.
        x_pred = nmpc.predict(x, u_sa)
        t_ref = t + T
        if settings.altitude_sync:  # the reference time whose altitude is the predicted one
            h_ref = _reference(ref, t_ref)[0, 2]
            sink = ref.problem.model.v_d + ref.problem.model.lambda_d
            t_ref = float(max(t_ref + (h_ref - x_pred[2]) / sink, ref.trajectory.t0))
        times = t_ref + T * np.arange(1, N + 1)
        res = nmpc.solve(x_pred, _reference(ref, times), ref.trajectory.control(t_ref + T * np.arange(N)))
        out.nmpc_times_s.append(res.solve_time_s)
        out.late_solves += int(res.solve_time_s > T)
        out.nmpc_failures += int(not res.success)
        sim.advance(T, controls_sa_to_lr(u_sa)[None])
        u_sa = res.u[0]
        t += T
        if sim.airborne[0]:
            meas.append(_kin_state(sim.x[0]))
        if progress is not None:
            progress(t, float(sim.x[0, 2]), res.solve_time_s)

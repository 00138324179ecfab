"""Where the landing error is made: the last metres' gusts against the vehicle's authority.

Run: python bench/error_budget.py [--scenario paper] [--samples 2000] [--heights 30,50,100,150,200]
                                  [--seeds 20] [--calm 0,30,60,100,150,200] [--no-correction]
                                  [--coordinated 0]
                                  [--level light] [--set SECTION.FIELD=VALUE ...]

0. What eq. 26 can learn: the posterior standard deviation of the speed errors
   (lambda_h, lambda_d) after a whole flight's windows (one per guidance period from
   ``correction.start_s`` down to ``phases.correction_floor_m``, the vehicle sinking at
   the trim rate from the scenario's mean release altitude), against the prior the
   stated dispersion gives (``control.correction.SpeedFilter``). In its linear-Gaussian
   model (each window's estimate = model error + the window-mean Dryden gust as a
   Gauss-Markov process + misfit) this does not depend on the measured values: under
   that model it is what an estimator fed eq. 26's windows can know in that turbulence.
1. Open loop (the one 6-DOF model, nominal vehicle, the scenario's wind): the
   vehicle glides at the planning trim into the wind (the landing heading) and, at
   height H above the landing area, either holds the trim in turbulence that blows only
   below H (``--samples`` realisations: where the gusts of the last H metres move the
   touchdown, with nothing answering them), or, in the constant wind alone, applies
   one extreme command from H to the ground (full brake, brake off, full turn: how far
   the vehicle can still move its touchdown from there, the most any controller has).
   Printed per H: the time to go, the reach of each command (along the heading and
   across it, m), and the gusts' displacement of the touchdown (standard deviation
   along and across, mean and 95th percentile of its length, the fraction beyond 5 and
   10 m, and the chance that 60 landings, the paper's 10 runs of 6, all stay within
   10 m if nothing answered those gusts).
2. Closed loop (Algorithm 2, one parafoil alone, default settings, seeds 1..--seeds,
   seed k flies parafoil ((k - 1) mod 6) + 1 as ``bench/closed_loop.py``): the same flights
   with the turbulence switched off below H (``run.turbulence_band_m``): the
   landing error that the gusts met below H make in the loop (H = 0: the real flight).
3. With ``--coordinated N``: the scenario's coordinated loop over seeds 1..N, calm below H
   likewise (``--calm`` sets the heights of 2 and 3).

A gust met in the last seconds moves the touchdown by more than the controller can see
in time (a period of command latency, the roll lag of a turn) and more than the
remaining authority can take back; the two tables say from which height on.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from paraswarm.control.correction import SpeedFilter, speed_prior_std
from paraswarm.loop.coordinated import fly
from paraswarm.loop.single import fly_single
from paraswarm.models.kinematic import KinematicModel
from paraswarm.models.params import ParafoilParams
from paraswarm.models.trim import trim
from paraswarm.scenario import load_scenario
from paraswarm.sim.simulator import TruthSimulator
from paraswarm.wind.field import WindField

from settings_args import add_set_argument, settings_from_args

#: Extreme commands (delta_l, delta_r) held from H to the ground.
COMMANDS = (("full brake", (1.0, 1.0)), ("brake off", (0.0, 0.0)), ("full turn", (1.0, 0.0)))
SETTLE_M = 60.0  # the glide from H + SETTLE_M down to H settles the trim in the constant wind


def _touchdowns(sc, H: float, controls, level: str, seed: int):
    """Touchdown (x, y) of vehicles gliding at trim into the wind from H + SETTLE_M,
    switching to ``controls`` (n, 2) at H (at the first wind window ending at or below
    it, within 1 m), turbulence ``level`` below H only; and the time from H to vehicle
    0's touchdown (the first row of ``controls``), s."""
    n = len(controls)
    tr = trim(delta_s=sc.vehicle.trim_brake)
    x0 = np.tile(tr.state, (n, 1))
    x0[:, 0:2] = 0.0
    x0[:, 2] = sc.landing.altitude + H + SETTLE_M
    x0[:, 5] = sc.landing.heading
    wind = WindField(sc.wind.speed, level, n, seed=seed, turbulence_band_m=(0.0, H))
    sim = TruthSimulator([ParafoilParams()] * n, x0, wind, sc.sim_config())
    sim.set_controls(np.tile((sc.vehicle.trim_brake, sc.vehicle.trim_brake), (n, 1)))
    while sim.x[0, 2] - sc.landing.altitude > H:  # identical above H: all cross together
        sim.advance(sim.config.wind_dt)
    t_h = sim.t
    sim.run_open_loop(np.asarray(controls, dtype=float))
    return sim.touchdown_state[:, :2].copy(), float(sim.touchdown_time[0] - t_h)


def information(sc, level: str, tree) -> None:
    c, floor = tree.correction, tree.phases.correction_floor_m
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    Tg, T = 1.0 / sc.rates.guidance_hz, 1.0 / sc.rates.control_hz
    h0 = float(np.mean(sc.initial_states()[:, 2])) - sc.landing.altitude
    print(f"0. What eq. 26's windows can tell (one per {Tg:g} s from {c.start_s:g} s down to "
          f"{floor:g} m, from {h0:.0f} m): standard deviation of (lambda_h, lambda_d), m/s")
    print(f"  {'dispersion':>10} {'turbulence':>10} {'prior':>15} {'after the flight':>17} {'left':>15}")
    for disp in sorted({0.05, 0.15, float(sc.vehicle.aero_dispersion)}):
        for lev in ("none", level):
            prior = speed_prior_std(disp, sc.vehicle.trim_brake)
            f = SpeedFilter(prior, lev, math.hypot(km.v_h, km.v_d), c.horizon * T)
            t = Tg
            while h0 - km.v_d * t >= floor:
                if t >= c.start_s + 2 * T:  # as the agent: >= 3 usable measurements
                    f.update(t, h0 - km.v_d * t, 0.0, 0.0, window_s=min(t - c.start_s, c.horizon * T))
                t += Tg
            post = f.posterior_std
            print(f"  {disp:10.2f} {lev:>10} {prior[0]:7.3f},{prior[1]:6.3f} {post[0]:9.3f},{post[1]:6.3f} "
                  f"{post[0] / prior[0]:7.1%},{post[1] / prior[1]:6.1%}", flush=True)
    print()


def open_loop(sc, heights, samples: int, level: str) -> None:
    psi = sc.landing.heading
    e_along = np.array([math.cos(psi), math.sin(psi)])
    e_cross = np.array([-math.sin(psi), math.cos(psi)])
    print(f"1. Open loop: nominal vehicle, trim delta_s = {sc.vehicle.trim_brake:g} into the wind "
          f"({sc.wind.speed:g} m/s), heading {math.degrees(psi):.0f} deg; {level} turbulence below H only, "
          f"{samples} realisations")
    print("  H: height above the landing area, m; reach: the touchdown moved by one command held from H to the ground")
    print("  (along the heading / across it, m); gusts: the touchdown moved by the turbulence met below H at the trim")
    print(f"  {'H':>5} {'to go s':>7} {'brake+':>7} {'brake0':>7} {'turn along':>10} {'turn across':>11} | "
          f"{'sd along':>8} {'sd across':>9} {'mean':>6} {'p95':>6} {'>5 m':>6} {'>10 m':>6} {'P(60 in 10 m)':>13}")
    for H in heights:
        ctrl = [(sc.vehicle.trim_brake,) * 2] + [c for _, c in COMMANDS]
        det, t_go = _touchdowns(sc, H, ctrl, "none", 0)
        ref = det[0]
        reach = [((det[k] - ref) @ e_along, (det[k] - ref) @ e_cross) for k in range(1, len(ctrl))]
        gus, _ = _touchdowns(sc, H, [(sc.vehicle.trim_brake,) * 2] * samples, level, 1000 + int(H))
        d = gus - ref
        a, c = d @ e_along, d @ e_cross
        r = np.hypot(a, c)
        p10 = float(np.mean(r > 10.0))
        print(f"  {H:5.0f} {t_go:7.1f} {reach[0][0]:+7.1f} {reach[1][0]:+7.1f} {reach[2][0]:+10.1f} "
              f"{reach[2][1]:+11.1f} | "
              f"{a.std():8.1f} {c.std():9.1f} {r.mean():6.1f} {np.percentile(r, 95):6.1f} {np.mean(r > 5.0):6.3f} "
              f"{p10:6.3f} {(1.0 - p10) ** 60:13.3f}", flush=True)


def closed_loop(sc, calm, seeds: int, tree) -> None:
    correction = tree.correction.enabled
    print(f"\n2. Closed loop: one parafoil alone, default settings{'' if correction else ' without correction'}, "
          f"{seeds} seeds, {sc.wind.turbulence} turbulence only above H (calm below)")
    print(f"  {'calm below H m':>14} {'mean err':>8} {'max err':>8} {'> 10 m':>6}  errors (m)")
    for H in calm:
        errs = []
        for seed in range(1, seeds + 1):
            r = fly_single(sc, (seed - 1) % 6, seed, tree.replace(run={"turbulence_band_m": (H, float("inf"))}))
            errs.append(r.landing_error_m)
        e = np.array(errs)
        print(f"  {H:14.0f} {e.mean():8.2f} {e.max():8.2f} {int(np.sum(e > 10.0)):6d}  {np.round(e, 1).tolist()}",
              flush=True)


def coordinated(sc, calm, seeds: int, tree) -> None:
    print(f"\n3. Coordinated loop: {sc.name}, default settings, seeds 1..{seeds}, {sc.wind.turbulence} "
          "turbulence only above H: per-seed max landing error, m")
    for H in calm:
        worst, errs = [], []
        for seed in range(1, seeds + 1):
            r = fly(sc, seed, tree.replace(run={"turbulence_band_m": (H, float("inf"))}))
            worst.append(float(r.landing_error_m.max()))
            errs += r.landing_error_m.tolist()
        print(f"  calm below {H:5.0f} m: mean of {len(errs)} landings {np.mean(errs):6.2f}, per-seed max mean "
              f"{np.mean(worst):6.2f}, worst {max(worst):6.2f}, landings > 10 m {int(np.sum(np.array(errs) > 10))}; "
              f"per seed {np.round(worst, 1).tolist()}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=2000, help="turbulence realisations per height (open loop)")
    ap.add_argument("--heights", default="30,50,100,150,200", help="heights H of the open-loop table, m")
    ap.add_argument("--seeds", type=int, default=20, help="closed-loop seeds (0: skip the closed loop)")
    ap.add_argument("--calm", default="0,30,60,100,150,200", help="heights H below which the closed loop is calm, m")
    ap.add_argument("--no-correction", action="store_true", help="the closed loop of part 2 without eq. 26")
    ap.add_argument("--coordinated", type=int, default=0,
                    help="also fly the scenario's coordinated loop over this many seeds with calm air below H (0: skip)")
    ap.add_argument("--level", default=None, help="turbulence level (default: the scenario's)")
    ap.add_argument("--scenario", default="paper", help="built-in name or scenario file (its wind, vehicles, release)")
    add_set_argument(ap)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    tree = settings_from_args(args, sc.settings)
    level = args.level or str(sc.wind.turbulence)
    if args.level:
        sc = dataclasses.replace(sc, wind=dataclasses.replace(sc.wind, turbulence=level))
    information(sc, level, tree)
    open_loop(sc, [float(h) for h in args.heights.split(",")], args.samples, level)
    calm = [float(h) for h in args.calm.split(",")]
    if args.seeds > 0:
        closed_loop(sc, calm, args.seeds, tree.replace(correction={"enabled": False}) if args.no_correction else tree)
    if args.coordinated > 0:
        coordinated(sc, calm, args.coordinated, tree)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"(total {time.perf_counter() - t0:.0f} s)")

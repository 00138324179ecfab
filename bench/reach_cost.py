"""What eq. 11's reach rows cost a solve: the reference solve to the area centre and its
sensitivity pricing, for each parafoil of a scenario, with and without the rows.

Run: python bench/reach_cost.py [--scenario campaigns/days/windy.toml] [--repeat 5] [--k 2] [--weight 0.03]

For every parafoil of the scenario at release: ``solve_best_branch`` to the landing area's
centre (three cold solves, one per heading branch) and ``price_points`` of the scenario's
landing points from it, in the scenario's wind at its turbulence level, once with the
paper's eq. 11 and once with reach rows of margin ``k`` (``guidance.reach_margin_sigma``).
Prints per parafoil the IPOPT iterations of the kept branch, the largest reach shortfall,
and the medians over ``--repeat`` repetitions of the wall times; then the ratios of the
totals (rows / paper) in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="campaigns/days/windy.toml")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--k", type=float, default=2.0)
    ap.add_argument("--weight", type=float, default=0.03)
    args = ap.parse_args()

    from paraswarm.coordination.guidance import reach_margin
    from paraswarm.models import KinematicModel
    from paraswarm.planning.landing import LandingOCP, LandingProblem, LandingSettings
    from paraswarm.planning.pricing import price_points
    from paraswarm.scenario import load_scenario
    from paraswarm.settings import Settings

    sc = load_scenario(args.scenario)
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake)
    tree = Settings().replace(guidance={"reach_margin_sigma": args.k})
    level = sc.wind.turbulence
    centre = tuple(float(v) for v in sc.landing.center)
    points = sc.landing.points_array()
    ocps = {"paper": LandingOCP(), "rows": LandingOCP(LandingSettings(reach_weight=args.weight))}
    totals = {name: {"solve": 0.0, "price": 0.0, "iterations": 0} for name in ocps}
    print(f"{args.scenario}: {len(sc.initial_states())} parafoils, wind {sc.wind.speed} m/s, {level} turbulence, "
          f"k = {args.k}, weight {args.weight} per m; medians of {args.repeat}")
    print(f"{'id':>3} {'variant':>7} {'iter':>5} {'shortfall m':>12} {'solve ms':>9} {'price ms':>9}")
    for i, x in enumerate(sc.initial_states(), start=1):
        base = LandingProblem(x0=(x[0], x[1], x[2], x[5]), model=km, target=centre,
                              z_f=sc.landing.altitude, psi_f=sc.landing.heading)
        for name, ocp in ocps.items():
            prob = base
            if len(ocp.reach_nodes):
                prob = base.with_reach(lambda h: reach_margin(h, km.v_d, level, tree))
            solve_t, price_t = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                sol = ocp.solve_best_branch(prob)
                solve_t.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                price_points(ocp, sol, points)
                price_t.append(time.perf_counter() - t0)
            s, p = statistics.median(solve_t), statistics.median(price_t)
            totals[name]["solve"] += s
            totals[name]["price"] += p
            totals[name]["iterations"] += sol.iterations
            print(f"{i:>3} {name:>7} {sol.iterations:>5} {sol.reach_shortfall_m:>12.2f} {1e3 * s:>9.1f} {1e3 * p:>9.1f}")
    a, b = totals["paper"], totals["rows"]
    print(f"totals: paper solve {a['solve']:.3f} s, price {a['price']:.3f} s, {a['iterations']} iterations; "
          f"rows solve {b['solve']:.3f} s, price {b['price']:.3f} s, {b['iterations']} iterations")
    print(f"ratio rows / paper: solve {b['solve'] / a['solve']:.2f}x, price {b['price'] / a['price']:.2f}x, "
          f"iterations {b['iterations'] / max(a['iterations'], 1):.2f}x")


if __name__ == "__main__":
    main()

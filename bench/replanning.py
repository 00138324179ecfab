"""Collision-free coordination benchmarks (eq. 22-25 against eq. 8).

Run: python bench/replanning.py [--sizes 6,12,24,48] [--centralized-max-time 60]
Prints, for the paper scenario and generated mass drops of N parafoils: conflicts
before, sequential replanning time (setup excluded and printed apart), passes, failed
sub-problems, conflicts left, minimum separation on the 0.1 s clock and total control
energy; the centralized solve (paired by index as in the paper, and on the common
clock) where it finishes within its time cap, with the speed-up ratio measured in the
same process; and the four replanning orders on the paper scenario (Table 3 and the
order comparison of the issue).
"""

from __future__ import annotations

import argparse
import time

from paraswarm.planning.centralized import plan_centralized
from paraswarm.planning.landing import LandingSettings
from paraswarm.loop.coordinated import plan_initial
from paraswarm.planning.replanning import ORDERS, ReplanSettings, SequentialReplanner
from paraswarm.scenario import load_scenario
from paraswarm.scenario.generator import generate_mass_drop


def _plan(sc):
    """Every parafoil's solve to its assigned point at t0, before any replanning."""
    return plan_initial(sc, sc.settings.replace(run={"replanning": False}))[0].final_solutions


def _sequential(plan, d_s, order="ascending", landing=None):
    rp = SequentialReplanner(landing, ReplanSettings(d_s=d_s, order=order, buffer_m=0.0, request_margin_m=0.0))  # the paper's planning
    rp.replan(plan)  # builds the problems it needs (setup), then the measured run
    return rp.replan(plan), rp.setup_time_s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="6,12,24,48")
    ap.add_argument("--centralized-max-time", type=float, default=60.0)
    ap.add_argument("--centralized-up-to", type=int, default=12)
    args = ap.parse_args()
    cases = [("paper", load_scenario("paper"))]
    cases += [(f"massdrop N={n}", generate_mass_drop(int(n), seed=1, area_radius_m=400.0))
              for n in args.sizes.split(",")]
    print(f"{'scenario':<16} {'method':<20} {'time s':>8} {'passes':>6} {'fail':>4} {'conf0':>5} {'conf':>4} "
          f"{'min sep m':>9} {'energy':>8} {'ratio':>7}")
    for name, sc in cases:
        plan = _plan(sc)
        d_s = sc.landing.safety_distance
        res, setup = _sequential(plan, d_s)
        n0 = len(res.conflicts_before.conflicts)
        print(f"{name:<16} {'sequential':<20} {res.time_s:8.3f} {res.passes:6d} {len(res.failures):4d} {n0:5d} "
              f"{len(res.conflicts_after.conflicts):4d} {res.conflicts_after.min_separation_m:9.2f} "
              f"{res.total_control_energy:8.4f} {'':>7}   (setup {setup:.1f} s, "
              f"{len([r for r in res.records if not r.skipped])} sub-problems, "
              f"{res.time_s / max(1, n0) * 1e3:.0f} ms per initial conflict)", flush=True)
        if sc.n <= args.centralized_up_to:
            for aligned in (False, True):
                c = plan_centralized(plan, d_s, aligned=aligned, max_time_s=args.centralized_max_time)
                label = "centralized-aligned" if aligned else "centralized (paper)"
                status = "" if c.success else f"  [{c.status}]"
                print(f"{name:<16} {label:<20} {c.time_s:8.3f} {'':>6} {'':>4} {n0:5d} {len(c.conflicts.conflicts):4d} "
                      f"{c.conflicts.min_separation_m:9.2f} {c.total_control_energy:8.4f} "
                      f"{c.time_s / max(res.time_s, 1e-9):6.1f}x   (build {c.build_time_s:.1f} s){status}", flush=True)
    print("\norders on the paper scenario (sequential, half-space form) and the ball form of eq. 24:")
    plan = _plan(load_scenario("paper"))
    for order in ORDERS:
        res, _ = _sequential(plan, 50.0, order)
        print(f"  {order:<11} time {res.time_s * 1e3:7.1f} ms  passes {res.passes}  clean {res.clean}  "
              f"min sep {res.conflicts_after.min_separation_m:6.2f} m  energy {res.total_control_energy:.4f}")
    res, _ = _sequential(plan, 50.0, landing=LandingSettings(avoidance_form="ball"))
    print(f"  ball form   time {res.time_s * 1e3:7.1f} ms  passes {res.passes}  clean {res.clean}  "
          f"min sep {res.conflicts_after.min_separation_m:6.2f} m  energy {res.total_control_energy:.4f}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"(total {time.perf_counter() - t0:.0f} s)")

"""Where a closed-loop run's wall time goes, per seed (the real-time factor's budget).

Run: python bench/time_budget.py [--seeds 10] [--first 1] [--scenario paper] [--set SECTION.FIELD=VALUE ...]

Flies each seed once in this process (after one warm-up flight, so that the one-time
builds and C compilation are not counted) and prints, from the agents' own records:
the wall time, the flight time and the real-time factor; the eq. 25 sub-problems
(count, total and mean solve time) and the proximity-triggered rounds that caused
many of them; the guidance re-plans (eq. 11), the NMPC solves (eq. 31) and the
corrections (eq. 26), each as count and total seconds; and the rest (truth simulator,
detection, coordination, bookkeeping) as wall time minus those.
"""

from __future__ import annotations

import argparse
import time

from paraswarm.loop.coordinated import fly
from paraswarm.scenario import load_scenario

from settings_args import add_set_argument, settings_from_args


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--scenario", default="paper")
    add_set_argument(ap)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    settings = settings_from_args(args, sc.settings)
    t0 = time.perf_counter()
    fly(sc, args.first, settings)  # warm-up: builds and compilation
    print(f"{sc.name}: warm-up flight {time.perf_counter() - t0:.1f} s (builds, compilation)")
    print(f"{'seed':>4} {'wall s':>7} {'flight s':>8} {'RTF':>5} | {'eq25 n':>6} {'eq25 s':>6} {'ms/solve':>8} "
          f"{'prox':>4} | {'eq11 n':>6} {'eq11 s':>6} | {'nmpc n':>6} {'nmpc s':>6} | {'corr s':>6} | "
          f"{'rest s':>6}")
    for seed in range(args.first, args.first + args.seeds):
        r = fly(sc, seed, settings)
        flight = float(max(r.sim.touchdown_time))
        reps = r.reports
        rep_t = [x for a in reps for x in a.replan_times_s]
        gui_t = [x for a in reps for x in a.guidance_times_s]
        nm_t = [x for a in reps for x in a.nmpc_times_s]
        co_t = [x for a in reps for x in a.correction_times_s]
        prox = sum(1 for e in r.events if e.get("type") == "proximity")
        solved = sum(rep_t) + sum(gui_t) + sum(nm_t) + sum(co_t)
        print(f"{seed:4d} {r.wall_time_s:7.2f} {flight:8.1f} {flight / r.wall_time_s:5.1f} | {len(rep_t):6d} "
              f"{sum(rep_t):6.2f} {1e3 * sum(rep_t) / max(len(rep_t), 1):8.1f} {prox:4d} | {len(gui_t):6d} "
              f"{sum(gui_t):6.2f} | {len(nm_t):6d} {sum(nm_t):6.2f} | {sum(co_t):6.3f} | "
              f"{r.wall_time_s - solved:6.2f}", flush=True)


if __name__ == "__main__":
    main()

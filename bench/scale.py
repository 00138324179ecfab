"""How the plan at t0 and the closed loop scale with the number of parafoils.

Run: python bench/scale.py [--sizes 6,12,24,48,100] [--jobs 1,2] [--repeat 1] [--fly-seconds 60]
[--layout stick] [--seed 3] [--set SECTION.FIELD=VALUE ...]

For each size N a generated mass drop (``paraswarm scenario generate --n N --seed S
--layout L``, landing area widened to fit the points) is planned (``paraswarm plan``'s
pipeline) and flown for ``--fly-seconds`` of simulated time (0: no flight) with each
``--jobs`` value, each configuration in a fresh subprocess (its own peak memory). Prints
per configuration: the plan's wall time and its stages (cost rows, allocation,
assigned trajectories, replanning, escalation), the conflicts left at ``d_s`` and the
escalation steps adopted, the closed loop's real-time factor over the flown seconds
(simulated time / wall time of the loop after the plan), and the peak resident memory
of the process and of its agent workers. With ``--repeat`` > 1 the medians.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _scenario(n: int, seed: int, layout: str):
    from paraswarm.scenario.generator import generate_mass_drop

    radius = max(300.0, 80.0 * (math.sqrt(n) + 2))
    return generate_mass_drop(n, seed, layout=layout, area_radius_m=radius)


def one(n: int, seed: int, layout: str, jobs: int, fly_s: float, assignments: list[str]) -> dict:
    """One configuration, in this process: the plan, then ``fly_s`` s of the loop."""
    from paraswarm.loop.coordinated import fly, plan_initial
    from paraswarm.planning.conflicts import detect_conflicts

    sc = _scenario(n, seed, layout)
    tree = sc.settings.with_assignments([*assignments, f"run.jobs={jobs}", "run.verify_pricing=false",
                                         "run.compare_centralized=false"])
    t0 = time.perf_counter()
    plan, _ = plan_initial(sc, tree)
    plan_s = time.perf_counter() - t0
    left = detect_conflicts(plan.final, sc.landing.safety_distance, tree.replan.clock_dt)
    out = {"n": n, "jobs": jobs, "plan_s": plan_s, "stages_s": dict(plan.timing_s),
           "pairs_within_ds": len(left.conflicts), "min_separation_m": left.min_separation_m,
           "escalation": plan.steps_needed}
    if fly_s > 0:
        marks = {}

        def progress(t, airborne, info):
            if "t_first" not in marks:
                marks["t_first"], marks["wall_first"] = t, time.perf_counter()
            marks["t"], marks["wall"] = t, time.perf_counter()
            if t >= fly_s:
                raise KeyboardInterrupt

        res = fly(sc, sc.seed, tree, progress=progress)
        span = marks.get("t", 0.0) - marks.get("t_first", 0.0)
        wall = marks.get("wall", 0.0) - marks.get("wall_first", 0.0)
        out.update(flown_s=span, loop_wall_s=wall, real_time_factor=span / wall if wall > 0 else float("nan"),
                   workers=res.workers)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["workers_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="6,12,24,48,100")
    ap.add_argument("--jobs", default="1,2")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--fly-seconds", type=float, default=60.0)
    ap.add_argument("--layout", default="stick")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--set", dest="assignments", action="append", default=[])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        n, jobs = (int(v) for v in args.child.split(":"))
        print(json.dumps(one(n, args.seed, args.layout, jobs, args.fly_seconds, args.assignments)))
        return
    print(f"generated drops, layout {args.layout}, seed {args.seed}; plan, then {args.fly_seconds:g} s of the loop")
    print(f"{'N':>4} {'jobs':>4} {'plan s':>7} {'rows':>6} {'traj':>6} {'replan':>7} {'escal':>6} {'<d_s':>4} "
          f"{'min sep':>7} {'steps':<18} {'RTF':>6} {'RSS MB':>7} {'wkr MB':>7}")
    for n in (int(v) for v in args.sizes.split(",")):
        for jobs in (int(v) for v in args.jobs.split(",")):
            runs = []
            for _ in range(args.repeat):
                cmd = [sys.executable, str(Path(__file__)), "--child", f"{n}:{jobs}", "--seed", str(args.seed),
                       "--layout", args.layout, "--fly-seconds", str(args.fly_seconds)]
                for a in args.assignments:
                    cmd += ["--set", a]
                p = subprocess.run(cmd, capture_output=True, text=True)
                if p.returncode != 0:
                    print(f"{n:>4} {jobs:>4} failed: {p.stderr.strip().splitlines()[-1] if p.stderr else p.returncode}")
                    break
                runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
            if not runs:
                continue
            med = lambda f: statistics.median(f(r) for r in runs)
            st = lambda k: med(lambda r: r["stages_s"].get(k, 0.0))
            rtf = med(lambda r: r.get("real_time_factor", float("nan")))
            print(f"{n:>4} {jobs:>4} {med(lambda r: r['plan_s']):>7.2f} {st('cost_rows_wall'):>6.2f} "
                  f"{st('trajectories_wall'):>6.2f} {st('replanning'):>7.2f} {st('escalation'):>6.2f} "
                  f"{runs[-1]['pairs_within_ds']:>4} {runs[-1]['min_separation_m']:>7.1f} "
                  f"{','.join(runs[-1]['escalation']) or '-':<18} {rtf:>6.2f} {med(lambda r: r['peak_rss_mb']):>7.0f} "
                  f"{med(lambda r: r['workers_peak_rss_mb']):>7.0f}", flush=True)


if __name__ == "__main__":
    main()

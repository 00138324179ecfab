"""The paper's closed-loop experiment over several seeds (Section IV; docs/reproduction.md).

Run: python bench/paper.py [--seeds 10] [--first 1] [--scenario paper] [--set SECTION.FIELD=VALUE ...]
Flies the coordinated loop (pricing, allocation, sequential replanning, guidance with
model correction, NMPC) once per seed with the scenario's settings and the ``--set``
changes (``paraswarm settings`` lists them; e.g. ``--set run.replanning=false``), and
prints per seed and over the seeds: max and mean landing error, max distance to the
centre, minimum flight separation and pairs within d_s, solver failures, late solves,
the solve-time maxima and the real-time factor (flight time / wall time of the run in
this process).
"""

from __future__ import annotations

import argparse

import numpy as np

from paraswarm.loop.coordinated import fly
from paraswarm.report.run import run_summary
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
    st = settings_from_args(args, sc.settings)
    print(f"{sc.name}: {sc.n} parafoils, turbulence {sc.wind.turbulence}, dispersion {sc.vehicle.aero_dispersion}, "
          f"settings changed: {', '.join(args.assignments) or 'none'}")
    print(f"{'seed':>4} {'max err':>8} {'mean err':>8} {'max ctr':>8} {'min sep':>8} {'viol':>4} {'fail':>4} "
          f"{'late':>4} {'guid max':>8} {'repl max':>8} {'nmpc med':>8} {'nmpc max':>8} {'corr max':>8} {'RTF':>6}")
    keys = []
    for seed in range(args.first, args.first + args.seeds):
        r = fly(sc, seed, st)
        s = run_summary(r, sc)
        ts = s["timing_s"]
        keys.append(s)
        print(f"{seed:4d} {s['max_landing_error_m']:8.2f} {s['mean_landing_error_m']:8.2f} "
              f"{s['max_distance_to_center_m']:8.2f} {s['min_separation_m']:8.2f} {len(s['separation_violations']):4d} "
              f"{s['solver_failures']:4d} {s['late_solves']:4d} {ts['guidance_max']:8.3f} {ts['replanning_max']:8.3f} "
              f"{ts['nmpc_median'] * 1e3:7.2f}m {ts['nmpc_max'] * 1e3:7.2f}m {ts['correction_max'] * 1e3:7.2f}m "
              f"{s['real_time_factor']:6.1f}", flush=True)
    col = lambda k: np.array([s[k] for s in keys], dtype=float)  # noqa: E731
    tcol = lambda k: np.array([s["timing_s"][k] for s in keys], dtype=float)  # noqa: E731
    print(f"over {len(keys)} seeds: max landing error mean {col('max_landing_error_m').mean():.2f} / worst "
          f"{col('max_landing_error_m').max():.2f} m; mean landing error {col('mean_landing_error_m').mean():.2f} m; "
          f"max distance to centre worst {col('max_distance_to_center_m').max():.2f} m; min separation mean "
          f"{col('min_separation_m').mean():.2f} / worst {col('min_separation_m').min():.2f} m; "
          f"runs with a violation {sum(bool(s['separation_violations']) for s in keys)}; "
          f"solver failures {int(col('solver_failures').sum())}; guidance max {tcol('guidance_max').max():.3f} s; "
          f"replanning max {tcol('replanning_max').max():.3f} s; NMPC max {tcol('nmpc_max').max() * 1e3:.1f} ms; "
          f"correction max {tcol('correction_max').max() * 1e3:.2f} ms; real-time factor min "
          f"{col('real_time_factor').min():.1f} / mean {col('real_time_factor').mean():.1f}")


if __name__ == "__main__":
    main()

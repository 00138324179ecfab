"""The paper's closed-loop experiment over several seeds (Section IV; docs/reproduction.md).

Run: python bench/paper.py [--seeds 10] [--first 1] [--jobs 1] [--no-replan] [--no-correction] [--no-nmpc-separation]
     [--noise-aware-correction] [--terminal-turn-factor F] [--buffer-weight W] [--buffer-slack row|obstacle]
     [--proximity-rule distance|plan] [--wind-observer S] [--wind-observer-ceiling M]
     [--wind-observer-axes 2|3] [--wind-observer-hold] [--planning-wind-ceiling M]
     [--scenario paper]
Flies the coordinated loop (pricing, allocation, sequential replanning, guidance with
model correction, NMPC) once per seed and prints per seed and over the seeds: max and
mean landing error, max distance to the centre, minimum flight separation and pairs
within d_s, solver failures, late solves, the solve-time maxima and the real-time
factor (flight time / wall time of the run in this process).
"""

from __future__ import annotations

import argparse

import numpy as np

from paraswarm.coordination.agent import AgentSettings
from paraswarm.loop.coordinated import PROXIMITY_RULES, RunSettings, fly
from paraswarm.planning.landing import LandingSettings
from paraswarm.report.run import run_summary
from paraswarm.scenario import load_scenario

from observer_options import add_wind_observer_args, wind_observer_settings


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--no-replan", action="store_true")
    ap.add_argument("--no-correction", action="store_true")
    ap.add_argument("--no-nmpc-separation", action="store_true", help="the NMPC ignores the neighbours")
    ap.add_argument("--range-reserve", type=float, default=None, help="AgentSettings.range_reserve")
    ap.add_argument("--noise-aware-correction", action="store_true",
                    help="combine eq. 26's windows by the noise-aware filter (AgentSettings.correction_gain=None)")
    ap.add_argument("--terminal-turn-factor", type=float, default=None, help="AgentSettings.terminal_turn_factor")
    ap.add_argument("--buffer", type=float, default=None, help="planning buffer over d_s, m")
    ap.add_argument("--buffer-weight", type=float, default=None, help="LandingSettings.avoidance_buffer_weight, 1/m")
    ap.add_argument("--buffer-slack", choices=("row", "obstacle"), default=None,
                    help="LandingSettings.avoidance_buffer_slack")
    ap.add_argument("--proximity", type=float, default=None, help="proximity look-ahead, s (0: off)")
    ap.add_argument("--cooldown", type=float, default=None, help="least time between proximity re-plans, s")
    ap.add_argument("--proximity-rule", choices=PROXIMITY_RULES, default=None, help="RunSettings.proximity_rule")
    ap.add_argument("--proximity-distance", type=float, default=None,
                    help="RunSettings.proximity_distance_m (default d_s + buffer)")
    add_wind_observer_args(ap)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    agent_kw = {"correction": not args.no_correction}
    landing_kw = {name: value for name, value in (("avoidance_buffer_weight", args.buffer_weight),
                                                  ("avoidance_buffer_slack", args.buffer_slack)) if value is not None}
    if landing_kw:
        agent_kw["landing"] = LandingSettings(**landing_kw)
    agent_kw.update(wind_observer_settings(args))
    if args.noise_aware_correction:
        agent_kw["correction_gain"] = None
    if args.range_reserve is not None:
        agent_kw["range_reserve"] = args.range_reserve
    if args.terminal_turn_factor is not None:
        agent_kw["terminal_turn_factor"] = args.terminal_turn_factor
    run_kw = {name: value for name, value in (("separation_buffer_m", args.buffer),
                                              ("proximity_cooldown_s", args.cooldown),
                                              ("proximity_horizon_s", args.proximity),
                                              ("proximity_distance_m", args.proximity_distance),
                                              ("proximity_rule", args.proximity_rule)) if value is not None}
    if args.no_nmpc_separation:
        run_kw["neighbour_radius_m"] = 0.0
    st = RunSettings(agent=AgentSettings(**agent_kw), replanning=not args.no_replan, jobs=args.jobs, **run_kw)
    print(f"{sc.name}: {sc.n} parafoils, turbulence {sc.wind.turbulence}, dispersion {sc.vehicle.aero_dispersion}, "
          f"replanning {st.replanning}, correction {st.agent.correction}, buffer {st.separation_buffer_m} m, "
          f"proximity {st.proximity_horizon_s} s, NMPC separation {st.neighbour_radius_m > 0}, "
          f"jobs {st.jobs}")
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

"""Paired comparison of a campaign's variants, seed by seed.

Run: python bench/paired.py CAMPAIGN_DIR [CAMPAIGN_DIR ...] [--base proposed] [--seeds 17-40] [--common]
     [--pool-scenarios]

Reads the campaigns' Parquet parts (runs/, landings/; several directories: their
variants side by side, e.g. two campaigns flown at once) and prints per variant: runs,
runs with a pair within d_s (with the Wilson 95 % interval), t0 plans with a pair
within d_s, the landing-error statistics (CEP50, CEP90, P99, max); then, against
``--base``, per seed paired differences of the mean and the max landing error (mean
and a 95 % bootstrap interval), the discordant unsafe runs (only base unsafe / only
the variant unsafe), and the differences of the landings' CEP50, P90 and P99 with a
95 % interval from resampling seeds. ``--seeds A-B`` restricts to those seeds;
``--common`` to the seeds every variant has flown (campaigns still under way);
``--pool-scenarios`` pairs across scenarios (one drop whose variants are scenario files,
e.g. its releases placed otherwise). With the
separation assurance's columns, the runs with advisories and the least distance under one.

The statistics are :mod:`paraswarm.campaign.stats`' (the Wilson interval, the
percentiles, the bootstrap intervals), their resamples drawn from one generator seeded
once (0), in the order the lines print.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from paraswarm.campaign.stats import (bootstrap_mean_interval, paired_percentile_difference, radial_percentiles,
                                      wilson_interval)

#: Bootstrap resamples of a paired mean difference (the landings' percentile differences
#: take paired_percentile_difference's default).
MEAN_RESAMPLES = 10000


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("campaign", type=Path, nargs="+")
    ap.add_argument("--base", default="proposed")
    ap.add_argument("--seeds", default=None)
    ap.add_argument("--common", action="store_true")
    ap.add_argument("--pool-scenarios", action="store_true",
                    help="pair across scenarios: one drop whose variants are different scenario files")
    args = ap.parse_args()
    runs = pd.concat([pd.read_parquet(p) for c in args.campaign for p in sorted((c / "runs").glob("*.parquet"))])
    lands = pd.concat([pd.read_parquet(p) for c in args.campaign
                       for p in sorted((c / "landings").glob("*.parquet"))])
    if args.pool_scenarios:
        label = " / ".join(sorted(set(runs.scenario)))
        runs, lands = runs.assign(scenario=label), lands.assign(scenario=label)
    if args.seeds:
        lo, hi = (int(v) for v in args.seeds.split("-"))
        runs, lands = runs[runs.seed.between(lo, hi)], lands[lands.seed.between(lo, hi)]
    if args.common:
        keep = set.intersection(*(set(g.seed) for _, g in runs[runs.status == "ok"].groupby("variant")))
        runs, lands = runs[runs.seed.isin(keep)], lands[lands.seed.isin(keep)]
    rng = np.random.default_rng(0)
    print(f"{', '.join(c.name for c in args.campaign)}: seeds {runs.seed.min()}-{runs.seed.max()} "
          f"({runs.seed.nunique()} seeds)")
    print(f"{'scenario':<22} {'variant':<14} {'runs':>4} {'unsafe':>6} {'95% CI':>15} {'plan<d_s':>8} "
          f"{'CEP50':>6} {'CEP90':>6} {'P99':>6} {'max':>6} {'min sep':>7}")
    for (scn, var), g in runs.groupby(["scenario", "variant"]):
        ok = g[g.status == "ok"]
        k = int((ok.separation_violations > 0).sum())
        lo, hi = wilson_interval(k, len(ok))
        e = lands[(lands.scenario == scn) & (lands.variant == var)].landing_error_m.to_numpy()
        q = radial_percentiles(e)
        plan = int((ok.plan_pairs_within_ds > 0).sum()) if "plan_pairs_within_ds" in ok else -1
        print(f"{scn:<22} {var:<14} {len(ok):>4} {k:>6} [{100 * lo:5.1f},{100 * hi:5.1f}]% {plan:>8} "
              f"{q[0]:>6.1f} {q[1]:>6.1f} {q[2]:>6.1f} {e.max() if e.size else math.nan:>6.1f} "
              f"{ok.min_separation_m.min():>7.1f}")
    if "separation_violations_healthy" in runs and (runs.noncooperative.fillna("") != "").any() | \
            (runs.separation_violations_healthy != runs.separation_violations).any():
        print(f"\n{'scenario':<22} {'variant':<14} among pairs with a healthy vehicle: runs within d_s, closest, "
              f"healthy vehicles' worst landing; non-cooperative declared")
        for (scn, var), g in runs[runs.status == "ok"].groupby(["scenario", "variant"]):
            k = int((g.separation_violations_healthy > 0).sum())
            lo, hi = wilson_interval(k, len(g))
            nc = int((g.noncooperative.fillna("") != "").sum())
            print(f"{scn:<22} {var:<14} {k}/{len(g)} [{100 * lo:5.1f},{100 * hi:5.1f}]%, "
                  f"{g.min_separation_healthy_m.min():.1f} m, {g.healthy_max_landing_error_m.max():.1f} m; "
                  f"declared in {nc} runs")
    if "advisories" in runs:
        print(f"\n{'scenario':<22} {'variant':<14} runs with advisories, advisories per run, pair-seconds under "
              f"advisory per run, least distance under one")
        for (scn, var), g in runs[runs.status == "ok"].groupby(["scenario", "variant"]):
            adv = g.advisories.fillna(0)
            print(f"{scn:<22} {var:<14} {int((adv > 0).sum())}/{len(g)}, {adv.mean():.2f}, "
                  f"{g.advisory_s.fillna(0).mean():.1f} s, {g.advisory_closest_m.min():.1f} m")
    print(f"\npaired by seed against {args.base!r} (variant minus base)")
    for scn, g in runs[runs.status == "ok"].groupby("scenario"):
        base = g[g.variant == args.base].set_index("seed")
        for var in sorted(set(g.variant) - {args.base}):
            other = g[g.variant == var].set_index("seed")
            seeds = base.index.intersection(other.index)
            if seeds.empty:
                continue
            dm = (other.loc[seeds, "mean_landing_error_m"] - base.loc[seeds, "mean_landing_error_m"]).to_numpy()
            dx = (other.loc[seeds, "max_landing_error_m"] - base.loc[seeds, "max_landing_error_m"]).to_numpy()
            ub, uo = base.loc[seeds, "separation_violations"] > 0, other.loc[seeds, "separation_violations"] > 0
            same = int((dm == 0).sum())
            bm = bootstrap_mean_interval(dm, resamples=MEAN_RESAMPLES, seed=rng)
            bx = bootstrap_mean_interval(dx, resamples=MEAN_RESAMPLES, seed=rng)
            print(f"{scn:<22} {var:<14} {len(seeds):>3} seeds: mean error {dm.mean():+.2f} m [{bm[0]:+.2f}, "
                  f"{bm[1]:+.2f}], max error {dx.mean():+.2f} m [{bx[0]:+.2f}, {bx[1]:+.2f}]; unsafe only in base {int((ub & ~uo).sum())}, "
                  f"only in {var} {int((uo & ~ub).sum())}; identical mean error on {same}")
            lb = lands[(lands.scenario == scn) & (lands.variant == args.base)].groupby("seed").landing_error_m
            lo_ = lands[(lands.scenario == scn) & (lands.variant == var)].groupby("seed").landing_error_m
            eb = {s: v.to_numpy() for s, v in lb}
            eo = {s: v.to_numpy() for s, v in lo_}
            both = [s for s in seeds if s in eb and s in eo]
            if both:
                parts = []
                for name, pct in (("CEP50", 50), ("P90", 90), ("P99", 99)):
                    d, a, b = paired_percentile_difference(eb, eo, pct, seeds=both, seed=rng)
                    parts.append(f"{name} {d:+.2f} m [{a:+.2f}, {b:+.2f}]")
                print(f"{'':<22} {'':<14} landings, seeds resampled: " + ", ".join(parts))
        steps = base.escalation_steps if "escalation_steps" in base else None
        if steps is not None:
            used = steps[steps != ""]
            print(f"{scn:<22} {args.base}: escalation adopted on seeds {sorted(used.index.tolist())} "
                  f"({', '.join(f'{s}: {v}' for s, v in used.items())})")


if __name__ == "__main__":
    main()

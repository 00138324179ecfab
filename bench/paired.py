"""Paired comparison of a campaign's variants, seed by seed.

Run: python bench/paired.py CAMPAIGN_DIR [--base proposed] [--seeds 17-40]

Reads the campaign's Parquet parts (runs/, landings/) and prints per variant: runs,
runs with a pair within d_s (with the Wilson 95 % interval), t0 plans with a pair
within d_s, the landing-error statistics (CEP50, CEP90, P99, max); then, against
``--base``, per seed paired differences of the mean and the max landing error (mean
and a 95 % bootstrap interval) and the discordant unsafe runs (only base unsafe /
only the variant unsafe). ``--seeds A-B`` restricts to those seeds.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, c - h), min(1.0, c + h))


def boot(d: np.ndarray, rng, n: int = 10000) -> tuple[float, float]:
    if d.size == 0:
        return (math.nan, math.nan)
    m = rng.choice(d, (n, d.size)).mean(axis=1)
    return (float(np.quantile(m, 0.025)), float(np.quantile(m, 0.975)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("campaign", type=Path)
    ap.add_argument("--base", default="proposed")
    ap.add_argument("--seeds", default=None)
    args = ap.parse_args()
    runs = pd.concat([pd.read_parquet(p) for p in sorted((args.campaign / "runs").glob("*.parquet"))])
    lands = pd.concat([pd.read_parquet(p) for p in sorted((args.campaign / "landings").glob("*.parquet"))])
    if args.seeds:
        lo, hi = (int(v) for v in args.seeds.split("-"))
        runs, lands = runs[runs.seed.between(lo, hi)], lands[lands.seed.between(lo, hi)]
    rng = np.random.default_rng(0)
    print(f"{args.campaign.name}: seeds {runs.seed.min()}-{runs.seed.max()}")
    print(f"{'scenario':<22} {'variant':<14} {'runs':>4} {'unsafe':>6} {'95% CI':>15} {'plan<d_s':>8} "
          f"{'CEP50':>6} {'CEP90':>6} {'P99':>6} {'max':>6} {'min sep':>7}")
    for (scn, var), g in runs.groupby(["scenario", "variant"]):
        ok = g[g.status == "ok"]
        k = int((ok.separation_violations > 0).sum())
        lo, hi = wilson(k, len(ok))
        e = lands[(lands.scenario == scn) & (lands.variant == var)].landing_error_m.to_numpy()
        q = np.quantile(e, [0.5, 0.9, 0.99]) if e.size else [math.nan] * 3
        plan = int((ok.plan_pairs_within_ds > 0).sum()) if "plan_pairs_within_ds" in ok else -1
        print(f"{scn:<22} {var:<14} {len(ok):>4} {k:>6} [{100 * lo:5.1f},{100 * hi:5.1f}]% {plan:>8} "
              f"{q[0]:>6.1f} {q[1]:>6.1f} {q[2]:>6.1f} {e.max() if e.size else math.nan:>6.1f} "
              f"{ok.min_separation_m.min():>7.1f}")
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
            print(f"{scn:<22} {var:<14} {len(seeds):>3} seeds: mean error {dm.mean():+.2f} m {boot(dm, rng)}, "
                  f"max error {dx.mean():+.2f} m {boot(dx, rng)}; unsafe only in base {int((ub & ~uo).sum())}, "
                  f"only in {var} {int((uo & ~ub).sum())}; identical mean error on {same}")
        steps = base.escalation_steps if "escalation_steps" in base else None
        if steps is not None:
            used = steps[steps != ""]
            print(f"{scn:<22} {args.base}: escalation adopted on seeds {sorted(used.index.tolist())} "
                  f"({', '.join(f'{s}: {v}' for s, v in used.items())})")


if __name__ == "__main__":
    main()

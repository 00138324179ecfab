"""Where a retargeted drop's vehicles landed: on open points, on alternates, near closed ones.

Run: python bench/retarget_points.py SCENARIO CAMPAIGN_DIR [CAMPAIGN_DIR ...]

For a scenario with ``[[retarget]]`` close events (``SCENARIO``, e.g.
``campaigns/days/paper-closed-point.toml``) and campaign directories that flew it, prints
per directory: the runs and landings; the landings whose final point is a closed one
(should be none) and those on an alternate (``landing.alternates``), with their errors;
the closest touchdown to a closed point; the landing error to each vehicle's final point
(CEP50, P90, P99, max) and the landings more than 100 m from it; the runs with a pair
within ``d_s``; the code hashes the runs were flown with.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from paraswarm.scenario import load_scenario


def _read(d: Path, part: str) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in sorted((d / part).glob("*.parquet"))])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("campaign", type=Path, nargs="+")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    points = sc.landing.points_array()
    closed = np.array([points[e.point - 1] for e in sc.retargets if e.action == "close"]).reshape(-1, 2)
    alternates = np.asarray(sc.landing.alternates, dtype=float).reshape(-1, 2)
    for d in args.campaign:
        L, R = _read(d, "landings"), _read(d, "runs")
        L = L[L.scenario.str.endswith(Path(args.scenario).name)]
        R = R[R.scenario.str.endswith(Path(args.scenario).name)]
        final = L[["point_x", "point_y"]].to_numpy()
        touch = L[["touchdown_x", "touchdown_y"]].to_numpy()
        on_closed = (np.linalg.norm(final[:, None, :] - closed[None], axis=2) < 1e-6).any(axis=1)
        on_alt = (np.linalg.norm(final[:, None, :] - alternates[None], axis=2) < 1e-6).any(axis=1)
        near_closed = np.linalg.norm(touch[:, None, :] - closed[None], axis=2).min(axis=1)
        err = L.landing_error_m.to_numpy()
        alt_err = err[on_alt]
        print(f"{d.name}: {R.seed.nunique()} runs ({int((R.status == 'ok').sum())} ok), {len(L)} landings; "
              f"final point closed: {int(on_closed.sum())}; on an alternate: {int(on_alt.sum())} in "
              f"{L[on_alt].seed.nunique()} runs (error median {np.median(alt_err) if len(alt_err) else np.nan:.1f} m, "
              f"max {alt_err.max() if len(alt_err) else np.nan:.1f} m); closest touchdown to a closed point "
              f"{near_closed.min():.1f} m")
        p50, p90, p99 = np.percentile(err, [50, 90, 99])
        print(f"    error to the final point: CEP50 {p50:.1f} m, P90 {p90:.1f} m, P99 {p99:.1f} m, max {err.max():.1f} m; "
              f"{int((err > 100).sum())} landings beyond 100 m; runs with a pair within d_s "
              f"{int((R.separation_violations > 0).sum())}; code {sorted(R.code_hash.unique())}")


if __name__ == "__main__":
    main()

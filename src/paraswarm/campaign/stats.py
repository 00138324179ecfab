"""The statistics airdrop engineers read from a campaign: circular error probable, the
share of landings within a radius, the unsafe-run rate with its Wilson interval, and
paired comparisons of variants with bootstrap intervals.

Every function takes plain arrays or rows and returns plain numbers (JSON-ready).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["RADII_M", "bootstrap_mean_interval", "campaign_stats", "group_stats", "paired_difference",
           "paired_percentile_difference", "radial_percentiles", "wilson_interval"]

#: Radii of the ``within_*`` shares, m.
RADII_M = (10, 25, 50, 100)


def radial_percentiles(miss, qs=(50, 90, 99)) -> list[float]:
    """Percentiles of the radial miss distance (linear interpolation between order
    statistics, NumPy's default): the 50th is CEP50, the circular error probable (the
    median miss), the 90th CEP90. NaN for no landings."""
    m = np.asarray(miss, dtype=float)
    m = m[np.isfinite(m)]
    if not m.size:
        return [math.nan for _ in qs]
    return [float(v) for v in np.percentile(m, qs)]


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate ``k / n`` (95 % by default).

    ``(c - h, c + h)`` with ``c = (p + z^2 / 2n) / (1 + z^2 / n)`` and ``h = z sqrt(p (1 -
    p) / n + z^2 / 4n^2) / (1 + z^2 / n)``; unlike the normal interval it stays inside
    [0, 1] and is not empty at ``k = 0``. ``(nan, nan)`` for ``n = 0``.
    """
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, c - h)), (1.0 if k == n else min(1.0, c + h))


def bootstrap_mean_interval(d, level: float = 0.95, resamples: int = 4000,
                            seed: int | np.random.Generator = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``d`` (resampling its elements with
    replacement, ``resamples`` times, a fixed seed: the same data give the same
    interval). ``(nan, nan)`` for no data.

    ``seed`` may also be a ``numpy.random.Generator``: the resamples are then drawn from
    it, continuing its stream (several intervals from one generator, as a script that
    seeds once draws them).
    """
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    if not d.size:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, d.size, size=(resamples, d.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def paired_percentile_difference(a, b, p: float, seeds=None, level: float = 0.95, resamples: int = 2000,
                                 seed: int | np.random.Generator = 0) -> tuple[float, float, float]:
    """The difference ``b - a`` of the ``p``-th percentile of samples grouped by seed (the
    landing errors of two variants, each seed's landings together), with its percentile
    bootstrap interval from resampling seeds.

    Each resample draws ``len(seeds)`` seeds with replacement and takes, for both
    variants on the same drawn seeds, the percentile of the pooled samples (linear
    interpolation, as :func:`radial_percentiles`); the interval is the ``level`` central
    range of the ``resamples`` differences. Resampling whole seeds keeps together what a
    seed's draw of turbulence and dispersion gives all its vehicles, and the pairing
    keeps what the two variants share on a seed out of the interval.

    Parameters
    ----------
    a, b : mapping
        ``{seed: array of samples}`` of the base and of the variant (non-finite samples
        are left out).
    p : float
        The percentile, 0-100 (50: CEP50 of landing errors).
    seeds : sequence, optional
        The seeds to pair, in this order (default: those in both ``a`` and ``b``,
        ascending).
    level : float
        The interval's coverage.
    resamples : int
        Bootstrap resamples.
    seed : int or numpy.random.Generator
        The resampling's seed (the same data give the same interval), or a generator to
        draw from, continuing its stream.

    Returns
    -------
    tuple of float
        ``(difference, low, high)``; NaN for no seed in common.
    """
    seeds = sorted(set(a) & set(b)) if seeds is None else list(seeds)
    if not seeds:
        return math.nan, math.nan, math.nan

    def finite(v):
        v = np.asarray(v, dtype=float).ravel()
        return v[np.isfinite(v)]

    xa, xb = [finite(a[s]) for s in seeds], [finite(b[s]) for s in seeds]

    def diff(pick) -> float:
        pa, pb = np.concatenate([xa[i] for i in pick]), np.concatenate([xb[i] for i in pick])
        return float(np.percentile(pb, p) - np.percentile(pa, p)) if pa.size and pb.size else math.nan

    rng = np.random.default_rng(seed)
    n = len(seeds)
    d = diff(range(n))
    out = np.array([diff(rng.integers(0, n, n)) for _ in range(resamples)])
    out = out[np.isfinite(out)]
    if not out.size:
        return d, math.nan, math.nan
    lo, hi = np.quantile(out, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return d, float(lo), float(hi)


def group_stats(runs: list[dict], landings: list[dict]) -> dict:
    """The statistics of one (scenario, variant): its run rows and landing rows."""
    ok = [r for r in runs if r["status"] == "ok"]
    miss = np.array([r["landing_error_m"] for r in landings], dtype=float)
    cep50, cep90, p99 = radial_percentiles(miss)
    n_viol = sum(1 for r in ok if r["separation_violations"] > 0)
    lo, hi = wilson_interval(n_viol, len(ok))
    seps = np.array([r["min_separation_m"] for r in ok], dtype=float)
    seps = seps[np.isfinite(seps)]
    rtf = np.array([r["real_time_factor"] for r in ok], dtype=float)
    rtf = rtf[np.isfinite(rtf)]
    finite = miss[np.isfinite(miss)]
    out = {"n_runs": len(runs), "n_failed": sum(1 for r in runs if r["status"] == "failed"),
           "n_landings": int(finite.size), "cep50_m": cep50, "cep90_m": cep90, "p99_m": p99,
           "max_m": float(finite.max()) if finite.size else math.nan,
           "mean_m": float(finite.mean()) if finite.size else math.nan}
    for r in RADII_M:
        out[f"within_{r}m"] = float(np.mean(finite <= r)) if finite.size else math.nan
    out.update(violation_runs=n_viol, violation_rate=n_viol / len(ok) if ok else math.nan,
               violation_rate_ci95=[lo, hi],
               min_separation_p01_m=float(np.percentile(seps, 1)) if seps.size else math.nan,
               min_separation_min_m=float(seps.min()) if seps.size else math.nan,
               rtf_median=float(np.median(rtf)) if rtf.size else math.nan,
               rtf_min=float(rtf.min()) if rtf.size else math.nan,
               solver_failures=int(sum(r["solver_failures"] for r in ok)))
    # the separation assurance's advisories (rows without the columns count none)
    adv = np.array([r.get("advisories", 0) or 0 for r in ok], dtype=float)
    close = np.array([r.get("advisory_closest_m", math.nan) for r in ok], dtype=float)
    close = close[np.isfinite(close)]
    out.update(advisory_runs=int(np.sum(adv > 0)), advisories_mean=float(adv.mean()) if adv.size else math.nan,
               advisory_s_mean=float(np.mean([r.get("advisory_s", 0.0) or 0.0 for r in ok])) if ok else math.nan,
               advisory_closest_min_m=float(close.min()) if close.size else math.nan)
    return out


def paired_difference(runs_a: list[dict], runs_b: list[dict], key: str = "mean_landing_error_m") -> dict:
    """``b - a`` of a run metric, paired by seed (runs that flew in both), with its mean
    and 95 % bootstrap interval: a variant against the baseline on the same draws of
    turbulence and dispersion."""
    a = {r["seed"]: r[key] for r in runs_a if r["status"] == "ok"}
    b = {r["seed"]: r[key] for r in runs_b if r["status"] == "ok"}
    seeds = sorted(set(a) & set(b))
    d = np.array([b[s] - a[s] for s in seeds], dtype=float)
    d = d[np.isfinite(d)]
    lo, hi = bootstrap_mean_interval(d)
    return {"metric": key, "n_pairs": int(d.size), "mean": float(d.mean()) if d.size else math.nan,
            "ci95": [lo, hi]}


def campaign_stats(runs: list[dict], landings: list[dict], variants: list[str]) -> dict:
    """``stats.json``'s groups: per scenario and variant (in ``variants`` order) the
    :func:`group_stats`, and for each variant after the first its paired differences
    against the first (mean and max landing error per run, min separation)."""
    groups = {}
    scenarios = list(dict.fromkeys(r["scenario"] for r in runs))
    for sc in scenarios:
        per = {}
        for v in variants:
            rs = [r for r in runs if r["scenario"] == sc and r["variant"] == v]
            if not rs:
                continue
            ls = [x for x in landings if x["scenario"] == sc and x["variant"] == v]
            per[v] = group_stats(rs, ls)
        base = variants[0]
        base_runs = [r for r in runs if r["scenario"] == sc and r["variant"] == base]
        for v in variants[1:]:
            if v in per:
                rs = [r for r in runs if r["scenario"] == sc and r["variant"] == v]
                per[v]["vs_" + base] = {k: paired_difference(base_runs, rs, k) for k in (
                    "mean_landing_error_m", "max_landing_error_m", "min_separation_m")}
        groups[sc] = per
    return groups

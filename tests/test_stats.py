"""The campaign statistics against independent truth: the Wilson interval's published
values, the bootstrap intervals against the normal theory of the mean and of sample
percentiles, and the paired percentile difference's pairing and resampling of seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paraswarm.campaign.stats import bootstrap_mean_interval, paired_percentile_difference, wilson_interval

Z95 = 1.959963984540054


@pytest.mark.parametrize("k, n, lo, hi", [
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718),
    (29, 29, 0.8830, 1.0)])
def test_wilson_interval_published_values(k, n, lo, hi):
    """Newcombe (1998), Statistics in Medicine 17, 857-872, Table I, method 3 (the score
    interval without continuity correction), to its four decimals."""
    got = wilson_interval(k, n)
    assert got[0] == pytest.approx(lo, abs=5e-5) and got[1] == pytest.approx(hi, abs=5e-5)


def test_bootstrap_mean_interval_against_the_normal_interval():
    """For 400 normal samples the percentile bootstrap of the mean is the normal theory's
    mean +- z s / sqrt(n) to a few per cent of its half-width; a generator as ``seed``
    draws as the integer seed it was made from, and a second interval from it goes on
    with its stream."""
    d = np.random.default_rng(3).normal(10.0, 2.0, 400)
    half = Z95 * d.std(ddof=1) / math.sqrt(d.size)
    lo, hi = bootstrap_mean_interval(d, resamples=20000)
    assert lo == pytest.approx(d.mean() - half, abs=0.06 * half)
    assert hi == pytest.approx(d.mean() + half, abs=0.06 * half)
    rng = np.random.default_rng(5)
    first = bootstrap_mean_interval(d, seed=rng)
    assert first == bootstrap_mean_interval(d, seed=5)
    second = bootstrap_mean_interval(d, seed=rng)
    assert second != first and second[0] == pytest.approx(first[0], abs=0.1 * half)


def _one_per_seed(n, shift, seed):
    r = np.random.default_rng(seed)
    return {s: r.normal(0.0, 1.0, 1) for s in range(n)}, {s: r.normal(shift, 1.0, 1) for s in range(n)}


def _normal_density(x):
    return math.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


@pytest.mark.parametrize("p, zp", [(50, 0.0), (90, 1.2815515655446004)])
def test_paired_percentile_difference_against_the_asymptotic_variance(p, zp):
    """Independent normal samples, one per seed: the difference of the p-th percentiles
    has the asymptotic variance 2 p (1 - p) / (n f(z_p)^2) (f the standard normal
    density); the bootstrap interval's half-width is that theory's within 25 %, and the
    interval holds the true shift."""
    n, shift = 400, 0.3
    a, b = _one_per_seed(n, shift, 11)
    q = p / 100.0
    half = Z95 * math.sqrt(2.0 * q * (1.0 - q) / (n * _normal_density(zp) ** 2))
    d, lo, hi = paired_percentile_difference(a, b, p)
    pooled_a, pooled_b = np.concatenate(list(a.values())), np.concatenate(list(b.values()))
    assert d == pytest.approx(np.percentile(pooled_b, p) - np.percentile(pooled_a, p), abs=1e-12)
    assert lo < shift < hi
    assert (hi - lo) / 2.0 == pytest.approx(half, rel=0.25)


def test_paired_percentile_difference_of_a_shift_is_exact():
    """A variant that lands every vehicle of every seed 0.75 m further than the base has
    a percentile difference of 0.75 m on every resample, whatever the spread the two
    share: the interval is the point."""
    r = np.random.default_rng(2)
    a = {s: np.abs(r.normal(0.0, 20.0, 6)) for s in range(30)}
    b = {s: v + 0.75 for s, v in a.items()}
    for p in (50, 90, 99):
        d, lo, hi = paired_percentile_difference(a, b, p, resamples=200)
        assert (d, lo, hi) == pytest.approx((0.75, 0.75, 0.75), abs=1e-9)


def test_paired_percentile_difference_resamples_seeds_not_landings():
    """Ten identical landings per seed carry the information of one: the interval is as
    wide as with one landing per seed (within 10 %), and about sqrt(10) times the
    width resampling 10 independent landings per seed gives."""
    n = 200
    a1, b1 = _one_per_seed(n, 0.0, 21)
    a10 = {s: np.repeat(v, 10) for s, v in a1.items()}
    b10 = {s: np.repeat(v, 10) for s, v in b1.items()}
    r = np.random.default_rng(22)
    ai = {s: r.normal(0.0, 1.0, 10) for s in range(n)}
    bi = {s: r.normal(0.0, 1.0, 10) for s in range(n)}
    w1 = np.subtract(*paired_percentile_difference(a1, b1, 50)[2:0:-1])
    w10 = np.subtract(*paired_percentile_difference(a10, b10, 50)[2:0:-1])
    wi = np.subtract(*paired_percentile_difference(ai, bi, 50)[2:0:-1])
    assert w10 == pytest.approx(w1, rel=0.10)
    assert w10 / wi == pytest.approx(math.sqrt(10.0), rel=0.25)


def test_paired_percentile_difference_seeds_level_and_edges():
    """Only the seeds in both (or those given) are paired; non-finite samples are left out;
    a 50 % interval lies inside the 95 % one; no common seed gives NaN."""
    r = np.random.default_rng(4)
    a = {s: r.normal(5.0, 1.0, 4) for s in range(1, 41)}
    b = {s: r.normal(6.0, 1.0, 4) for s in range(1, 41)}
    b[99] = np.array([1e6])  # a seed the base did not fly
    d, lo, hi = paired_percentile_difference(a, b, 90, resamples=500)
    assert (d, lo, hi) == paired_percentile_difference(a, {s: b[s] for s in a}, 90, resamples=500)
    with_nan = {s: np.append(v, np.nan) for s, v in a.items()}
    assert paired_percentile_difference(with_nan, b, 90, resamples=500) == (d, lo, hi)
    d50, lo50, hi50 = paired_percentile_difference(a, b, 90, level=0.5, resamples=500)
    assert d50 == d and lo < lo50 < hi50 < hi
    d3, _, _ = paired_percentile_difference(a, b, 50, seeds=[3, 1], resamples=10)
    assert d3 == pytest.approx(np.percentile(np.r_[b[3], b[1]], 50) - np.percentile(np.r_[a[3], a[1]], 50))
    assert all(math.isnan(v) for v in paired_percentile_difference({1: [1.0]}, {2: [2.0]}, 50))

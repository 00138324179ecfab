"""Dryden turbulence against the standard (docs/model.md, 'What the tests check')."""

import numpy as np
import pytest
from scipy import integrate, linalg, signal

from paraswarm.wind import DrydenTurbulence, Intensity, WindField, intensities, scale_lengths, spectrum_u, spectrum_vw
from paraswarm.wind.dryden import FT, transition_u, transition_vw

LEVELS = ["light", "moderate", "severe"]


def test_worked_values_low_altitude():
    su, sv, sw = intensities(100.0, "light")
    lu, lv, lw = scale_lengths(100.0, "light")
    assert sw == pytest.approx(0.772, abs=5e-4)
    assert su == pytest.approx(1.065, abs=5e-4) and sv == su
    assert lu == pytest.approx(262.8, abs=0.05) and lv == lu
    assert lw == pytest.approx(100.0, abs=1e-9)


@pytest.mark.parametrize("level", LEVELS)
def test_at_1000_ft_lu_is_1000_ft_and_sigma_u_equals_sigma_w(level):
    lu, _, lw = scale_lengths(1000 * FT, level)
    su, _, sw = intensities(1000 * FT, level)
    assert lu == pytest.approx(1000 * FT, rel=1e-3) and lw == pytest.approx(1000 * FT, rel=1e-12)
    assert su == pytest.approx(sw, rel=1e-3)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("h_ft", [1000.0, 2000.0])
def test_continuity_at_band_edges(level, h_ft):
    eps = 1e-6
    lo = np.array([*scale_lengths((h_ft - eps) * FT, level), *intensities((h_ft - eps) * FT, level)])
    hi = np.array([*scale_lengths((h_ft + eps) * FT, level), *intensities((h_ft + eps) * FT, level)])
    # The low-altitude formula gives L_u(1000 ft) = 1000 ft only to 3 digits: allow that.
    np.testing.assert_allclose(lo, hi, rtol=2e-3)


@pytest.mark.parametrize("level, idx", [("light", 2), ("moderate", 3), ("severe", 4)])
def test_high_altitude_table(level, idx):
    table = {"light": [6.6, 6.9, 7.4, 6.7, 4.6], "moderate": [8.6, 9.6, 10.6, 10.1, 8.0],
             "severe": [15.6, 17.6, 23.0, 23.6, 22.1]}[level]
    alt_ft = [500, 1750, 3750, 7500, 15000][idx]
    su, sv, sw = intensities(alt_ft * FT, level)
    assert su == sv == sw == pytest.approx(table[idx] * FT, rel=1e-12)
    assert scale_lengths(alt_ft * FT, level) == pytest.approx((1750 * FT,) * 3)


def test_no_turbulence_is_zero():
    d = DrydenTurbulence("none", 3, 0)
    assert np.all(d.step(500.0, 17.0, 0.1) == 0)
    with pytest.raises(ValueError, match="turbulence level"):
        Intensity.parse("lite")


@pytest.mark.parametrize("L", [50.0, 262.8, 533.4])
def test_spectra_integrate_to_variance(L):
    sigma = 1.3
    iu, _ = integrate.quad(lambda W: spectrum_u(W, sigma, L), 0, np.inf, limit=400)
    iv, _ = integrate.quad(lambda W: spectrum_vw(W, sigma, L), 0, np.inf, limit=400)
    assert iu == pytest.approx(sigma**2, rel=1e-7)
    assert iv == pytest.approx(sigma**2, rel=1e-7)


def _shaping_filter(kind, sigma, L, V):
    """The standard's transfer functions as state space (independent of the package)."""
    T = L / V
    if kind == "u":
        num, den = [sigma * np.sqrt(2 * L / (np.pi * V))], [T, 1]
    else:
        k = sigma * np.sqrt(L / (np.pi * V))
        num, den = [k * np.sqrt(3) * T, k], [T**2, 2 * T, 1]
    return signal.tf2ss(num, den)


def _van_loan(A, B, q, dt):
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = B @ B.T * q
    M[n:, n:] = A.T
    E = linalg.expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, Qd


@pytest.mark.parametrize("kind", ["u", "v"])
@pytest.mark.parametrize("dt", [0.01, 0.1, 1.0, 5.0])
def test_discrete_filter_stationary_variance_is_sigma_squared(kind, dt):
    """Van Loan discretisation + discrete Lyapunov: output variance sigma^2 for any dt,
    with white noise of intensity pi (one-sided unit spectral density)."""
    sigma, L, V = 1.07, 262.8, 17.0
    A, B, C, _ = _shaping_filter(kind, sigma, L, V)
    Ad, Qd = _van_loan(A, B, np.pi, dt)
    P = linalg.solve_discrete_lyapunov(Ad, Qd)
    assert (C @ P @ C.T).item() == pytest.approx(sigma**2, rel=1e-9)


@pytest.mark.parametrize("dt", [0.01, 0.1, 1.0, 5.0])
def test_normalised_transition_equals_van_loan(dt):
    """The package's closed-form transition and noise are the exact discretisation."""
    L, V = 150.0, 16.0
    theta = V * dt / L
    # First order: state x with stationary variance pi * K^2 / (2 T) ... normalised.
    phi, q = transition_u(theta)
    A = np.array([[-V / L]])
    Ad, Qd = _van_loan(A, np.array([[1.0]]), 1.0, dt)
    P = 1.0 / (2 * V / L)
    assert phi == pytest.approx(Ad[0, 0], rel=1e-12)
    assert q**2 == pytest.approx(Qd[0, 0] / P, rel=1e-9)
    # Second order: x'' + 2a x' + a^2 x = n, normalised by its stationary deviations.
    a = V / L
    A2 = np.array([[0, 1], [-a * a, -2 * a]])
    Ad2, Qd2 = _van_loan(A2, np.array([[0.0], [1.0]]), 1.0, dt)
    S = np.diag([np.sqrt(1 / (4 * a**3)), np.sqrt(1 / (4 * a))])
    Si = np.linalg.inv(S)
    Phi, Lc = transition_vw(theta)
    np.testing.assert_allclose(Phi, Si @ Ad2 @ S, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(Lc @ Lc.T, Si @ Qd2 @ Si.T, rtol=1e-8, atol=1e-13)


# ------------------------------------------------------------------------ statistics
H_TEST, V_TEST = 30.0, 17.0  # low altitude: short scale lengths keep the series affordable


@pytest.fixture(scope="module")
def long_series():
    """60 independent realisations of 8000 steps at dt = 0.5 s (exact for any dt)."""
    n, k, dt = 60, 8000, 0.5
    d = DrydenTurbulence("moderate", n, seed=11)
    out = np.empty((k, n, 3))
    for i in range(k):
        out[i] = d.step(H_TEST, V_TEST, dt)
    return out, dt


@pytest.mark.slow
def test_sample_variance(long_series):
    data, _ = long_series
    s = np.array(intensities(H_TEST, "moderate"))
    var = data.var(axis=(0, 1))
    # ~1e4 effective samples per component: a few percent is 3-4 standard errors.
    np.testing.assert_allclose(var, s**2, rtol=0.05)


@pytest.mark.slow
def test_autocorrelation(long_series):
    data, dt = long_series
    lu, lv, lw = scale_lengths(H_TEST, "moderate")
    lags = np.array([1, 2, 4, 8])
    for comp, L, form in ((0, lu, "u"), (2, lw, "w")):
        x = data[:, :, comp]
        x = x / x.std()
        for lag in lags:
            r = np.mean(x[:-lag] * x[lag:])
            tau = lag * dt
            rho = np.exp(-V_TEST * tau / L) if form == "u" else np.exp(-V_TEST * tau / L) * (1 - V_TEST * tau / (2 * L))
            assert r == pytest.approx(rho, abs=0.03), (form, lag)


@pytest.mark.slow
def test_welch_psd_matches_aliased_spectrum(long_series):
    data, dt = long_series
    fs = 1 / dt
    lu, _, lw = scale_lengths(H_TEST, "moderate")
    su, _, sw = intensities(H_TEST, "moderate")
    for comp, sigma, L, spec in ((0, su, lu, spectrum_u), (2, sw, lw, spectrum_vw)):
        f, P = signal.welch(data[:, :, comp], fs=fs, nperseg=512, axis=0)
        P = P.mean(axis=1)
        # One-sided per-Hz PSD of the sampled series: the time spectrum Phi(w / V) / V per
        # rad/s is 2 pi Phi per Hz, folded over the aliases f + k fs.
        def analytic(fr):
            ks = np.arange(-200, 201)
            om = 2 * np.pi * np.abs(fr[:, None] + ks[None, :] * fs)
            return (2 * np.pi * spec(om / V_TEST, sigma, L) / V_TEST).sum(axis=1)
        band = (f > 0.01) & (f < 0.5)
        ratio = P[band] / analytic(f[band])
        assert np.mean(ratio) == pytest.approx(1.0, abs=0.06)
        assert np.all(np.abs(ratio - 1) < 0.35)


@pytest.mark.parametrize("dt, steps", [pytest.param(0.05, 2000, marks=pytest.mark.slow), (1.0, 400)])
def test_intensity_does_not_depend_on_step(dt, steps):
    """The classic pitfall (noise not scaled with the step) would miss by sqrt(dt ratio)."""
    d = DrydenTurbulence("light", 200, seed=5)
    x = np.array([d.step(H_TEST, V_TEST, dt) for _ in range(steps)])
    s = np.array(intensities(H_TEST, "light"))
    np.testing.assert_allclose(x.std(axis=(0, 1)), s, rtol=0.08)


def test_same_seed_same_series_and_vehicles_independent():
    a = DrydenTurbulence("light", 3, seed=9)
    b = DrydenTurbulence("light", 3, seed=9)
    c = DrydenTurbulence("light", 3, seed=10)
    sa = np.array([a.step(500, 17, 0.1) for _ in range(300)])
    sb = np.array([b.step(500, 17, 0.1) for _ in range(300)])
    sc = np.array([c.step(500, 17, 0.1) for _ in range(300)])
    np.testing.assert_array_equal(sa, sb)
    assert not np.allclose(sa, sc)
    assert not np.allclose(sa[:, 0], sa[:, 1])


@pytest.mark.slow
def test_one_long_call_equals_chunked_calls():
    a = DrydenTurbulence("moderate", 2, seed=4)
    long = a.series(200.0, 17.0, 250.0, 0.1)
    b = DrydenTurbulence("moderate", 2, seed=4)
    c1 = b.series(200.0, 17.0, 100.0, 0.1)
    c2 = b.series(200.0, 17.0, 149.9, 0.1)
    np.testing.assert_array_equal(long[:, 1:], np.vstack([c1, c2])[:, 1:])


def test_vehicle_stream_is_independent_of_swarm_and_of_others_activity():
    swarm = DrydenTurbulence("light", 4, seed=2)
    alone = DrydenTurbulence("light", 1, seed=2, ids=[2])
    active = np.array([True, False, True, True])
    for k in range(200):
        if k == 100:
            active[0] = False  # vehicle 1 lands: vehicle 3's realisation must not change
        s = swarm.step(300.0, 17.0, 0.1, active=active)
        a = alone.step(300.0, 17.0, 0.1)
        np.testing.assert_array_equal(s[2], a[0])


def test_wind_field_adds_the_known_wind():
    wf = WindField(3.0, "none", 2, seed=0)
    np.testing.assert_array_equal(wf.step([100, 200], [17, 17], 0.1), [[3, 0, 0], [3, 0, 0]])


def test_turbulence_band_keeps_the_realisation_inside_and_only_the_known_wind_outside():
    """Two vehicles descend through 400-0 m; with the band (100, 300) each meets exactly
    the unbanded field's turbulence inside it and the constant wind alone outside."""
    plain = WindField(3.0, "light", 2, seed=5)
    band = WindField(3.0, "light", 2, seed=5, turbulence_band_m=(100.0, 300.0))
    inside = outside = 0
    for k in range(400):
        h = np.array([400.0 - k, 350.0 - 0.8 * k])
        a, b = plain.step(h, [17, 17], 0.1), band.step(h, [17, 17], 0.1)
        for i in range(2):
            if 100.0 <= h[i] < 300.0:
                np.testing.assert_array_equal(b[i], a[i])
                inside += 1
            else:
                np.testing.assert_array_equal(b[i], [3.0, 0.0, 0.0])
                assert not np.allclose(a[i], [3.0, 0.0, 0.0])
                outside += 1
    assert inside > 100 and outside > 100


@pytest.mark.parametrize("band", [(-1.0, 100.0), (200.0, 100.0), (50.0,), "low"])
def test_turbulence_band_rejects_bad_bands(band):
    with pytest.raises(ValueError, match="turbulence_band_m"):
        WindField(3.0, "light", 1, turbulence_band_m=band)

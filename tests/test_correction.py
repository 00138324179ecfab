"""Moving-horizon model correction (eq. 26; paraswarm.control.correction) against
independent truth: exact recovery of flown speed factors, the truth simulator in steady
flight, and the speed filter's Bayesian posterior."""

import dataclasses

import numpy as np
import pytest

from paraswarm.control.correction import (CorrectionSettings, SpeedFilter, correct_model, speed_prior_std,
                                          window_gust_variance)
from paraswarm.models import KinematicModel, ParafoilParams
from paraswarm.models.sixdof import controls_sa_to_lr
from paraswarm.models.trim import glide
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind.field import WindField


def test_correction_recovers_speeds_exactly():
    km = KinematicModel(v_h=15.0, v_d=9.0, psi_dot_max=0.1, w_x=3.0)
    truth = dataclasses.replace(km, lambda_h=0.8, lambda_d=-0.4)
    x = np.array([0.0, 0.0, 1000.0, 0.3])
    z = [x]
    for k in range(10):
        x = truth.propagate(x, 0.05 * np.sin(k), 1.0)
        z.append(x)
    s = CorrectionSettings(r_lambda=0.0, lambda_bound=float("inf"))
    c = correct_model(km, np.array(z), 1.0, s)
    assert (c.lambda_h, c.lambda_d) == pytest.approx((0.8, -0.4), abs=1e-9)
    assert c.residual_rms_m < 1e-9
    # regularisation shrinks the estimate toward the uncorrected model
    shrunk = correct_model(km, np.array(z), 1.0, CorrectionSettings(r_lambda=100.0, lambda_bound=float("inf")))
    assert abs(shrunk.lambda_h) < 0.8 and abs(shrunk.lambda_d) < 0.4
    # the bound of the box-constrained form is active where the estimate exceeds it
    boxed = correct_model(km, np.array(z), 1.0, CorrectionSettings(r_lambda=0.0, lambda_bound=0.5))
    assert (boxed.lambda_h, boxed.lambda_d) == pytest.approx((0.5, -0.4), abs=1e-8)


def test_correction_is_zero_in_steady_nominal_flight(x_trim):
    km = KinematicModel.from_trim(None, 3.0, 0.25)
    sim = TruthSimulator([ParafoilParams()], x_trim[None], WindField(3.0, "none", 1), SimConfig())
    sim.advance(40.0, controls_sa_to_lr(np.array([0.25, 0.0]))[None])  # settle in the wind
    z = []
    for _ in range(11):
        z.append(sim.x[0][[0, 1, 2, 5]].copy())
        sim.advance(1.0)
    c = correct_model(km, np.array(z), 1.0)
    assert abs(c.lambda_h) < 0.02 and abs(c.lambda_d) < 0.02


def test_correction_rejects_bad_measurements():
    km = KinematicModel(v_h=15.0, v_d=9.0, psi_dot_max=0.1)
    with pytest.raises(ValueError, match="measurements"):
        correct_model(km, np.zeros((1, 4)), 1.0)


@pytest.mark.parametrize("window_s, tau", [(10.0, 28.0), (10.0, 2.0), (0.5, 30.0), (60.0, 10.0)])
def test_window_gust_variance_is_the_variance_of_the_window_mean(window_s, tau):
    """Against the double integral of the exponential autocorrelation over the window."""
    n = 801
    t = np.linspace(0.0, window_s, n)
    w = np.full(n, window_s / (n - 1))
    w[[0, -1]] /= 2  # trapezoid
    cov = 1.7 ** 2 * np.exp(-np.abs(t[:, None] - t[None, :]) / tau)
    assert window_gust_variance(1.7, tau, window_s) == pytest.approx(w @ cov @ w / window_s ** 2, rel=1e-4)


def test_speed_prior_matches_sampled_dispersed_vehicles():
    """The first-order prior against the spread of 200 vehicles dispersed at 15 %
    (3 sigma), each trimmed: within sampling error (~10 % at 200 draws)."""
    lin = np.array(speed_prior_std(0.15, 0.25))
    rng = np.random.default_rng(11)
    g = [glide(ParafoilParams().dispersed(rng, 0.15), 0.25) for _ in range(200)]
    mc = np.std([[x.horizontal_speed for x in g], [x.sink_rate for x in g]], axis=1, ddof=1)
    np.testing.assert_allclose(lin, mc, rtol=0.2)
    assert speed_prior_std(0.0, 0.25) == (0.0, 0.0)


def test_speed_filter_is_the_bayesian_mean_in_still_air_and_shrinks_gusts():
    prior = (0.1, 0.2)
    r = 0.05
    calm = SpeedFilter(prior, "none", 19.0, 10.0, r)
    assert calm.posterior_std == prior
    ys = [(0.3, -0.1), (0.25, -0.15), (0.35, -0.05), (0.3, -0.12)]
    for k, (yh, yd) in enumerate(ys):
        got = calm.update(15.0 + 10 * k, 1200.0 - 100 * k, yh, yd)
        n = k + 1
        # prior N(0, p^2), n measurements of noise r^2: (sum y / r^2) / (n / r^2 + 1 / p^2)
        want = [sum(y[i] for y in ys[:n]) / r ** 2 / (n / r ** 2 + 1 / prior[i] ** 2) for i in range(2)]
        assert got == pytest.approx(want, rel=1e-12)
        assert calm.posterior_std == pytest.approx([(n / r ** 2 + 1 / p ** 2) ** -0.5 for p in prior], rel=1e-12)
    # light turbulence above 600 m: the same persistent 1 m/s in every window is mostly
    # gust (2.2 m/s over 28 s); a vehicle stated nominal is never corrected
    gusty = SpeedFilter(prior, "light", 19.0, 10.0, r)
    for k in range(8):
        lam = gusty.update(15.0 + 10 * k, 1200.0 - 50 * k, 1.0, 1.0)
    assert 0.0 < lam[0] < 0.05 and 0.0 < lam[1] < 0.1
    # at one altitude the filter is the exact posterior of the linear-Gaussian model
    # y_k = lambda + g_k + v_k, g a stationary AR(1) of the window-mean variance
    f = SpeedFilter(prior, "light", 19.0, 10.0, r)
    var, tau = f.gust(1000.0)
    rng = np.random.default_rng(5)
    ys = rng.normal(0.3, 1.5, size=(6, 2))
    times = 15.0 + 10.0 * np.arange(6)
    for k, (yh, yd) in enumerate(ys):
        got = f.update(times[k], 1000.0, yh, yd)
        n = k + 1
        for i in range(2):
            phi = np.exp(-np.abs(times[:n, None] - times[None, :n]) / tau[i])
            S = var[i] * phi + r ** 2 * np.eye(n)
            one = np.ones(n)
            Si = np.linalg.inv(S)
            want = (one @ Si @ ys[:n, i]) / (one @ Si @ one + 1.0 / prior[i] ** 2)
            assert got[i] == pytest.approx(want, rel=1e-9, abs=1e-12)
            assert f.posterior_std[i] == pytest.approx((one @ Si @ one + 1.0 / prior[i] ** 2) ** -0.5, rel=1e-9)
    nominal = SpeedFilter((0.0, 0.0), "none", 19.0, 10.0, r)
    assert nominal.update(15.0, 1000.0, 0.4, 0.4) == (0.0, 0.0)
    with pytest.raises(ValueError, match="misfit_std"):
        SpeedFilter(prior, "light", 19.0, 10.0, 0.0)
    with pytest.raises(ValueError, match="window_s"):
        window_gust_variance(1.0, 10.0, -1.0)

"""NMPC (eq. 27-31) and moving-horizon correction (eq. 26) against independent truth:
the truth simulator's integration, closed-form kinematics, the trim relation."""

import dataclasses
import json

import numpy as np
import pytest

from paraswarm.control.correction import (CorrectionSettings, SpeedFilter, correct_model, speed_prior_std,
                                          window_gust_variance)
from paraswarm.control.nmpc import NMPCSettings, NMPCTracker, TurnRateMap
from paraswarm.models import KinematicModel, ParafoilParams, trim
from paraswarm.models.sixdof import controls_sa_to_lr
from paraswarm.models.trim import glide
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind.field import WindField


@pytest.fixture(scope="module")
def tracker():
    return NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def x_trim():
    x = trim(None, 0.25, 0.0).state.copy()
    x[2] = 1000.0
    return x


# -------------------------------------------------------------- correction (eq. 26)
@pytest.mark.parametrize("estimate_wind", [False, True])
def test_correction_recovers_speeds_and_wind_exactly(estimate_wind):
    km = KinematicModel(v_h=15.0, v_d=9.0, psi_dot_max=0.1, w_x=3.0)
    truth = dataclasses.replace(km, lambda_h=0.8, lambda_d=-0.4,
                                w_x=3.0 + (0.6 if estimate_wind else 0.0), w_y=(-0.3 if estimate_wind else 0.0))
    x = np.array([0.0, 0.0, 1000.0, 0.3])
    z = [x]
    for k in range(10):
        x = truth.propagate(x, 0.05 * np.sin(k), 1.0)
        z.append(x)
    s = CorrectionSettings(r_lambda=0.0, r_wind=0.0, estimate_wind=estimate_wind, lambda_bound=float("inf"))
    c = correct_model(km, np.array(z), 1.0, s)
    assert (c.lambda_h, c.lambda_d) == pytest.approx((0.8, -0.4), abs=1e-9)
    if estimate_wind:
        assert c.wind_correction == pytest.approx((0.6, -0.3), abs=1e-9)
    assert c.residual_rms_m < 1e-9
    # regularisation shrinks the estimate toward the uncorrected model
    shrunk = correct_model(km, np.array(z), 1.0, CorrectionSettings(r_lambda=100.0, lambda_bound=float("inf")))
    assert abs(shrunk.lambda_h) < 0.8 and abs(shrunk.lambda_d) < 0.4
    # the bound of the box-constrained form is active where the estimate exceeds it
    if not estimate_wind:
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


# --------------------------------------------------------------------- NMPC
def test_nmpc_prediction_matches_the_truth_simulator(tracker, x_trim):
    """The NMPC's discretised nominal model (eq. 28) against the truth simulator's
    integration of the same equations in the same constant wind."""
    U = [(0.25, 0.3)] * 5 + [(0.1, -0.5)] * 5
    sim = TruthSimulator([ParafoilParams()], x_trim[None], WindField(3.0, "none", 1), SimConfig(dt=0.01))
    x = x_trim
    for u in U:
        x = tracker.predict(x, u)
        sim.advance(1.0, controls_sa_to_lr(np.array(u))[None])
    assert np.max(np.abs(x[:3] - sim.x[0, :3])) < 0.05
    assert abs(x[5] - sim.x[0, 5]) < 1e-3


def test_turn_rate_map_inverts_the_trim_relation():
    m = TurnRateMap(None, 0.25)
    for rate in (0.0, 0.02, -0.05, 0.08):
        ds, da = m.controls(rate)
        assert 0.0 <= ds and ds + abs(da) <= 1.0 + 1e-12
        assert trim(None, ds, da).turn_rate == pytest.approx(rate, abs=2e-3)


def test_nmpc_tracks_a_reference_flown_by_its_own_model(tracker, x_trim):
    """Reference = the nominal model flown under a known control sequence: the NMPC
    reproduces the path within a metre and its commands satisfy eq. 30."""
    u_true = [(0.25, 0.4)] * tracker.settings.horizon
    x = x_trim
    ref = []
    for u in u_true:
        x = tracker.predict(x, u)
        ref.append([x[0], x[1], x[2], x[5]])
    tracker.reset()
    rates = np.full(tracker.settings.horizon, trim(None, 0.25, 0.4).turn_rate)
    for _ in range(3):
        res = tracker.solve(x_trim, np.array(ref), rates)
    assert res.success
    U = res.u
    assert np.all(U[:, 0] >= -1e-9) and np.all(U[:, 0] + np.abs(U[:, 1]) <= 1 + 1e-9)
    x = x_trim
    for u in U:
        x = tracker.predict(x, u)
    assert np.hypot(x[0] - ref[-1][0], x[1] - ref[-1][1]) < 1.0


def _straight_reference(tracker, x0, u=(0.25, 0.0)):
    x, ref = x0, []
    for _ in range(tracker.settings.horizon):
        x = tracker.predict(x, u)
        ref.append([x[0], x[1], x[2], x[5]])
    return np.array(ref)


def _rollout(tracker, x0, U):
    out, x = [], x0
    for u in U:
        x = tracker.predict(x, u)
        out.append(x[:3].copy())
    return np.array(out)


def test_nmpc_separation_term_opens_the_distance_to_a_neighbour(x_trim):
    """A neighbour parked on the reference path 8 s ahead: without the separation term
    the NMPC flies through it; with it the rolled-out horizon keeps clear by more, and a
    neighbour out of range changes nothing (the hinge is inactive)."""
    sep = NMPCTracker(NMPCSettings(max_iter=6), trim_brake=0.25, separation_m=60.0, wind=(3.0, 0.0, 0.0))
    ref = _straight_reference(sep, x_trim)
    N = sep.settings.horizon
    rates = np.zeros(N)
    here = np.tile(ref[7, :3] + [0.0, 5.0, 0.0], (1, N, 1))  # (1, N, 3), 5 m beside the path
    far = here + [0.0, 0.0, 500.0]
    sep.reset()
    plain = sep.solve(x_trim, ref, rates)
    sep.reset()
    away = sep.solve(x_trim, ref, rates, neighbours=here)
    sep.reset()
    inactive = sep.solve(x_trim, ref, rates, neighbours=far)
    d_plain = np.min(np.linalg.norm(_rollout(sep, x_trim, plain.u) - here[0], axis=1))
    d_away = np.min(np.linalg.norm(_rollout(sep, x_trim, away.u) - here[0], axis=1))
    assert away.success and d_plain < 20.0 and d_away > d_plain + 15.0
    np.testing.assert_allclose(inactive.u, plain.u, atol=1e-12)
    U = away.u
    assert np.all(U[:, 0] >= -1e-9) and np.all(U[:, 0] + np.abs(U[:, 1]) <= 1 + 1e-9)  # eq. 30


def test_nmpc_separation_needs_its_radius(x_trim):
    tr = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    ref = _straight_reference(tr, x_trim)
    with pytest.raises(ValueError, match="separation_m"):
        tr.solve(x_trim, ref, np.zeros(len(ref)), neighbours=np.zeros((1, len(ref), 3)))


# the ground crossed in the first, a middle, the last interval; beyond the horizon (extrapolated)
@pytest.mark.parametrize("h0", [8.0, 45.0, 95.0, 150.0])
def test_nmpc_touchdown_term_jacobian_matches_finite_differences(x_trim, h0):
    tr = NMPCTracker(NMPCSettings(q_landing=4.0, landing_extension_s=10.0), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    x0 = x_trim.copy()
    x0[2] = h0
    N = tr.settings.horizon
    U = np.tile([0.3, 0.15], N)
    ctx = tr.context(x0, landing=(150.0, 20.0, 0.0))
    _check_touchdown_jacobian(tr, ctx, x0, U)


def _check_touchdown_jacobian(tr, ctx, x0, U):
    """The touchdown term's residuals at ``U`` (active) and its Jacobian against central
    differences; returns the horizon's outputs and the residuals."""
    N = tr.settings.horizon
    P, dP = (np.asarray(v) for v in tr._horizon(x0, U, ctx.wind))
    r, J = tr._touchdown(ctx, P.ravel(), dP)
    assert np.linalg.norm(r) > 10.0  # active
    eps, Jn = 1e-6, np.zeros_like(J)
    for j in range(2 * N):
        e = np.zeros(2 * N)
        e[j] = eps
        rp, rm = (tr._touchdown(ctx, np.asarray(tr._horizon_value(x0, U + sgn * e, ctx.wind)).ravel())[0]
                  for sgn in (1, -1))
        Jn[:, j] = (rp - rm) / (2 * eps)
    np.testing.assert_allclose(J, Jn, atol=1e-6 * max(1.0, np.abs(J).max()))
    return P, r


def test_nmpc_touchdown_term_is_continuous_where_the_extrapolation_takes_over(x_trim):
    """Landing altitude just below / just above the horizon's last altitude: the
    crossing in the last interval and the extrapolation from the last state agree."""
    tr = NMPCTracker(NMPCSettings(landing_extension_s=10.0), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    x0 = x_trim.copy()
    x0[2] = 120.0
    U = np.tile([0.3, 0.15], tr.settings.horizon)
    P = np.asarray(tr._horizon_value(x0, U, tr.context(x0).wind)).ravel()
    h_end = P[-2]
    out = []
    for zf in (h_end - 1e-7, h_end + 1e-7):
        out.append(tr._touchdown(tr.context(x0, landing=(150.0, 20.0, zf)), P)[0])
    np.testing.assert_allclose(out[0], out[1], atol=1e-5)
    assert np.linalg.norm(out[0]) > 10.0


def _ground_crossing(a, b):
    """(x, y) where the straight segment between states ``a`` and ``b`` meets h = 0."""
    return a[:2] + a[2] / (a[2] - b[2]) * (b[:2] - a[:2])


def _land_on(tr, x0, point, steps=20):
    """Fly ``tr``'s own model under its NMPC (receding horizon, the straight trim glide
    from ``x0`` as reference) to the ground; the touchdown point (x, y)."""
    N = tr.settings.horizon
    x, glide = x0, [x0]
    for _ in range(steps + N):
        glide.append(tr.predict(glide[-1], (0.25, 0.0)))
    ref = np.array([[g[0], g[1], g[2], g[5]] for g in glide[1:]])
    tr.reset()
    for n in range(steps):
        res = tr.solve(x, ref[n:n + N], np.zeros(N), landing=(*point, 0.0))
        xn = tr.predict(x, res.u[0])
        if xn[2] <= 0.0:
            return _ground_crossing(x, xn)
        x = xn
    raise AssertionError("did not land")


def test_nmpc_touchdown_term_steers_the_landing_onto_the_point(x_trim):
    """The last 80 m of a straight glide whose reference lands 30 m beside the point:
    without the term the NMPC lands on the reference, with it near the point; at
    altitude (the horizon far above the ground) the term changes nothing."""
    x0 = x_trim.copy()
    x0[2] = 80.0
    plain = NMPCTracker(NMPCSettings(q_landing=0.0), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    homing = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))  # the default weight
    glide = [x0]
    while glide[-1][2] > 0.0:
        glide.append(plain.predict(glide[-1], (0.25, 0.0)))
    ref_td = _ground_crossing(glide[-2], glide[-1])
    heading = np.array([np.cos(x0[5]), np.sin(x0[5])])
    point = ref_td + 30.0 * np.array([-heading[1], heading[0]])  # 30 m to the left
    miss_plain = np.linalg.norm(_land_on(plain, x0, point) - point)
    miss_homing = np.linalg.norm(_land_on(homing, x0, point) - point)
    assert miss_plain > 25.0 and miss_homing < 0.5 * miss_plain
    ref = _straight_reference(plain, x_trim)  # 1000 m up: the horizon never reaches z_f
    plain.reset()
    homing.reset()
    u0 = plain.solve(x_trim, ref, np.zeros(len(ref))).u
    u1 = homing.solve(x_trim, ref, np.zeros(len(ref)), landing=(*point, 0.0)).u
    np.testing.assert_allclose(u1, u0, atol=1e-12)


def test_explained_wind_recovers_the_flown_wind_from_the_truth_simulator(x_trim):
    """The observer's interval fit (one Gauss-Newton step per interval, each from the
    last estimate) against the truth simulator flying the nominal vehicle in a wind
    2 m/s stronger than the one the tracker knows, turning."""
    tr = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(1.0, 0.0, 0.0))
    sim = TruthSimulator([ParafoilParams()], x_trim[None], WindField(3.0, "none", 1), SimConfig(dt=0.01))
    w, x, u = tr.wind.copy(), x_trim.copy(), np.array([0.25, 0.2])
    for _ in range(4):
        sim.advance(1.0, controls_sa_to_lr(u)[None])
        w = tr.explained_wind(x, u, sim.x[0], w)
        x = sim.x[0].copy()
    np.testing.assert_allclose(w, [3.0, 0.0, 0.0], atol=0.02)
    w3 = tr.explained_wind(x_trim, u, x_trim, (1.0, 0.0, 0.7))  # a state that did not move: a large fit
    w2 = tr.explained_wind(x_trim, u, x_trim, (1.0, 0.0, 0.7), axes=2)
    assert abs(w3[2] - 0.7) > 0.1 and w2[2] == 0.7  # two axes: the vertical component stays
    assert np.abs(w2[:2] - (1.0, 0.0)).max() > 1.0


def _gust_solve(tr, x0, gust=None, tau=None, ref=None):
    ref = _straight_reference(tr, x0) if ref is None else ref
    tr.reset()
    return tr.solve(x0, ref, np.zeros(len(ref)), landing=(150.0, 20.0, 0.0), gust=gust, gust_tau_s=tau).u


def test_a_held_gust_is_the_wind_it_adds(x_trim):
    """``gust`` with infinite correlation times flies as a tracker that knows the
    known wind plus the gust (horizon, glide-path weights and the touchdown
    extension alike)."""
    x0 = x_trim.copy()
    x0[2] = 150.0  # the touchdown extension active
    g = np.array([0.8, -0.5, 0.0])
    known = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    total = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.8, -0.5, 0.0))
    ref = _straight_reference(known, x0)
    u_held = _gust_solve(known, x0, g, np.inf, ref)
    np.testing.assert_allclose(u_held, _gust_solve(total, x0, ref=ref), atol=1e-9)
    assert np.abs(u_held - _gust_solve(known, x0)).max() > 1e-3  # the gust changes the commands
    np.testing.assert_allclose(_gust_solve(known, x0, np.zeros(3), 5.0), _gust_solve(known, x0), atol=1e-12)
    with pytest.raises(ValueError, match="gust_tau_s"):
        _gust_solve(known, x0, g)


@pytest.mark.parametrize("h0", [45.0, 150.0])
def test_a_decaying_gust_is_the_gauss_markov_mean(x_trim, h0):
    """Interval winds ``w + g exp(-(l + 1/2) T / tau)``; the touchdown extension
    displaced by the gust's integral over the extension (quadrature), and the
    touchdown term's Jacobian with the gust on against finite differences."""
    tr = NMPCTracker(NMPCSettings(q_landing=4.0), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    g, tau = np.array([0.9, -0.6, 0.3]), np.array([12.0, 9.0, 4.0])
    x0 = x_trim.copy()
    x0[2] = h0
    ctx = tr.context(x0, landing=(150.0, 20.0, 0.0), gust=g, gust_tau_s=tau)
    N, T = tr.settings.horizon, tr.period_s
    for l in (0, 3, N - 1):
        np.testing.assert_allclose(ctx.wind[:, l], tr.wind + g * np.exp(-(l + 0.5) * T / tau), rtol=1e-14)
    U = np.tile([0.3, 0.15], N)
    P, r = _check_touchdown_jacobian(tr, ctx, x0, U)
    if h0 > 100.0:  # the horizon ends in the air: the extension's gust drift by quadrature
        drifted = r
        plain = tr._touchdown(dataclasses.replace(ctx, drift=None), P.ravel())[0]
        tau_ext = float(P.ravel()[-2]) / (tr._vd + tr.wind[2])
        s = np.linspace(N * T, N * T + tau_ext, 20001)
        quad = np.trapezoid(g[:2, None] * np.exp(-s[None, :] / tau[:2, None]), s, axis=1)
        np.testing.assert_allclose((drifted - plain) / (2.0 * ctx.landing_rho), quad, rtol=1e-6)


@pytest.mark.parametrize("kw", [{"horizon": 0}, {"q_psi": -1.0}, {"substeps": 0},
                                {"q_separation": -1.0}, {"separation_margin_m": -1.0}, {"q_landing": -1.0},
                                {"landing_extension_s": -1.0}, {"wind_observer_s": -1.0},
                                {"max_time_s": 0.0}, {"wind_observer_axes": 1},
                                {"wind_observer_s": float("nan")}, {"wind_observer_axes": 2.0}])
def test_nmpc_settings_reject_bad_values(kw):
    with pytest.raises(ValueError, match=f"NMPCSettings.{next(iter(kw))}"):
        NMPCSettings(**kw)


@pytest.mark.parametrize("kw", [{"period_s": 0.0}, {"trim_brake": 1.0}, {"trim_brake": -0.1},
                                {"separation_m": 0.0}])
def test_nmpc_tracker_rejects_bad_scenario_values(kw):
    with pytest.raises(ValueError, match=f"NMPCTracker: {next(iter(kw))}"):
        NMPCTracker(NMPCSettings(), **kw)


# ----------------------------------------------------------------- closed loop
def test_run_only_flies_one_parafoil_and_writes_the_summary(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    res = CliRunner().invoke(main, ["run", "paper", "--out", str(tmp_path), "--only", "4", "--seed", "2",
                                    "--no-compare", "--no-verify-pricing", "--no-nmpc-separation",
                                    "--no-wind-observer"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())
    from paraswarm.settings import Settings

    # the whole effective tree: the defaults with the options' short forms, nothing else
    assert Settings.from_dict(s["settings"]) == Settings().replace(
        run={"neighbour_radius_m": 0.0, "verify_pricing": False}, nmpc={"wind_observer_s": 0.0})
    assert s["only"] == 4
    for key in ("touchdown", "landing_error_m", "max_landing_error_m"):
        assert key in s
    assert set(s["timing_s"]) >= {"nmpc_median", "nmpc_max", "correction_max", "guidance_max"}
    assert s["flown"] == [4] and len(s["touchdown"]) == 1
    td = np.array(s["touchdown"][0])
    point = np.array(s["landing_points"][s["assignment"][3]])
    assert np.hypot(*(td - point)) == pytest.approx(s["landing_error_m"][0])
    assert s["corrections"]["4"] and s["complete"] is True
    rows = np.loadtxt(tmp_path / "trajectories.csv", delimiter=",", skiprows=1)
    assert rows[-1, 4] == pytest.approx(0.0, abs=1e-6) and np.all(rows[:, 1] == 4)
    res = CliRunner().invoke(main, ["run", "paper", "--out", str(tmp_path), "--only", "7"])
    assert res.exit_code == 2 and "--only 7" in res.output

"""The NMPC tracker (eq. 27-31; paraswarm.control.nmpc) against independent truth: the
truth simulator's integration, its own model flown open loop, the trim relation,
finite differences of the touchdown term."""

import dataclasses

import numpy as np
import pytest

from paraswarm.control.nmpc import NMPCSettings, NMPCTracker, TurnRateMap
from paraswarm.models import ParafoilParams, trim
from paraswarm.models.sixdof import controls_sa_to_lr
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind.field import WindField


@pytest.fixture(scope="module")
def tracker():
    return NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))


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


@pytest.mark.slow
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


@pytest.mark.slow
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
                                {"max_time_s": 0.0}, {"wind_observer_s": float("nan")}])
def test_nmpc_settings_reject_bad_values(kw):
    with pytest.raises(ValueError, match=f"NMPCSettings.{next(iter(kw))}"):
        NMPCSettings(**kw)


@pytest.mark.parametrize("kw", [{"period_s": 0.0}, {"trim_brake": 1.0}, {"trim_brake": -0.1},
                                {"separation_m": 0.0}])
def test_nmpc_tracker_rejects_bad_scenario_values(kw):
    with pytest.raises(ValueError, match=f"NMPCTracker: {next(iter(kw))}"):
        NMPCTracker(NMPCSettings(), **kw)


#: A vehicle 1 s after release into moderate turbulence in a 6 m/s wind: nose 74 deg
#: down at 39 m/s (the paper's parafoil 5 released on such a day).
_DIVE = np.array([88.89, -657.92, 1303.03, -0.2572, -1.2969, 0.5064, 39.262, -0.0661, -0.3992, 0.01455, -1.1277,
                  0.02775])


def test_a_prediction_whose_rk4_step_diverges_is_integrated_at_a_finer_step():
    """From the dive the interval's four RK4 steps leave their stability region (the state
    goes non-finite); :meth:`predict` then integrates at a tenth of the step and agrees
    with a high-accuracy integration of the same model."""
    from scipy.integrate import solve_ivp

    from paraswarm.models.sixdof import dynamics_functions

    nm = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(6.0, 0.0, 0.0))
    u = np.array([1.0, 0.0])
    assert not np.all(np.isfinite(np.asarray(nm._step(_DIVE, u, nm.wind)).ravel()))
    f = dynamics_functions().f_sa
    p = ParafoilParams().to_vector()
    ref = solve_ivp(lambda t, x: np.asarray(f(x, u, nm.wind, p)).ravel(), (0.0, 1.0), _DIVE, rtol=1e-10,
                    atol=1e-10, method="DOP853").y[:, -1]
    got = nm.predict(_DIVE, u)
    np.testing.assert_allclose(got[:3], ref[:3], atol=0.05)
    np.testing.assert_allclose(got[6:9], ref[6:9], atol=0.05)


@pytest.mark.parametrize("bad", ["start", "reference"])
def test_a_non_finite_start_or_reference_is_a_reported_failure_not_an_exception(x_trim, bad):
    """A NaN start or reference (a diverged prediction upstream) returns a failed solve
    with the trim command, never a QP built with NaN bounds."""
    nm = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(3.0, 0.0, 0.0))
    N = nm.settings.horizon
    x0 = x_trim.copy()
    ref = np.tile([x0[0], x0[1], x0[2], x0[5]], (N, 1)) + np.outer(np.arange(1, N + 1), [16.0, 0.0, -10.0, 0.0])
    if bad == "start":
        x0[4] = np.nan
    else:
        ref[3, 0] = np.nan
    res = nm.solve(x0, ref, np.zeros(N))
    assert not res.success and res.status == "non_finite_input"
    assert np.all(np.isfinite(res.u)) and np.allclose(res.u[:, 0], 0.25) and np.allclose(res.u[:, 1], 0.0)


def test_a_horizon_that_diverges_from_its_start_is_a_reported_failure(x_trim):
    """From the dive, the horizon's rollouts at the interval's RK4 step diverge: the solve
    reports it and returns the shifted previous solution, finite, within eq. 30."""
    nm = NMPCTracker(NMPCSettings(), trim_brake=0.25, wind=(6.0, 0.0, 0.0))
    N = nm.settings.horizon
    x0 = _DIVE
    ref = np.tile([x0[0], x0[1], x0[2], x0[5]], (N, 1)) + np.outer(np.arange(1, N + 1), [20.0, 0.0, -10.0, 0.0])
    res = nm.solve(x0, ref, np.zeros(N))
    assert not res.success and res.status == "non_finite_prediction"
    assert np.all(np.isfinite(res.u)) and np.all(res.u[:, 0] >= 0) and np.all(np.abs(res.u).sum(axis=1) <= 1 + 1e-12)

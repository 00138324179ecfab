"""The wind by height: forecast profiles, the forecast error, its estimation, and eq. 11
in a wind that varies with height (against integration of eq. 10)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.coordination.sensing import WindSensing
from paraswarm.models.kinematic import KinematicModel
from paraswarm.planning.landing import WIND_KNOTS, LandingOCP, LandingProblem
from paraswarm.scenario import ScenarioError, load_scenario, loads_scenario
from paraswarm.scenario.io import dumps_scenario
from paraswarm.settings import EstimationSettings
from paraswarm.wind import WindField
from paraswarm.wind.estimation import EstimatedProfile, ProfileEstimator
from paraswarm.wind.forecast import ForecastError
from paraswarm.wind.profile import WindProfile


# ------------------------------------------------------------------ profiles
@pytest.mark.parametrize("h", [0.0, 37.0, 400.0, 1234.5])
def test_power_law_and_its_height_average_in_closed_form(h):
    p = WindProfile(kind="power", speed=3.0, direction_deg=30.0, shear_exponent=0.14, reference_height_m=10.0)
    s = 3.0 * (h / 10.0) ** 0.14
    np.testing.assert_allclose(p.at(h)[0], s * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))]))
    if h > 0:  # mean of s (h'/10)^a over [0, h] = s(h) / (1 + a)
        np.testing.assert_allclose(np.hypot(*p.mean_between(0.0, h)), s / 1.14, rtol=2e-3)


def test_table_profile_is_linear_in_speed_and_direction_and_held_beyond():
    p = WindProfile(kind="table", table=((100.0, 2.0, 0.0), (500.0, 6.0, 40.0)))
    np.testing.assert_allclose(p.at(300.0)[0], 4.0 * np.array([math.cos(math.radians(20)), math.sin(math.radians(20))]))
    np.testing.assert_allclose(p.at(0.0)[0], [2.0, 0.0])
    np.testing.assert_allclose(p.at(900.0)[0], p.at(500.0)[0])
    # Exact height average of a piecewise-linear x component (speed 2 -> 6 at direction 0).
    q = WindProfile(kind="table", table=((0.0, 2.0, 0.0), (400.0, 6.0, 0.0)))
    np.testing.assert_allclose(q.mean_between(0.0, 400.0), [4.0, 0.0], atol=1e-9)


def test_table_directions_turn_the_shorter_way():
    p = WindProfile(kind="table", table=((0.0, 4.0, 350.0), (100.0, 4.0, 10.0)))
    np.testing.assert_allclose(p.at(50.0)[0], [4.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("bad", [dict(kind="spiral"), dict(speed=-1.0),
                                 dict(kind="table", table=((0.0, 2.0, 0.0), (0.0, 3.0, 0.0)))])
def test_bad_profiles_are_refused(bad):
    with pytest.raises(ValueError):
        WindProfile(**bad)


def _with_wind(text: str, wind: str) -> str:
    return text.replace('turbulence = "light"\n', 'turbulence = "light"\n' + wind, 1)


@pytest.mark.parametrize("wind", [
    'profile = "power"\nshear_exponent = 0.2\nreference_height_m = 20.0\ndirection_deg = 15.0\n',
    'profile = "table"\ntable = [[0.0, 2.0, 0.0], [500.0, 5.0, 15.0], [1500.0, 8.0, 30.0]]\n',
    'turbulence_field = "shared"\n\n[wind.forecast_error]\nspeed_std = 1.5\ndirection_std_deg = 20.0\n',
])
def test_wind_fields_round_trip_through_the_scenario_file(wind):
    text = _with_wind(dumps_scenario(load_scenario("paper")), wind)
    if "table" in wind:  # the table gives the speeds
        text = text.replace("speed = 3.0\n", "", 1)
    sc = loads_scenario(text)
    again = loads_scenario(dumps_scenario(sc))
    assert again.wind == sc.wind and sc.wind != load_scenario("paper").wind


@pytest.mark.parametrize("wind, field", [
    ('profile = "log"\n', "wind.profile"),
    ('profile = "table"\n', "wind.table"),
    ('profile = "table"\ntable = [[0.0, 2.0, 0.0], [0.0, 3.0, 0.0]]\n', r"wind.table\[1\]"),
    ('profile = "table"\ntable = [[0.0, 2.0]]\n', r"wind.table\[0\]"),
    ('profile = "table"\ntable = [[0.0, 2.0, 0.0]]\ndirection_deg = 5.0\n', "wind.direction_deg"),
    ('table = [[0.0, 2.0, 0.0]]\n', "wind.table"),
    ('reference_height_m = 0.0\n', "wind.reference_height_m"),
    ('\n[wind.forecast_error]\nspeed_std = -1.0\n', "wind.forecast_error.speed_std"),
    ('\n[wind.forecast_error]\nlayer_m = 0.0\n', "wind.forecast_error.layer_m"),
    ('\n[wind.forecast_error]\nspeed_sd = 1.0\n', "wind.forecast_error.speed_sd"),
    ('shear_exponent = 0.2\n', "wind.shear_exponent'?: is used with profile = \"power\" only"),
    ('profile = "table"\ntable = [[0.0, 2.0, 0.0]]\n', None),
])
def test_bad_wind_fields_name_the_field(wind, field):
    from paraswarm.scenario import ScenarioError
    text = _with_wind(dumps_scenario(load_scenario("paper")), wind)
    if field is None:  # a table with the paper's speed line left in: speed is the table's
        field = "wind.speed'?: the table's rows give the speeds"
    with pytest.raises(ScenarioError, match=field):
        loads_scenario(text, "s.toml")


@pytest.mark.parametrize("direction, heading", [(0.0, 180.0), (90.0, 270.0), (-30.0, 150.0)])
def test_the_default_landing_heading_is_into_the_forecasts_wind(direction, heading):
    text = _with_wind(dumps_scenario(load_scenario("paper")), f"direction_deg = {direction}\n")
    text = text.replace("heading_deg = 180.0\n", "")
    assert loads_scenario(text).landing.heading_deg == pytest.approx(heading)


# ------------------------------------------------------------------ forecast error
def test_forecast_error_has_its_standard_deviations_and_correlation_height():
    spec = ForecastError(speed_std=1.5, direction_std_deg=20.0, layer_m=300.0)
    draws = [spec.draw(s) for s in range(400)]
    ds = np.array([d.errors([100.0, 400.0, 1600.0])[0] for d in draws])
    dd = np.array([d.errors([100.0, 400.0])[1] for d in draws])
    np.testing.assert_allclose(ds.std(axis=0), 1.5, rtol=0.12)
    np.testing.assert_allclose(np.degrees(dd.std(axis=0)), 20.0, rtol=0.12)
    rho = np.corrcoef(ds[:, 0], ds[:, 1])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.1)  # 300 m apart: e^-1
    assert abs(np.corrcoef(ds[:, 0], ds[:, 2])[0, 1]) < 0.15  # 1500 m apart: e^-5


def test_the_truth_mean_is_the_forecast_turned_and_stretched():
    fc = WindProfile(kind="power", speed=3.0)
    wf = WindField(3.0, "none", 1, seed=4, forecast_error=ForecastError(1.0, 10.0, 200.0), profile=fc)
    h = np.array([50.0, 700.0])
    ds, dd = wf.error.errors(h)
    w = wf.mean_at(h)
    np.testing.assert_allclose(np.hypot(w[:, 0], w[:, 1]), np.hypot(*fc.at(h).T) + ds)
    np.testing.assert_allclose(np.arctan2(w[:, 1], w[:, 0]), dd)
    exact = WindField(3.0, "none", 1, seed=4, forecast_error=ForecastError(), profile=fc)
    np.testing.assert_allclose(exact.mean_at(h)[:, :2], fc.at(h))


def test_a_speed_error_larger_than_the_speed_leaves_calm():
    fc = WindProfile(kind="power", speed=0.5)
    wf = WindField(0.5, "none", 1, seed=4, forecast_error=ForecastError(5.0, 0.0, 200.0), profile=fc)
    h = np.linspace(0.0, 2000.0, 401)
    ds, _ = wf.error.errors(h)
    w = wf.mean_at(h)
    assert np.any(np.hypot(*fc.at(h).T) + ds < 0)  # the draw has such heights
    np.testing.assert_allclose(np.hypot(w[:, 0], w[:, 1]), np.maximum(np.hypot(*fc.at(h).T) + ds, 0.0))
    assert np.all(w[:, 0] >= -1e-12)  # never reversed


# ------------------------------------------------------------------ estimation
def test_estimator_without_samples_is_the_forecast():
    est = ProfileEstimator(1.5, 300.0)
    np.testing.assert_array_equal(est.deviation([0.0, 500.0]), 0.0)


def test_estimator_is_the_gauss_markov_conditional_mean():
    """One nearly noise-free sample d at h0: the mean at h is d exp(-|h - h0| / layer)."""
    est = ProfileEstimator(1.5, 300.0, bin_m=10.0)
    est.add(1, 605.0, [2.0, -1.0], 1e-4)
    h = np.array([605.0, 305.0, 5.0, 905.0])
    expect = np.exp(-np.abs(h - 605.0) / 300.0)[:, None] * [2.0, -1.0]
    np.testing.assert_allclose(est.deviation(h), expect, rtol=1e-6)


def test_estimator_recovers_a_sampled_profile_and_pools_vehicles():
    rng = np.random.default_rng(1)
    truth = lambda h: np.column_stack([np.sin(h / 400.0), 0.5 * np.cos(h / 300.0)])  # noqa: E731
    est = ProfileEstimator(1.5, 300.0)
    for v in range(6):
        for h in np.arange(1200.0, 0.0, -5.0):
            est.add(v, h, truth(np.array([h]))[0] + rng.normal(0, 1.0, 2), 1.0)
    grid = np.arange(50.0, 1150.0, 50.0)
    assert np.abs(est.deviation(grid) - truth(grid)).max() < 0.35
    h, _, var = est.observations()
    assert h.size == 49 and np.allclose(var, 1.0 / 6)  # 25 m bins from 0 to 1200 m, six vehicles each


def test_estimated_profile_is_the_forecast_plus_the_deviation():
    fc = WindProfile(kind="power", speed=3.0)
    table = np.array([[0.0, 1.0, 0.0], [1000.0, -1.0, 2.0]])
    p = EstimatedProfile(fc, table)
    np.testing.assert_allclose(p.at(500.0), fc.at(500.0) + [[0.0, 1.0]])
    np.testing.assert_allclose(p.mean_between(0.0, 1000.0), fc.mean_between(0.0, 1000.0) + [0.0, 1.0], atol=1e-6)
    assert EstimatedProfile(WindProfile()).uniform and not p.uniform


def test_sensing_sends_the_truth_or_its_estimate():
    fc = WindProfile(speed=3.0)
    wf = WindField(3.0, "light", 1, seed=2, forecast_error=ForecastError(1.5, 20.0, 300.0), profile=fc)
    truth = WindSensing(EstimationSettings(wind="truth"), fc, "light")
    truth.set_truth(wf)
    tb = truth.table(0.0, 1000.0)
    np.testing.assert_allclose(tb[tb[:, 0] == 600.0, 1:][0], wf.mean_at(600.0)[0, :2] - fc.at(600.0)[0])
    shared = WindSensing(EstimationSettings(wind="shared", ground_station=True), fc, "light")
    assert shared.table(0.0, 1000.0) is None
    shared.station(2.5, wf)  # readings at t = 0, 1, 2 s
    assert shared.estimator.samples == 3 and shared.table(2.5, 1000.0) is not None
    none = WindSensing(EstimationSettings(), fc, "light")
    none.take(0, (500.0, 3.0, 0.0, 1.0))
    assert not none.sends and none.table(0.0, 1000.0) is None


@pytest.mark.parametrize("field,level,ratio", [("shared", "none", 0.25), ("shared", "light", 0.9),
                                               ("per-vehicle", "light", 0.9)])
def test_a_dropsonde_profile_corrects_the_forecast_error(field, level, ratio):
    """Before any vehicle has flown, the fusion of a dropsonde's column (one reading per
    bin from 1100 m down) estimates the true mean profile: over 20 drops with a 1.5 m/s,
    20 deg forecast error, its RMS error below 1000 m is within ``ratio`` of the
    forecast's. In still air the readings are the mean itself (only the model-error
    floor of the fusion is left); in light turbulence (sigma_u 0.9-2.2 m/s, as large as
    the forecast error and correlated over hundreds of metres) one column is a weaker
    sensor."""
    fc = WindProfile(kind="power", speed=3.0)
    grid = np.arange(25.0, 1000.0, 25.0)
    err_fc, err_est = [], []
    for seed in range(20):
        wf = WindField(3.0, level, 1, seed=seed, forecast_error=ForecastError(1.5, 20.0, 300.0), profile=fc,
                       field=field)
        sensing = WindSensing(EstimationSettings(wind="shared", dropsonde=True), fc, level)
        sensing.sonde(wf, 1100.0)
        assert sensing.estimator.samples == 44
        truth = wf.mean_at(grid)[:, :2] - fc.at(grid)
        tb = sensing.table(0.0, 1100.0)
        est = np.column_stack([np.interp(grid, tb[:, 0], tb[:, k]) for k in (1, 2)])
        err_fc.append(np.mean(truth ** 2))
        err_est.append(np.mean((est - truth) ** 2))
    assert math.sqrt(np.mean(err_est)) < ratio * math.sqrt(np.mean(err_fc))


@pytest.mark.parametrize("top", [1100.0, 1130.0, 10.0])
def test_a_dropsonde_reads_the_shared_fields_column_at_bin_centres(top):
    """Its readings are what two vehicles at the landing-area centre at those heights
    meet in the same field at the same time; one per bin, all above the ground."""
    wf = WindField(3.0, "light", 2, seed=3, field="shared")
    h = np.array([800.0, 300.0])
    np.testing.assert_allclose(wf.sonde(h), WindField(3.0, "light", 2, seed=3, field="shared").step(
        h, 12.0, 0.1, position=np.zeros((2, 2))), atol=1e-12)
    sensing = WindSensing(EstimationSettings(wind="shared", dropsonde=True), WindProfile(speed=3.0), "light")
    sensing.sonde(wf, top)
    heights, _, _ = sensing.estimator.observations()
    assert np.all(heights > 0.0) and sensing.estimator.samples == max(math.ceil(top / 25.0), 1)


@pytest.mark.parametrize("settings", [EstimationSettings(wind="shared"), EstimationSettings(wind="none", dropsonde=True)])
def test_no_dropsonde_without_it_or_without_shared_estimation(settings):
    wf = WindField(3.0, "light", 1, seed=1)
    sensing = WindSensing(settings, WindProfile(speed=3.0), "light")
    sensing.sonde(wf, 1000.0)
    assert sensing.table(0.0, 1000.0) is None


# ------------------------------------------------------------------ eq. 11 in a sheared wind
def _paper_start():
    sc = load_scenario("paper")
    x = sc.initial_states()[0]
    km = KinematicModel.from_trim(None, 0.0, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    return km, (float(x[0]), float(x[1]), float(x[2]), float(x[5]))


@pytest.fixture(scope="module")
def sheared():
    """Eq. 11 from paper parafoil 1's release in a power-law wind turned 30 deg, solved with
    the wind by height and with its height average only."""
    prof = WindProfile(kind="power", speed=2.0, direction_deg=30.0, shear_exponent=0.3, reference_height_m=10.0)
    km, x0 = _paper_start()
    mean = prof.mean_between(0.0, x0[2])
    base = LandingProblem(x0=x0, model=KinematicModel(**{**km.__dict__, "w_x": mean[0], "w_y": mean[1]}),
                          target=(50.0, 20.0))
    ocp = LandingOCP()
    layered = ocp.solve_best_branch(base.with_profile(prof.at))
    flat = ocp.solve_best_branch(base)
    return prof, km, layered, flat


def _fly(sol, prof, km):
    """Eq. 10 integrated (DOP853) with the plan's heading rates in the profile's wind at the
    vehicle's height."""
    tr = sol.trajectory

    def rhs(t, x):
        w = prof.at(max(x[2], 0.0))[0]
        return [km.v_h * math.cos(x[3]) + w[0], km.v_h * math.sin(x[3]) + w[1], -km.v_d,
                float(tr.control(np.array([t]))[0])]

    bp = tr.breakpoints
    x = np.array(sol.problem.x0, float)
    out = [x]
    for a, b in zip(bp[:-1], bp[1:]):
        x = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-10, atol=1e-8).y[:, -1]
        out.append(x)
    return bp, np.array(out)


def test_a_plan_in_the_wind_by_height_is_flown_by_eq_10_in_that_wind(sheared):
    prof, km, layered, _ = sheared
    assert layered.success and np.shape(layered.problem.wind) == (WIND_KNOTS, 2)
    bp, xs = _fly(layered, prof, km)
    planned = layered.trajectory.state(bp)
    assert np.abs(xs[:, :2] - planned[:, :2]).max() < 3.0  # every element boundary, m
    assert np.hypot(*(xs[-1, :2] - layered.problem.target)) < 3.0


def test_a_plan_in_the_mean_wind_lands_there_too_but_its_path_is_elsewhere(sheared):
    """The drift of a constant sink depends on the height only, so the mean's plan has the
    same end; on the way its reference is far from where the vehicle is."""
    prof, km, layered, flat = sheared
    bp, xs = _fly(flat, prof, km)
    assert np.hypot(*(xs[-1, :2] - flat.problem.target)) < 3.0
    assert np.abs(xs[:, :2] - flat.trajectory.state(bp)[:, :2]).max() > 40.0


def test_a_uniform_deviation_is_the_same_as_a_stronger_model_wind():
    km, x0 = _paper_start()
    km = KinematicModel(**{**km.__dict__, "w_x": 2.0})
    target = (50.0, 20.0)
    shifted = LandingProblem(x0=x0, model=KinematicModel(**{**km.__dict__, "w_x": 3.0, "w_y": 0.5}), target=target)
    knots = LandingProblem(x0=x0, model=km, target=target, wind=((1.0, 0.5),) * WIND_KNOTS)
    ocp = LandingOCP()
    a, b = ocp.solve_best_branch(shifted), ocp.solve_best_branch(knots)
    assert a.success and b.success
    np.testing.assert_allclose(b.w, a.w, atol=1e-6)


def test_an_agent_plans_in_its_profile_by_height_and_takes_the_coordinators():
    from paraswarm.coordination.agent import Agent
    from paraswarm.loop.coordinated import agent_specs

    sc = load_scenario("campaigns/days/real-air.toml")
    agent = Agent(agent_specs(sc, sc.settings)[0])
    z = np.array([-264.0, -818.96, 1201.99, -0.1])
    prob = agent._problem(z, 0.0, (100.0, 0.0))
    fc = sc.wind.forecast
    np.testing.assert_allclose([prob.model.w_x, prob.model.w_y], fc.mean_between(0.0, 1201.99))
    np.testing.assert_allclose(np.array(prob.wind), fc.at(prob.knot_heights) - fc.mean_between(0.0, 1201.99))
    table = np.array([[0.0, 1.0, -1.0], [2000.0, 1.0, -1.0]])  # the coordinator's: 1 m/s more, 1 m/s across
    agent._take_wind(table)
    prob = agent._problem(z, 0.0, (100.0, 0.0))
    np.testing.assert_allclose([prob.model.w_x, prob.model.w_y], fc.mean_between(0.0, 1201.99) + [1.0, -1.0],
                               atol=1e-9)
    np.testing.assert_allclose(agent._local(500.0)[:2], fc.at(500.0)[0] + [1.0, -1.0])


def test_in_a_profile_eq_26_and_the_observer_start_from_the_wind_at_the_vehicles_height():
    from paraswarm.coordination.agent import Agent
    from paraswarm.loop.coordinated import agent_specs

    sc = load_scenario("campaigns/days/real-air.toml")
    agent = Agent(agent_specs(sc, sc.settings)[0])
    seen = {}
    agent.correction.correct = lambda model, meas, h, applied, wind=None: seen.update(wind=wind)
    z = np.array([0.0, 0.0, 800.0, 0.0])
    agent.meas = [(0.0, z)]
    agent._correct(z)
    np.testing.assert_allclose(seen["wind"][:2], sc.wind.forecast.at(800.0)[0])
    # A glide rebuilt in flight (the escalation) starts its NMPC and observer there too.
    agent._trim(agent.spec)
    for w in (agent.nmpc.wind, agent.observer.known, agent.observer.estimate):
        np.testing.assert_allclose(w[:2], sc.wind.forecast.at(800.0)[0])


# ------------------------------------------------------------------ a dropsonde's profile from a file
SONDE_ROWS = ((0.0, 5.0, 40.0), (600.0, 7.0, 55.0), (1500.0, 9.0, 70.0))


def _sonde(time_s=30.0, **kw):
    from paraswarm.scenario.schema import SondeSpec

    return SondeSpec(table=SONDE_ROWS, time_s=time_s, **{"speed_std": 0.4, "direction_std_deg": 4.0, **kw})


@pytest.mark.parametrize("mode", ["none", "own", "shared"])
def test_a_sondes_profile_reaches_the_coordinator_at_its_time(mode):
    """Before ``time_s`` nothing of it is sent; from then the deviation sent is the
    profile's from the forecast, at every height of the table (no samples yet)."""
    fc = WindProfile(speed=3.0)
    s = WindSensing(EstimationSettings(wind=mode), fc, "light", sonde=_sonde())
    assert s.sends and s.table(0.0, 1000.0) is None and s.table(29.9, 1000.0) is None
    tb = s.table(30.0, 1000.0)
    assert s.sonde_arrived == 30.0 and tb[-1, 0] >= 1000.0
    np.testing.assert_allclose(tb[:, 1:], _sonde().profile.at(tb[:, 0]) - fc.at(tb[:, 0]), rtol=0, atol=1e-12)


def test_the_shared_estimate_is_regressed_about_the_sondes_profile_whenever_its_samples_came():
    """Samples taken before the sonde's arrival are regressed about its profile as those
    taken after: the tables are the same; a sample on the profile moves nothing; one
    1 m/s off pulls the estimate at its height toward it, less than all the way."""
    fc = WindProfile(speed=3.0)
    sd = _sonde()
    samples = [(1, 400.0, 6.0, 4.0, 0.8), (2, 800.0, 4.0, 6.5, 0.8), (1, 420.0, 6.2, 4.1, 0.8)]
    early = WindSensing(EstimationSettings(wind="shared"), fc, "light", sonde=sd)
    for a, *smp in samples:
        early.take(a, tuple(smp))
    early.table(10.0, 1000.0)
    late = WindSensing(EstimationSettings(wind="shared"), fc, "light", sonde=sd)
    late.table(30.0, 1000.0)
    for a, *smp in samples:
        late.take(a, tuple(smp))
    np.testing.assert_allclose(early.table(30.0, 1000.0), late.table(31.0, 1000.0), rtol=0, atol=1e-12)
    on = WindSensing(EstimationSettings(wind="shared"), fc, "light", sonde=sd)
    w500 = sd.profile.at(500.0)[0]
    on.take(0, (500.0, w500[0], w500[1], 0.5))
    tb = on.table(30.0, 1000.0)
    np.testing.assert_allclose(tb[:, 1:], sd.profile.at(tb[:, 0]) - fc.at(tb[:, 0]), rtol=0, atol=1e-12)
    off = WindSensing(EstimationSettings(wind="shared"), fc, "light", sonde=sd)
    off.take(0, (500.0, w500[0] + 1.0, w500[1], 0.5))
    tb = off.table(30.0, 1000.0)
    pulled = tb[tb[:, 0] == 500.0, 1][0] - (w500[0] - fc.at(500.0)[0, 0])
    far = tb[tb[:, 0] == 1000.0, 1][0] - (sd.profile.at(1000.0)[0, 0] - fc.at(1000.0)[0, 0])
    assert 0.05 < pulled < 1.0 and abs(far) < pulled


def test_an_own_estimate_is_regressed_about_the_coordinators_table_whenever_its_samples_came():
    """``own`` with a dropsonde's profile to come: an agent's samples taken before the
    coordinator's table arrives are regressed about it as those taken after (the same
    estimate), and a sample on the prior mean leaves the wind the forecast plus the table."""
    import dataclasses

    from paraswarm.coordination.agent import Agent
    from paraswarm.loop.coordinated import agent_specs

    sc = load_scenario("campaigns/days/real-air.toml")
    tree = sc.settings.merged({"estimation": {"wind": "own"}}, "test")
    spec = dataclasses.replace(agent_specs(sc, tree)[0], sonde=True)
    table = np.array([[0.0, 1.0, -1.0], [600.0, 2.0, 0.5], [2000.0, 1.5, -0.5]])
    samples = [(400.0, np.array([5.0, 1.0]), 0.8), (900.0, np.array([7.0, -2.0]), 0.8)]
    early, late = Agent(spec), Agent(spec)
    for h, w, n in samples:
        early._own_sample(h, w, n)
    early._take_wind(table)
    late._take_wind(table)
    for h, w, n in samples:
        late._own_sample(h, w, n)
    heights = np.arange(0.0, 1001.0, 50.0)
    np.testing.assert_allclose(early._own_profile(1000.0).at(heights), late._own_profile(1000.0).at(heights),
                               rtol=0, atol=1e-12)
    fresh = Agent(spec)
    fresh._take_wind(table)
    prior = fresh._own_prior(500.0)
    fresh._own_sample(500.0, prior, 0.8)  # a sample on the prior mean moves nothing
    np.testing.assert_allclose(fresh._own_profile(1000.0).at(heights), fresh.wind.at(heights), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fresh.wind.at(heights), EstimatedProfile(sc.wind.forecast, table).at(heights))


def test_the_truths_mean_is_the_sondes_profile_with_its_own_error():
    """With a dropsonde's profile the truth is drawn about it: exactly it for a zero error;
    the forecast (3 m/s along +x) is then only what the guidance knows before it arrives."""
    import tomllib

    raw = tomllib.loads(dumps_scenario(load_scenario("paper")))
    del raw["landing"]["heading_deg"]  # into the wind
    raw["wind"]["sonde"] = {"table": [list(r) for r in SONDE_ROWS], "speed_std": 0.0, "direction_std_deg": 0.0}
    from paraswarm.scenario.schema import parse_scenario

    sc = parse_scenario(raw, "s.toml")
    h = np.array([0.0, 300.0, 900.0, 1400.0])
    np.testing.assert_allclose(sc.wind_field(seed=4).mean_at(h)[:, :2], sc.wind.sonde.profile.at(h), rtol=0,
                               atol=1e-12)
    assert sc.landing.heading_deg == pytest.approx(180.0 + 40.0)  # into the sonde's wind at the ground
    raw["wind"]["sonde"].update(speed_std=0.5, direction_std_deg=5.0)
    sc = parse_scenario(raw, "s.toml")
    raw["wind"]["forecast_error"] = {"speed_std": 2.0, "direction_std_deg": 30.0}  # the forecast's: not the truth's
    np.testing.assert_array_equal(parse_scenario(raw, "s.toml").wind_field(seed=4).mean_at(h),
                                  sc.wind_field(seed=4).mean_at(h))
    wf = WindField(sc.wind.speed, "light", sc.n, seed=4, profile=sc.wind.sonde.profile,
                   forecast_error=ForecastError(0.5, 5.0, 300.0))
    np.testing.assert_allclose(sc.wind_field(seed=4).mean_at(h), wf.mean_at(h), rtol=0, atol=1e-12)
    assert np.max(np.abs(wf.mean_at(h)[:, :2] - sc.wind.sonde.profile.at(h))) > 1e-3


@pytest.mark.parametrize("time_s, sent_at", [(0.0, 0.0), (40.0, 40.0), (5000.0, None)])
def test_a_flight_flies_the_sondes_profile_from_its_time(time_s, sent_at):
    """One parafoil of the paper's scenario in still air whose truth is a dropsonde's profile
    (zero error): the profile sent first at the first guidance round from ``time_s`` on;
    known before the drop or 40 s into the flight it lands within 2 m, never known (the
    forecast's 3 m/s along +x against 5-9 m/s at 40-70 deg) more than 15 m off."""
    import tomllib

    from paraswarm.loop.coordinated import fly
    from paraswarm.scenario.schema import parse_scenario

    raw = tomllib.loads(dumps_scenario(load_scenario("paper")))
    raw["wind"].update(turbulence="none", sonde={"table": [list(r) for r in SONDE_ROWS], "time_s": time_s,
                                                 "speed_std": 0.0, "direction_std_deg": 0.0})
    sc = parse_scenario(raw, "s.toml")
    res = fly(sc, 1, sc.settings, only=(1,))
    assert res.complete
    if sent_at is None:
        assert res.wind_profiles == [] and res.landing_error_m[0] > 15.0
        return
    t_first, table = res.wind_profiles[0]
    assert sent_at <= t_first < sent_at + 1.0 / sc.rates.guidance_hz + 1e-9
    assert table[-1, 0] >= SONDE_ROWS[-1][0]  # to the profile's top
    np.testing.assert_allclose(table[:, 1:], sc.wind.sonde.profile.at(table[:, 0]) - sc.wind.forecast.at(table[:, 0]),
                               rtol=0, atol=1e-12)
    assert res.landing_error_m[0] < 2.0


def test_a_simulated_dropsonde_beside_a_sonde_profile_is_refused_in_one_line(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    raw = tomllib_loads_paper()
    raw["wind"]["sonde"] = {"table": [list(r) for r in SONDE_ROWS]}
    import tomli_w

    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(raw), encoding="utf-8")
    r = CliRunner().invoke(main, ["run", str(f), "--out", str(tmp_path / "o"), "--set", "estimation.dropsonde=true"])
    lines = r.output.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1 and "estimation.dropsonde" in lines[0], r.output
    raw["settings"] = {"estimation": {"dropsonde": True}}
    f.write_text(tomli_w.dumps(raw), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"field 'settings.estimation.dropsonde': "):
        load_scenario(f)


def tomllib_loads_paper() -> dict:
    """The paper's scenario as a TOML table."""
    import tomllib

    return tomllib.loads(dumps_scenario(load_scenario("paper")))

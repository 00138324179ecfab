"""Navigation errors (the loop's measurements) and the agents' state filter."""

import math

import numpy as np
import pytest

from paraswarm.control.navfilter import NavigationFilter, euler_rates, steady_gain
from paraswarm.loop.navigation import Navigation
from paraswarm.models.sixdof import ground_velocity
from paraswarm.scenario import ScenarioError, load_scenario, loads_scenario
from paraswarm.scenario.io import dumps_scenario
from paraswarm.scenario.schema import NavigationSpec
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind import WindField


@pytest.fixture(scope="module")
def sim():
    sc = load_scenario("paper")
    s = TruthSimulator(sc.vehicle_params()[:2], sc.initial_states()[:2], WindField(3.0, "light", 2, seed=1),
                       SimConfig())
    s.advance(3.0)
    return s


def test_exact_navigation_is_the_truth(sim):
    nav = Navigation(NavigationSpec(), 3)
    np.testing.assert_array_equal(nav.measure(sim, np.arange(2)), sim.x)


def test_latency_takes_the_state_that_many_samples_back(sim):
    nav = Navigation(NavigationSpec(latency_s=0.2), 3, [0, 1])
    np.testing.assert_array_equal(nav.measure(sim, np.arange(2)), sim.log.x[-2])


def test_measurement_errors_have_their_standard_deviations(sim):
    spec = NavigationSpec(position_std_m=2.0, velocity_std_mps=0.2, attitude_std_deg=1.0)
    nav = Navigation(spec, 3, [0, 1])
    err = np.array([nav.measure(sim, np.arange(2)) - sim.x for _ in range(2000)]).reshape(-1, 12)
    std = err.std(axis=0)
    np.testing.assert_allclose(std[0:3], 2.0, rtol=0.06)
    np.testing.assert_allclose(std[3:6], math.radians(1.0), rtol=0.06)
    np.testing.assert_allclose(std[6:9], 0.2, rtol=0.06)
    assert np.all(std[9:] == 0.0)
    again = Navigation(spec, 3, [0, 1]).measure(sim, np.arange(2))
    np.testing.assert_array_equal(again, Navigation(spec, 3, [0, 1]).measure(sim, np.arange(2)))  # seeded
    # Each vehicle its own stream: vehicle 1 flown alone meets the errors it meets beside vehicle 0.
    alone = Navigation(spec, 3, [1]).measure(sim, np.array([0]))  # (the first vehicle's truth stands in)
    np.testing.assert_allclose(alone[0] - sim.x[0], again[1] - sim.x[1], rtol=0, atol=1e-9)


def test_a_latency_off_the_log_period_is_refused_naming_both():
    with pytest.raises(ValueError, match="navigation.latency_s.*sim.wind_dt"):
        Navigation(NavigationSpec(latency_s=0.1), 3, [0], wind_dt=0.2)


@pytest.mark.parametrize("q, r", [(0.5, 2.0), (1.0, 1.0), (3.0, 0.5)])
def test_steady_gain_is_the_kalman_filters_limit(q, r):
    p = 1e6
    for _ in range(2000):  # scalar random walk: predict, then update
        p = p + q * q
        k = p / (p + r * r)
        p = (1 - k) * p
    assert steady_gain(q, r) == pytest.approx(k, rel=1e-9)


def _straight(n=200, T=1.0, yaw_rate=0.05):
    """States of a steady turn: body velocity (15, 0, 8), yaw rate constant, level."""
    xs = []
    for k in range(n):
        psi = yaw_rate * k * T
        x = np.zeros(12)
        x[5], x[6], x[8], x[11] = psi, 15.0, 8.0, yaw_rate
        xs.append(x)
    xs = np.array(xs)
    # Positions: the integral of the ground velocity (exact for the turn, by fine quadrature).
    for k in range(1, n):
        s = np.linspace((k - 1) * T, k * T, 201)
        v = ground_velocity(np.array([np.r_[0, 0, 0, 0, 0, yaw_rate * t, 15.0, 0, 8.0, 0, 0, yaw_rate] for t in s]))
        xs[k, :3] = xs[k - 1, :3] + np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(s)[:, None], axis=0)
    return xs


def test_the_filter_removes_most_of_the_position_and_attitude_noise():
    spec = NavigationSpec(position_std_m=2.0, velocity_std_mps=0.2, attitude_std_deg=1.0)
    truth = _straight()
    rng = np.random.default_rng(0)
    f = NavigationFilter(spec, 1.0, 17.0)
    err_meas, err_est = [], []
    for k, x in enumerate(truth):
        z = x.copy()
        z[0:3] += rng.normal(0, 2.0, 3)
        z[3:6] += rng.normal(0, math.radians(1.0), 3)
        z[6:9] += rng.normal(0, 0.2, 3)
        est = f.update(float(k), z)
        if k > 20:
            err_meas.append(z[:6] - x[:6])
            err_est.append(est[:6] - x[:6])
    rm, re = np.sqrt(np.mean(np.square(err_meas), axis=0)), np.sqrt(np.mean(np.square(err_est), axis=0))
    assert np.all(re[:3] < 0.6 * rm[:3]) and np.all(re[3:6] < 0.8 * rm[3:6])
    last = est.copy()
    np.testing.assert_array_equal(f.update(float(len(truth) - 1), truth[-1]), last)  # the same time: the same estimate


def test_latency_is_carried_forward_along_the_measured_motion():
    spec = NavigationSpec(latency_s=0.4)
    truth = _straight(n=3, T=0.4, yaw_rate=0.0)
    f = NavigationFilter(spec, 1.0, 17.0)
    np.testing.assert_allclose(f.update(0.0, truth[0])[:3], truth[1][:3], atol=1e-9)  # straight: exact


def test_euler_rates_of_a_level_turn():
    x = np.zeros(12)
    x[11] = 0.07
    np.testing.assert_allclose(euler_rates(x), [0.0, 0.0, 0.07])


def _nav(text: str) -> str:
    return dumps_scenario(load_scenario("paper")) + "\n[navigation]\n" + text


def test_navigation_round_trips_through_the_scenario_file():
    sc = loads_scenario(_nav("position_std_m = 2.0\nvelocity_std_mps = 0.2\nattitude_std_deg = 1.0\nlatency_s = 0.2\n"))
    assert sc.navigation == NavigationSpec(2.0, 0.2, 1.0, 0.2) and not sc.navigation.exact
    assert loads_scenario(dumps_scenario(sc)).navigation == sc.navigation
    assert load_scenario("paper").navigation.exact


@pytest.mark.parametrize("text, field", [
    ("position_std_m = -1.0\n", "navigation.position_std_m"),
    ("latency_s = 0.25\n", "navigation.latency_s'?: must be a multiple"),
    ("latency_s = 2.0\n", "navigation.latency_s'?: must not exceed the control period"),
    ("gps_std_m = 2.0\n", "navigation.gps_std_m"),
])
def test_bad_navigation_fields_name_the_field(text, field):
    with pytest.raises(ScenarioError, match=field):
        loads_scenario(_nav(text), "s.toml")


def test_a_set_that_breaks_the_latency_exits_2_naming_both(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    path = tmp_path / "nav.toml"
    path.write_text(_nav("latency_s = 0.2\n"))
    res = CliRunner().invoke(main, ["run", str(path), "--set", "sim.wind_dt=0.25", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "navigation.latency_s" in res.stderr and "sim.wind_dt" in res.stderr

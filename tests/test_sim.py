"""Truth simulator: accuracy against tight-tolerance integration, touchdown, vectorisation."""

import pickle

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from paraswarm.codegen import Evaluator, build_time_s, codegen_enabled, compiled
from paraswarm.models import ParafoilParams, SixDOF, glide
from paraswarm.scenario import load_scenario
from paraswarm.sim import SimConfig, TruthSimulator
from paraswarm.wind import WindField


def _schedule(k):
    """A deterministic brake schedule exercising turns both ways and brake changes."""
    table = [(0.5, 0.5), (0.3, 0.7), (0.5, 0.5), (0.9, 0.4), (0.2, 0.2), (0.6, 1.0)]
    return table[k % len(table)]


@pytest.fixture(scope="module")
def flown():
    sc = load_scenario("paper")
    ids = [3, 0]  # the second vehicle only for the touchdown check
    x0 = sc.initial_states()[ids]
    x0[:, 2] = [1700.0, 1100.0]  # about 150 s of flight for the first
    params = [sc.vehicle_params()[i] for i in ids]
    sim = TruthSimulator(params, x0, WindField(3.0, "light", 2, seed=3, ids=ids), SimConfig(dt=0.05, wind_dt=0.1))
    k = 0
    while not sim.all_landed:
        sim.advance(5.0, np.array([_schedule(k), _schedule(k + 2)]))
        k += 1
    return sim, params, x0


@pytest.mark.slow
def test_integration_accurate_against_dop853(flown):
    """Replaying the recorded wind and controls window by window at rtol 1e-11."""
    sim, params, x0 = flown
    t, x, u, w = sim.log.arrays()
    worst = 0.0
    for i, p in enumerate(params[:1]):
        m = SixDOF(p)
        xs = x0[i].copy()
        for k in range(len(t) - 1):
            if not np.isfinite(x[k + 1, i, 0]):
                break
            sol = solve_ivp(lambda _, y: m.rhs(y, u[k, i], w[k, i]), (t[k], t[k + 1]), xs, method="DOP853",
                            rtol=1e-10, atol=1e-9)
            xs = sol.y[:, -1]
            worst = max(worst, np.max(np.abs(xs[:3] - x[k + 1, i, :3])))
        assert t[k] > 150.0  # the comparison covered a 150 s flight
    assert worst < 0.05, f"position error {worst:.3g} m"


@pytest.mark.slow
def test_touchdown_interpolation_against_event_location(flown):
    sim, params, x0 = flown
    t, x, u, w = sim.log.arrays()
    for i, p in enumerate(params):
        m = SixDOF(p)
        k = np.flatnonzero(np.isfinite(x[:, i, 0]))[-1]  # last window start while airborne
        ev = lambda _, y: y[2]  # noqa: E731
        ev.terminal = True
        sol = solve_ivp(lambda _, y: m.rhs(y, u[k, i], w[k, i]), (t[k], t[k] + 1.0), x[k, i], method="DOP853",
                        rtol=1e-12, atol=1e-10, events=ev)
        t_ref = sol.t_events[0][0]
        x_ref = sol.y_events[0][0]
        assert sim.touchdown_time[i] == pytest.approx(t_ref, abs=1e-4)
        np.testing.assert_allclose(sim.touchdown_state[i, :2], x_ref[:2], atol=1e-3)
        assert sim.touchdown_state[i, 2] == 0.0


@pytest.mark.slow
def test_vectorised_swarm_equals_vehicles_flown_alone():
    sc = load_scenario("paper")
    params, x0 = sc.vehicle_params(), sc.initial_states()
    cfg = sc.sim_config()
    u = np.array([[0.5, 0.6], [0.4, 0.4], [0.7, 0.5]])
    swarm = TruthSimulator(params[:3], x0[:3], WindField(3.0, "light", 3, seed=8), cfg)
    swarm.run_open_loop(u)
    for i in range(3):
        alone = TruthSimulator([params[i]], x0[i:i + 1], WindField(3.0, "light", 1, seed=8, ids=[i]), cfg)
        alone.run_open_loop(u[i:i + 1])
        np.testing.assert_allclose(alone.touchdown_state[0], swarm.touchdown_state[i], rtol=1e-12, atol=1e-9)
        assert alone.touchdown_time[0] == pytest.approx(swarm.touchdown_time[i], abs=1e-12)


def test_still_air_trim_glide_is_a_straight_line():
    g = glide(None, 0.5)
    x0 = g.state.copy()
    x0[2] = 1000.0
    sim = TruthSimulator([ParafoilParams()], x0[None], WindField(0.0, "none", 1))
    sim.advance(60.0, [[0.5, 0.5]])
    assert sim.x[0, 0] == pytest.approx(g.horizontal_speed * 60.0, rel=1e-10)
    assert sim.x[0, 2] == pytest.approx(1000.0 - g.sink_rate * 60.0, rel=1e-10)
    assert sim.t == pytest.approx(60.0)


def test_landing_altitude_and_vehicles_leave_the_integration():
    g = glide(None, 0.5)
    x0 = np.tile(g.state, (2, 1))
    x0[:, 2] = [400.0, 900.0]
    sim = TruthSimulator([ParafoilParams()] * 2, x0, WindField(0.0, "none", 2), SimConfig(landing_altitude=200.0))
    sim.run_open_loop(np.full((2, 2), 0.5))
    expect = (x0[:, 2] - 200.0) / g.sink_rate
    np.testing.assert_allclose(sim.touchdown_time, expect, rtol=1e-9)
    np.testing.assert_allclose(sim.touchdown_state[:, 0], g.horizontal_speed * expect, rtol=1e-9)
    _, x, _, _ = sim.log.arrays()
    assert np.all(np.isnan(x[-1, 0]))  # the first one left the integration early


def test_turbulence_takes_the_height_above_the_landing_area():
    """Dryden's profile is a function of the height above the ground: over a landing area
    at 200 m, a vehicle at 350 m meets the turbulence of 150 m, here the only height where
    the band (100, 200) lets it blow."""
    g = glide(None, 0.5)
    for land, blows in ((200.0, True), (0.0, False)):
        x0 = g.state.copy()
        x0[2] = 350.0
        wind = WindField(3.0, "light", 1, seed=2, turbulence_band_m=(100.0, 200.0))
        sim = TruthSimulator([ParafoilParams()], x0[None], wind, SimConfig(landing_altitude=land))
        sim.advance(2.0, np.full((1, 2), 0.5))
        _, _, _, w = sim.log.arrays()
        assert np.any(np.abs(w[:, 0] - [3.0, 0.0, 0.0]) > 1e-6) == blows


def test_bad_inputs_are_errors():
    g = glide(None, 0.5)
    x0 = g.state[None].copy()
    x0[0, 2] = 500
    sim = TruthSimulator([ParafoilParams()], x0, WindField(0.0, "none", 1))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        sim.advance(1.0, [[1.2, 0.5]])
    with pytest.raises(ValueError, match="realisations"):
        TruthSimulator([ParafoilParams()], x0, WindField(0.0, "none", 2))
    with pytest.raises(ValueError, match="wind_dt"):
        SimConfig(dt=0.2, wind_dt=0.1)


def test_compiled_and_interpreted_functions_agree(monkeypatch):
    x = ca.SX.sym("x", 3)
    f = ca.Function("paraswarm_test_fn", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[2]) / (1 + x[0] ** 2))])
    fc = compiled(f)
    for v in ([0.3, -1.2, 0.5], [2.0, 0.1, -3.0]):
        np.testing.assert_allclose(np.asarray(fc(v)), np.asarray(f(v)), rtol=1e-14)
    monkeypatch.setenv("PARASWARM_NO_CODEGEN", "1")
    assert compiled(f) is f


@pytest.mark.parametrize("compile_it", [False, True])
def test_evaluator_returns_what_the_function_call_returns(compile_it):
    """The buffer-interface evaluator gives the plain call's values and shapes: matrix
    inputs read column by column, a sparse (triangular) output scattered into zeros, a
    mapped function, repeated calls independent of each other."""
    x = ca.SX.sym("x", 3, 2)
    u = ca.SX.sym("u", 2)
    y = ca.vertcat(x[0, 0] * u[0], ca.sin(x[1, 1]) + u[1], x[2, 0] - x[2, 1])
    f = ca.Function("paraswarm_eval_fn", [x, u], [y, ca.jacobian(y, u), ca.tril(ca.DM.ones(3, 3)) * x[0, 1]])
    f = compiled(f) if compile_it else f
    assert not f.sparsity_out(1).is_dense()
    ev = Evaluator(f)
    rng = np.random.default_rng(3)
    first = None
    for _ in range(3):
        X, U = rng.normal(size=(3, 2)), rng.normal(size=2)
        got, want = ev(X, U), [np.asarray(v) for v in f(X, U)]
        for g, w in zip(got, want):
            assert g.shape == w.shape
            np.testing.assert_array_equal(g, w)
        if first is None:
            first = (got[0].copy(), got[0])
    np.testing.assert_array_equal(first[0], first[1])  # an earlier result is not overwritten
    mapped = f.map(4)
    X, U = rng.normal(size=(3, 8)), rng.normal(size=(2, 4))
    for g, w in zip(Evaluator(mapped)(X, U), mapped(X, U)):
        np.testing.assert_array_equal(g, np.asarray(w))
    with pytest.raises(TypeError, match="takes 2 inputs"):
        ev(X)
    X, U = rng.normal(size=(3, 2)), rng.normal(size=2)
    with pytest.raises(ValueError, match=r"expects shape \(3, 2\)"):
        ev(X.T, U)  # the plain call refuses it too; a silent reshuffle would be wrong values
    for g, w in zip(pickle.loads(pickle.dumps(ev))(X, U), f(X, U)):  # pickles as its function
        np.testing.assert_array_equal(g, np.asarray(w))


def test_compiled_artifact_is_cached_per_expression(monkeypatch, tmp_path):
    """Built once per expression graph: an identical function rebuilt in another call (as
    in a new run) loads the cached artifact, a different one gets its own."""
    monkeypatch.setenv("PARASWARM_CACHE", str(tmp_path))
    if not codegen_enabled():
        pytest.skip("no C compiler")

    def make(scale):
        x = ca.SX.sym("x", 2)
        return ca.Function("paraswarm_cache_fn", [x], [scale * x[0] * x[1]])

    b0 = build_time_s()
    compiled(make(2.0))
    b1 = build_time_s()
    first = sorted(tmp_path.glob("*.so"))
    stamp = first[0].stat().st_mtime_ns
    again = compiled(make(2.0))
    assert sorted(tmp_path.glob("*.so")) == first and first[0].stat().st_mtime_ns == stamp
    assert b1 > b0 and build_time_s() == b1  # a miss is timed as a build, a hit is not
    assert float(again([3.0, 4.0])) == 24.0
    other = compiled(make(5.0))
    assert len(list(tmp_path.glob("*.so"))) == 2 and float(other([3.0, 4.0])) == 60.0

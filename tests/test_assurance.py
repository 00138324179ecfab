"""Separation assurance in flight: the drift margin, the manoeuvres, the advisory NMPC,
the resolution against an independent simulation, stale intents, and the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from paraswarm.control.manoeuvres import ManoeuvrePredictor, manoeuvres
from paraswarm.control.nmpc import NMPCTracker
from paraswarm.coordination.assurance import SeparationAssurance
from paraswarm.coordination.events import EventLog
from paraswarm.models.params import ParafoilParams
from paraswarm.models.sixdof import controls_sa_to_lr
from paraswarm.models.trim import trim
from paraswarm.settings import AssuranceSettings, NMPCSettings
from paraswarm.sim.simulator import SimConfig, TruthSimulator
from paraswarm.wind.drift import integrated_variance, relative_drift_std, shared_correlation
from paraswarm.wind.field import WindField

TRIM = 0.5
D_S = 50.0


# ---------------------------------------------------------------------------- the drift margin
@pytest.mark.parametrize("tau,T", [(1.0, 30.0), (10.0, 34.0), (25.0, 10.0), (60.0, 5.0)])
def test_integrated_variance_is_the_double_integral_of_the_covariance(tau, T):
    sigma = 1.7
    # twice the integral over the triangle s < u, where the covariance is smooth
    half, _ = integrate.dblquad(lambda s, u: sigma ** 2 * math.exp(-(u - s) / T), 0.0, tau, 0.0, lambda u: u,
                                epsabs=1e-12, epsrel=1e-12)
    num = 2.0 * half
    assert integrated_variance(tau, sigma, T) == pytest.approx(num, rel=1e-7)


def test_integrated_variance_limits():
    sigma, T = 2.0, 30.0
    assert integrated_variance(0.01, sigma, T) == pytest.approx((sigma * 0.01) ** 2, rel=1e-3)  # ballistic
    big = 1e5
    assert integrated_variance(big, sigma, T) == pytest.approx(2 * sigma ** 2 * T * big, rel=1e-3)  # random walk


def test_shared_field_drift_vanishes_together_and_is_independent_apart():
    tau = np.array([5.0, 10.0, 20.0])
    los = np.array([1.0, 0.0, 0.0])
    per = relative_drift_std(tau, los, 30.0, 800.0, 16.0, "light", "per-vehicle")
    assert np.all(relative_drift_std(tau, los, 0.0, 800.0, 16.0, "light", "shared") == 0.0)
    far = relative_drift_std(tau, los, 1e5, 800.0, 16.0, "light", "shared")
    np.testing.assert_allclose(far, per, rtol=1e-12)
    near = relative_drift_std(tau, los, 30.0, 800.0, 16.0, "light", "shared")
    assert np.all(near < per)
    assert shared_correlation(0.0, 100.0) == 1.0 and shared_correlation(1e4, 100.0) == 0.0
    # the per-vehicle relative drift is sqrt(2) one vehicle's
    from paraswarm.wind.dryden import intensities, scale_lengths
    su = float(np.asarray(intensities(800.0, "light")[0]))
    Lu = float(np.asarray(scale_lengths(800.0, "light")[0]))
    np.testing.assert_allclose(per, np.sqrt(2 * integrated_variance(tau, su, Lu / 16.0)), rtol=1e-12)


# ---------------------------------------------------------------------------- vehicles
def _state(x, y, h, psi_deg):
    s = trim(None, TRIM, 0.0).state.copy()
    s[0:3] = (x, y, h)
    s[5] = math.radians(psi_deg)
    return s


def test_manoeuvre_rollouts_equal_the_nmpc_interval_chained():
    pred = ManoeuvrePredictor(steps=6, candidates=len(manoeuvres(TRIM)), hold=3, after=(TRIM, 0.0))
    tracker = NMPCTracker(wind=(2.0, 1.0, 0.0))
    x0 = _state(0.0, 0.0, 1000.0, 30.0)
    cmds = [m.u for m in manoeuvres(TRIM)]
    P = pred.predict(x0, (TRIM, 0.2), cmds, (2.0, 1.0, 0.0))
    for k, u in enumerate(cmds):
        x = tracker.predict(x0, (TRIM, 0.2))
        want = [x[:3]]
        for j in range(1, 6):
            x = tracker.predict(x, u if j <= 3 else (TRIM, 0.0))
            want.append(x[:3])
        np.testing.assert_allclose(P[k], np.array(want), atol=1e-9)


def test_turn_right_increases_the_heading():
    pred = ManoeuvrePredictor(steps=10, candidates=3)
    P = pred.predict(_state(0.0, 0.0, 1000.0, 0.0), (TRIM, 0.0), [(0.0, 1.0), (0.0, -1.0), (TRIM, 0.0)], np.zeros(3))
    assert P[0, -1, 1] > 20.0 and P[1, -1, 1] < -20.0 and abs(P[2, -1, 1]) < 1.0


# ---------------------------------------------------------------------------- the advisory NMPC
def _straight(tracker, x0, n):
    xs, x = [], x0
    for _ in range(n):
        x = tracker.predict(x, (TRIM, 0.0))
        xs.append(x[:3])
    return np.array(xs)


def test_advisory_qp_stays_feasible_with_the_slack():
    tracker = NMPCTracker(NMPCSettings(), wind=(3.0, 0.0, 0.0), separation_m=70.0)
    x0 = _state(0.0, 0.0, 1000.0, 0.0)
    own = _straight(tracker, x0, 10)
    res = tracker.solve_advisory(x0, (TRIM, 0.0), own[None], np.full((1, 10), 5000.0), AssuranceSettings())
    assert res.success and res.status != "qp_failed"
    assert res.slack_m > 1000.0  # the constraint cannot be met: the slack takes it
    u = res.u
    assert np.all(u[:, 0] >= -1e-9) and np.all(u[:, 0] + np.abs(u[:, 1]) <= 1 + 1e-9)


def test_advisory_moves_away_from_its_threat_and_predicts_what_it_flies():
    tracker = NMPCTracker(NMPCSettings(), wind=(3.0, 0.0, 0.0), separation_m=70.0)
    x0 = _state(0.0, 0.0, 1000.0, 0.0)
    own = _straight(tracker, x0, 10)
    threat = (own + np.array([0.0, 20.0, 0.0]))[None]
    res = tracker.solve_advisory(x0, (TRIM, 0.0), threat, np.full((1, 10), 60.0), AssuranceSettings())
    assert res.success
    d = np.linalg.norm(res.positions - threat[0], axis=1)
    assert d[-1] > 60.0 and d[-1] > d[0] + 30.0
    assert np.all(res.u[:3, 1] < -0.5)  # turns left, away from the threat at +y
    # the prediction is the model's: re-integrated interval by interval
    x, P = x0, []
    for u in res.u:
        x = tracker.predict(x, u)
        P.append(x[:3])
    np.testing.assert_allclose(res.positions, np.array(P), atol=1e-9)


def test_tracking_solve_returns_its_prediction_only_when_asked():
    tracker = NMPCTracker(NMPCSettings(), wind=(3.0, 0.0, 0.0))
    x0 = _state(0.0, 0.0, 1000.0, 0.0)
    own = _straight(tracker, x0, 10)
    ref = np.column_stack([own + np.array([0.0, 15.0, 0.0]), np.zeros(10)])  # a reference 15 m aside
    assert tracker.fresh().solve(x0, ref, np.zeros(10)).positions is None
    res = tracker.fresh().solve(x0, ref, np.zeros(10), positions=True)
    x, P = x0, []
    for u in res.u:
        x = tracker.predict(x, u)
        P.append(x[:3])
    np.testing.assert_allclose(res.positions, np.array(P), atol=1e-9)


# ---------------------------------------------------------------------------- resolution
def _assurance(turbulence="none", field="per-vehicle", events=None, **kw):
    return SeparationAssurance(AssuranceSettings(enabled=True, **kw), D_S, 1.0, 10, TRIM, turbulence, field, 17.0,
                               events or EventLog())


GEOMETRIES = {
    # two vehicles meeting at the origin about 10 s ahead
    "head-on": ((-160.0, 5.0, 1000.0, 0.0), (160.0, -5.0, 1000.0, 180.0)),
    "crossing": ((-190.0, 0.0, 1000.0, 0.0), (0.0, -190.0, 1000.0, 90.0)),
    "converging": ((-183.5, -49.2, 1000.0, 15.0), (-183.5, 49.2, 1000.0, -15.0)),
}


def _fly(x0s, commands, steps, hold=10):
    """An independent two-vehicle simulation (the truth simulator, nominal vehicles, still
    air) of ``(delta_s, delta_a)`` commands held ``hold`` periods after the first, then
    straight at the trim: positions on the 1 s clock."""
    sim = TruthSimulator([ParafoilParams()] * 2, np.array(x0s), WindField(0.0, "none", 2), SimConfig())
    sim.set_controls(controls_sa_to_lr(np.array([(TRIM, 0.0), (TRIM, 0.0)])))
    out = []
    sim.advance(1.0)
    out.append(sim.x[:, :3].copy())
    for k in range(1, steps):
        sim.set_controls(controls_sa_to_lr(np.array(commands) if k <= hold else np.array([(TRIM, 0.0)] * 2)))
        sim.advance(1.0)
        out.append(sim.x[:, :3].copy())
    return np.array(out)  # (steps, 2, 3)


@pytest.mark.parametrize("geometry", sorted(GEOMETRIES))
def test_resolution_is_complementary_and_holds_in_an_independent_simulation(geometry):
    a, b = GEOMETRIES[geometry]
    x0 = [_state(*a), _state(*b)]
    events = EventLog()
    asr = _assurance(events=events)
    states = {0: x0[0], 1: x0[1]}
    pos = np.array([x[:3] for x in x0])
    from paraswarm.models.sixdof import ground_velocity
    vel = ground_velocity(np.array(x0))
    adv, _ = asr.step(0.0, [0, 1], states, pos, vel, {0: 1000.0, 1: 1000.0}, {0: np.zeros(3), 1: np.zeros(3)})
    ev = [e for e in events.events if e["type"] == "separation_advisory"]
    assert ev, "a conflict was predicted and resolved"
    names = ev[0]["manoeuvres"]
    cand = {m.name: m.u for m in manoeuvres(TRIM)}
    straight = cand["straight"]
    cmds = [cand.get(names["1"], straight) if names["1"] != "intent" else straight,
            cand.get(names["2"], straight) if names["2"] != "intent" else straight]
    P = _fly(x0, cmds, asr.S)
    closest = float(np.min(np.linalg.norm(P[:, 0] - P[:, 1], axis=1)))
    predicted = ev[0]["predicted_margin_m"] + D_S + asr.settings.buffer_m  # still air: no drift margin
    assert closest == pytest.approx(predicted, abs=0.5)
    assert closest >= D_S + asr.settings.buffer_m + asr.settings.clear_m - 0.5
    # complementary: never both displaced toward the same side of their straight paths
    S = _fly(x0, [straight, straight], asr.S)
    side = np.array([-np.sin(np.radians(a[3])), np.cos(np.radians(a[3]))])  # one direction for both
    lateral = [float(np.dot(P[-1, k, :2] - S[-1, k, :2], side)) for k in range(2)]
    assert lateral[0] * lateral[1] <= 0.0 or min(abs(lateral[0]), abs(lateral[1])) < 1.0
    # the members told to manoeuvre are given it with their threats
    for v, nm in ((0, names["1"]), (1, names["2"])):
        if nm != "intent":
            assert adv[v].manoeuvre == nm and adv[v].threats.shape == (1, 10, 3)
            assert np.all(adv[v].required >= D_S)


def test_no_conflict_no_advisory():
    asr = _assurance()
    x0 = [_state(0.0, 0.0, 1000.0, 0.0), _state(0.0, 400.0, 1000.0, 0.0)]
    from paraswarm.models.sixdof import ground_velocity
    adv, paths = asr.step(0.0, [0, 1], {0: x0[0], 1: x0[1]}, np.array([x[:3] for x in x0]),
                          ground_velocity(np.array(x0)), {0: 1000.0, 1: 1000.0}, {0: np.zeros(3), 1: np.zeros(3)},
                          radius=1000.0)
    assert adv == {} and asr.count == 0
    assert paths[0].shape == (1, 10, 3)


def test_stale_and_fresh_intents():
    asr = _assurance()
    T = 1.0
    pos = np.array([[0.0, 0.0, 1000.0], [0.0, 300.0, 1000.0]])
    vel = np.array([[15.0, 0.0, -9.0], [15.0, 0.0, -9.0]])
    states = {0: _state(*pos[0], 0.0), 1: _state(*pos[1], 0.0)}
    intent = pos[0] + np.arange(2, 27)[:, None] * T * np.array([10.0, 5.0, -9.0])  # at t + (l + 1) T
    asr.take(0, 0.0, intent, (TRIM, 0.0))
    winds = {0: np.zeros(3), 1: np.zeros(3)}
    # fresh (made a period before): the intent, anchored on the measurement
    _, paths = asr.step(1.0, [0, 1], states, pos, vel, {0: 1000.0, 1: 1000.0}, winds, radius=1000.0)
    got = paths[1][0]  # agent 1's view of agent 0 at t + (l + 1) T, l = 1..N
    anchor = pos[0] + T * vel[0] - intent[0]
    np.testing.assert_allclose(got, intent[1:11] + anchor, atol=1e-9)
    # three periods old: the beacon's straight line
    _, paths = asr.step(3.0, [0, 1], states, pos, vel, {0: 1000.0, 1: 1000.0}, winds, radius=1000.0)
    np.testing.assert_allclose(paths[1][0], pos[0] + np.arange(2, 12)[:, None] * T * vel[0], atol=1e-9)
    # declared (stale) with a fresh intent: the beacon too, and its uncertainty widens the conflict distance
    asr.take(0, 3.0, intent, (TRIM, 0.0))
    _, paths = asr.step(4.0, [0, 1], states, pos, vel, {0: 1000.0, 1: 1000.0}, winds, stale={0}, fixed={0},
                        radius=1000.0)
    np.testing.assert_allclose(paths[1][0], pos[0] + np.arange(2, 12)[:, None] * T * vel[0], atol=1e-9)
    p = asr._paths(4.0, [0, 1], states, pos, vel, {0})
    assert np.all(np.diff(p.unc[0]) > 0) and np.all(p.unc[1] == 0)


class _Line:
    """A planned trajectory as the assurance reads one (``t0``, ``t_final``, ``state``): a
    straight glide from ``start`` at ground velocity ``v`` (heading in the fourth column)."""

    def __init__(self, start, v, t0=0.0, t_final=200.0):
        self.start, self.v, self.t0, self.t_final = np.asarray(start, float), np.asarray(v, float), t0, t_final

    def state(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        xyz = self.start + (t - self.t0)[:, None] * self.v
        return np.column_stack([xyz, np.zeros(len(t))])


@pytest.mark.parametrize("apart", [False, True])
def test_before_its_first_intent_a_vehicle_is_predicted_along_its_plan(apart):
    """The head-on pair released without intents: planned head-on they are predicted in
    conflict (and the prediction is the plan anchored on the measured position); planned
    to pass 300 m apart they are not, though their straight glides would meet."""
    a, b = GEOMETRIES["head-on"]
    x0 = [_state(*a), _state(*b)]
    from paraswarm.models.sixdof import ground_velocity
    pos, vel = np.array([x[:3] for x in x0]), ground_velocity(np.array(x0))
    side = np.array([0.0, 150.0, 0.0]) if apart else np.zeros(3)
    plans = {0: _Line(pos[0] + side + [3.0, 0.0, 0.0], vel[0] + side / 20.0),
             1: _Line(pos[1] - side, vel[1] - side / 20.0)}
    asr = _assurance()
    predicted = asr._paths(0.0, [0, 1], {0: x0[0], 1: x0[1]}, pos, vel, set(), plans)
    expect = plans[0].state(asr.tau)[:, :3] + (pos[0] - plans[0].state(0.0)[0, :3])
    np.testing.assert_allclose(predicted.pos[0], expect, atol=1e-9)
    adv, _ = asr.step(0.0, [0, 1], {0: x0[0], 1: x0[1]}, pos, vel, {0: 1000.0, 1: 1000.0},
                      {0: np.zeros(3), 1: np.zeros(3)}, radius=5000.0, plans=plans)
    assert (asr.count == 0) == apart and (adv == {}) == apart
    straight = _assurance()
    straight.step(0.0, [0, 1], {0: x0[0], 1: x0[1]}, pos, vel, {0: 1000.0, 1: 1000.0},
                  {0: np.zeros(3), 1: np.zeros(3)})
    assert straight.count == 1


def test_a_vehicle_that_cannot_manoeuvre_leaves_it_to_the_other():
    events = EventLog()
    asr = _assurance(events=events)
    a, b = GEOMETRIES["head-on"]
    x0 = [_state(*a), _state(*b)]
    from paraswarm.models.sixdof import ground_velocity
    asr.step(0.0, [0, 1], {0: x0[0], 1: x0[1]}, np.array([x[:3] for x in x0]), ground_velocity(np.array(x0)),
             {0: 1000.0, 1: 1000.0}, {0: np.zeros(3), 1: np.zeros(3)}, stale={1}, fixed={1})
    ev = [e for e in events.events if e["type"] == "separation_advisory"]
    assert ev and ev[0]["manoeuvres"]["2"] == "intent" and ev[0]["manoeuvres"]["1"] != "intent"


# ---------------------------------------------------------------------------- the closed loop
def _first_seconds(seconds: float, **sets):
    from paraswarm.loop.coordinated import fly
    from paraswarm.scenario import load_scenario
    from paraswarm.settings import Settings

    def stop(t, airborne, info):
        if t >= seconds:
            raise KeyboardInterrupt

    tree = Settings().merged(sets, "test") if sets else Settings()
    sc = load_scenario("paper")
    return sc, fly(sc, 23, tree, progress=stop)


def test_closed_loop_advisories_are_flown_recorded_and_marked():
    from paraswarm.report.figures import advisory_spans
    from paraswarm.report.run import run_summary

    sc, res = _first_seconds(12.0, **{"assurance.enabled": True})
    assert not res.complete
    adv = [e for e in res.events if e["type"] == "separation_advisory"]
    names = {m.name for m in manoeuvres(sc.vehicle.trim_brake)} | {"intent"}
    assert adv and adv[0]["t"] <= 3.0  # the release encounter's advisory, in its first seconds
    assert all(set(e["manoeuvres"].values()) <= names for e in adv)
    assert res.assurance["advisories"] >= 1 and res.assurance["advisory_s"] > 0
    summary = run_summary(res, sc)
    assert summary["advisories"] == res.assurance["advisories"]
    assert summary["advisory_closest_m"] == pytest.approx(res.assurance["advisory_closest_m"])
    spans = advisory_spans(res.events, res.sim.t)
    pair = adv[0]["pair"]
    assert spans and spans[0][0] == adv[0]["t"] and spans[0][2] == f"{pair[0]}-{pair[1]}"
    # the advisory's closest measured distance is the pair's measured distance in that window
    t, x = res.sim.log.arrays()[:2]
    whole = np.arange(0, len(t), 10)  # the control clock (1 s on the 0.1 s log)
    d = np.linalg.norm(x[whole, pair[0] - 1, :3] - x[whole, pair[1] - 1, :3], axis=1)
    inside = (t[whole] >= spans[0][0] - 1e-9) & (t[whole] < spans[0][1] - 1e-9)
    # measured states carry the navigation's errors (none in the paper scenario)
    assert res.assurance["advisory_closest_m"] <= float(np.min(d[inside])) + 1e-6


def test_closed_loop_without_the_layer_has_no_advisories():
    _, res = _first_seconds(3.0)
    assert res.assurance == {}
    assert not [e for e in res.events if e["type"].startswith("separation_")]

"""Coordination layer: messages, agents, transports, coordinator; the coordinated loop."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

from paraswarm.coordination.agent import AgentSpec
from paraswarm.coordination.coordinator import Coordinator
from paraswarm.coordination.events import EventLog
from paraswarm.coordination.messages import ControlRequest, LandingPointMsg, PriceRequest
from paraswarm.coordination.transport import AgentError, InProcessTransport, MultiProcessTransport, make_transport
from paraswarm.loop.coordinated import flight_separation, fly
from paraswarm.loop.single import fly_single
from paraswarm.models.kinematic import KinematicModel
from paraswarm.planning.plan import make_collision_free, plan_landing
from paraswarm.planning.replanning import ReplanSettings
from paraswarm.settings import (CorrectionSettings, GuidanceSettings, NMPCSettings, PhaseSchedule, RunSettings,
                                Settings)
from paraswarm.scenario import load_scenario


@pytest.fixture(scope="module")
def sc():
    return load_scenario("paper")


def _specs(sc, ids):
    return [AgentSpec(agent=i, settings=Settings(), wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                      turn_fraction=sc.vehicle.turn_fraction, center=tuple(sc.landing.center), z_f=sc.landing.altitude,
                      psi_f=sc.landing.heading, control_period_s=1.0, guidance_period_s=10.0) for i in ids]


def _assigned_agent(sc, settings, **spec_kw):
    """Agent 0 built with ``settings`` (and ``spec_kw`` on its spec), priced and assigned
    the first landing point at t0; with its initial state."""
    from paraswarm.coordination.agent import Agent

    agent = Agent(dataclasses.replace(_specs(sc, [0])[0], settings=settings, **spec_kw))
    x = sc.initial_states()
    pts = sc.landing.points_array()
    agent.price(PriceRequest(t=0.0, x=x[0], points=pts))
    agent.assign(LandingPointMsg(agent=0, k=0, point=tuple(pts[0])))
    return agent, x[0].copy()


def _exchange(transport, sc, ids):
    """Price, assign and one control step through ``transport``; every reply."""
    x = sc.initial_states()
    pts = sc.landing.points_array()
    rows = transport.map([(i, "price", PriceRequest(t=0.0, x=x[i], points=pts)) for i in ids])
    msgs = transport.map([(i, "assign", LandingPointMsg(agent=i, k=k, point=tuple(pts[k])))
                          for k, i in enumerate(ids)])
    cmds = transport.map([(i, "control", ControlRequest(t=0.0, x=x[i])) for i in ids])
    return rows, msgs, cmds


def test_multiprocess_transport_gives_the_in_process_replies(sc):
    ids = [0, 3, 5]
    with InProcessTransport(_specs(sc, ids)) as tp:
        a = _exchange(tp, sc, ids)
    with MultiProcessTransport(_specs(sc, ids), workers=2) as tp:
        assert tp.workers == 2
        b = _exchange(tp, sc, ids)
    for ra, rb in zip(a[0], b[0]):
        assert ra.agent == rb.agent
        np.testing.assert_allclose(ra.second_order, rb.second_order, rtol=1e-10)
    for ma, mb in zip(a[1], b[1]):
        np.testing.assert_allclose(ma.solution.w, mb.solution.w, rtol=1e-9, atol=1e-12)
    for ca, cb in zip(a[2], b[2]):
        np.testing.assert_allclose(ca.u_lr, cb.u_lr)
    # every message crossed a process boundary, so it pickles; check the reply types do too
    for m in a[0] + a[1] + a[2]:
        assert type(pickle.loads(pickle.dumps(m))) is type(m)


@pytest.mark.parametrize("kind", ["inprocess", "multiprocess"])
def test_an_agent_bug_comes_back_with_its_traceback(sc, kind):
    specs = _specs(sc, [0])
    tp = InProcessTransport(specs) if kind == "inprocess" else MultiProcessTransport(specs)
    with tp:
        with pytest.raises(AgentError, match="agent 1 failed in control") as info:
            tp.call(0, "control", ControlRequest(t=0.0, x=sc.initial_states()[0]))  # no reference yet
        assert "Traceback" in str(info.value)
        with pytest.raises(AgentError, match="unknown agent method"):
            tp.call(0, "solve_everything", None)


@pytest.mark.parametrize("alone, change, expected", [(False, {}, 0.05), (True, {}, 0.0),
                                                     (True, {"range_reserve_alone": 0.05}, 0.05),
                                                     (False, {"range_reserve": 0.1}, 0.1)])
def test_guidance_plans_with_the_range_reserve_of_its_flight(sc, alone, change, expected):
    """Above ``phases.reserve_full_m`` the re-plan's model is the agent's own with its
    horizontal speed shortened by the reserve: 5 % among others, none alone (default)."""
    from paraswarm.coordination.messages import GuidanceRequest

    agent, x0 = _assigned_agent(sc, Settings().replace(guidance=change), alone=alone)
    msg = agent.guidance(GuidanceRequest(t=0.0, x=x0, scheduled=False))
    assert msg.success
    assert msg.solution.problem.model.v_h == pytest.approx(agent.model.v_h * (1.0 - expected), rel=1e-12)


def test_make_transport_rejects_negative_jobs(sc):
    with pytest.raises(ValueError, match="jobs must be >= 0"):
        make_transport(_specs(sc, [0]), -1)


def test_coordinator_initial_plan_equals_the_one_process_plan(sc):
    """Algorithm 1 over messages reproduces plan_landing + make_collision_free exactly."""
    ids = list(range(sc.n))
    x = sc.initial_states()
    km = KinematicModel.from_trim(None, sc.wind.speed, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)
    ref = plan_landing(x[:, [0, 1, 2, 5]], [km] * sc.n, sc.landing.points_array(), center=sc.landing.center,
                       z_f=sc.landing.altitude, psi_f=sc.landing.heading)
    rp = ReplanSettings(d_s=sc.landing.safety_distance, buffer_m=0.0, request_margin_m=0.0)  # the paper's planning
    ref = make_collision_free(ref, "sequential", rp)
    with InProcessTransport(_specs(sc, ids)) as tp:
        co = Coordinator(tp, sc.landing.points_array(), rp, EventLog())
        plan = co.initial_plan(0.0, {i: x[i] for i in ids})
    np.testing.assert_allclose(plan.cost_matrix, ref.cost_matrix, rtol=1e-9)
    assert plan.assignment == list(ref.assignment)
    assert len(plan.conflicts_before.conflicts) == len(ref.conflicts_before.conflicts) >= 1
    assert plan.conflicts_after.clean and ref.conflicts_after.clean
    for a, b in zip(plan.final, ref.solutions):
        np.testing.assert_allclose(a.nodes, b.trajectory.nodes, rtol=1e-7, atol=1e-6)
    types = [e["type"] for e in co.events.events]
    assert types.count("allocation") == 1 and "replan" in types and "conflict" in types


@pytest.fixture(scope="module")
def paper_run(sc):
    return fly(sc, 3, Settings())


def test_coordinated_run_lands_everyone_and_keeps_separation(paper_run, sc):
    r = paper_run
    assert r.complete and r.flown == list(range(sc.n))
    assert np.all(np.isfinite(r.touchdown_time_s))
    assert sorted(e["agent"] for e in r.events if e["type"] == "touchdown") == list(range(1, sc.n + 1))
    # flight separation from the simulator log, checked against a direct pairwise loop
    t, pairs, d = flight_separation(r.sim)
    _, x, _, _ = r.sim.log.arrays()
    i, j = pairs[int(np.nanargmin(np.nanmin(d, axis=1)))]
    direct = np.nanmin(np.linalg.norm(x[:, i, :3] - x[:, j, :3], axis=1))
    assert np.nanmin(d) == pytest.approx(direct, abs=1e-9)
    assert np.nanmin(d) > sc.landing.safety_distance
    # guidance rounds fall on the control clock; every 10 s (0.1 Hz) all agents update
    assert all(abs(rd.t - round(rd.t)) < 1e-9 for rd in r.rounds)
    for t_round in (10.0, 20.0, 30.0):
        assert any(abs(rd.t - t_round) < 1e-9 and len(rd.agents) == sc.n for rd in r.rounds)
    for rep in r.reports:
        assert rep.nmpc_times_s and rep.guidance_times_s and len(rep.nmpc_t) == len(rep.nmpc_times_s)
        assert rep.references[0][1] == "assigned"
    # proximity re-plans happen, and none in the release transient
    prox = [e["t"] for e in r.events if e["type"] == "proximity"]
    assert prox and min(prox) >= RunSettings().proximity_start_s


def test_single_loop_is_the_coordinated_loop_with_one_vehicle(paper_run, sc):
    """Flying parafoil 2 alone differs from the full run only through coordination: where
    the full run never replanned it, the flights agree exactly."""
    untouched = [a for a in range(sc.n) if not any(e["type"] == "replan" and e["agent"] == a + 1
                                                   for e in paper_run.events)]
    a = untouched[0]
    one = fly_single(sc, a, 3, Settings().replace(guidance={"range_reserve_alone": 0.05}))  # as in the full run
    assert one.landing_error_m == pytest.approx(float(paper_run.landing_error_m[a]), abs=1e-6)


def test_a_failed_guidance_solve_keeps_the_reference_and_is_reported(sc, monkeypatch):
    from paraswarm.planning import landing

    orig = landing.LandingOCP.solve

    def flaky(self, problem, *args, **kw):
        sol = orig(self, problem, *args, **kw)
        if abs(problem.t0 - 30.0) < 1e-9 and self.n_obstacles == 0:
            return dataclasses.replace(sol, success=False, status="Injected_Failure")
        return sol

    monkeypatch.setattr(landing.LandingOCP, "solve", flaky)
    r = fly(sc, 3, only=(1,))
    fails = [e for e in r.events if e["type"] == "solver_failure" and e["solve"] == "guidance"]
    assert len(fails) == 1 and fails[0]["t"] == 30.0 and fails[0]["agent"] == 2
    rep = r.reports[1]
    assert rep.guidance_failures == 1
    kinds = [(t, k) for t, k, _ in rep.references]
    assert (30.0, "guidance") not in kinds and (40.0, "guidance") in kinds
    assert r.complete and np.isfinite(r.touchdown_time_s[0])


def test_interrupted_run_keeps_what_it_has(sc, tmp_path):
    from paraswarm.report.run import write_run

    def stop(t, airborne, info):
        if t >= 25.0:
            raise KeyboardInterrupt

    r = fly(sc, 1, only=(0,), progress=stop, events_path=tmp_path / "events.jsonl")
    assert not r.complete and 24.0 <= r.sim.t <= 26.0
    assert r.reports and r.reports[0].nmpc_times_s
    s = write_run(tmp_path, r, sc, figures=False)
    assert s["complete"] is False and np.all(np.isnan(s["touchdown"][0]))  # not landed
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["complete"] is False and on_disk["touchdown"][0] == [None, None]  # NaN written as null
    lines = (tmp_path / "events.jsonl").read_text().splitlines()
    assert '"interrupted"' in lines[-1]


@pytest.mark.parametrize("cls, kw, msg", [
    (RunSettings, {"method": "telepathy"}, "method must be one of"),
    (RunSettings, {"jobs": -2}, "jobs must be >= 0"),
    (RunSettings, {"neighbour_radius_m": -1.0}, "RunSettings.neighbour_radius_m"),
    (RunSettings, {"proximity_cooldown_s": -1.0}, "RunSettings.proximity_cooldown_s"),
    (RunSettings, {"proximity_start_s": -1.0}, "RunSettings.proximity_start_s"),
    (RunSettings, {"proximity_distance_m": -1.0}, "RunSettings.proximity_distance_m"),
    (RunSettings, {"turbulence_band_m": (100.0, 50.0)}, "RunSettings.turbulence_band_m"),
    (RunSettings, {"proximity_rule": "hunch"}, "RunSettings.proximity_rule"),
    (RunSettings, {"proximity_floor_m": -1.0}, "proximity_floor_m must be >= 0"),
    (RunSettings, {"proximity_plan_margin_m": float("nan")}, "proximity_plan_margin_m must be >= 0"),
    (GuidanceSettings, {"range_reserve": 1.0}, "GuidanceSettings.range_reserve"),
    (GuidanceSettings, {"range_reserve_alone": -0.1}, "GuidanceSettings.range_reserve_alone"),
    (NMPCSettings, {"separation_margin_m": -5.0}, "NMPCSettings.separation_margin_m"),
    (PhaseSchedule, {"planning_wind_ceiling_m": -1.0}, "PhaseSchedule.planning_wind_ceiling_m"),
    (PhaseSchedule, {"replan_floor_m": float("nan")}, "PhaseSchedule.replan_floor_m"),
    (CorrectionSettings, {"gain": 0.0}, "CorrectionSettings.gain"),
    (CorrectionSettings, {"gain": 1.5}, "CorrectionSettings.gain"),
    (CorrectionSettings, {"filter": "kalman"}, "CorrectionSettings.filter"),
])
def test_run_settings_reject_bad_values(cls, kw, msg):
    with pytest.raises(ValueError, match=msg):
        cls(**kw)


@pytest.mark.parametrize("kw, msg", [({"turbulence": "stormy"}, "AgentSpec.turbulence"),
                                     ({"aero_dispersion": 1.5}, "AgentSpec.aero_dispersion")])
def test_agent_spec_rejects_bad_values(kw, msg):
    sc = load_scenario("paper")
    with pytest.raises(ValueError, match=msg):
        AgentSpec(agent=0, settings=Settings(), wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                  turn_fraction=sc.vehicle.turn_fraction, center=(0.0, 0.0), z_f=0.0, psi_f=np.pi,
                  control_period_s=1.0, guidance_period_s=10.0, **kw)


def test_noise_aware_correction_is_wired_to_the_scenario():
    """``correction.filter = "noise-aware"``: the agent's filter gets the scenario's turbulence and
    dispersion, and in light turbulence keeps the correction near zero (the windows
    are gust) where the fixed filter follows them."""
    sc = load_scenario("paper")
    fixed = fly_single(sc, 1, 2, Settings())
    aware = fly_single(sc, 1, 2, Settings().replace(correction={"filter": "noise-aware"}))
    assert aware.corrections and len(aware.corrections) == len(fixed.corrections)
    lam_aware = np.abs([c[1:] for c in aware.corrections]).max()
    lam_fixed = np.abs([c[1:] for c in fixed.corrections]).max()
    assert lam_aware < 0.05 < lam_fixed


def test_multiprocess_loop_flies_the_in_process_flight(sc):
    """Agents in two worker processes fly exactly the flight of agents in this process
    (to the bit: no solver state is shared between agents or carried over from the
    runs this process made before)."""
    a = fly(sc, 4, only=(0, 3))
    b = fly(sc, 4, Settings().replace(run={"jobs": 2}), only=(0, 3))
    assert b.transport == "multi-process" and b.workers == 2
    np.testing.assert_array_equal(a.touchdown, b.touchdown)
    assert [e["type"] for e in a.events] == [e["type"] for e in b.events]


def test_off_schedule_guidance_replans_without_correcting(sc):
    """An extra update the coordinator asks for re-plans but leaves eq. 26 (and the
    agent's schedule) to the guidance period."""
    from paraswarm.coordination.agent import Agent
    from paraswarm.coordination.messages import GuidanceRequest

    agent = Agent(_specs(sc, [0])[0])
    x = sc.initial_states()[0]
    pts = sc.landing.points_array()
    agent.price(PriceRequest(t=0.0, x=x, points=pts))
    agent.assign(LandingPointMsg(agent=0, k=0, point=tuple(pts[0])))
    for k in range(21):  # a straight glide at the nominal trim sink, measured every second
        xk = x.copy()
        xk[0] += 15.0 * k
        xk[2] -= 10.0 * k
        agent.control(ControlRequest(t=float(k), x=xk))
    next_before = agent.next_guidance
    extra = agent.guidance(GuidanceRequest(t=20.0, x=xk, scheduled=False))
    assert extra.kind == "guidance" and agent.report_data.corrections == []
    assert agent.next_guidance == next_before
    agent.guidance(GuidanceRequest(t=20.0, x=xk))
    assert len(agent.report_data.corrections) == 1 and agent.next_guidance == 30.0


def test_turbulence_band_reaches_the_truth_simulator(sc):
    """A band above the release altitude leaves only the constant wind: the flight is the
    still-air scenario's to the bit; a band holding the whole descent flies the unbanded
    flight to the bit."""
    still = dataclasses.replace(sc, wind=dataclasses.replace(sc.wind, turbulence="none"))
    calm = fly_single(sc, 2, 4, Settings().replace(run={"turbulence_band_m": (1.0e4, float("inf"))}))
    ref = fly_single(still, 2, 4, Settings())
    np.testing.assert_array_equal(calm.touchdown, ref.touchdown)
    gusty = fly_single(sc, 2, 4, Settings().replace(run={"turbulence_band_m": (0.0, 1.0e4)}))
    np.testing.assert_array_equal(gusty.touchdown, fly_single(sc, 2, 4, Settings()).touchdown)
    assert np.linalg.norm(gusty.touchdown - ref.touchdown) > 0.1


def test_a_seed_flies_the_same_flight_whatever_flew_before(sc):
    """A solver that remembered an earlier run (qpOASES hot-starts from the last QP its
    instance solved) makes a seed's flight depend, at rounding level, on the runs before
    it in the process, and the loop in turbulence can grow a rounding-level difference
    into a different landing."""
    first = fly_single(sc, 1, 7, Settings())
    fly_single(sc, 4, 5, Settings())
    again = fly_single(sc, 1, 7, Settings())
    np.testing.assert_array_equal(first.touchdown, again.touchdown)
    assert first.nmpc_times_s and len(first.nmpc_times_s) == len(again.nmpc_times_s)


def test_noise_aware_filter_is_told_the_height_above_the_landing_area(sc):
    """Dryden's profile is a function of the height above the ground: an agent landing at
    z_f = 200 m hands its filter the measured altitude minus 200 m."""
    from paraswarm.coordination.agent import Agent

    spec = dataclasses.replace(_specs(sc, [0])[0], settings=Settings().replace(correction={"filter": "noise-aware"}), z_f=200.0,
                               turbulence="light", aero_dispersion=0.05)
    agent = Agent(spec)
    seen = []
    update = agent.speed_filter.update
    agent.speed_filter.update = lambda t, h, *a, **k: seen.append(h) or update(t, h, *a, **k)
    x = sc.initial_states()[0]
    for k in range(20, 31):  # a straight trim glide sampled at 1 s, 1200 m and below
        z = np.array([x[0] + 16.0 * k, x[1], 1500.0 - 10.0 * k, 0.0])
        agent.meas.append((float(k), z))
    agent._correct(agent.meas[-1][1])
    assert seen == [pytest.approx(1500.0 - 10.0 * 30 - 200.0)]


def test_wind_observer_tracks_the_flown_wind_and_acts_only_below_its_ceiling(sc):
    """The NMPC's wind observer (``NMPCSettings.wind_observer_s``) against the truth
    simulator's own wind (turbulence and the constant wind, averaged over each
    estimate's interval): its horizontal estimates follow the gusts; and the flight is
    the one without the observer, to the bit, until the vehicle is below the
    observer's ceiling (the estimate is made all along, used only there)."""

    on = fly_single(sc, 3, 2)  # the default: observer on
    off = fly_single(sc, 3, 2, Settings().replace(nmpc={"wind_observer_s": 0.0}))
    assert not off.wind_estimates
    t, x, _, w = on.sim.log.arrays()
    est = np.array(on.wind_estimates)
    truth = np.array([w[(t > te - 1.0 - 1e-9) & (t <= te + 1e-9), 0].mean(axis=0) for te in est[:, 0]])
    settled = est[:, 0] > 20.0
    err = est[settled, 1:3] - truth[settled, :2]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert np.all(rms < 0.6 * truth[settled, :2].std(axis=0)), rms  # the known wind: >= 1 x the std
    t2, x2 = off.sim.log.arrays()[:2]
    ceiling = PhaseSchedule().observer_ceiling_m
    high = x[:, 0, 2] > ceiling + 30.0  # a period's sink above it: the commands are still the same
    k = int(np.argmin(high))
    np.testing.assert_array_equal(x[:k, 0], x2[:k, 0])
    assert np.all(high[:k]) and k > 100
    assert np.abs(on.touchdown - off.touchdown).max() > 1e-3


@pytest.mark.parametrize("height, ceiling", [(150.0, 200.0), (60.0, 200.0), (300.0, 200.0), (150.0, 0.0)])
def test_terminal_replans_plan_in_the_observed_wind(sc, monkeypatch, height, ceiling):
    """Below ``phases.planning_wind_ceiling_m`` a guidance re-plan's kinematic model carries the
    observer's horizontal gust averaged over the time left to the ground, decaying at
    Dryden's correlation time (quadrature); above it, or with the ceiling at 0, the
    known wind."""
    from paraswarm.coordination.messages import GuidanceRequest
    from paraswarm.wind.dryden import scale_lengths

    agent, xs = _assigned_agent(sc, Settings().replace(phases={"planning_wind_ceiling_m": ceiling}))
    gust = np.array([1.2, -0.7, 0.4])
    agent.wind_estimate = agent.nmpc.wind + gust
    agent.report_data.wind_estimates.append((0.0, *agent.wind_estimate))
    posed = []
    real_solve = agent.ocp.solve
    monkeypatch.setattr(agent.ocp, "solve", lambda problem, **kw: posed.append(problem) or real_solve(problem, **kw))
    xs[2] = sc.landing.altitude + height
    agent.guidance(GuidanceRequest(t=0.0, x=xs, scheduled=False))
    model = posed[0].model
    if height < ceiling:
        left = height / (agent.model.v_d + agent.model.lambda_d)
        tau = np.array(scale_lengths(height))[:2] / np.hypot(agent.km0.v_h, agent.km0.v_d)
        s = np.linspace(0.0, left, 20001)
        mean = np.trapezoid(gust[:2, None] * np.exp(-s[None, :] / tau[:, None]), s, axis=1) / left
        np.testing.assert_allclose([model.w_x, model.w_y], agent.nmpc.wind[:2] + mean, rtol=1e-6)
        assert abs(model.w_y) > 0.1
    else:
        assert (model.w_x, model.w_y) == (sc.wind.speed, 0.0)


@pytest.mark.parametrize("height", [30.0, 150.0, 250.0])
def test_the_observer_hands_the_nmpc_its_gust_decayed_from_the_last_interval(sc, height):
    """``Agent._observe_wind``: the wind over the next period (the gust decayed over
    ``T``), the gust at the horizon's start (``3T/2``) and Dryden's ``L / V`` at the
    vehicle's height; nothing above the ceiling (the estimate is still made)."""
    from paraswarm.wind.dryden import scale_lengths

    agent, x = _assigned_agent(sc, Settings())
    g = np.array([1.0, -0.6, 0.0])
    agent.wind_estimate = agent.nmpc.wind + g
    x[2] = sc.landing.altitude + height
    z = np.array([x[0], x[1], x[2], x[5]])
    obs = agent._observe_wind(5.0, x, np.array([0.5, 0.0]), z)  # no previous measurement: no update
    if height >= PhaseSchedule().observer_ceiling_m:
        assert obs is None
        return
    tau = np.array(scale_lengths(height)) / np.hypot(agent.km0.v_h, agent.km0.v_d)
    T = agent.T
    np.testing.assert_allclose(obs[0], agent.nmpc.wind + g * np.exp(-T / tau), rtol=1e-12)
    np.testing.assert_allclose(obs[1], g * np.exp(-1.5 * T / tau), rtol=1e-12)
    np.testing.assert_allclose(obs[2], tau, rtol=1e-12)
    # the next period's measurement updates the estimate by the filter's gain, and records it
    x1 = agent.nmpc.predict(x, np.array([0.5, 0.0]), agent.nmpc.wind + np.array([2.0, 0.0, 0.0]))
    agent._observe_wind(5.0 + T, x1, np.array([0.5, 0.0]), z)
    assert len(agent.report_data.wind_estimates) == 1
    assert agent.wind_estimate[0] == pytest.approx(agent.nmpc.wind[0] + 1.0 + (1.0 - np.exp(-T / 3.0)) * 1.0,
                                                   abs=0.05)


@pytest.mark.parametrize("case", ["observer off", "no estimate yet", "eq. 26 estimates the wind"])
def test_terminal_replans_keep_the_known_wind_without_an_observed_one(sc, case):

    settings = {"observer off": Settings().replace(nmpc={"wind_observer_s": 0.0}),
                "no estimate yet": Settings(),
                "eq. 26 estimates the wind": Settings().replace(correction={"estimate_wind": True})}[case]
    agent, x = _assigned_agent(sc, settings)
    agent.wind_estimate = agent.nmpc.wind + np.array([1.0, -0.6, 0.0])
    if case != "no estimate yet":
        agent.report_data.wind_estimates.append((0.0, *agent.wind_estimate))
    z = np.array([x[0], x[1], sc.landing.altitude + 100.0, x[5]])
    assert agent._planning_wind(z, 10.0) is None

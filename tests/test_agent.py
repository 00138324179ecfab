"""The agent (paraswarm.coordination.agent): its requests wired to the planner, the
guidance policy, the model correction, the wind observer and the NMPC, and what it
records."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import _spec
from paraswarm.coordination.agent import Agent, AgentSpec
from paraswarm.coordination.messages import (ControlRequest, GlideRequest, GuidanceRequest, LandingPointMsg,
                                            PriceRequest)
from paraswarm.loop.coordinated import fly
from paraswarm.settings import PhaseSchedule, Settings
from paraswarm.scenario import load_scenario
from paraswarm.wind.dryden import scale_lengths


def _assigned_agent(sc, settings, **spec_kw):
    """Agent 0 built with ``settings`` (and ``spec_kw`` on its spec), priced and assigned
    the first landing point at t0; with its initial state."""
    agent = Agent(_spec(sc, settings=settings, **spec_kw))
    x = sc.initial_states()
    pts = sc.landing.points_array()
    agent.price(PriceRequest(t=0.0, x=x[0], points=pts))
    agent.assign(LandingPointMsg(agent=0, k=0, point=tuple(pts[0])))
    return agent, x[0].copy()


def _fake_estimate(agent, estimate) -> None:
    """Put ``estimate`` in the agent's observer as if it had made one update."""
    agent.observer.estimate = np.asarray(estimate, dtype=float)
    agent.observer.updates = 1


@pytest.mark.parametrize("kw, msg", [({"turbulence": "stormy"}, "AgentSpec.turbulence")])
def test_agent_spec_rejects_bad_values(kw, msg):
    sc = load_scenario("paper")
    with pytest.raises(ValueError, match=msg):
        AgentSpec(agent=0, settings=Settings(), wind_speed=sc.wind.speed, trim_brake=sc.vehicle.trim_brake,
                  turn_fraction=sc.vehicle.turn_fraction, center=(0.0, 0.0), z_f=0.0, psi_f=np.pi,
                  control_period_s=1.0, guidance_period_s=10.0, **kw)


@pytest.mark.parametrize("alone, change, expected", [(False, {}, 0.05), (True, {}, 0.0),
                                                     (True, {"range_reserve": 0.1}, 0.0),
                                                     (False, {"range_reserve": 0.1}, 0.1)])
def test_guidance_plans_with_the_range_reserve_of_its_flight(sc, alone, change, expected):
    """Above ``phases.reserve_full_m`` the re-plan's model is the agent's own with its
    horizontal speed shortened by the reserve: 5 % among others, none alone."""
    agent, x0 = _assigned_agent(sc, Settings().replace(guidance=change), alone=alone)
    msg = agent.guidance(GuidanceRequest(t=0.0, x=x0, scheduled=False))
    assert msg.success
    assert msg.solution.problem.model.v_h == pytest.approx(agent.model.v_h * (1.0 - expected), rel=1e-12)


def test_off_schedule_guidance_replans_without_correcting(sc):
    """An extra update the coordinator asks for re-plans but leaves eq. 26 (and the
    agent's schedule) to the guidance period; the agent records what it did."""
    agent, x = _assigned_agent(sc, Settings())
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
    rep = agent.report()
    assert rep.recorder is agent.recorder
    assert rep.nmpc_t == [float(k) for k in range(21)] and len(rep.nmpc_times_s) == 21
    assert len(rep.tracking) == 21 and rep.tracking[0][0] == 0.0
    assert rep.guidance_t == [20.0, 20.0] and list(agent.recorder["guidance"]["scheduled"]) == [False, True]
    assert rep.correction_t == [20.0] and rep.corrections[0][1:] == (agent.model.lambda_h, agent.model.lambda_d)
    assert len(rep.wind_estimates) == 20 and rep.wind_estimates[0][0] == 1.0  # from the second period on
    assert rep.references[0][:2] == (0.0, "assigned") and [k for _, k, _ in rep.references].count("guidance") == 2
    counts = (rep.nmpc_failures, rep.guidance_failures, rep.replan_failures, rep.late_solves)
    assert all(type(c) is int for c in counts) and rep.guidance_failures == 0 and rep.replan_t == []


@pytest.mark.slow
def test_a_failed_guidance_solve_keeps_the_reference_and_is_reported(sc, monkeypatch):
    from paraswarm.planning import landing

    orig = landing.LandingOCP.solve

    def flaky(self, problem, *args, **kw):
        sol = orig(self, problem, *args, **kw)
        if abs(problem.t0 - 30.0) < 1e-9 and self.n_obstacles == 0:
            return dataclasses.replace(sol, success=False, converged=False, status="Injected_Failure")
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


@pytest.mark.parametrize("height, ceiling", [(150.0, 200.0), (60.0, 200.0), (300.0, 200.0), (150.0, 0.0)])
def test_terminal_replans_plan_in_the_observed_wind(sc, monkeypatch, height, ceiling):
    """Below ``phases.planning_wind_ceiling_m`` a guidance re-plan's kinematic model carries the
    observer's horizontal gust averaged over the time left to the ground, decaying at
    Dryden's correlation time (quadrature); above it, or with the ceiling at 0, the
    known wind."""
    agent, xs = _assigned_agent(sc, Settings().replace(phases={"planning_wind_ceiling_m": ceiling}))
    gust = np.array([1.2, -0.7, 0.4])
    _fake_estimate(agent, agent.nmpc.wind + gust)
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


@pytest.mark.parametrize("case", ["observer off", "no estimate yet"])
def test_terminal_replans_keep_the_known_wind_without_an_observed_one(sc, case):
    settings = {"observer off": Settings().replace(nmpc={"wind_observer_s": 0.0}),
                "no estimate yet": Settings()}[case]
    agent, x = _assigned_agent(sc, settings)
    if case == "no estimate yet":
        agent.observer.estimate = agent.nmpc.wind + np.array([1.0, -0.6, 0.0])
    else:
        _fake_estimate(agent, agent.nmpc.wind + np.array([1.0, -0.6, 0.0]))
    z = np.array([x[0], x[1], sc.landing.altitude + 100.0, x[5]])
    assert agent._planning_wind(agent._height(z), 10.0) is None


@pytest.mark.parametrize("height", [30.0, 150.0, 250.0])
def test_the_observer_hands_the_nmpc_its_gust_decayed_from_the_last_interval(sc, height):
    """The agent's wind observer: the wind over the next period (the gust decayed over
    ``T``), the gust at the horizon's start (``3T/2``) and Dryden's ``L / V`` at the
    vehicle's height; nothing above the ceiling (the estimate is still made); each
    estimate recorded by the agent."""
    agent, x = _assigned_agent(sc, Settings())
    g = np.array([1.0, -0.6, 0.0])
    agent.observer.estimate = agent.nmpc.wind + g
    x[2] = sc.landing.altitude + height
    z = np.array([x[0], x[1], x[2], x[5]])
    obs = agent._observe_wind(5.0, x, np.array([0.5, 0.0]), z)  # no previous measurement: no update
    if height >= PhaseSchedule().observer_ceiling_m:
        assert obs is None
        return
    tau = np.array(scale_lengths(height)) / np.hypot(agent.km0.v_h, agent.km0.v_d)
    T = agent.T
    np.testing.assert_allclose(obs.wind, agent.nmpc.wind + g * np.exp(-T / tau), rtol=1e-12)
    np.testing.assert_allclose(obs.gust, g * np.exp(-1.5 * T / tau), rtol=1e-12)
    np.testing.assert_allclose(obs.tau_s, tau, rtol=1e-12)
    # the next period's measurement updates the estimate by the filter's gain, and records it
    x1 = agent.nmpc.predict(x, np.array([0.5, 0.0]), agent.nmpc.wind + np.array([2.0, 0.0, 0.0]))
    agent._observe_wind(5.0 + T, x1, np.array([0.5, 0.0]), z)
    assert len(agent.report_data.wind_estimates) == 1
    assert agent.observer.estimate[0] == pytest.approx(agent.nmpc.wind[0] + 1.0 + (1.0 - np.exp(-T / 3.0)) * 1.0,
                                                       abs=0.05)
    assert agent.report_data.wind_estimates[0] == (5.0 + T, *map(float, agent.observer.estimate))


def test_glide_flies_the_trim_of_another_brake(sc):
    """Vertical separation's agent side: a glide at a higher brake rebuilds the planning
    model about that brake's 6-DOF trim (slower sink, so a longer flight to the same
    point), the NMPC and the correction about it too; a glide back restores the first
    model exactly; bad brakes and a glide before any point are refused."""
    from paraswarm.models.kinematic import KinematicModel

    agent, _ = _assigned_agent(sc, sc.settings)
    trim = agent.spec.trim_brake
    first = agent.ref
    reply = agent.glide(GlideRequest(agent=0, t=0.0, brake=trim + 0.25))
    expected = KinematicModel.from_trim(None, sc.wind.speed, trim + 0.25, sc.vehicle.turn_fraction)
    assert reply.success and agent.spec.trim_brake == trim + 0.25
    assert agent.model.v_d == pytest.approx(expected.v_d) and agent.model.v_d < first.problem.model.v_d
    assert agent.nmpc.trim_brake == trim + 0.25 and agent.correction is not None
    assert reply.trajectory.duration > first.trajectory.duration + 5.0
    np.testing.assert_allclose(reply.trajectory.state(reply.trajectory.t_final)[0, :2], agent.point, atol=1.0)
    agent.glide(GlideRequest(agent=0, t=0.0, brake=trim))
    assert agent.model.v_d == first.problem.model.v_d
    with pytest.raises(ValueError, match="brake"):
        agent.glide(GlideRequest(agent=0, t=0.0, brake=1.0))
    with pytest.raises(ValueError, match="no landing point"):
        Agent(_spec(sc)).glide(GlideRequest(agent=0, t=0.0, brake=trim))


@pytest.mark.parametrize("weight", [0.0, 0.03])
def test_pricing_and_the_assigned_plan_carry_the_reach_margin_with_reach_rows(sc, weight):
    """With reach rows every problem the agent poses carries the reach margin at its wind
    knots' heights (guidance.reach_margin at the model's sink, moderate turbulence);
    without them none, and its plan keeps every node within the shrunk reach disc."""
    from paraswarm.coordination.guidance import reach_margin

    tree = Settings().replace(landing={"reach_weight": weight}, guidance={"reach_margin_sigma": 1.0})
    agent, x = _assigned_agent(sc, tree, turbulence="moderate")
    for sol in (agent.center_ref, agent.ref):
        prob = sol.problem
        if weight == 0.0:
            assert prob.reach == ()
            continue
        m = prob.model
        want = reach_margin(prob.knot_heights - prob.z_f, m.v_d + m.lambda_d, "moderate", tree)
        np.testing.assert_allclose(prob.reach, want, rtol=1e-12)
        assert max(prob.reach) > 50.0  # released about 1 km up: a margin of more than 50 m there
        rows = agent.ocp.reach_rows(sol.w, prob, sol.psi_target)
        assert np.max(rows) <= sol.reach_shortfall_m + 1e-6

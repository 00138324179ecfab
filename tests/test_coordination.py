"""Coordination layer: transports, coordinator; the coordinated loop. (The agent, its guidance
policy, wind observer and recorder: test_agent.py, test_guidance.py, test_observer.py,
test_recorder.py.)"""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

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
from test_agent import _spec


@pytest.fixture(scope="module")
def sc():
    return load_scenario("paper")


def _specs(sc, ids):
    return [_spec(sc, i) for i in ids]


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


def test_multiprocess_loop_flies_the_in_process_flight(sc):
    """Agents in two worker processes fly exactly the flight of agents in this process
    (to the bit: no solver state is shared between agents or carried over from the
    runs this process made before)."""
    a = fly(sc, 4, only=(0, 3))
    b = fly(sc, 4, Settings().replace(run={"jobs": 2}), only=(0, 3))
    assert b.transport == "multi-process" and b.workers == 2
    np.testing.assert_array_equal(a.touchdown, b.touchdown)
    assert [e["type"] for e in a.events] == [e["type"] for e in b.events]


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

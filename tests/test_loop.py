"""The closed loops (paraswarm.loop.coordinated, paraswarm.loop.single): the paper's
coordinated flight, one vehicle alone, interruption, worker processes, the
turbulence band, seed reproducibility."""

import dataclasses
import json

import numpy as np
import pytest

from paraswarm.loop.coordinated import flight_separation, fly
from paraswarm.loop.single import fly_single
from paraswarm.planning.conflicts import detect_conflicts
from paraswarm.report.run import separation_summary
from paraswarm.settings import RunSettings, Settings


@pytest.fixture(scope="module")
def paper_run(sc):
    return fly(sc, 3, Settings())


@pytest.mark.slow
def test_coordinated_run_lands_everyone_and_measures_separation(paper_run, sc):
    """Everyone lands; the plan at t0 keeps d_s; the flight's separation (which the loop
    does not guarantee in flight: its rate is the campaigns' measure, docs/safety.md) is
    the direct pairwise distance, and the run's summary lists exactly the pairs within d_s."""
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
    assert detect_conflicts(r.plan.final, r.d_s, 0.1).min_separation_m > sc.landing.safety_distance
    within = {tuple(int(v) + 1 for v in pairs[k]) for k in range(len(pairs)) if np.nanmin(d[k]) < r.d_s}
    assert {tuple(p) for p in separation_summary(r)["separation_violations"]} == within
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


@pytest.mark.slow
def test_single_loop_is_the_coordinated_loop_with_one_vehicle(sc):
    """A parafoil flown alone differs from the full run only through coordination and the
    range reserve (none alone): with the reserve off in the full run too, a parafoil the
    full run never replanned flies the same flight alone."""
    tree = Settings().replace(guidance={"range_reserve": 0.0})
    full = fly(sc, 3, tree)
    untouched = [a for a in range(sc.n) if not any(e["type"] == "replan" and e["agent"] == a + 1
                                                   for e in full.events)]
    assert untouched
    a = untouched[0]
    one = fly_single(sc, a, 3, tree)
    assert one.landing_error_m == pytest.approx(float(full.landing_error_m[a]), abs=1e-6)


@pytest.mark.slow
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


@pytest.mark.slow
def test_an_agent_that_raises_in_flight_is_reported_and_the_run_completes(sc, monkeypatch):
    """Exceptions injected into agent 4's NMPC at t = 5 and 6 s and into agent 1's
    guidance at t = 10 s: each is an ``agent_error`` event, agent 4 flies the command in
    force through those periods, agent 1 keeps its reference, both land, and the
    summary counts three."""
    from paraswarm.coordination.agent import Agent
    from paraswarm.report.run import run_summary

    control, guidance = Agent.control, Agent.guidance

    def bad_control(self, req):
        if self.id == 3 and req.t in (5.0, 6.0):
            raise RuntimeError("injected control fault")
        return control(self, req)

    def bad_guidance(self, req):
        if self.id == 0 and req.t == 10.0:
            raise FloatingPointError("injected guidance fault")
        return guidance(self, req)

    monkeypatch.setattr(Agent, "control", bad_control)
    monkeypatch.setattr(Agent, "guidance", bad_guidance)
    r = fly(sc, 4, Settings().replace(run={"verify_pricing": False}), only=(0, 3))
    errs = [e for e in r.events if e["type"] == "agent_error"]
    assert [(e["t"], e["agent"], e["method"]) for e in errs] == [(5.0, 4, "control"), (6.0, 4, "control"),
                                                                  (10.0, 1, "guidance")]
    assert "injected control fault" in errs[0]["error"] and "injected guidance fault" in errs[2]["error"]
    assert r.complete and np.all(np.isfinite(r.touchdown_time_s))
    # agent 4's command over [5, 7] s is the one in force from t = 4 s
    t, _, u, _ = r.sim.log.arrays()
    k = 1  # agent 4 is the second flown vehicle
    at = {float(round(v, 6)): i for i, v in enumerate(t)}
    assert at and np.array_equal(u[at[5.0], k], u[at[4.5], k]) and np.array_equal(u[at[6.5], k], u[at[4.5], k])
    assert run_summary(r, sc)["agent_errors"] == 3


@pytest.mark.slow
def test_multiprocess_loop_flies_the_in_process_flight(sc):
    """Agents in two worker processes fly exactly the flight of agents in this process
    (to the bit: no solver state is shared between agents or carried over from the
    runs this process made before)."""
    a = fly(sc, 4, only=(0, 3))
    b = fly(sc, 4, Settings().replace(run={"jobs": 2}), only=(0, 3))
    assert b.transport == "multi-process" and b.workers == 2
    np.testing.assert_array_equal(a.touchdown, b.touchdown)
    assert [e["type"] for e in a.events] == [e["type"] for e in b.events]


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_the_nmpc_knows_its_neighbours_from_the_first_control_period(sc, monkeypatch):
    """At release (t = 0) every agent's first control request already carries the
    others within run.neighbour_radius_m (the NMPC's separation term acts from the
    first period), with their measured positions and ground velocities."""
    import paraswarm.loop.coordinated as loop

    seen = []
    real = loop.make_transport

    def spy(*args, **kw):
        tp = real(*args, **kw)
        inner = tp.map

        def map_(calls, **kw):
            seen.extend(c for c in calls if c[1] == "control")
            return inner(calls, **kw)

        tp.map = map_
        return tp

    def stop(t, airborne, info):
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "make_transport", spy)
    fly(sc, 1, sc.settings.replace(run={"verify_pricing": False}), progress=stop)
    first = [msg for _, _, msg in seen if msg.t == 0.0]
    assert len(first) == sc.n
    x = sc.initial_states()
    radius = sc.settings.run.neighbour_radius_m
    for a, (_, _, msg) in enumerate(seen[:sc.n]):
        d = np.linalg.norm(x[:, :3] - x[a, :3], axis=1)
        expected = int(np.sum((d < radius) & (np.arange(sc.n) != a)))
        got = 0 if msg.neighbours is None else len(msg.neighbours)
        assert got == expected and expected >= 1
        if got:
            assert np.min(np.linalg.norm(msg.neighbours[:, :3] - x[a, :3], axis=1)) == pytest.approx(
                float(np.min(d[d > 0])))


@pytest.mark.slow
def test_a_flight_stepped_by_hand_is_the_flight_fly_flies(sc):
    """Flight's steps, called one by one for twelve control periods (a guidance round
    among them), leave the truth simulator where fly's run leaves it after those periods
    (fly interrupted then), and the events agree."""
    from paraswarm.coordination.events import EventLog
    from paraswarm.loop.coordinated import Flight

    tree, periods = Settings().replace(run={"verify_pricing": False}), 12

    def stop(t, airborne, info):
        if t >= periods - 1e-9:
            raise KeyboardInterrupt

    run = fly(sc, 5, tree, only=(1, 4), progress=stop)
    events = EventLog(None)
    flight = Flight(sc, 5, tree, [1, 4], events)
    try:
        flight.plan()
        t = 0.0
        for _ in range(periods):
            p = flight.sense(t)
            flight.declare(p)
            flight.guide(p)
            flight.control(p)
            flight.advance(p)
            flight.record(p)
            t += flight.T
    finally:
        flight.transport.close()
    assert not run.complete and flight.sim.t == pytest.approx(run.sim.t) and flight.coord.rounds
    np.testing.assert_array_equal(flight.sim.x, run.sim.x)
    assert [e["type"] for e in events.events] == [e["type"] for e in run.events if e["type"] != "interrupted"]

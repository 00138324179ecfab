"""Staggered release and the opening phase (beyond the paper): ``[[parafoil]] release_s``
and ``[vehicle] opening_s`` through the schema, the truth simulator, the plan at ``t0``,
the closed loop, ``paraswarm release`` and the scenario's release check."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.loop.coordinated import fly
from paraswarm.models.sixdof import controls_sa_to_lr
from paraswarm.scenario.builtin import builtin_raw
from paraswarm.scenario.declared import ScenarioError
from paraswarm.scenario.io import dumps_scenario, loads_scenario
from paraswarm.scenario.schema import parse_scenario, release_conflicts
from paraswarm.settings import Settings
from paraswarm.sim.simulator import TruthSimulator

#: The second vehicle's release delay and the opening phase of the flights below, s.
DELAY_S = 10.0
OPENING_S = 3.0


def _pair(release=(0.0, 0.0), opening=0.0) -> dict:
    """The paper's first two parafoils (240 m apart), released at ``release`` (s), with
    the opening phase ``opening`` (s), as a raw scenario table."""
    raw = copy.deepcopy(builtin_raw("paper"))
    raw["name"] = "paper-pair"
    raw["parafoil"] = raw["parafoil"][:2]
    for p, r in zip(raw["parafoil"], release):
        if r:
            p["release_s"] = float(r)
    if opening:
        raw.setdefault("vehicle", {})["opening_s"] = float(opening)
    return raw


def _scenario(release=(0.0, 0.0), opening=0.0):
    return parse_scenario(_pair(release, opening), "<pair>")


# ------------------------------------------------------------------ the truth simulator
@pytest.mark.parametrize("release_s,appears_at", [(10.0, 10.0), (10.05, 10.1), (0.35, 0.4)])
def test_simulator_holds_a_vehicle_until_the_first_window_at_or_after_its_release(release_s, appears_at):
    sc = _scenario()
    x0 = sc.initial_states()
    sim = TruthSimulator(sc.vehicle_params(1), x0, sc.wind_field(1), sc.sim_config(), release_s=[0.0, release_s])
    cfg = sim.config
    assert sim.airborne.tolist() == [True, False] and sim.pending.tolist() == [False, True]
    u = np.tile(controls_sa_to_lr(np.array([sc.vehicle.trim_brake, 0.0])), (2, 1))
    while sim.t < appears_at - cfg.wind_dt / 2:
        sim.advance(cfg.wind_dt, u)
        if sim.t < appears_at - 1e-9:  # not in the air: not integrated, neither airborne nor landed
            assert not sim.airborne[1] and sim.pending[1] and not sim.all_landed
            assert np.isnan(sim.touchdown_time[1]) and np.isnan(sim.release_time[1])
            np.testing.assert_array_equal(sim.x[1], x0[1])
    assert sim.airborne[1] and not sim.pending[1]
    assert sim.release_time[1] == pytest.approx(appears_at, abs=1e-9)
    t, x, _, _ = sim.log.arrays()
    assert np.all(np.isnan(x[:, 1, 0]))  # no sample of it before it appeared
    sim.advance(1.0, u)
    t, x, _, _ = sim.log.arrays()
    first = int(np.flatnonzero(np.isfinite(x[:, 1, 0]))[0])
    assert t[first] == pytest.approx(appears_at, abs=1e-9)
    np.testing.assert_array_equal(x[first, 1], x0[1])  # it appears at its release state
    assert np.isfinite(x[-1, 1]).all() and x[-1, 1, 2] < x0[1, 2]  # then it flies
    assert np.all(np.isfinite(x[:, 0, 0]))  # the other flew from t = 0


def test_simulator_runs_on_while_a_vehicle_is_still_to_be_released():
    """Every vehicle released so far has landed (one released on the ground lands at
    once), another is pending: the flight goes on until it is released and lands."""
    sc = _scenario()
    x0 = sc.initial_states()
    x0[0, 2] = 0.0  # on the ground at t = 0
    sim = TruthSimulator(sc.vehicle_params(1), x0, sc.wind_field(1), sc.sim_config(), release_s=[0.0, 2.0])
    assert sim.touchdown_time[0] == 0.0 and not sim.airborne.any() and not sim.all_landed
    sim.advance(1.0)
    assert not sim.airborne.any() and sim.pending[1] and sim.t == pytest.approx(1.0)
    sim.advance(1.5)
    assert sim.airborne[1] and sim.release_time[1] == pytest.approx(2.0)


@pytest.mark.parametrize("bad", [[-1.0, 0.0], [0.0, math.inf], [math.nan, 0.0]])
def test_simulator_refuses_bad_release_times(bad):
    sc = _scenario()
    with pytest.raises(ValueError, match="release times"):
        TruthSimulator(sc.vehicle_params(1), sc.initial_states(), sc.wind_field(1), sc.sim_config(), release_s=bad)


# ------------------------------------------------------------------ the closed loop
@pytest.fixture(scope="module")
def flights():
    """The pair flown together at t = 0, with the second released DELAY_S later, and
    with that and an opening phase of OPENING_S (seed 1, the default settings)."""
    tree = Settings()
    return {name: (sc, fly(sc, 1, tree)) for name, sc in (
        ("together", _scenario()),
        ("staggered", _scenario((0.0, DELAY_S))),
        ("opening", _scenario((0.0, DELAY_S), OPENING_S)),
    )}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["staggered", "opening"])
def test_a_later_release_is_not_in_the_air_before_it_then_flies_and_lands_later(flights, name):
    sc, res = flights[name]
    _, together = flights["together"]
    assert res.complete and np.all(np.isfinite(res.touchdown_time_s))
    t, x, _, _ = res.sim.log.arrays()
    before = t < DELAY_S - 1e-9
    assert np.all(np.isnan(x[before, 1, 0])) and np.all(np.isfinite(x[before, 0, 0]))
    first = int(np.flatnonzero(np.isfinite(x[:, 1, 0]))[0])
    assert t[first] == pytest.approx(DELAY_S, abs=1e-9)
    np.testing.assert_array_equal(x[first, 1], sc.initial_states()[1])  # held at its release state until then
    assert res.touchdown_time_s[1] > together.touchdown_time_s[1] + 0.5 * DELAY_S
    assert res.sim.release_time.tolist() == pytest.approx([0.0, DELAY_S])
    # the separation counts the pair only while both are in the air
    ev = [e for e in res.events if e["type"] == "release"]
    assert [(e["agent"], e["t"]) for e in ev] == [(2, pytest.approx(DELAY_S))]
    assert np.all(res.landing_error_m < 20.0), res.landing_error_m


@pytest.mark.slow
@pytest.mark.parametrize("name", ["staggered", "opening"])
def test_the_plan_at_t0_starts_each_vehicle_at_its_release(flights, name):
    sc, res = flights[name]
    plan = res.plan
    for trajs in (plan.assigned, plan.final):
        assert [tr.t0 for tr in trajs] == pytest.approx([0.0, DELAY_S])
    x0 = sc.initial_states()
    start = plan.final[1].state(DELAY_S)[0]
    np.testing.assert_allclose(start[:3], x0[1, :3], atol=1e-6)  # from its release state
    assert plan.rows[1].reference is not None and plan.rows[1].reference.t0 == pytest.approx(DELAY_S)


@pytest.mark.slow
@pytest.mark.parametrize("name,opening", [("staggered", 0.0), ("opening", OPENING_S)])
def test_the_agents_start_after_their_opening(flights, name, opening):
    """No command asked and no guidance before a vehicle's release plus its opening; the
    trim command flown meanwhile; the first re-plan when the agent starts."""
    sc, res = flights[name]
    trim = controls_sa_to_lr(np.array([sc.vehicle.trim_brake, 0.0]))
    t, _, u, _ = res.sim.log.arrays()
    for a, release in ((0, 0.0), (1, DELAY_S)):
        start = release + opening
        rep = next(r for r in res.reports if r.agent == a)
        assert min(rep.nmpc_t) == pytest.approx(start)  # no NMPC solve before it
        rounds = [rd.t for rd in res.rounds if a in rd.agents]
        assert rounds and rounds[0] == pytest.approx(start if start > 0 else 1.0 / sc.rates.guidance_hz)
        during = (t >= release - 1e-9) & (t < start - 1e-9)
        assert during.sum() == round(opening / res.sim.config.wind_dt)
        np.testing.assert_array_equal(u[during, a], np.tile(trim, (int(during.sum()), 1)))
        if opening:  # then it steers: not the trim command throughout
            after = (t >= start - 1e-9) & (t < start + 30.0)
            assert np.any(np.abs(u[after, a] - trim).max(axis=1) > 1e-3)
        starts = [e for e in res.events if e["type"] == "agent_start" and e["agent"] == a + 1]
        if start > 0:
            assert len(starts) == 1 and starts[0]["t"] == pytest.approx(start)
        else:
            assert not starts
    assert not [e for e in res.events if e["type"] == "noncooperative"]


@pytest.mark.slow
def test_the_opening_phase_is_the_trim_command_for_vehicles_released_at_t0_too(flights):
    _, res = flights["opening"]
    _, together = flights["together"]
    _, xo, _, _ = res.sim.log.arrays()
    _, xt, _, _ = together.sim.log.arrays()
    k = round(OPENING_S / res.sim.config.wind_dt)
    assert not np.allclose(xo[k, 0], xt[k, 0])  # the first vehicle flew otherwise while it opened


# ------------------------------------------------------------------ the schema
@pytest.mark.parametrize("table,key,value", [
    ("parafoil", "release_s", -1.0),
    ("parafoil", "release_s", math.inf),
    ("parafoil", "release_s", math.nan),
    ("parafoil", "release_s", "10"),
    ("parafoil", "release_s", True),
    ("vehicle", "opening_s", -0.5),
    ("vehicle", "opening_s", math.inf),
    ("vehicle", "opening_s", "3 s"),
])
def test_bad_release_or_opening_is_an_error_naming_the_field(table, key, value):
    raw = _pair()
    if table == "parafoil":
        raw["parafoil"][1][key] = value
        field = "parafoil[2].release_s"
    else:
        raw.setdefault("vehicle", {})[key] = value
        field = "vehicle.opening_s"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(raw, "pair.toml")
    msg = str(err.value)
    assert msg.startswith(f"pair.toml: field '{field}'") and "\n" not in msg


@pytest.mark.parametrize("line,field", [("release_s = -5.0", "parafoil[2].release_s"),
                                        ("release_s = inf", "parafoil[2].release_s"),
                                        ("opening_s = -1", "vehicle.opening_s")])
def test_plan_exits_2_on_one_line_naming_the_field(tmp_path, line, field):
    text = dumps_scenario(_scenario((0.0, 5.0)))
    if field.startswith("vehicle"):
        text = text.replace("[vehicle]\n", f"[vehicle]\n{line}\n")
    else:
        text = text.replace("release_s = 5.0", line)
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    r = CliRunner().invoke(main, ["plan", str(path), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and f"field '{field}'" in lines[0], lines


def test_release_and_opening_default_to_zero_and_round_trip():
    sc = _scenario()
    assert sc.release_times().tolist() == [0.0, 0.0] and sc.vehicle.opening_s == 0.0
    assert "release_s" not in dumps_scenario(sc) and "opening_s" not in dumps_scenario(sc)
    sc2 = loads_scenario(dumps_scenario(_scenario((2.5, 7.0), 1.5)))
    assert sc2.release_times().tolist() == [2.5, 7.0] and sc2.vehicle.opening_s == 1.5
    assert sc2.start_times().tolist() == [4.0, 8.5]


def _same_point(release):
    raw = _pair()
    raw["parafoil"][1]["position"] = list(raw["parafoil"][0]["position"])
    for p, r in zip(raw["parafoil"], release):
        p["release_s"] = float(r)
    return raw


def test_release_check_accepts_one_point_at_two_times_and_refuses_it_at_one():
    sc = parse_scenario(_same_point((0.0, 5.0)), "stick.toml")
    assert sc.release_times().tolist() == [0.0, 5.0]
    with pytest.raises(ScenarioError, match=r"stick.toml: field 'parafoil\[2\].position': parafoil 1 \('parafoil 1'\) "
                                            r"and 2 \('parafoil 2'\) are released 0.0 m apart, within the safety "
                                            r"distance 50 m, at the same time"):
        parse_scenario(_same_point((5.0, 5.0)), "stick.toml")


def test_release_conflicts_compare_only_pairs_released_together():
    x = np.array([[0.0, 0.0, 1000.0], [10.0, 0.0, 1000.0], [20.0, 0.0, 1000.0], [500.0, 0.0, 1000.0]])
    assert {(int(i), int(j)) for i, j, _ in release_conflicts(x, 50.0)} == {(0, 1), (0, 2), (1, 2)}
    got = release_conflicts(x, 50.0, [0.0, 5.0, 0.0, 0.0])
    assert [(int(i), int(j)) for i, j, _ in got] == [(0, 2)] and got[0, 2] == pytest.approx(20.0)
    assert len(release_conflicts(x, 50.0, [0.0, 5.0, 10.0, 0.0])) == 0


# ------------------------------------------------------------------ paraswarm release
@pytest.mark.parametrize("interval", [5.0, 7.5])
def test_release_out_writes_a_stick_leaving_one_after_another(tmp_path, interval):
    from conftest import small_drop

    path = small_drop(tmp_path, 3)
    out = tmp_path / "released.toml"
    r = CliRunner().invoke(main, ["release", str(path), "--heading", "20", "--ground-speed", "45", "--altitude",
                                  "1200", "--exit-interval", str(interval), "--out", str(out)])
    assert r.exit_code == 0, r.output
    raw = tomllib.loads(out.read_text(encoding="utf-8"))
    times = [p.get("release_s", 0.0) for p in raw["parafoil"]]
    assert times == pytest.approx([k * interval for k in range(3)])
    sc = loads_scenario(out.read_text(encoding="utf-8"))
    assert np.all(np.diff(sc.release_times()) > 0)
    pos = np.array([p.position for p in sc.parafoils])
    assert np.allclose(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1), 45.0 * interval, atol=1e-3)


# ------------------------------------------------------------------ in flight, period by period
def test_a_vehicle_in_its_opening_is_measured_and_a_neighbour_but_its_agent_is_not_asked():
    """Second vehicle released at 6 s, opening 4 s (the first one's over [0, 4)): over
    [6, 10) the first vehicle's NMPC is told its measured position and velocity, and it is
    in the separation record, while its own agent gets no request at all; from 10 s it
    is asked."""
    from paraswarm.coordination.events import EventLog
    from paraswarm.loop.coordinated import Flight

    sc = _scenario((0.0, 6.0), 4.0)
    flight = Flight(sc, 1, Settings(), [0, 1], EventLog())
    calls = []
    send = flight.transport.map

    def spy(batch, **kw):
        calls.extend((t_now, a, method, req) for a, method, req in batch)
        return send(batch, **kw)

    try:
        flight.plan()
        flight.transport.map = spy
        for k in range(12):
            t_now = float(k)
            p = flight.sense(t_now)
            assert (1 in p.opening) == (6.0 <= t_now < 10.0) and (1 in p.pending) == (t_now < 6.0)
            assert (0 in p.opening) == (t_now < 4.0)
            flight.declare(p)
            flight.guide(p)
            flight.control(p)
            if 1 in p.opening:
                j = p.airborne.index(1)
                near = calls[-1][3].neighbours if calls[-1][1] == 0 else None
                assert near is not None and np.allclose(near[0, :3], p.pos[j])
                np.testing.assert_array_equal(p.U[p.idx[j]], controls_sa_to_lr(np.array([sc.vehicle.trim_brake, 0.0])))
            flight.advance(p)
            flight.record(p)
    finally:
        flight.transport.close()
    asked = sorted({t_now for t_now, a, _, _ in calls if a == 1})
    assert asked and asked[0] == 10.0
    assert {m for t_now, a, m, _ in calls if a == 1 and t_now == 10.0} == {"guidance", "control"}
    assert min(t_now for t_now, a, _, _ in calls if a == 0) == 4.0
    d = flight_separation_at(flight, 8.0)
    assert np.isfinite(d) and d > 0


def flight_separation_at(flight, t_s: float) -> float:
    """The pair's distance in the flight's separation record at ``t_s``."""
    from paraswarm.loop.coordinated import flight_separation

    t, pairs, d = flight_separation(flight.sim)
    return float(d[0, int(np.argmin(np.abs(t - t_s)))])


@pytest.mark.parametrize("release_s", [0.0, 60.0])
def test_the_model_correction_skips_the_release_transient_after_each_release(release_s):
    from paraswarm.coordination.guidance import correction_window

    c = Settings().correction
    meas = [(release_s + k, np.zeros(4)) for k in range(40)]
    win = correction_window(meas, c, release_s)
    assert win[0][0] >= release_s + c.start_s - 1e-9 and win[-1][0] == release_s + 39
    assert correction_window(meas[:int(c.start_s) + 2], c, release_s) is None  # two usable only

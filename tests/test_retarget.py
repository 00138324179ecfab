"""Retargeting in flight (paraswarm.scenario.retargets, paraswarm.coordination.retarget):
the [[retarget]] tables and landing.alternates read, written back and refused with one
line naming the field (exit 2 in the CLI); the reach of a glide against its closed form;
the choice of points against brute force; and flights of the paper's drop with a point
closed, a point moved, and a vehicle out of reach of every open point going to the
nearest alternate it can reach."""

import itertools
import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.coordination.retarget import ALTERNATE_COST, REACH_FRACTION, choose, glide_reach
from paraswarm.loop.coordinated import fly
from paraswarm.models.trim import kinematic_speeds
from paraswarm.report.run import write_run
from paraswarm.scenario import ScenarioError, dumps_scenario, load_scenario, loads_scenario, parse_scenario
from paraswarm.scenario.builtin import builtin_raw
from paraswarm.settings import Settings

ALTERNATES = [[0.0, -400.0], [-400.0, 0.0]]


def _raw(retarget=None, alternates=ALTERNATES, **landing):
    raw = builtin_raw("paper")
    raw["landing"].update(landing)
    if alternates is not None:
        raw["landing"]["alternates"] = alternates
    if retarget is not None:
        raw["retarget"] = retarget
    return raw


# ------------------------------------------------------------------ the tables
def test_retarget_tables_and_alternates_are_read_and_written_back():
    sc = parse_scenario(_raw([{"at_s": 60.0, "point": 1, "action": "close"},
                              {"at_s": 30, "point": 3, "action": "move", "to": [0.0, 150.0]}]), "r.toml")
    assert [(e.at_s, e.point, e.action, e.to) for e in sc.retargets] == [
        (60.0, 1, "close", ()), (30.0, 3, "move", (0.0, 150.0))]
    assert sc.landing.alternates == ((0.0, -400.0), (-400.0, 0.0))
    again = loads_scenario(dumps_scenario(sc), "again.toml")
    assert again.retargets == sc.retargets and again.landing == sc.landing
    one = parse_scenario(_raw({"at_s": 5.0, "point": 2}), "one.toml")  # one [retarget] table; close by default
    assert [(e.at_s, e.point, e.action) for e in one.retargets] == [(5.0, 2, "close")]
    assert load_scenario("paper").retargets == () and load_scenario("paper").landing.alternates == ()


def test_points_on_the_map_are_taken_to_the_local_frame():
    raw = _raw([{"at_s": 10.0, "point": 2, "action": "move", "to": {"lat": 0.0005, "lon": 0.0}}],
               alternates=[{"lat": 0.0, "lon": -0.004}])
    raw["origin"] = {"latitude_deg": 0.0, "longitude_deg": 0.0, "ground_msl_m": 0.0}
    sc = parse_scenario(raw, "map.toml")
    x, y, _ = sc.origin.to_local(0.0005, 0.0)
    assert sc.retargets[0].to == pytest.approx((x, y)) and abs(y - 55.3) < 1.0  # 0.0005 deg of latitude
    ax, ay, _ = sc.origin.to_local(0.0, -0.004)
    assert sc.landing.alternates == (pytest.approx((ax, ay)),) and ax < -400
    back = tomllib.loads(dumps_scenario(sc))
    assert back["retarget"][0]["to"] == {"lat": 0.0005, "lon": 0.0}
    assert back["landing"]["alternates"] == [{"lat": 0.0, "lon": -0.004}]


BAD = [
    ([{"at_s": 10.0, "point": 7}], None, r"field 'retarget\[1\]\.point': expected a landing point in 1\.\.6, got 7"),
    ([{"at_s": 10.0, "point": 0}], None, r"field 'retarget\[1\]\.point': expected an integer >= 1"),
    ([{"at_s": -1.0, "point": 1}], None, r"field 'retarget\[1\]\.at_s': expected a non-negative number"),
    ([{"point": 1}], None, r"field 'retarget\[1\]\.at_s': is required"),
    ([{"at_s": 1.0, "point": 1, "action": "shut"}], None,
     r"field 'retarget\[1\]\.action': expected one of close, move; got 'shut'"),
    ([{"at_s": 1.0, "point": 1, "action": "move"}], None, r"field 'retarget\[1\]\.to': is required with action"),
    ([{"at_s": 1.0, "point": 1, "to": [0.0, 0.0]}], None, r"field 'retarget\[1\]\.to': is used with action"),
    ([{"at_s": 1.0, "point": 1, "action": "move", "to": [0.0, 400.0]}], None,
     r"field 'retarget\[1\]\.to': point \[0\.0, 400\.0\] lies outside the landing area"),
    ([{"at_s": 1.0, "point": 1, "action": "move", "to": [0.0]}], None, r"field 'retarget\[1\]\.to': expected \[x, y\]"),
    ([{"at_s": 1.0, "point": 1, "when": 3}], None, r"unknown field 'retarget\[1\]\.when'"),
    ([{"at_s": 1.0, "point": 1}], [], r"field 'retarget\[1\]\.point': closing point 1 at 1 s leaves 5 open landing "
                                      r"points and 0 alternates for 6 parafoils"),
    ([{"at_s": 1.0, "point": 1}, {"at_s": 2.0, "point": 2}, {"at_s": 3.0, "point": 3}], ALTERNATES,
     r"field 'retarget\[3\]\.point': closing point 3 at 3 s leaves 3 open"),
    ("close", None, r"field 'retarget': expected \[\[retarget\]\] tables"),
    (None, [[0.0, "x"]], r"field 'landing\.alternates\[1\]\[1\]': expected a number"),
    (None, [{"lat": 1.0, "lon": 2.0}], r"field 'landing\.alternates\[1\]': is given in latitude/longitude"),
    (None, "far", r"field 'landing\.alternates': expected a list"),
]


@pytest.mark.parametrize("retarget, alternates, message", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_tables_are_refused_with_one_line_naming_the_field(retarget, alternates, message):
    raw = _raw(retarget, ALTERNATES if alternates is None else alternates)
    with pytest.raises(ScenarioError, match=message) as err:
        parse_scenario(raw, "bad.toml")
    assert str(err.value).startswith("bad.toml: ") and "\n" not in str(err.value)


def test_a_reopened_point_counts_again():
    events = [{"at_s": 1.0, "point": 1}, {"at_s": 2.0, "point": 1, "action": "move", "to": [0.0, 0.0]},
              {"at_s": 3.0, "point": 2}]
    assert len(parse_scenario(_raw(events, [[0.0, -400.0]]), "ok.toml").retargets) == 3
    with pytest.raises(ScenarioError, match=r"retarget\[2\]\.point': closing point 2 at 3 s leaves 4 open"):
        parse_scenario(_raw(events[:1] + events[2:], [[0.0, -400.0]]), "no.toml")


def test_the_cli_exits_2_with_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    sc = parse_scenario(_raw([{"at_s": 1.0, "point": 1}]), "x")
    path.write_text(dumps_scenario(sc).replace("point = 1", "point = 9"))
    res = CliRunner().invoke(main, ["simulate", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "field 'retarget[1].point': expected a landing point in 1..6, got 9" in lines[0]


def test_the_shipped_closed_point_day_is_the_paper_with_point_1_closed_at_60_s():
    sc, paper = load_scenario("campaigns/days/paper-closed-point.toml"), load_scenario("paper")
    assert [(e.at_s, e.point, e.action) for e in sc.retargets] == [(60.0, 1, "close")]
    assert sc.landing.alternates and sc.parafoils == paper.parafoils and sc.wind == paper.wind
    assert sc.landing.points == paper.landing.points


# ------------------------------------------------------------------ reach and choice
def test_glide_reach_is_the_drifted_still_air_circle():
    v_h, v_d, h, w = 16.0, 8.0, 400.0, np.array([3.0, -1.0])
    radius = REACH_FRACTION * v_h * h / v_d  # 720 m
    centre = np.array([100.0, 200.0]) + w * h / v_d  # (250, 150)
    pts = centre + np.array([[radius - 1.0, 0.0], [0.0, -(radius + 1.0)], [0.0, 0.0]])
    reach, dist = glide_reach([[100.0, 200.0]], [h], pts, v_h, v_d, [w])
    assert reach.tolist() == [[True, False, True]]
    assert dist[0] == pytest.approx([radius - 1.0, radius + 1.0, 0.0])


def _brute(cost, reach, alternate):
    """The least (points out of reach, alternates, priced cost) over every injective assignment."""
    n, C = cost.shape
    best = None
    for cols in itertools.permutations(range(C), n):
        key = (sum(not reach[i, c] for i, c in enumerate(cols)), sum(alternate[c] for c in cols),
               round(sum(cost[i, c] for i, c in enumerate(cols)), 9))
        best = key if best is None or key < best else best
    return best


@pytest.mark.parametrize("seed", range(8))
def test_choose_uses_the_fewest_alternates_then_the_least_priced_cost(seed):
    rng = np.random.default_rng(seed)
    n, C = 4, 6
    cost = rng.uniform(0.1, 0.2, (n, C))
    alternate = np.array([False] * 4 + [True] * 2)
    reach = np.ones((n, C), dtype=bool)
    reach[rng.integers(n), rng.integers(4)] = False
    dist = rng.uniform(100, 900, (n, C))
    out, why = choose(cost, reach, alternate, dist, np.ones(n, bool), [0, 1, 2, -1], rng.uniform(-800, 800, (n, 2)),
                      rng.uniform(-300, 300, (C, 2)), penalty=0.0)
    assert sorted(set(out)) == sorted(out) and min(out) >= 0  # every point at most once
    got = (sum(not reach[i, c] for i, c in enumerate(out)), sum(alternate[c] for c in out),
           round(sum(cost[i, c] for i, c in enumerate(out)), 9))
    assert got == _brute(cost, reach, alternate)
    assert why[3] in ("its point closed", "alternate: no open point left for it")


def test_a_vehicle_without_an_open_point_in_reach_takes_the_nearest_alternate_it_can_reach():
    cost = np.array([[0.1, 0.1, 0.3, 0.2], [0.1, 0.2, 0.3, 0.3]])
    alternate = np.array([False, False, True, True])
    reach = np.array([[False, False, False, True], [True, True, True, True]])  # vehicle 0: only alternate 3
    dist = np.array([[900.0, 950.0, 500.0, 700.0], [100.0, 200.0, 300.0, 400.0]])
    out, why = choose(cost, reach, alternate, dist, [True, True], [0, 1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    assert out == [3, 0] and why[0] == "no open point in reach: nearest alternate in reach"
    out, why = choose(cost, reach, alternate, dist, [False, True], [0, 1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    assert out[0] == 3  # a failed reference solve: no open point counts as in reach
    glide = reach.copy()
    glide[0, 0] = True  # its own point open and in glide reach: a failed solve does not send it away
    out, why = choose(cost, glide, alternate, dist, [False, True], [0, 1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    assert out == [0, 1] and why[0] == "kept: its reference solve failed, its point in glide reach"
    out, why = choose(cost, glide, alternate, dist, [False, True], [-1, 1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    assert out[0] == 3  # its point closed: the nearest alternate in reach
    none = np.zeros_like(reach)
    out, why = choose(cost, none, alternate, dist, [True, True], [0, 1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    # nothing in reach: the nearest of the alternates left and its own point (vehicle 0: alternate 2 at
    # 500 m before its point at 900 m; vehicle 1: its point at 200 m before alternate 3 at 400 m)
    assert out == [2, 1] and why == ["no point in reach: nearest alternate", "no point in reach: its own the nearest"]
    out, why = choose(cost, none, alternate, dist, [True, True], [-1, -1], np.zeros((2, 2)), np.zeros((4, 2)), 0.0)
    assert out == [2, 3] and why == ["no point in reach: nearest alternate"] * 2  # both points closed
    assert ALTERNATE_COST > 1e6


# ------------------------------------------------------------------ flights
def _fly(raw, seconds, seed=101, settings=None):
    def stop(t, airborne, info):
        if t >= seconds:
            raise KeyboardInterrupt

    return fly(parse_scenario(raw, "flight.toml"), seed, settings, progress=stop)


def _events(res, kind):
    return [e for e in res.events if e["type"] == kind]


def _plans_at(res, t):
    """Each agent's reference adopted at ``t`` last (after the avoidance re-plans)."""
    out = {}
    for rep in res.reports:
        at = [tr for (tt, kind, tr) in rep.references if abs(tt - t) < 1e-9]
        if at:
            out[rep.agent] = at[-1]
    return out


@pytest.fixture(scope="module")
def closed():
    """The paper's drop with point 1 closed at 8 s, flown to 10 s (the pricing verified, for Fig. 6)."""
    raw = _raw([{"at_s": 8.0, "point": 1, "action": "close"}])
    tree = Settings().merged({"run": {"verify_pricing": True}}, "test")
    return parse_scenario(raw, "closed.toml"), _fly(raw, 10.0, settings=tree)


def test_a_point_closed_in_flight_is_left_and_every_vehicle_replans_to_its_new_point(closed):
    _, res = closed
    assert not res.complete
    (ev,) = _events(res, "retarget")
    assert ev["t"] == 8.0 and ev["point"] == 1 and ev["action"] == "close"
    (re,) = _events(res, "reallocated")
    assert re["closed"] == [1] and re["changes"]
    assert 0 not in res.assignment and len(set(res.assignment)) == len(res.assignment)
    assert res.plan.assignment != res.assignment and 0 in res.plan.assignment
    assert len(res.landing_points) == 6 + len(ALTERNATES)
    assert res.landing_points[6:].tolist() == ALTERNATES
    moved = {c["agent"] - 1: c["to"]["point"] - 1 for c in re["changes"]}
    assert res.plan.assignment.index(0) in moved  # the vehicle on the closed point got another
    for a, k in moved.items():
        assert res.assignment[a] == k
    assert sum(k >= 6 for k in res.assignment) == 1  # six vehicles, five open points: one alternate
    plans = _plans_at(res, 8.0)
    for a in range(6):
        end = plans[a].nodes[-1, :2] if a in plans else None
        if a in moved:
            assert np.hypot(*(end - res.landing_points[res.assignment[a]])) < 5.0, (a, end)
    assert res.assigned_points.tolist() == [res.landing_points[k].tolist() for k in res.assignment]


def test_a_retargeted_run_writes_its_outputs_with_the_final_points(closed, tmp_path):
    sc, res = closed
    summary = write_run(tmp_path, res, sc)
    assert summary["landing_points"] == res.landing_points.tolist() and len(summary["landing_points"]) == 8
    assert summary["assignment"] == res.assignment and 0 not in summary["assignment"]
    for name in ("fig06_pricing.png", "fig12_closed_loop.png", "report.html"):  # the t0 pricing, the final points
        assert (tmp_path / name).is_file(), name
    assert json.loads((tmp_path / "summary.json").read_text())["assignment"] == res.assignment


def test_a_moved_point_is_flown_to_where_it_moved():
    to = [0.0, 150.0]
    res = _fly(_raw([{"at_s": 6.0, "point": 2, "action": "move", "to": to}], alternates=None), 8.0)
    (re,) = _events(res, "reallocated")
    assert res.landing_points[1].tolist() == to and len(res.landing_points) == 6
    a = res.assignment.index(1)
    end = _plans_at(res, 6.0)[a].nodes[-1, :2]
    assert np.hypot(*(end - np.array(to))) < 5.0
    assert any(c["agent"] == a + 1 for c in re["changes"])
    assert sorted(res.assignment) == list(range(6))


def test_a_vehicle_out_of_reach_of_every_open_point_goes_to_the_nearest_alternate_it_can_reach():
    raw = builtin_raw("paper")
    raw["parafoil"] = raw["parafoil"][:1]
    raw["parafoil"][0]["position"] = [-264.0, -3200.0, 1201.99]  # 3.2 km out: the area is beyond its glide
    raw["landing"]["points"] = [[100.0, 0.0], [-100.0, 0.0]]
    raw["landing"]["alternates"] = [[0.0, -1200.0], [-200.0, -2300.0]]  # the first nearer the area, out of reach
    raw["retarget"] = {"at_s": 3.0, "point": 2}
    res = _fly(raw, 5.0)
    (re,) = _events(res, "reallocated")
    (c,) = re["changes"]
    assert c["to"] == {"point": 4, "alternate": 2} and c["in_reach"]
    assert c["reason"] == "no open point in reach: nearest alternate in reach"
    assert res.assignment == [3] and res.assigned_points.tolist() == [[-200.0, -2300.0]]
    end = _plans_at(res, 3.0)[0].nodes[-1, :2]
    assert np.hypot(*(end - np.array([-200.0, -2300.0]))) < 5.0
    ks = kinematic_speeds(None, 0.25)
    x = res.sim.x[0]  # two seconds after: the area still beyond the drifted glide circle, alternate 2 inside
    radius, drifted = REACH_FRACTION * ks.v_h * x[2] / ks.v_d, x[:2] + np.array([3.0, 0.0]) * x[2] / ks.v_d
    assert np.hypot(*drifted) > radius > np.hypot(*(drifted - [-200.0, -2300.0]))
    assert np.hypot(*(drifted - [0.0, -1200.0])) > radius

"""Scenario files (validation at the boundary) and the command line."""

import csv
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.scenario import ScenarioError, dumps_scenario, load_scenario, loads_scenario, scenario_toml

PAPER = scenario_toml("paper")


def _mutate(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


BAD = [
    # (description, transform of the paper TOML, field named in the message)
    ("toml syntax", lambda t: _mutate(t, "area_radius = 300.0", "area_radius = = 300"), r"line \d+"),
    ("unknown key", lambda t: _mutate(t, "area_radius", "area_radus"), "landing.area_radus"),
    ("wrong type", lambda t: _mutate(t, "area_radius = 300.0", 'area_radius = "big"'), "landing.area_radius"),
    ("nan", lambda t: _mutate(t, "safety_distance = 50.0", "safety_distance = nan"), "landing.safety_distance"),
    ("infinite", lambda t: _mutate(t, "speed = 3.0", "speed = inf"), "wind.speed"),
    ("negative distance", lambda t: _mutate(t, "safety_distance = 50.0", "safety_distance = -5.0"),
     "landing.safety_distance"),
    ("negative radius", lambda t: _mutate(t, "circle_radius = 100.0", "circle_radius = -100.0"),
     "landing.points.circle_radius"),
    ("no parafoil", lambda t: t[: t.index("[[parafoil]]")], "parafoil"),
    ("below landing altitude", lambda t: _mutate(t, "altitude = 0.0", "altitude = 1300.0"), r"parafoil\[1\].position"),
    ("too few points", lambda t: _mutate(t, "start_deg = 0.0", "start_deg = 0.0\ncount = 4"), "landing.points"),
    ("body speed", lambda t: _mutate(t, "velocity_body = [15.06, 0.24, 7.87]", "velocity_body = [45.0, 0.0, 8.0]"),
     r"parafoil\[1\].velocity_body"),
    ("turbulence typo", lambda t: _mutate(t, 'turbulence = "light"', 'turbulence = "lite"'), "wind.turbulence"),
    ("bad vector", lambda t: _mutate(t, "position = [-264.0, -818.96, 1201.99]", "position = [-264.0, 1201.99]"),
     r"parafoil\[1\].position"),
    ("point outside area", lambda t: _mutate(t, "[landing.points]\ncircle_radius = 100.0\nstart_deg = 0.0",
                                             "points = [[0, 0], [400, 0], [1, 1], [2, 2], [3, 3], [4, 4]]"),
     r"landing.points\[2\]"),
]


@pytest.mark.parametrize("desc, transform, field", BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_exit_2_with_one_line(tmp_path, desc, transform, field):
    path = tmp_path / "bad.toml"
    path.write_text(transform(PAPER))
    with pytest.raises(ScenarioError, match=field):
        load_scenario(path)
    res = CliRunner().invoke(main, ["simulate", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0] and re.search(field, lines[0]), lines[0]
    assert "Traceback" not in res.output


def test_unknown_scenario_name():
    res = CliRunner().invoke(main, ["simulate", "no-such-scenario", "--out", "x"])
    assert res.exit_code == 2 and "built-ins: paper" in res.stderr


def test_paper_scenario_matches_table1():
    sc = load_scenario("paper")
    rows = [r for r in csv.reader(line for line in open(_table1()) if not line.startswith("#"))][1:]
    assert sc.n == 6 == len(rows)
    for p, r in zip(sc.parafoils, rows):
        assert p.position == tuple(float(v) for v in r[1:4])
        assert p.velocity_body == tuple(float(v) for v in r[7:10])
    assert (sc.wind.speed, sc.landing.safety_distance, sc.landing.area_radius) == (3.0, 50.0, 300.0)
    pts = sc.landing.points_array()
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 100.0)
    ang = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))
    np.testing.assert_allclose(np.diff(ang), 2 * np.pi / 6)
    assert sc.vehicle.aero_dispersion == 0.05 and sc.landing.heading_deg == 180.0


def _table1():
    from importlib import resources

    return str(resources.files("paraswarm.scenario").joinpath("data/paper_table1.csv"))


def test_toml_roundtrip():
    sc = load_scenario("paper")
    back = loads_scenario(dumps_scenario(sc))
    for f in ("name", "seed", "wind", "landing", "vehicle", "rates", "settings", "parafoils"):
        assert getattr(back, f) == getattr(sc, f)


def test_dispersion_and_wind_are_seeded():
    sc = load_scenario("paper")
    assert sc.vehicle_params() == sc.vehicle_params()
    assert sc.vehicle_params(2) != sc.vehicle_params(3)
    assert len({p.C_L0 for p in sc.vehicle_params()}) == 6  # each vehicle its own draw


def test_scenario_command_prints_loadable_toml():
    res = CliRunner().invoke(main, ["scenario", "paper"])
    assert res.exit_code == 0
    assert loads_scenario(res.output).n == 6


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    res = CliRunner().invoke(main, ["simulate", "paper", "--out", str(out), "--brake", "0.6"])
    assert res.exit_code == 0, res.output + res.stderr
    return out


def test_simulate_writes_trajectories(simulated):
    with open(simulated / "trajectories.csv") as fh:
        header = fh.readline().strip().split(",")
    assert header == "t,id,x,y,h,phi,theta,psi,u,v,w,p,q,r,delta_l,delta_r".split(",")
    data = np.loadtxt(simulated / "trajectories.csv", delimiter=",", skiprows=1)
    summary = json.loads((simulated / "summary.json").read_text())
    assert summary["scenario"] == "paper" and summary["complete"] is True
    for i in range(1, 7):
        r = data[data[:, 1] == i]
        assert np.all(np.diff(r[:, 0]) <= 0.1 + 1e-6)  # 10 Hz or finer
        assert r[-1, 4] == pytest.approx(0.0, abs=1e-6)  # last row at touchdown, h = 0
        assert np.all(r[:-1, 4] > 0)
        assert r[-1, 0] == pytest.approx(summary["touchdown_time_s"][i - 1], abs=1e-3)
        np.testing.assert_allclose(r[-1, 2:4], summary["touchdown"][i - 1], atol=1e-3)
        np.testing.assert_allclose(r[:, 14:16], 0.6)
    assert (simulated / "trajectories_3d.png").stat().st_size > 10_000


def test_wind_command(tmp_path):
    out = tmp_path / "w.csv"
    res = CliRunner().invoke(main, ["wind", "--altitude", "100", "--airspeed", "17", "--duration", "60",
                                    "--dt", "0.1", "--intensity", "moderate", "--seed", "3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert open(out).readline().strip() == "t,u,v,w"
    assert data.shape == (601, 4)
    np.testing.assert_allclose(data[:, 0], np.arange(601) * 0.1, atol=1e-9)
    again = tmp_path / "w2.csv"
    CliRunner().invoke(main, ["wind", "--altitude", "100", "--airspeed", "17", "--duration", "60",
                              "--intensity", "moderate", "--seed", "3", "--out", str(again)])
    assert out.read_text() == again.read_text()


def test_trim_command():
    res = CliRunner().invoke(main, ["trim", "--brake", "0.76"])
    assert res.exit_code == 0
    assert "15.65" in res.output and "8.27" in res.output


def test_run_rejects_an_unknown_proximity_rule_naming_the_choices(tmp_path):
    res = CliRunner().invoke(main, ["run", "--proximity-rule", "hunch", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "--proximity-rule" in res.output and "'plan', 'distance'" in res.output
    assert not (tmp_path / "o").exists()

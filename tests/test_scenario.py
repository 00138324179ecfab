"""Scenario files (paraswarm.scenario): the built-in paper scenario against Table 1, the
TOML round trip, seeded dispersion. (Bad files refused by the command line: test_cli.py.)"""

import csv

import numpy as np

from paraswarm.scenario import dumps_scenario, load_scenario, loads_scenario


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

"""A drop on the map in the outputs: latitude/longitude in trajectories.csv, summary.json and plan.json, and the
maps drop.kml and drop.geojson (paraswarm.report.outputs, .run, .plan, .maps)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import geojson
import numpy as np
import pytest
from conftest import small_drop
import tomli_w

from paraswarm.report.maps import map_features, write_maps
from paraswarm.report.outputs import GEODETIC_COLUMNS, TRAJECTORY_COLUMNS, latlon, write_trajectories_csv
from paraswarm.scenario.builtin import builtin_raw
from paraswarm.scenario.io import load_scenario
from paraswarm.scenario.schema import parse_scenario

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # fastkml without lxml: no pretty printing
    from fastkml import kml as fastkml

ROOT = Path(__file__).resolve().parents[1]
DZ = ROOT / "campaigns" / "drops" / "dz-12.toml"
DEG = 1e-9  # the files' precision in degrees (0.1 mm)


def _rows(rng, n_vehicles=2, k=30):
    """Synthetic trajectory rows (t, id, x, y, h, ... 16 columns) spiralling down."""
    out = []
    for i in range(n_vehicles):
        t = np.arange(k) * 0.5
        r = np.zeros((k, len(TRAJECTORY_COLUMNS)))
        r[:, 0], r[:, 1] = t, i + 1
        r[:, 2] = -700 + 80 * i + 200 * np.cos(0.1 * t) + rng.normal(0, 1, k)
        r[:, 3] = -100 + 150 * np.sin(0.1 * t)
        r[:, 4] = 1500 - 5 * t
        r[:, 5:] = rng.normal(0, 0.1, (k, 11))
        out.append(r)
    return np.vstack(out)


def _read_csv(path):
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_trajectories_csv_gains_lat_lon_alt_only_with_an_origin(tmp_path):
    sc = load_scenario(DZ)
    rows = _rows(np.random.default_rng(1))
    write_trajectories_csv(tmp_path / "plain.csv", rows)
    write_trajectories_csv(tmp_path / "none.csv", rows, None)
    write_trajectories_csv(tmp_path / "geo.csv", rows, sc.origin)
    assert (tmp_path / "plain.csv").read_bytes() == (tmp_path / "none.csv").read_bytes()
    head, plain = _read_csv(tmp_path / "plain.csv")
    assert tuple(head) == TRAJECTORY_COLUMNS and plain.shape == (len(rows), 16)
    head, geo = _read_csv(tmp_path / "geo.csv")
    assert tuple(head) == TRAJECTORY_COLUMNS + GEODETIC_COLUMNS and geo.shape == (len(rows), 19)
    assert np.array_equal(geo[:, :16], plain)  # the local columns are the same text
    lat, lon, alt = sc.origin.to_geodetic(plain[:, 2], plain[:, 3], plain[:, 4])
    assert np.abs(geo[:, 16] - lat).max() < DEG and np.abs(geo[:, 17] - lon).max() < DEG
    assert np.abs(geo[:, 18] - alt).max() < 1e-4 and np.allclose(geo[:, 18], plain[:, 4] + 431.0)
    back = np.array(sc.origin.to_local(geo[:, 16], geo[:, 17], geo[:, 18])).T
    assert np.abs(back - plain[:, 2:5]).max() < 1e-3  # the file's 1e-9 deg: 0.1 mm


def test_latlon_of_points_and_of_a_vehicle_that_did_not_land():
    sc = load_scenario(DZ)
    got = latlon(sc.origin, [[40.0, -40.0], [np.nan, np.nan]])
    assert got[1] is None
    lat, lon, _ = sc.origin.to_geodetic(40.0, -40.0)
    assert got[0] == [lat, lon]
    x, y, _ = sc.origin.to_local(*got[0])
    assert abs(x - 40.0) < 1e-6 and abs(y + 40.0) < 1e-6


def _kml_placemarks(path):
    doc = fastkml.KML.from_string(path.read_bytes()).features[0]
    return {folder.name: folder.features for folder in doc.features}


def test_the_maps_hold_every_feature_in_lon_lat_alt_msl(tmp_path):
    sc = load_scenario(DZ)
    rows = _rows(np.random.default_rng(2))
    planned = [(1, [-700.0, -600.0, -500.0], [-100.0, -50.0, 0.0], [1500.0, 1400.0, 1300.0])]
    touchdowns = [(1, 40.0, -40.0), (2, np.nan, np.nan)]
    assert write_maps(tmp_path, sc, planned, rows, touchdowns) == ["drop.kml", "drop.geojson"]
    o = sc.origin

    def expect(x, y, h):
        lat, lon, alt = o.to_geodetic(np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(h))
        return np.column_stack([lon, lat, alt])  # RFC 7946 and KML order

    want = {"landing_point": [expect(x, y, 0.0) for x, y in sc.landing.points],
            "release": [expect(*p.position) for p in sc.parafoils],
            "planned_track": [expect(*planned[0][1:])],
            "flown_track": [expect(rows[rows[:, 1] == i, 2], rows[rows[:, 1] == i, 3], rows[rows[:, 1] == i, 4])
                            for i in (1, 2)],
            "touchdown": [expect(40.0, -40.0, 0.0)]}
    assert want["landing_point"][0][0, 2] == 431.0 and want["release"][0][0, 2] == pytest.approx(1923.5)

    text = (tmp_path / "drop.geojson").read_text(encoding="utf-8")
    assert geojson.loads(text).is_valid
    gj = json.loads(text)  # the coordinates as written (geojson.loads rounds them to 1e-6 deg)
    assert gj["type"] == "FeatureCollection"
    for kind, coords in want.items():
        feats = [f for f in gj["features"] if f["properties"]["kind"] == kind]
        assert len(feats) == len(coords), kind
        for f, c in zip(feats, coords):
            got = np.atleast_2d(np.array(f["geometry"]["coordinates"], dtype=float))
            assert f["geometry"]["type"] == ("LineString" if kind.endswith("track") else "Point")
            assert got.shape == c.shape and np.abs(got[:, :2] - c[:, :2]).max() < DEG, kind
            assert np.abs(got[:, 2] - c[:, 2]).max() < 1e-6, kind
            assert -180 <= got[0, 0] <= 180 and got[0, 0] < -117 and 33 < got[0, 1] < 34  # lon first
    assert [f["properties"]["parafoil"] for f in gj["features"] if f["properties"]["kind"] == "flown_track"] == [1, 2]

    folders = _kml_placemarks(tmp_path / "drop.kml")
    names = {"landing_point": "landing points", "release": "releases", "planned_track": "planned tracks",
             "flown_track": "flown tracks", "touchdown": "touchdowns"}
    for kind, coords in want.items():
        marks = folders[names[kind]]
        assert len(marks) == len(coords), kind
        for pm, c in zip(marks, coords):
            got = np.array(pm.geometry.coords, dtype=float)
            assert got.shape == c.shape and np.abs(got[:, :2] - c[:, :2]).max() < DEG, kind
            assert np.abs(got[:, 2] - c[:, 2]).max() < 1e-6, kind
            assert pm.kml_geometry.altitude_mode.value == "absolute"
    assert [pm.name for pm in folders["touchdowns"]] == ["touchdown 1"]


def test_no_maps_without_an_origin(tmp_path):
    sc = parse_scenario(builtin_raw("paper"))
    assert write_maps(tmp_path, sc, flown=_rows(np.random.default_rng(3))) == []
    assert list(tmp_path.iterdir()) == []
    assert {f["kind"] for f in map_features(load_scenario(DZ))} == {"landing_point", "release"}


def _small_drop(tmp_path, n=2):
    """dz-12.toml with its first ``n`` parafoils and ``n + 1`` landing points (:func:`conftest.small_drop`)."""
    return small_drop(tmp_path, n)


def _paraswarm(*args):
    p = subprocess.run([sys.executable, "-m", "paraswarm.cli", *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    return p


def test_paraswarm_plan_writes_lat_lon_and_the_maps(tmp_path):
    path = _small_drop(tmp_path)
    sc = load_scenario(path)
    out = tmp_path / "plan"
    p = _paraswarm("plan", path, "--out", out)
    assert "drop.kml" in p.stdout and "drop.geojson" in p.stdout
    data = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    assert data["origin"] == {"latitude_deg": 33.7597, "longitude_deg": -117.2186, "ground_msl_m": 431.0}
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    assert np.abs(np.array(data["landing_points_latlon"])
                  - [[q["lat"], q["lon"]] for q in raw["landing"]["points"]]).max() < DEG
    text = (out / "drop.geojson").read_text(encoding="utf-8")
    assert geojson.loads(text).is_valid
    gj = json.loads(text)
    tracks = [f for f in gj["features"] if f["properties"]["kind"] == "planned_track"]
    assert [f["properties"]["parafoil"] for f in tracks] == [1, 2]
    for tr, f in zip(data["trajectories"], tracks):
        lat, lon, alt = sc.origin.to_geodetic(np.array(tr["x"]), np.array(tr["y"]), np.array(tr["h"]))
        assert np.abs(np.array(tr["lat_deg"]) - lat).max() < DEG and np.abs(np.array(tr["lon_deg"]) - lon).max() < DEG
        assert np.allclose(tr["alt_msl_m"], np.array(tr["h"]) + 431.0)
        c = np.array(f["geometry"]["coordinates"])
        assert np.abs(c[:, 0] - lon).max() < DEG and np.abs(c[:, 1] - lat).max() < DEG
        # the planned track starts at the release given in the file
        q = raw["parafoil"][tr["id"] - 1]["position"]
        assert abs(tr["lat_deg"][0] - q["lat"]) < DEG and abs(tr["alt_msl_m"][0] - q["altitude_msl_m"]) < 1e-6
    marks = _kml_placemarks(out / "drop.kml")
    assert set(marks) == {"landing points", "releases", "planned tracks"}


def test_paraswarm_plan_without_origin_writes_no_maps_nor_lat_lon(tmp_path):
    raw = tomllib.loads(_small_drop(tmp_path).read_text(encoding="utf-8"))
    sc = load_scenario(_small_drop(tmp_path))
    del raw["origin"]
    raw["landing"]["points"] = [list(p) for p in sc.landing.points]
    for q, p in zip(raw["parafoil"], sc.parafoils):
        q["position"] = list(p.position)
    path = tmp_path / "local.toml"
    path.write_text(tomli_w.dumps(raw), encoding="utf-8")
    out = tmp_path / "plan"
    _paraswarm("plan", path, "--out", out)
    data = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    assert "origin" not in data and "landing_points_latlon" not in data and "lat_deg" not in data["trajectories"][0]
    assert not (out / "drop.kml").exists() and not (out / "drop.geojson").exists()


@pytest.mark.slow
def test_paraswarm_run_writes_lat_lon_and_the_maps(tmp_path):
    path = _small_drop(tmp_path, n=1)
    sc = load_scenario(path)
    out = tmp_path / "run"
    _paraswarm("run", path, "--out", out)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert "drop.kml" in summary["files"] and "drop.geojson" in summary["files"]
    td = np.array(summary["touchdown"])
    lat, lon, _ = sc.origin.to_geodetic(td[:, 0], td[:, 1])
    assert np.abs(np.array(summary["touchdown_latlon"]) - np.column_stack([lat, lon])).max() < DEG
    assert len(summary["landing_points_latlon"]) == 2
    head, rows = _read_csv(out / "trajectories.csv")
    assert tuple(head[-3:]) == GEODETIC_COLUMNS
    text = (out / "drop.geojson").read_text(encoding="utf-8")
    assert geojson.loads(text).is_valid
    gj = json.loads(text)
    flown = [f for f in gj["features"] if f["properties"]["kind"] == "flown_track"]
    assert len(flown) == 1
    c = np.array(flown[0]["geometry"]["coordinates"])
    assert c.shape == (len(rows), 3)
    assert np.abs(c[:, 0] - rows[:, 17]).max() < 2 * DEG and np.abs(c[:, 1] - rows[:, 16]).max() < 2 * DEG
    assert np.abs(c[:, 2] - rows[:, 18]).max() < 1e-3
    touch = [f for f in gj["features"] if f["properties"]["kind"] == "touchdown"]
    assert np.abs(np.array(touch[0]["geometry"]["coordinates"][:2]) - [lon[0], lat[0]]).max() < DEG
    marks = _kml_placemarks(out / "drop.kml")
    assert set(marks) == {"landing points", "releases", "planned tracks", "flown tracks", "touchdowns",
                          "failure footprints"}
    assert np.abs(np.array(marks["flown tracks"][0].geometry.coords)[:, :2] - c[:, :2]).max() < DEG

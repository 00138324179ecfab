"""A drop on the map: the local frame tied to WGS-84 latitude/longitude (paraswarm.scenario.geodetic)."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from paraswarm.scenario.builtin import builtin_raw
from paraswarm.scenario.geodetic import WGS84, OriginSpec, meridian_radius, normal_radius
from paraswarm.scenario.io import dumps_scenario, load_scenario, loads_scenario
from paraswarm.scenario.schema import ScenarioError, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = OriginSpec(latitude_deg=33.7597, longitude_deg=-117.2186, ground_msl_m=431.0)
A = WGS84.semimajor_axis
E2 = 1.0 - (WGS84.semiminor_axis / A) ** 2


def _meridian_plane(lat_deg, height):
    """(distance from the axis, height above the equator plane) of a point on the meridian, m (closed form)."""
    p = math.radians(lat_deg)
    n = normal_radius(lat_deg)
    return (n + height) * math.cos(p), (n * (1 - E2) + height) * math.sin(p)


# ------------------------------------------------------------------ conversions against closed forms
@pytest.mark.parametrize("lat0", [0.0, 33.7597, 52.0, -70.0])
def test_a_point_north_of_the_origin_is_its_meridian_arc_over_m_of_latitude(lat0):
    o = OriginSpec(lat0, 5.0, 431.0)
    lat, lon, alt = o.to_geodetic(0.0, 1000.0, 0.0)
    assert lon == pytest.approx(5.0, abs=1e-12) and alt == 431.0
    # the exact north component: the chord between the two meridian points on the north axis at the origin
    r0, z0 = _meridian_plane(lat0, 431.0)
    r1, z1 = _meridian_plane(lat, 431.0)
    p0 = math.radians(lat0)
    north = -(r1 - r0) * math.sin(p0) + (z1 - z0) * math.cos(p0)
    assert north == pytest.approx(1000.0, abs=1e-6)
    # the arc: 1000 m is 1000 / M(phi) rad of latitude, M at the arc's middle (its error ~1e-9 m), on the
    # ellipsoid (431 m up the arc is longer by 431 / M); the chord's north component falls short of the arc
    # by (d phi)^2 / 6 of it: 4e-6 m
    phi = lat0
    for _ in range(5):
        phi = lat0 + math.degrees(1000.0 / (meridian_radius(0.5 * (lat0 + phi)) + 431.0))
    assert (lat - phi) * math.pi / 180 * meridian_radius(lat0) == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("lat0", [0.0, 33.7597, 60.0, -45.0])
def test_a_point_on_the_origins_parallel_has_its_closed_form_east_and_north(lat0):
    """The parallel at the origin's height has radius r = (N + h0) cos(phi); a point d lambda east on it
    lies r sin(d lambda) east of the origin and r (1 - cos(d lambda)) sin(phi) north (the parallel curves
    away from the east axis toward the pole)."""
    o = OriginSpec(lat0, -117.0, 100.0)
    r = (normal_radius(lat0) + 100.0) * math.cos(math.radians(lat0))
    dlam = 1000.0 / r
    x, y, h = o.to_local(lat0, -117.0 + math.degrees(dlam))
    assert x == pytest.approx(r * math.sin(dlam), abs=1e-6)
    assert y == pytest.approx(r * (1 - math.cos(dlam)) * math.sin(math.radians(lat0)), abs=1e-6)
    assert h == 0.0


def test_round_trips_are_exact_to_a_micrometre():
    rng = np.random.default_rng(3)
    for lat0 in (-89.0, -33.9, 0.0, 33.7597, 78.2):
        o = OriginSpec(lat0, float(rng.uniform(-180, 180)), float(rng.uniform(-50, 3000)))
        x, y, h = rng.uniform(-20000, 20000, 50), rng.uniform(-20000, 20000, 50), rng.uniform(0, 3000, 50)
        lat, lon, alt = o.to_geodetic(x, y, h)
        back = np.array(o.to_local(lat, lon, alt))
        assert np.abs(back - np.array([x, y, h])).max() < 1e-6
        lat2, lon2, alt2 = o.to_geodetic(*back)
        assert np.abs(np.array(o.to_local(lat2, lon2, alt2)) - back).max() < 1e-6


@pytest.mark.parametrize("bearing_deg", [0.0, 37.0, 90.0, 200.0, 301.0])
def test_horizontal_distance_from_the_origin_is_the_geodesic_distance(bearing_deg):
    """Karney's geodesic (geographiclib) from the origin: the local frame's horizontal distance is the
    geodesic's within 0.1 mm at 2 km (the chord falls short of the arc by d^3 / (24 R^2), 1e-5 m), and its
    bearing the azimuth (x east, y north)."""
    g = Geodesic.WGS84.Direct(ORIGIN.latitude_deg, ORIGIN.longitude_deg, bearing_deg, 2000.0)
    # the ellipsoid's point is projected at the origin's height (431 m): distances there are (R + 431) / R longer
    x, y, h = ORIGIN.to_local(g["lat2"], g["lon2"], ORIGIN.ground_msl_m)
    scale = 1 + ORIGIN.ground_msl_m / math.sqrt(meridian_radius(ORIGIN.latitude_deg)
                                                * normal_radius(ORIGIN.latitude_deg))
    assert h == 0.0
    assert math.hypot(x, y) == pytest.approx(2000.0 * scale, abs=0.01)
    o0 = OriginSpec(ORIGIN.latitude_deg, ORIGIN.longitude_deg, 0.0)
    x0, y0, _ = o0.to_local(g["lat2"], g["lon2"])
    assert math.hypot(x0, y0) == pytest.approx(2000.0, abs=1e-4)
    assert (math.degrees(math.atan2(x0, y0)) - bearing_deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-4)


def test_a_geoid_offset_moves_horizontal_positions_by_millimetres():
    """Ellipsoidal height taken as MSL: an undulation of 50 m shifts the origin and the point alike."""
    lat, lon, _ = ORIGIN.to_geodetic(600.0, 800.0)  # 1 km away
    shifted = OriginSpec(ORIGIN.latitude_deg, ORIGIN.longitude_deg, ORIGIN.ground_msl_m + 50.0)
    x, y, _ = shifted.to_local(lat, lon)
    moved = math.hypot(x - 600.0, y - 800.0)
    assert moved == pytest.approx(1000.0 * 50.0 / 6.37e6, rel=0.01)  # 0.8 cm: 1 + N / R
    assert moved < 0.01


# ------------------------------------------------------------------ scenario files
_GEO = """
name = "geo"
[origin]
latitude_deg = 33.7597
longitude_deg = -117.2186
ground_msl_m = 431.0
[landing]
points = [{ lat = 33.76, lon = -117.2186 }, [40.0, 40.0]]
[[parafoil]]
position = { lat = 33.752, lon = -117.2186, altitude_msl_m = 1631.0 }
[[parafoil]]
position = { lat = 33.752, lon = -117.2176, height_agl_m = 1210.0 }
"""


def test_a_scenario_on_the_map_places_its_points_in_the_local_frame():
    sc = loads_scenario(_GEO, "geo.toml")
    assert sc.origin == ORIGIN
    (x0, y0), (x1, y1) = sc.landing.points
    assert x0 == pytest.approx(0.0, abs=1e-6)
    assert y0 == pytest.approx(0.0003 * math.pi / 180 * meridian_radius(33.75985) * (1 + 431.0 / 6.37e6), abs=1e-3)
    assert (x1, y1) == (40.0, 40.0)
    p0, p1 = sc.parafoils
    assert p0.position[2] == 1200.0 and p1.position[2] == 1210.0
    lat, lon, alt = ORIGIN.to_geodetic(*p1.position)
    assert (lat, lon, alt) == pytest.approx((33.752, -117.2176, 1641.0), abs=1e-10)
    assert p0.position[1] < -800 and p1.position[0] == pytest.approx(
        (normal_radius(33.7597) + 431.0) * math.cos(math.radians(33.7597)) * math.sin(math.radians(0.001)), abs=0.05)


def test_a_scenario_on_the_map_writes_back_in_its_geodetic_form():
    sc = loads_scenario(_GEO, "geo.toml")
    text = dumps_scenario(sc)
    raw = tomllib.loads(text)
    assert raw["origin"] == {"latitude_deg": 33.7597, "longitude_deg": -117.2186, "ground_msl_m": 431.0}
    assert raw["landing"]["points"][0] == {"lat": 33.76, "lon": -117.2186}
    assert raw["parafoil"][1]["position"] == {"lat": 33.752, "lon": -117.2176, "height_agl_m": 1210.0}
    again = loads_scenario(text, "again.toml")
    for f in ("origin", "landing", "parafoils", "wind", "settings"):
        assert getattr(again, f) == getattr(sc, f), f
    assert dumps_scenario(again) == text


def test_a_scenario_without_origin_is_unchanged():
    sc = parse_scenario(builtin_raw("paper"))
    assert sc.origin is None and all(p.position_geodetic is None for p in sc.parafoils)
    assert "[origin]" not in dumps_scenario(sc) and "lat" not in dumps_scenario(sc)


def _error(text: str) -> str:
    with pytest.raises(ScenarioError) as err:
        loads_scenario(text, "b.toml")
    msg = str(err.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("old, new, field, says", [
    ("latitude_deg = 33.7597", "latitude_deg = 91.0", "origin.latitude_deg", "in [-90, 90] (deg), got 91.0"),
    ("longitude_deg = -117.2186", "longitude_deg = -180.5", "origin.longitude_deg", "in [-180, 180] (deg)"),
    ("lat = 33.76,", "lat = -95.0,", "landing.points[1].lat", "in [-90, 90] (deg), got -95.0"),
    ("lon = -117.2176,", "lon = 181.0,", "parafoil[2].position.lon", "in [-180, 180] (deg), got 181.0"),
    ("altitude_msl_m = 1631.0", "altitude_msl_m = 1631.0, height_agl_m = 1200.0", "parafoil[1].position",
     "exactly one of height_agl_m"),
    (", altitude_msl_m = 1631.0", "", "parafoil[1].position", "exactly one of height_agl_m"),
    ("lat = 33.76,", "lats = 33.76,", "landing.points[1].lats", "did you mean 'landing.points[1].lat'"),
    ("longitude_deg = -117.2186\n", "", "origin.longitude_deg", "is required"),
])
def test_bad_geodetic_input_names_the_field(old, new, field, says):
    assert old in _GEO
    msg = _error(_GEO.replace(old, new, 1))
    assert msg.startswith(f"b.toml: field '{field}'") or msg.startswith(f"b.toml: unknown field '{field}'"), msg
    assert says in msg, msg


def test_latitude_longitude_without_origin_is_refused_naming_the_field():
    no_origin = _GEO.split("[landing]")[0].split("[origin]")[0] + "[landing]" + _GEO.split("[landing]")[1]
    msg = _error(no_origin)
    assert msg.startswith("b.toml: field 'parafoil[1].position': is given in latitude/longitude") and "[origin]" in msg
    in_metres = no_origin.replace("{ lat = 33.752, lon = -117.2186, altitude_msl_m = 1631.0 }", "[0.0, -900.0, 1200.0]")
    msg = _error(in_metres.replace("{ lat = 33.752, lon = -117.2176, height_agl_m = 1210.0 }", "[90.0, -900.0, 1210.0]"))
    assert msg.startswith("b.toml: field 'landing.points[1]': is given in latitude/longitude") and "[origin]" in msg


def test_the_command_line_exits_2_with_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(_GEO.replace("latitude_deg = 33.7597", "latitude_deg = -90.5"), encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "paraswarm.cli", "plan", str(f), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        f"paraswarm: error: {f}: field 'origin.latitude_deg': expected a number in [-90, 90] (deg), got -90.5"]


def test_the_shipped_drop_zone_converts_as_stated():
    """campaigns/drops/dz-12.toml: grid-12.toml's geometry given on the map (rounded to 1e-7 deg, 1 cm)."""
    path = ROOT / "campaigns" / "drops" / "dz-12.toml"
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    sc = load_scenario(path)
    grid = load_scenario(ROOT / "campaigns" / "drops" / "grid-12.toml")
    assert sc.n == 12 and len(sc.landing.points) == 12 and sc.origin == ORIGIN
    assert np.abs(np.array(sc.landing.points) - np.array(grid.landing.points)).max() < 0.01
    assert np.abs(sc.initial_states() - grid.initial_states()).max() < 0.01
    for q, p in zip(raw["parafoil"], sc.parafoils):
        g = q["position"]
        assert p.position[2] == pytest.approx(g["altitude_msl_m"] - 431.0, abs=1e-9)
        lat, lon, alt = ORIGIN.to_geodetic(*p.position)
        assert (lat, lon, alt) == pytest.approx((g["lat"], g["lon"], g["altitude_msl_m"]), abs=1e-9)
    for q, (x, y) in zip(raw["landing"]["points"], sc.landing.points):
        d = Geodesic.WGS84.Inverse(ORIGIN.latitude_deg, ORIGIN.longitude_deg, q["lat"], q["lon"])
        assert math.hypot(x, y) == pytest.approx(d["s12"] * (1 + 431.0 / 6.37e6), abs=1e-4)

"""The forecast's wind from a file (paraswarm.wind.files, ``[wind] profile = "file"``):
a CSV, a University of Wyoming TEXT:LIST sounding and a GRIB2 forecast written here, read
back to the values put in (knots to m/s, FROM-clockwise-from-north to TOWARD-counter-
clockwise-from-east, MSL to above the drop zone's ground, a field linear in latitude and
longitude interpolated exactly), flown through load_scenario, and bad files refused with
one line naming wind.file and the fix."""

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.scenario import ScenarioError, dumps_scenario, load_scenario, loads_scenario
from paraswarm.wind.files import (WindFileError, above, read_csv, read_grib2, read_sounding, read_wind_file,
                                  toward_from_meteorological)

ROOT = Path(__file__).resolve().parents[1]
KT = 0.514444  # m/s per knot, to the sixth digit (1852 m / 3600 s)
R_EARTH = 6371008.8
ORIGIN = {"latitude_deg": 33.7597, "longitude_deg": -117.2186, "ground_msl_m": 431.0}


def _scenario(tmp_path, wind: str, origin: bool = True, release_h: float = 1500.0, extra: str = "") -> Path:
    """A one-parafoil scenario file in ``tmp_path`` with the ``[wind]`` table's lines ``wind``."""
    o = "[origin]\nlatitude_deg = 33.7597\nlongitude_deg = -117.2186\nground_msl_m = 431.0\n" if origin else ""
    text = (f'name = "file-wind"\n{o}\n[wind]\n{wind}\n{extra}\n'
            f"[[parafoil]]\nposition = [-800.0, 0.0, {release_h}]\n")
    path = tmp_path / "drop.toml"
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ conversions
@pytest.mark.parametrize("from_deg, toward", [(0.0, 270.0), (90.0, 180.0), (180.0, 90.0), (270.0, 0.0),
                                              (225.0, 45.0), (360.0, 270.0)])
def test_a_meteorological_direction_turns_to_the_direction_toward_from_east(from_deg, toward):
    """From the north blows toward the south (-y: 270 from +x); from the south-west toward the north-east."""
    assert float(toward_from_meteorological(from_deg)) == pytest.approx(toward, abs=1e-12)
    a = math.radians(from_deg)  # the unit vector the wind blows along, east and north components
    east, north = -math.sin(a), -math.cos(a)
    got = math.radians(float(toward_from_meteorological(from_deg)))
    assert (math.cos(got), math.sin(got)) == pytest.approx((east, north), abs=1e-12)


# ------------------------------------------------------------------ CSV
def test_a_csv_above_ground_toward_in_mps_is_read_as_written(tmp_path):
    f = tmp_path / "w.csv"
    f.write_text("# a comment\nheight_agl_m,speed_mps,direction_deg\n0,2.5,10\n\n500,4,350\n1800,9.25,30\n")
    rows = read_csv(f)
    assert rows.tolist() == [[0.0, 2.5, 10.0], [500.0, 4.0, 350.0], [1800.0, 9.25, 30.0]]


def test_a_csv_in_msl_knots_and_from_directions_is_converted(tmp_path):
    f = tmp_path / "w.csv"
    f.write_text("direction_from_deg,altitude_msl_m,speed_kt\n270,431,10\n0,1431,20\n135,2431,0\n")
    rows = read_csv(f, ground_msl_m=431.0, on_map=True)
    assert rows[:, 0] == pytest.approx([0.0, 1000.0, 2000.0], abs=1e-9)
    assert rows[:, 1] == pytest.approx([10 * KT, 20 * KT, 0.0], rel=1e-6)
    assert rows[:, 2] == pytest.approx([0.0, 270.0, 135.0], abs=1e-9)


@pytest.mark.parametrize("text, needle", [
    ("height_m,speed_mps,direction_deg\n0,1,0\n", "needs exactly one height column"),
    ("height_agl_m,speed_mps,direction_deg\n0,1,0\n0,2,0\n", "line 3: heights must increase"),
    ("height_agl_m,speed_mps,direction_deg\n0,-1,0\n", "line 2: the speed must be >= 0"),
    ("height_agl_m,speed_mps,direction_deg\n0,one,0\n", "line 2: expected three numbers"),
    ("height_agl_m,speed_mps,direction_deg\n0,1\n", "line 2: expected three numbers"),
    ("height_agl_m,speed_mps,direction_deg\n", "no rows after the header"),
    ("height_agl_m,speed_mps,direction_from_deg\n0,1,0\n", "needs the drop zone on the map"),
])
def test_a_bad_csv_is_refused_with_one_line_naming_the_line(tmp_path, text, needle):
    f = tmp_path / "w.csv"
    f.write_text(text)
    with pytest.raises(WindFileError) as err:
        read_csv(f)
    assert needle in str(err.value) and "\n" not in str(err.value) and str(err.value).startswith("w.csv")


# ------------------------------------------------------------------ sounding
SOUNDING = """<HTML>
<TITLE>University of Wyoming - Radiosonde Data</TITLE>
<BODY BGCOLOR="white">
<H2>99999 TEST Observations at 12Z 22 Dec 2026</H2>
<PRE>
-----------------------------------------------------------------------------
   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
    hPa     m      C      C      %    g/kg    deg   knot     K      K      K 
-----------------------------------------------------------------------------
 1019.0    128   13.0    8.0     72   6.68     50      4  285.1  303.8  286.2
 1000.0    292   12.4    6.4     67   6.04     55      6  285.9  303.0  287.0
  978.0    487                                 70      8
  959.0    660   10.6    2.6     58   4.83                 289.3  303.4  290.2
  925.0    966    9.2    1.2     57   4.42    270     10  290.7  303.8  291.5
  850.0   1657    6.2   -7.8     36   2.44    300     20  294.6  302.3  295.0
  700.0   3169   -2.5  -22.5     20   0.86    360     35  301.1  304.0  301.3
</PRE><H3>Station information and sounding indices</H3><PRE>
                         Station identifier: TEST
                           Station elevation: 128.0
</PRE>
</BODY></HTML>
"""


def test_a_wyoming_sounding_is_read_in_m_above_ground_toward_and_in_mps(tmp_path):
    f = tmp_path / "s.txt"
    f.write_text(SOUNDING)
    rows = read_sounding(f, ground_msl_m=431.0)
    hght = np.array([128, 292, 487, 966, 1657, 3169], float)  # the 959 hPa level has no wind: skipped
    assert rows[:, 0] == pytest.approx(R_EARTH * hght / (R_EARTH - hght) - 431.0, abs=1e-6)
    assert rows[:, 0] == pytest.approx(hght - 431.0, abs=2.0)  # geometric within 2 m of geopotential below 3.2 km
    assert rows[:, 1] == pytest.approx(np.array([4, 6, 8, 10, 20, 35]) * KT, rel=1e-6)
    assert rows[:, 2] == pytest.approx([220.0, 215.0, 200.0, 0.0, 330.0, 270.0], abs=1e-9)


@pytest.mark.parametrize("text, needle", [
    ("no table here\n", "no sounding header"),
    (SOUNDING + SOUNDING, "holds 2 soundings"),
    (SOUNDING.replace(" 1000.0    292   12.4", " 1000.0    2x2   12.4"), "HGHT is not a number"),
])
def test_a_bad_sounding_is_refused_with_one_line(tmp_path, text, needle):
    f = tmp_path / "s.txt"
    f.write_text(text)
    with pytest.raises(WindFileError) as err:
        read_sounding(f, 0.0)
    assert needle in str(err.value) and "\n" not in str(err.value)


# ------------------------------------------------------------------ GRIB2
LATS = np.array([34.5, 34.0, 33.5, 33.0])  # north to south, as forecast grids are written
LONS = np.array([242.0, 242.5, 243.0, 243.5])  # 0..360 east
LEVELS = (1000, 850, 700)  # hPa


def _u(lat, lon, p):
    return 1.0 + 2.0 * (lat - 33.0) + 3.0 * (lon - 242.0) + (1000.0 - p) / 50.0


def _v(lat, lon, p):
    return -1.0 - 1.5 * (lat - 33.0) + 0.5 * (lon - 242.0) + (1000.0 - p) / 100.0


def _z_gpm(lat, lon, p):
    return 100.0 + 10.0 * (1000.0 - p) + 20.0 * (lat - 33.0) - 10.0 * (lon - 242.0)


def _message(f, name, level_type, level, values):
    import eccodes

    g = eccodes.codes_grib_new_from_samples("regular_ll_pl_grib2")
    eccodes.codes_set_key_vals(g, {
        "Ni": len(LONS), "Nj": len(LATS),
        "latitudeOfFirstGridPointInDegrees": float(LATS[0]), "latitudeOfLastGridPointInDegrees": float(LATS[-1]),
        "longitudeOfFirstGridPointInDegrees": float(LONS[0]), "longitudeOfLastGridPointInDegrees": float(LONS[-1]),
        "iDirectionIncrementInDegrees": 0.5, "jDirectionIncrementInDegrees": 0.5, "jScansPositively": 0})
    eccodes.codes_set(g, "typeOfLevel", level_type)
    eccodes.codes_set(g, "level", level)
    eccodes.codes_set(g, "shortName", name)
    eccodes.codes_set(g, "bitsPerValue", 24)
    eccodes.codes_set_values(g, np.asarray(values, dtype=float).ravel())
    eccodes.codes_write(g, f)
    eccodes.codes_release(g)


def _grib(path, geopotential="z", surface=False, levels=LEVELS, steps=(0,)):
    """A GRIB2 file of u, v and the geopotential linear in latitude and longitude on ``levels``."""
    la, lo = np.meshgrid(LATS, LONS, indexing="ij")
    with open(path, "wb") as f:
        for p in levels:
            _message(f, "u", "isobaricInhPa", p, _u(la, lo, p))
            _message(f, "v", "isobaricInhPa", p, _v(la, lo, p))
            if geopotential == "z":
                _message(f, "z", "isobaricInhPa", p, 9.80665 * _z_gpm(la, lo, p))
            elif geopotential == "gh":
                _message(f, "gh", "isobaricInhPa", p, _z_gpm(la, lo, p))
        if surface:
            _message(f, "10u", "heightAboveGround", 10, 0.5 + 0.0 * la)
            _message(f, "10v", "heightAboveGround", 10, -0.5 + 0.0 * la)
    return path


def _expected_grib_rows(lat, lon, ground):
    lon = lon % 360.0
    z = np.array([_z_gpm(lat, lon, p) for p in LEVELS])
    u = np.array([_u(lat, lon, p) for p in LEVELS])
    v = np.array([_v(lat, lon, p) for p in LEVELS])
    return R_EARTH * z / (R_EARTH - z) - ground, np.hypot(u, v), np.degrees(np.arctan2(v, u)) % 360.0


@pytest.mark.parametrize("geopotential", ["z", "gh"])
def test_a_grib2_linear_field_is_interpolated_exactly_to_the_drop_zone(tmp_path, geopotential):
    f = _grib(tmp_path / "f.grib2", geopotential)
    rows = read_grib2(f, ORIGIN["latitude_deg"], ORIGIN["longitude_deg"], ORIGIN["ground_msl_m"])
    h, s, d = _expected_grib_rows(ORIGIN["latitude_deg"], ORIGIN["longitude_deg"], ORIGIN["ground_msl_m"])
    assert rows[:, 0] == pytest.approx(h, abs=1e-3)  # 24-bit packing: values to about 1e-4 of their span
    assert rows[:, 1] == pytest.approx(s, abs=1e-4)
    assert rows[:, 2] == pytest.approx(d, abs=1e-3)
    # a grid point is read as it is: the interpolation is bilinear, not nearest
    at = read_grib2(f, 34.0, 242.5 - 360.0, 0.0)
    assert at[:, 1] == pytest.approx(_expected_grib_rows(34.0, 242.5, 0.0)[1], abs=1e-4)


def test_a_grib2_height_above_ground_level_joins_the_pressure_levels(tmp_path):
    f = _grib(tmp_path / "f.grib2", surface=True)
    rows = read_grib2(f, ORIGIN["latitude_deg"], ORIGIN["longitude_deg"], ORIGIN["ground_msl_m"])
    h, _, _ = _expected_grib_rows(ORIGIN["latitude_deg"], ORIGIN["longitude_deg"], ORIGIN["ground_msl_m"])
    assert rows[:, 0] == pytest.approx(np.sort(np.append(h, 10.0)), abs=1e-3)
    ten = rows[np.argmin(abs(rows[:, 0] - 10.0))]
    assert ten[1:] == pytest.approx([math.hypot(0.5, 0.5), 315.0], abs=1e-4)


@pytest.mark.parametrize("lat, lon, needle", [(35.0, -117.2186, "does not contain the drop zone"),
                                              (33.7597, -116.0, "does not contain the drop zone")])
def test_a_grib2_grid_without_the_drop_zone_is_refused(tmp_path, lat, lon, needle):
    f = _grib(tmp_path / "f.grib2")
    with pytest.raises(WindFileError, match=needle):
        read_grib2(f, lat, lon, 0.0)


def test_a_grib2_without_geopotential_or_not_grib_is_refused(tmp_path):
    with pytest.raises(WindFileError, match=r"need the geopotential \(z\) or geopotential height \(gh\)"):
        read_grib2(_grib(tmp_path / "f.grib2", geopotential=None), 33.7597, -117.2186, 0.0)
    temperature = tmp_path / "t.grib2"
    with open(temperature, "wb") as f:
        _message(f, "t", "isobaricInhPa", 850, np.full((len(LATS), len(LONS)), 280.0))
    with pytest.raises(WindFileError, match="no wind components"):
        read_grib2(temperature, 33.7597, -117.2186, 0.0)
    junk = tmp_path / "junk.grib2"
    junk.write_text("not a GRIB file\n")
    with pytest.raises(WindFileError, match="cannot read it as GRIB2"):
        read_grib2(junk, 33.7597, -117.2186, 0.0)


# ------------------------------------------------------------------ rows above the landing area
def test_rows_above_a_floor_start_there_with_the_interpolated_wind():
    rows = np.array([[0.0, 2.0, 350.0], [100.0, 4.0, 10.0], [300.0, 8.0, 30.0]])
    out = above(rows, 50.0)
    assert out[:, :2] == pytest.approx(np.array([[0.0, 3.0], [50.0, 4.0], [250.0, 8.0]]))
    turn = (out[:, 2] - np.array([0.0, 10.0, 30.0]) + 180.0) % 360.0 - 180.0  # 350 to 10 the shorter way: 0
    assert turn == pytest.approx(np.zeros(3), abs=1e-9)
    assert above(rows, 0.0).tolist() == rows.tolist()  # a row at the floor is kept as it is
    assert above(rows, -20.0)[:, 0].tolist() == [20.0, 120.0, 320.0]
    assert len(above(rows, 400.0)) == 0


# ------------------------------------------------------------------ scenarios
def test_a_csv_scenario_holds_the_rows_as_a_table_profile(tmp_path):
    (tmp_path / "f.csv").write_text("height_agl_m,speed_kt,direction_from_deg\n0,4,270\n1000,10,180\n2000,20,90\n")
    sc = load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "f.csv"'))
    assert sc.wind.profile == "table" and sc.wind.file == "" and sc.wind.format == ""
    assert np.array(sc.wind.table) == pytest.approx(np.array([[0, 4 * KT, 0], [1000, 10 * KT, 90],
                                                              [2000, 20 * KT, 180]]), rel=1e-6, abs=1e-9)
    assert sc.wind.speed == pytest.approx(4 * KT, rel=1e-6)  # the lowest row's
    w = sc.wind.forecast.at([0.0, 1000.0, 1500.0])  # toward the east at the ground, the north at 1000 m
    assert w[0] == pytest.approx([4 * KT, 0.0], rel=1e-6, abs=1e-12)
    assert w[1] == pytest.approx([0.0, 10 * KT], rel=1e-6, abs=1e-12)
    a = math.radians(135.0)  # half-way between north (90) and west (180)
    assert w[2] == pytest.approx([15 * KT * math.cos(a), 15 * KT * math.sin(a)], rel=1e-6)
    assert sc.landing.heading_deg == pytest.approx(180.0)  # into the file's wind at the ground
    again = loads_scenario(dumps_scenario(sc), "again.toml")  # the TOML stands alone: no file needed
    assert again.wind == sc.wind


def test_a_campaign_of_a_file_scenario_carries_the_rows_not_the_file(tmp_path):
    from paraswarm.campaign.spec import load_campaign

    (tmp_path / "f.csv").write_text("height_agl_m,speed_mps,direction_deg\n0,2,0\n2000,6,45\n")
    sc = load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "f.csv"'))
    (tmp_path / "c.toml").write_text('name = "c"\nscenarios = ["drop.toml"]\nseeds = [1]\n[[variant]]\n'
                                     'name = "plain"\n[[variant]]\nname = "rough"\n'
                                     'wind = { turbulence = "moderate" }\n')
    runs = load_campaign(tmp_path / "c.toml").runs()
    (tmp_path / "f.csv").unlink()  # the runs need the file no more
    winds = {r.variant: loads_scenario(r.scenario_toml, "run.toml").wind for r in runs}
    assert winds["plain"] == sc.wind and winds["rough"].table == sc.wind.table
    assert winds["rough"].turbulence == "moderate"


def test_a_file_profile_is_measured_from_the_landing_area_and_takes_the_forecast_error(tmp_path):
    (tmp_path / "f.csv").write_text("altitude_msl_m,speed_mps,direction_deg\n431,2,0\n831,6,40\n2431,10,40\n")
    path = _scenario(tmp_path, 'profile = "file"\nfile = "f.csv"\n', release_h=1500.0,
                     extra="[wind.forecast_error]\nspeed_std = 1.0\ndirection_std_deg = 10.0\n"
                           "[landing]\naltitude = 200.0\n")
    sc = load_scenario(path)
    assert np.array(sc.wind.table) == pytest.approx(np.array([[0, 4, 20], [200, 6, 40], [1800, 10, 40]]))
    field = sc.wind_field()
    assert field.error is not None
    truth, forecast = field.mean_at([0.0, 600.0, 1200.0])[:, :2], sc.wind.forecast.at([0.0, 600.0, 1200.0])
    assert np.abs(truth - forecast).max() > 0.01  # the error applies on top of the file's forecast


def test_a_sounding_scenario_reads_through_load_scenario(tmp_path):
    (tmp_path / "s.txt").write_text(SOUNDING)
    sc = load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "s.txt"', release_h=2000.0))
    direct = above(read_wind_file(tmp_path / "s.txt", None, **ORIGIN), 0.0)
    assert np.array(sc.wind.table) == pytest.approx(direct)
    assert sc.wind.table[0][0] == 0.0 and sc.wind.table[-1][0] == pytest.approx(3169.0 * R_EARTH / (
        R_EARTH - 3169.0) - 431.0)
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "sonde.dat").write_text(SOUNDING)  # no known suffix: the format given
    assert load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "sub/sonde.dat"\nformat = "sounding"',
                                   release_h=2000.0)).wind == sc.wind


def test_a_grib2_scenario_reads_through_load_scenario(tmp_path):
    _grib(tmp_path / "gfs.grib2", levels=(1000, 850, 700, 600))
    sc = load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "gfs.grib2"'))
    h, s, d = _expected_grib_rows(ORIGIN["latitude_deg"], ORIGIN["longitude_deg"], ORIGIN["ground_msl_m"])
    table = np.array(sc.wind.table)
    assert table[1:3, 0] == pytest.approx(h[1:], abs=1e-3) and table[1:3, 1] == pytest.approx(s[1:], abs=1e-4)
    assert table[0, 0] == 0.0  # 1000 hPa lies below the ground here: the wind at the ground interpolated


def test_the_shipped_file_drop_reads_its_forecast():
    path = ROOT / "campaigns" / "drops" / "dz-12-file.toml"
    sc, plain = load_scenario(path), load_scenario(ROOT / "campaigns" / "drops" / "dz-12.toml")
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    lines = [line for line in (path.parent / raw["wind"]["file"]).read_text().splitlines()
             if line.strip() and not line.startswith("#")]
    assert lines[0] == "height_agl_m,speed_mps,direction_from_deg"
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert np.array(sc.wind.table) == pytest.approx(np.column_stack([rows[:, 0], rows[:, 1],
                                                                     (270.0 - rows[:, 2]) % 360.0]))
    assert sc.wind.table[-1][0] >= max(p.position[2] for p in sc.parafoils)
    assert sc.parafoils == plain.parafoils and sc.landing.points == plain.landing.points


def test_paraswarm_plan_plans_a_drop_in_a_file_wind(tmp_path):
    (tmp_path / "f.csv").write_text("height_agl_m,speed_mps,direction_from_deg\n0,3,270\n2000,8,250\n")
    p = subprocess.run([sys.executable, "-m", "paraswarm.cli", "plan",
                        str(_scenario(tmp_path, 'profile = "file"\nfile = "f.csv"')), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "plan.json").is_file()


# ------------------------------------------------------------------ bad input at the command line
BAD = [
    ("missing file", 'profile = "file"\nfile = "nowhere.csv"', {}, "no such file"),
    ("no file key", 'profile = "file"', {}, "is required with profile = \"file\""),
    ("unparsable csv", 'profile = "file"\nfile = "f.csv"', {"f.csv": "height_agl_m,speed_mps,direction_deg\n0,x,1\n"},
     "f.csv line 2: expected three numbers"),
    ("unknown suffix", 'profile = "file"\nfile = "f.dat"', {"f.dat": "x"}, "give wind.format"),
    ("file without profile", 'file = "f.csv"', {"f.csv": "x"}, "is used with profile = \"file\" only"),
    ("speed with a file", 'profile = "file"\nfile = "f.csv"\nspeed = 3.0', {"f.csv": "x"}, "remove speed"),
    ("not GRIB", 'profile = "file"\nfile = "g.grib2"', {"g.grib2": "not a GRIB file\n"},
     "g.grib2: cannot read it as GRIB2"),
    ("too low", 'profile = "file"\nfile = "f.csv"', {"f.csv": "height_agl_m,speed_mps,direction_deg\n0,1,0\n900,2,0\n"},
     "reaches 900 m above the landing area, below parafoil 1's release at 1500 m"),
]


@pytest.mark.parametrize("desc, wind, files, needle", BAD, ids=[b[0] for b in BAD])
def test_a_bad_wind_file_exits_2_with_one_line_naming_the_field(tmp_path, desc, wind, files, needle):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    path = _scenario(tmp_path, wind)
    res = CliRunner().invoke(main, ["settings", str(path), "--no-docs"])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    field = "wind.speed" if desc == "speed with a file" else "wind.file"
    assert len(lines) == 1 and f"field '{field}'" in lines[0] and needle in lines[0], lines


@pytest.mark.parametrize("name, text", [("s.txt", SOUNDING), ("g.grib2", None)])
def test_a_file_that_needs_the_map_without_an_origin_exits_2(tmp_path, name, text):
    if text is None:
            _grib(tmp_path / name)
    else:
        (tmp_path / name).write_text(text)
    res = CliRunner().invoke(main, ["settings", str(_scenario(tmp_path, f'profile = "file"\nfile = "{name}"',
                                                               origin=False)), "--no-docs"])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        f"paraswarm: error: {tmp_path / 'drop.toml'}: field 'wind.file': {name}: a "
        f"{'sounding' if name.endswith('txt') else 'grib2'} file needs the drop zone on the map; add an [origin] "
        "table (latitude_deg, longitude_deg, ground_msl_m)"]


def test_a_grib2_off_the_drop_zone_exits_2_from_plan(tmp_path):
    _grib(tmp_path / "g.grib2")
    path = _scenario(tmp_path, 'profile = "file"\nfile = "g.grib2"').read_text()
    f = tmp_path / "drop.toml"
    f.write_text(path.replace("longitude_deg = -117.2186", "longitude_deg = -110.0"))
    p = subprocess.run([sys.executable, "-m", "paraswarm.cli", "plan", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "field 'wind.file': g.grib2: the grid (latitude 33..34.5, longitude 242..243.5) " \
        "does not contain the drop zone (33.7597, 250)" in lines[0], lines


def test_load_scenario_raises_scenario_error_for_a_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"field 'wind.file': .*nowhere.csv: no such file"):
        load_scenario(_scenario(tmp_path, 'profile = "file"\nfile = "nowhere.csv"'))

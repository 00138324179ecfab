"""The failure footprint (paraswarm.report.footprint): the touchdown of the open-loop glide from each sampled state
with its controls held, on the nominal 6-DOF model in the forecast wind, against closed forms (a straight trim
glide in a constant and in a sheared wind, held turns on their circle), the copies of one vectorised simulator
against each glide flown alone, and a short closed loop's footprints in footprints.csv and on the maps."""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings
from pathlib import Path

import casadi as ca
import geojson
import numpy as np
import pytest

from paraswarm.models.sixdof import controls_sa_to_lr, ground_to_body, ground_velocity
from paraswarm.models.trim import kinematic_speeds, trim
from paraswarm.report.footprint import (FOOTPRINT_COLUMNS, FOOTPRINT_GEODETIC_COLUMNS, footprint_lines, footprints,
                                        run_footprints, write_footprints_csv)
from paraswarm.report.outputs import latlon
from paraswarm.wind.profile import WindProfile

ROOT = Path(__file__).resolve().parents[1]
DZ = ROOT / "campaigns" / "drops" / "dz-12.toml"


def _in_trim(point, position, psi, wind) -> np.ndarray:
    """The state of trim ``point`` at ``position`` with heading ``psi``, in trim relative to the air moving
    with ``wind`` (3,): the body velocity is the trim's air-relative one plus the wind in body axes."""
    x = point.state.copy()
    x[:3] = position
    x[5] = psi
    C = np.array(ca.DM(ground_to_body(x[3], x[4], x[5])))
    x[6:9] = point.state[6:9] + C @ np.asarray(wind, dtype=float)
    return x


def _one_log(states, controls):
    """A log of one sample at ``t = 0`` of the vehicles ``states`` (F, 12) flying ``controls`` (F, 2)."""
    return np.zeros(1), np.asarray(states, float)[None], np.asarray(controls, float)[None]


def _profile(w) -> WindProfile:
    return WindProfile(speed=float(np.hypot(w[0], w[1])), direction_deg=float(np.degrees(np.arctan2(w[1], w[0]))))


# --------------------------------------------------------------------------- straight glides
@pytest.mark.parametrize("wind", [(0.0, 0.0), (4.0, 0.0), (3.0, -2.5)])
def test_a_trim_glide_in_a_constant_wind_lands_on_the_closed_form(wind):
    """start + (v_h along the heading + wind) h / v_d, for vehicles of several headings, heights and landing
    altitudes flown together."""
    ks = kinematic_speeds(delta_s=0.5)
    point = trim(None, 0.5, 0.0)
    w = np.array([wind[0], wind[1], 0.0])
    z_f = 150.0
    starts = [(100.0, -50.0, 900.0, 0.7), (-400.0, 300.0, 1400.0, -2.0), (0.0, 0.0, 400.0, 3.0)]
    states = [_in_trim(point, (x, y, h), psi, w) for x, y, h, psi in starts]
    t, x, u = _one_log(states, [controls_sa_to_lr([0.5, 0.0])] * len(starts))
    got = footprints(t, x, u, _profile(w), landing_altitude=z_f)
    assert len(got) == len(starts)
    for f, (x0, y0, h0, psi) in zip(got, starts):
        T = (h0 - z_f) / ks.v_d
        want = np.array([x0, y0]) + (ks.v_h * np.array([np.cos(psi), np.sin(psi)]) + w[:2]) * T
        assert len(f) == 1 and f.t[0] == 0.0
        assert np.hypot(*(f.touchdown[0] - want)) < 1.0
        assert f.time_to_ground_s[0] == pytest.approx(T, abs=0.05)
        assert np.array_equal(f.position[0], [x0, y0, h0])


def test_a_trim_glide_in_a_sheared_wind_drifts_by_the_profile_integrated_over_height():
    """In a power-law profile the drift is the wind integrated over the descent, ``int w(h) dh / v_d``: the
    glides fly the forecast by height, neither its ground value nor its value at the release. The vehicle's
    inertia lags behind the wind changing as it descends: about 7 m of the 490 m the shear adds here."""
    ks = kinematic_speeds(delta_s=0.5)
    point = trim(None, 0.5, 0.0)
    prof = WindProfile(kind="power", speed=5.0, direction_deg=30.0, shear_exponent=0.14, reference_height_m=10.0)
    h0, psi = 600.0, 2.0
    w0 = np.append(prof.at(h0)[0], 0.0)
    t, x, u = _one_log([_in_trim(point, (0.0, 0.0, h0), psi, w0)], [controls_sa_to_lr([0.5, 0.0])])
    f = footprints(t, x, u, prof)[0]
    hs = np.linspace(0.0, h0, 20001)
    drift = np.trapezoid(prof.at(hs), hs, axis=0) / ks.v_d
    want = ks.v_h * h0 / ks.v_d * np.array([np.cos(psi), np.sin(psi)]) + drift
    still = ks.v_h * h0 / ks.v_d * np.array([np.cos(psi), np.sin(psi)])
    assert np.hypot(*(f.touchdown[0] - want)) < 10.0
    for h in (0.0, h0):  # the test tells the profile from one height's wind
        assert np.hypot(*(still + prof.at(h)[0] * h0 / ks.v_d - f.touchdown[0])) > 50.0


# --------------------------------------------------------------------------- held turns
@pytest.mark.parametrize("delta_s, delta_a", [(0.3, 0.4), (0.2, -0.6), (0.0, 1.0)])
def test_a_held_turn_lands_on_its_circle(delta_s, delta_a):
    """A steady turn in still air of radius R = v / |psi_dot| (v the trim's horizontal speed): the footprint is
    on the circle about the centre R to the turn's side of the start, at the arc angle psi_dot T
    (T = h / v_d), within 2 R of the start."""
    point = trim(None, delta_s, delta_a)
    w = np.zeros(3)
    h0 = 600.0
    x0 = _in_trim(point, (50.0, -20.0, h0), 0.4, w)
    v = ground_velocity(x0)
    chi0, R, r = np.arctan2(v[1], v[0]), np.hypot(v[0], v[1]) / abs(point.turn_rate), point.turn_rate
    s = np.sign(r)
    T = h0 / point.sink_rate
    centre = x0[:2] + s * R * np.array([-np.sin(chi0), np.cos(chi0)])
    want = centre + s * R * np.array([np.sin(chi0 + r * T), -np.cos(chi0 + r * T)])
    t, x, u = _one_log([x0], [controls_sa_to_lr([delta_s, delta_a])])
    f = footprints(t, x, u, _profile(w))[0]
    assert abs(np.hypot(*(f.touchdown[0] - centre)) - R) < 1.0
    assert np.hypot(*(f.touchdown[0] - want)) < 1.0
    assert abs(r) * T > np.pi / 2  # the glide turns far enough to leave the straight line
    assert np.hypot(*(f.touchdown[0] - x0[:2])) <= 2 * R + 1.0


# --------------------------------------------------------------------------- sampling and the copies
def test_samples_every_period_while_airborne_and_the_copies_fly_as_each_alone():
    """A log on a 0.1 s clock of three vehicles, one landed at 15 s, one at 0.05 s: samples at 0, 10, 20, 30 s,
    at 0 and 10 s and at 0 s, their logged states and controls; each copy of the one simulator lands where
    the same glide flown alone does."""
    point = trim(None, 0.4, 0.0)
    t = np.cumsum(np.full(351, 0.1)) - 0.1  # 0 .. 35 s, with the clock's rounding
    K = t.size
    x = np.full((K, 3, 12), np.nan)
    u = np.zeros((K, 3, 2))
    rng = np.random.default_rng(3)
    for i in range(3):
        for k in range(K):
            x[k, i] = _in_trim(point, (10.0 * i + 15.0 * t[k], -5.0 * i, 1200.0 - 9.0 * t[k]), 0.1 * i, np.zeros(3))
        u[:, i] = rng.uniform(0.0, 1.0, (K, 2))
    x[t > 15.0, 1] = np.nan
    x[1:, 2] = np.nan
    prof = WindProfile(speed=2.0, direction_deg=-40.0)
    got = footprints(t, x, u, prof, every_s=10.0, ids=[4, 7, 9])
    assert [f.agent for f in got] == [4, 7, 9]
    assert [len(f) for f in got] == [4, 2, 1]
    assert np.allclose(got[0].t, [0.0, 10.0, 20.0, 30.0], atol=1e-9) and np.allclose(got[1].t, [0.0, 10.0])
    for i, f in enumerate(got):
        k = np.rint(f.t / 0.1).astype(int)
        assert np.array_equal(f.position, x[k, i, :3]) and np.array_equal(f.controls, u[k, i])
        assert np.all(np.isfinite(f.touchdown)) and np.all(f.time_to_ground_s > 0)
        for s in range(len(f)):
            alone = footprints(t[k[s]:k[s] + 1], x[k[s]:k[s] + 1, i:i + 1], u[k[s]:k[s] + 1, i:i + 1], prof)[0]
            assert np.abs(alone.touchdown[0] - f.touchdown[s]).max() < 1e-6
            assert alone.time_to_ground_s[0] == pytest.approx(f.time_to_ground_s[s], abs=1e-9)
    # different held controls land in different places: the held controls are each sample's own
    assert len({tuple(np.round(p, 3)) for p in got[0].touchdown}) == 4
    with pytest.raises(ValueError, match="every_s"):
        footprints(t, x, u, prof, every_s=0.0)


# --------------------------------------------------------------------------- the closed loop
@pytest.fixture(scope="module")
def short_flight():
    from paraswarm.loop.coordinated import fly
    from paraswarm.scenario import load_scenario

    def stop(t, airborne, info):
        if t >= 21.0:
            raise KeyboardInterrupt

    sc = load_scenario("paper")
    return sc, fly(sc, 23, progress=stop)


def test_the_footprints_of_a_short_closed_loop(short_flight):
    """Every guidance period (10 s) of a flight stopped after 21 s: three finite footprints per vehicle, at the
    logged states, each reached after the glide from that height takes at least its height over the fastest
    sink of the vehicle (full brake) and at most its height over the slowest."""
    sc, res = short_flight
    assert not res.complete
    t, x, _, _ = res.sim.log.arrays()
    fps = run_footprints(res, sc)
    assert [f.agent for f in fps] == res.flown
    n_expected = int(np.floor(t[-1] / 10.0 + 1e-6)) + 1
    assert n_expected == 3
    sinks = [trim(None, b, 0.0).sink_rate for b in (0.0, 0.25, 0.5, 0.75, 1.0)]
    for k, f in enumerate(fps):
        assert len(f) == n_expected
        assert np.allclose(f.t, 10.0 * np.arange(n_expected), atol=1e-6)
        idx = np.rint(f.t / res.sim.config.wind_dt).astype(int)
        assert np.array_equal(f.position, x[idx, k, :3])
        assert np.all(np.isfinite(f.touchdown)) and np.all(np.isfinite(f.time_to_ground_s))
        height = f.position[:, 2] - sc.landing.altitude
        assert np.all(f.time_to_ground_s > 0.8 * height / max(sinks))
        assert np.all(f.time_to_ground_s < 1.2 * height / min(sinks))


def test_the_run_directory_holds_footprints_csv_and_the_maps_their_lines(short_flight, tmp_path):
    """write_run writes footprints.csv (lat/lon with an [origin]) and a footprint line per vehicle on the maps."""
    from paraswarm.report.run import write_run
    from paraswarm.scenario import load_scenario

    sc, res = short_flight
    origin = load_scenario(DZ).origin
    sc_map = dataclasses.replace(sc, origin=origin)
    summary = write_run(tmp_path, res, sc_map, figures=False)
    assert "footprints.csv" in summary["files"]
    with open(tmp_path / "footprints.csv", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == FOOTPRINT_COLUMNS + FOOTPRINT_GEODETIC_COLUMNS
    data = np.array(rows[1:], dtype=float)
    fps = run_footprints(res, sc)
    assert len(data) == sum(len(f) for f in fps)
    want = np.vstack([np.column_stack([np.full(len(f), f.agent + 1), f.t, f.position, f.touchdown,
                                       f.time_to_ground_s]) for f in fps])
    assert np.allclose(data[:, :8], want, rtol=1e-8, atol=1e-4)
    geo = np.array([p for f in fps for p in latlon(origin, f.touchdown)])
    assert np.abs(data[:, 10:12] - geo).max() < 1e-8
    text = (tmp_path / "drop.geojson").read_text(encoding="utf-8")
    assert geojson.loads(text).is_valid
    features = json.loads(text)["features"]
    lines = {f["properties"]["parafoil"]: f for f in features if f["properties"]["kind"] == "footprint"}
    assert sorted(lines) == [a + 1 for a in res.flown]
    for f in fps:
        g = lines[f.agent + 1]
        assert g["geometry"]["type"] == "LineString"
        lonlat = np.array(g["geometry"]["coordinates"])[:, [1, 0]]
        assert np.abs(lonlat - np.array(latlon(origin, f.touchdown))).max() < 1e-8
        assert np.allclose(np.array(g["geometry"]["coordinates"])[:, 2], origin.to_geodetic(0.0, 0.0, 0.0)[2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fastkml without lxml: no pretty printing
        from fastkml import kml as fastkml
    doc = fastkml.KML.from_string((tmp_path / "drop.kml").read_bytes()).features[0]
    marks = {folder.name: folder.features for folder in doc.features}["failure footprints"]
    assert [m.name for m in marks] == [f"footprint {a + 1}" for a in res.flown]
    for m, f in zip(marks, fps):
        lonlat = np.array(m.geometry.coords)[:, [1, 0]]
        assert np.abs(lonlat - np.array(latlon(origin, f.touchdown))).max() < 1e-8
    # without an origin: the local columns only, and no maps
    write_footprints_csv(tmp_path / "plain.csv", fps)
    assert (tmp_path / "plain.csv").read_text().splitlines()[0] == ",".join(FOOTPRINT_COLUMNS)
    assert [p[0] for p in footprint_lines(fps)] == [a + 1 for a in res.flown]

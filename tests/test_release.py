"""Release planning (paraswarm.planning.release, paraswarm.report.release, paraswarm release): Dubins'
path length, the launch acceptability region against eq. 11 re-solves, the window against a brute-force scan,
the no-window message, bad input, and the released scenario on the map and in paraswarm plan."""

from __future__ import annotations

import itertools
import json
import dataclasses
import math
import subprocess
import sys
import warnings
from pathlib import Path

import geojson
import numpy as np
import pytest
from conftest import small_drop
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.models.kinematic import KinematicModel
from paraswarm.planning.release import (GlideReach, NoWindow, ReachShape, bottleneck_assignment, dubins_length,
                                        plan_release, verify_region)
from paraswarm.scenario.io import load_scenario

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # fastkml without lxml: no pretty printing
    from fastkml import kml as fastkml

ROOT = Path(__file__).resolve().parents[1]
DZ = ROOT / "campaigns" / "drops" / "dz-12.toml"


def _model() -> KinematicModel:
    return KinematicModel.from_trim(None, 0.0, 0.25, 0.8)  # dz-12's vehicle: trim_brake 0.25, turn_fraction 0.8


def _end(words, lengths, psi0, r):
    """End pose of a path of arcs (L, R) and straights (S) of the given lengths from the origin."""
    x = y = 0.0
    psi = psi0
    for w, ell in zip(words, lengths):
        if w == "S":
            x, y = x + ell * math.cos(psi), y + ell * math.sin(psi)
        else:
            s = 1.0 if w == "L" else -1.0
            x += s * r * (math.sin(psi + s * ell / r) - math.sin(psi))
            y -= s * r * (math.cos(psi + s * ell / r) - math.cos(psi))
            psi += s * ell / r
    return x, y, psi


def test_dubins_length_is_the_shortest_of_curvature_bounded_paths():
    rng = np.random.default_rng(7)
    r = 50.0
    for _ in range(3000):
        words = rng.choice(["LSL", "RSR", "LSR", "RSL", "RLR", "LRL"])
        lengths = [rng.uniform(0, 2 * math.pi * r) if w != "S" else rng.uniform(0, 400) for w in words]
        psi0 = rng.uniform(-math.pi, math.pi)
        x, y, psi = _end(words, lengths, psi0, r)
        d = float(dubins_length(x, y, psi0, psi, r))
        assert math.hypot(x, y) - 1e-9 <= d <= sum(lengths) + 1e-7
    # attained: straight ahead is the distance; a point behind on the same line is a U-turn short of a loop
    assert float(dubins_length(300.0, 0.0, 0.0, 0.0, r)) == pytest.approx(300.0)
    x, y, psi = _end("LSL", [math.pi * r, 500.0, math.pi * r], 0.0, r)  # turn back, 500 m, turn round again
    assert (x, y) == pytest.approx((-500.0, 0.0), abs=1e-6)
    assert 500.0 < float(dubins_length(x, y, 0.0, psi, r)) <= 2 * math.pi * r + 500.0 + 1e-6


@pytest.mark.parametrize("opening_s, H", [(0.0, 1000.0), (20.0, 1500.0)])
def test_region_boundary_against_eq11_resolves(opening_s, H):
    """Just inside the closed-form boundary eq. 11 meets its terminal conditions; just outside no branch does
    (with an opening phase, eq. 11 posed where its straight glide ends; from high enough that c itself is
    reachable, so that the rays from c cross the boundary once)."""
    m = _model()
    reach = GlideReach(m, H, (3.0, 0.0), 0.0, math.pi, opening_s=opening_s)
    L = reach.path_length
    phis = np.radians([0.0, 60.0, 90.0, 150.0, 180.0, 240.0, 300.0])
    rows = verify_region(reach, (40.0, -30.0), 0.0, phis, inside_m=0.01 * L, outside_m=0.02 * L)
    for row in rows:
        assert row["inside_success"], row
        assert not row["outside_success"], row
    # the turn authority matters: the boundary is far from the glide disc of radius L behind and ahead
    assert min(r["rho_m"] for r in rows) < 0.8 * L
    # the grid's boundary lies on the rays' boundary (within a grid cell)
    shape = ReachShape(reach, 0.0)
    for row in rows:
        u = np.array([math.cos(math.radians(row["phi_deg"])), math.sin(math.radians(row["phi_deg"]))])
        assert abs(float(shape.signed_distance(row["rho_m"] * u))) < shape.spacing_m


def test_an_opening_phase_keeps_the_straight_reach_and_never_adds_any():
    """Straight ahead (terminal heading the run-in's) the reach is L with or without the opening's straight
    (it lies on the shortest path); everywhere else the region with an opening lies inside the one without
    (a path from the release may always begin with that straight: the triangle inequality), and strictly
    inside where the vehicle must turn round at once."""
    m = _model()
    for psi_f in (0.0, math.pi, 2.0):
        plain = GlideReach(m, 1000.0, (0.0, 0.0), 0.0, psi_f)
        opened = dataclasses.replace(plain, opening_s=20.0)
        L = plain.path_length
        if psi_f == 0.0:
            for reach in (plain, opened):
                assert float(reach.excess(np.array([-L + 1e-6, 0.0]))) <= 1e-6  # c straight ahead at L
                assert float(reach.excess(np.array([-L - 1.0, 0.0]))) > 0.0
        g = np.stack(np.meshgrid(np.linspace(-1.2 * L, 1.2 * L, 61), np.linspace(-1.2 * L, 1.2 * L, 61)), -1)
        assert np.all(opened.excess(g) >= plain.excess(g) - 1e-9)
        if psi_f == math.pi:  # c just behind the release: a turn round at once is cut by the straight
            assert float(opened.excess(np.array([50.0, 0.0]))) > float(plain.excess(np.array([50.0, 0.0]))) + 1.0
    with pytest.raises(ValueError, match="opening_s"):
        GlideReach(m, 100.0, (0.0, 0.0), 0.0, 0.0, opening_s=100.0 / m.v_d)


def test_region_polygon_is_the_margin_level_of_the_exact_distance():
    reach = GlideReach(_model(), 1000.0, (3.0, 0.0), math.radians(30.0), math.pi)
    M = 150.0
    shape = ReachShape(reach, M)
    poly = shape.region_polygon()
    assert len(poly) > 100
    margins = shape.margins(poly)
    assert np.abs(margins).max() < 1.5 * shape.spacing_m
    # raster and exact distances agree within a grid cell at random offsets
    q = np.random.default_rng(1).uniform(-reach.path_length, reach.path_length, (300, 2))
    assert np.abs(shape.raster_distance(q) - shape.signed_distance(q)).max() < 1.5 * shape.spacing_m


def test_bottleneck_assignment_against_every_permutation():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = rng.normal(0, 100, (4, 5))
        worst, a = bottleneck_assignment(m)
        brute = max(min(m[i, p[i]] for i in range(4)) for p in itertools.permutations(range(5), 4))
        assert worst == pytest.approx(brute)
        assert len(set(a)) == 4 and min(m[i, a[i]] for i in range(4)) == pytest.approx(worst)


def test_window_against_a_brute_force_scan():
    """Margin 0: a first exit is in the window iff some assignment makes every landing point reachable by the
    closed form (no grid, no distances); scanned every 0.5 m along the CARP's run-in."""
    reach = GlideReach(_model(), 900.0, (4.0, 1.0), math.radians(20.0), math.pi)
    shape = ReachShape(reach, 0.0)
    targets = np.array([[0.0, 0.0], [120.0, 60.0], [-80.0, 100.0], [60.0, -140.0]])
    n, spacing = 3, 400.0
    plan = plan_release(shape, targets, n, reach.psi0, spacing)
    t = np.arange(-3000.0, 3000.0, 0.5)
    first = plan.carp[None, :] + t[:, None] * plan.along[None, :]
    ok = np.zeros((len(t), n, len(targets)), dtype=bool)
    for k in range(n):
        for j, tgt in enumerate(targets):
            ok[:, k, j] = reach.reachable(first + k * spacing * plan.along, tgt)
    inside = np.array([any(all(ok[i, k, p[k]] for k in range(n)) for p in itertools.permutations(range(4), n))
                       for i in range(len(t))])
    i0 = int(np.argmin(np.abs(t)))
    assert inside[i0]
    lo, hi = i0, i0
    while lo > 0 and inside[lo - 1]:
        lo -= 1
    while hi < len(t) - 1 and inside[hi + 1]:
        hi += 1
    assert plan.window[0] == pytest.approx(t[lo], abs=2.0)
    assert plan.window[1] == pytest.approx(t[hi], abs=2.0)
    assert plan.window_length_m > 100.0
    # the CARP's worst margin is the largest on a fine scan of that line (exact distances)
    scan = []
    for s in np.linspace(plan.window[0], plan.window[1], 41):
        P = plan.carp + (s + np.arange(n)[:, None] * spacing) * plan.along
        scan.append(bottleneck_assignment(shape.margins(P[:, None, :] - (targets - reach.drift)[None, :, :]))[0])
    assert plan.worst_margin_m >= max(scan) - shape.spacing_m
    assert all(shape.margins(P - targets[j] + reach.drift) == pytest.approx(m, abs=1e-6)
               for P, j, m in zip(plan.releases, plan.assignment, plan.margins))


def test_no_window_raises_with_the_shortfall():
    reach = GlideReach(_model(), 900.0, (4.0, 0.0), 0.0, math.pi)
    shape = ReachShape(reach, 0.0)
    targets = np.array([[0.0, 0.0], [50.0, 50.0]])
    with pytest.raises(NoWindow) as exc:
        plan_release(shape, targets, 2, 0.0, 2.0 * reach.path_length + 500.0)  # exits farther apart than a region
    best = exc.value.best
    assert exc.value.shortfall_m > 0 and best.worst_margin_m == pytest.approx(-exc.value.shortfall_m)
    assert min(best.margins) == pytest.approx(best.worst_margin_m)


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("args,option", [
    (["--heading", "nan", "--ground-speed", "40", "--altitude", "1500"], "--heading"),
    (["--heading", "0", "--ground-speed", "-40", "--altitude", "1500"], "--ground-speed"),
    (["--heading", "0", "--ground-speed", "40", "--altitude", "-5"], "--altitude"),
    (["--heading", "0", "--ground-speed", "40", "--altitude", "150"], "--altitude"),
    (["--heading", "0", "--ground-speed", "40", "--altitude", "1500", "--exit-interval", "1"], "--exit-interval"),
    (["--heading", "0", "--ground-speed", "40", "--altitude", "1500", "--exit-interval", "-1"], "--exit-interval"),
])
def test_bad_input_exits_2_naming_the_option(args, option):
    r = _invoke("release", DZ, *args)
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("paraswarm: error: " + option), lines


def _small_drop(tmp_path, n=3):
    """dz-12.toml with its first ``n`` parafoils and ``n + 1`` landing points (:func:`conftest.small_drop`)."""
    return small_drop(tmp_path, n)


def test_no_window_message_exit_1_and_its_altitude_opens_one(tmp_path):
    path = _small_drop(tmp_path)
    r = _invoke("release", path, "--heading", "0", "--ground-speed", "60", "--altitude", "700")
    assert r.exit_code == 1, r.output
    msg = r.output.strip().splitlines()
    assert len(msg) == 1 and "no release window" in msg[0] and "m short of its region" in msg[0]
    short = float(msg[0].split(" m short of its region")[0].split()[-1])
    assert short > 0
    assert "vehicles per pass" in msg[0] or "one vehicle per pass" in msg[0]
    higher = float(msg[0].split("release higher: from about ")[1].split(" m")[0])
    assert higher > 700
    ok = _invoke("release", path, "--heading", "0", "--ground-speed", "60", "--altitude", higher + 30)
    assert ok.exit_code == 0, ok.output


def test_released_scenario_is_on_the_map_and_plans(tmp_path):
    path = _small_drop(tmp_path)
    out = tmp_path / "released.toml"
    r = _invoke("release", path, "--heading", "20", "--ground-speed", "45", "--altitude", "1200",
                "--out", out)
    assert r.exit_code == 0, r.output
    assert "window: first exit from" in r.output and "MISSED" not in r.output
    src, sc = load_scenario(path), load_scenario(out)
    assert sc.n == src.n and sc.origin == src.origin and sc.landing.points == src.landing.points
    pos = np.array([p.position for p in sc.parafoils])
    assert np.allclose(pos[:, 2], 1200.0)
    gaps = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    assert np.allclose(gaps, 45.0 * 5.0, atol=1e-3)  # the default 5 s between exits
    along = np.diff(pos[:, :2], axis=0) / gaps[:, None]
    assert np.allclose(along, [math.cos(math.radians(20.0)), math.sin(math.radians(20.0))], atol=1e-6)
    assert all(p.attitude_deg[2] == pytest.approx(20.0) for p in sc.parafoils)
    # the maps: a region polygon per vehicle, the run-in through the releases
    gj = json.loads((tmp_path / "released.geojson").read_text(encoding="utf-8"))
    assert geojson.loads(json.dumps(gj)).is_valid
    regions = [f for f in gj["features"] if f["properties"]["kind"] == "release_region"]
    assert [f["properties"]["parafoil"] for f in regions] == [1, 2, 3]
    for f in regions:
        ring = np.array(f["geometry"]["coordinates"][0])
        assert f["geometry"]["type"] == "Polygon" and np.allclose(ring[0], ring[-1]) and len(ring) > 50
        assert np.allclose(ring[:, 2], 1200.0 + 431.0)
    line = [f for f in gj["features"] if f["properties"]["kind"] == "run_in"]
    assert len(line) == 1 and line[0]["geometry"]["type"] == "LineString"
    doc = fastkml.KML.from_string((tmp_path / "released.kml").read_bytes()).features[0]
    names = {f.name for f in doc.features}
    assert {"release regions", "run-in", "releases", "landing points"} <= names
    # paraswarm plan: every vehicle's plan at t0 meets its landing point
    plan_out = tmp_path / "plan"
    p = subprocess.run([sys.executable, "-m", "paraswarm.cli", "plan", str(out), "--out", str(plan_out),
                        "--set", "run.replanning=false"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    data = json.loads((plan_out / "plan.json").read_text(encoding="utf-8"))
    assert len(data["trajectories"]) == 3 and all(tr["reachable"] for tr in data["trajectories"])


def test_released_scenario_of_a_wind_file_loads_from_another_folder(tmp_path):
    """A source whose forecast and dropsonde profile are files (``wind.file``,
    ``wind.sonde.file``, relative to the source) released into another folder: the command
    succeeds and the written scenario holds the files' winds."""
    import shutil
    import tomllib

    import tomli_w

    src_dir, out_dir = tmp_path / "zone", tmp_path / "elsewhere" / "deep"
    src_dir.mkdir()
    path = _small_drop(src_dir)
    shutil.copy(Path(__file__).resolve().parents[1] / "campaigns" / "drops" / "dz-12-forecast.csv", src_dir)
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    shutil.copy(Path(__file__).resolve().parents[1] / "campaigns" / "drops" / "dz-12-sonde.csv", src_dir)
    raw["wind"] = {"profile": "file", "file": "dz-12-forecast.csv", "turbulence": raw["wind"].get("turbulence", "light"),
                   "sonde": {"file": "dz-12-sonde.csv", "time_s": 20.0}}
    path.write_text(tomli_w.dumps(raw), encoding="utf-8")
    out = out_dir / "released.toml"
    r = _invoke("release", path, "--heading", "20", "--ground-speed", "45", "--altitude", "1200", "--out", out)
    assert r.exit_code == 0, r.output
    src, sc = load_scenario(path), load_scenario(out)
    assert sc.wind.table == src.wind.table and len(src.wind.table) >= 6
    assert sc.wind.sonde == src.wind.sonde and len(src.wind.sonde.table) >= 6  # the sonde's file too


@pytest.mark.parametrize("time_s", [0.0, 30.0])
def test_a_dropsonde_known_before_the_drop_is_the_wind_the_release_is_planned_in(tmp_path, time_s):
    """``[wind.sonde]`` at ``time_s = 0`` plans the release as a scenario whose forecast is the
    sonde's profile with the sonde's error as its forecast error (the same releases, the
    same margin); a sonde that arrives in flight leaves the plan the forecast's, with the
    forecast's own error (``[wind.forecast_error]`` beside the sonde) as its margin."""
    import tomllib

    import tomli_w

    from paraswarm.report.release import plan_drop

    path = _small_drop(tmp_path)
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    rows = [[0.0, 5.0, 40.0], [600.0, 7.0, 55.0], [1500.0, 9.0, 70.0]]
    err = {"speed_std": 0.4, "direction_std_deg": 4.0, "layer_m": 250.0}
    turbulence = raw["wind"].get("turbulence", "light")
    fc_err = {"speed_std": 1.0, "direction_std_deg": 10.0, "layer_m": 300.0}
    variants = {"sonde": {**raw["wind"], "forecast_error": fc_err, "sonde": {"table": rows, "time_s": time_s, **err}},
                "as_forecast": {"profile": "table", "table": rows, "turbulence": turbulence, "forecast_error": err},
                "forecast": {**raw["wind"], "forecast_error": fc_err}}
    scs = {}
    for name, wind in variants.items():
        f = tmp_path / f"{name}.toml"
        f.write_text(tomli_w.dumps({**raw, "wind": wind}), encoding="utf-8")
        scs[name] = load_scenario(f)
    ref = scs["as_forecast"] if time_s == 0 else scs["forecast"]
    a, b = (plan_drop(sc, sc.settings, 20.0, 45.0, 1200.0, 5.0) for sc in (scs["sonde"], ref))
    assert a.margin_m == pytest.approx(b.margin_m, rel=1e-12)
    np.testing.assert_allclose(a.plan.releases, b.plan.releases, rtol=0, atol=1e-9)
    assert list(a.plan.assignment) == list(b.plan.assignment)
    if time_s == 0:  # the sonde's wind is not the forecast's: the plans differ
        c = plan_drop(scs["forecast"], ref.settings, 20.0, 45.0, 1200.0, 5.0)
        assert np.max(np.abs(np.asarray(c.plan.releases) - np.asarray(a.plan.releases))) > 50.0

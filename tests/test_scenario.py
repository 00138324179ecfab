"""Scenario files (paraswarm.scenario): the built-in paper scenario against Table 1, the
TOML round trip, seeded dispersion, the release check (no two parafoils released within
d_s) and the mass-drop generator's formations (stick, grid, cluster) and landing rings.
(Bad files refused by the command line: test_cli.py.)"""

import csv
import itertools
import math

import numpy as np
import pytest

from paraswarm.scenario import BUILTIN_NAMES, ScenarioError, dumps_scenario, load_scenario, loads_scenario
from paraswarm.scenario.generator import LAYOUTS, generate_mass_drop, landing_points
from paraswarm.scenario.schema import parse_scenario, release_conflicts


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


# ------------------------------------------------------------------ the release check
def _two(offset, d_s=50.0, labels=("", "")):
    a = [-800.0, 0.0, 1500.0]
    b = [a[0] + offset[0], a[1] + offset[1], a[2] + offset[2]]
    return {"landing": {"safety_distance": d_s},
            "parafoil": [{"position": a, **({"label": labels[0]} if labels[0] else {})},
                         {"position": b, **({"label": labels[1]} if labels[1] else {})}]}


@pytest.mark.parametrize("offset", [(30.0, 0.0, 0.0), (0.0, 0.0, 30.0), (18.0, 0.0, 24.0), (0.0, 0.0, 0.0)])
def test_release_within_the_safety_distance_is_refused_naming_the_pair(offset):
    d = math.dist((0, 0, 0), offset)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_two(offset), "two.toml")
    msg = str(err.value)
    assert "two.toml" in msg and "parafoil[2].position" in msg
    assert f"parafoil 1 and 2 are released {d:.1f} m apart, within the safety distance 50 m" in msg
    assert "landing.safety_distance" in msg and "\n" not in msg


@pytest.mark.parametrize("offset", [(60.0, 0.0, 0.0), (0.0, 36.0, 48.0), (50.0, 0.0, 0.0)])
def test_release_at_or_beyond_the_safety_distance_is_accepted(offset):
    assert parse_scenario(_two(offset)).n == 2


def test_release_check_follows_the_safety_distance_and_names_labels():
    assert parse_scenario(_two((30.0, 0.0, 0.0), d_s=25.0)).n == 2
    with pytest.raises(ScenarioError, match=r"parafoil 1 \('lead'\) and 2 \('wing'\) are released 30.0 m"):
        parse_scenario(_two((30.0, 0.0, 0.0), labels=("lead", "wing")))


def test_release_check_names_the_closest_pair_and_counts_the_others():
    # within 50 m: 1-2 (45 m), 2-4 (12 m), 1-4 (46.6 m), 3-5 (40 m)
    pos = [[0.0, 0.0, 1000.0], [0.0, 45.0, 1000.0], [500.0, 0.0, 1000.0], [0.0, 45.0, 1012.0],
           [500.0, 40.0, 1000.0]]
    raw = {"parafoil": [{"position": p} for p in pos]}
    with pytest.raises(ScenarioError, match=r"parafoil 2 and 4 are released 12.0 m apart.*\(4 pairs in all\)"):
        parse_scenario(raw)


def test_release_conflicts_match_every_pair():
    x = np.random.default_rng(7).uniform([-600, -600, 1000], [600, 600, 1400], size=(300, 3))
    got = {(int(i), int(j)) for i, j, _ in release_conflicts(x, 60.0)}
    want = {(i, j) for i, j in itertools.combinations(range(300), 2) if np.linalg.norm(x[i] - x[j]) < 60.0}
    assert got == want and len(want) > 10
    d = release_conflicts(x, 60.0)[:, 2]
    assert np.all(np.diff(d) >= 0)
    assert len(release_conflicts(x[:1], 60.0)) == 0


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_builtin_scenarios_pass_the_release_check(name):
    sc = load_scenario(name)
    assert _min_3d(sc) >= sc.landing.safety_distance


# ---------------------------------------------------------------------- the generator
def _min_3d(sc):
    x = sc.initial_states()[:, :3]
    return _min_distance(x)


def _min_distance(x):
    if len(x) < 2:
        return math.inf
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    return d[np.triu_indices(len(x), 1)].min()


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("n", [1, 2, 12, 24, 61])
def test_each_layout_makes_the_count_asked_released_apart(layout, n):
    sc = generate_mass_drop(n, seed=4, layout=layout, spacing_m=70.0, point_spacing_m=50.0, area_radius_m=600.0)
    assert sc.n == n and len(sc.landing.points) == n
    assert len({p.label for p in sc.parafoils}) == n
    assert _min_3d(sc) >= sc.landing.safety_distance
    if layout != "stick":
        assert _min_distance(sc.initial_states()[:, :2]) >= 70.0 - 1e-9  # horizontally too
    assert sc.name.startswith("massdrop-") and (layout in sc.name) == (layout != "stick")


@pytest.mark.parametrize("layout", ["grid", "cluster"])
@pytest.mark.parametrize("step, levels", [(5.0, 4), (5.0, 1), (2.0, 3), (0.0, 4), (None, 4)])
def test_grid_and_cluster_release_at_nearly_one_height(layout, step, levels):
    sc = generate_mass_drop(20, seed=1, layout=layout, spacing_m=70.0, height_step_m=step, levels=levels,
                            altitude_m=1200.0)
    h = sc.initial_states()[:, 2]
    span = (levels - 1) * (5.0 if step is None else step)  # the default step of grid and cluster is 5 m
    assert np.ptp(h) <= span + 1e-9
    assert abs(np.mean([h.min(), h.max()]) - 1200.0) < 1e-9 or levels == 1
    if levels > 1 and span > 0:
        assert len(np.unique(np.round(h, 6))) == levels


@pytest.mark.parametrize("n", [12, 10, 17])
def test_grid_is_near_square_spacing_apart_and_centred_upwind(n):
    sc = generate_mass_drop(n, seed=0, layout="grid", spacing_m=70.0, release_distance_m=900.0, levels=1)
    x = sc.initial_states()[:, :3]
    cols = math.ceil(math.sqrt(n))
    ys, xs = np.unique(np.round(x[:, 1], 6)), np.unique(np.round(x[:, 0], 6))
    assert len(xs) == math.ceil(n / cols) and len(np.unique(np.round(x[x[:, 0] == x[0, 0], 1], 6))) == cols
    np.testing.assert_allclose(np.diff(xs), 70.0)
    assert np.mean(xs) == pytest.approx(-900.0)
    assert np.all(np.isclose(np.diff(ys) % 35.0, 0.0) | np.isclose(np.diff(ys) % 35.0, 35.0))
    # every parafoil has a neighbour exactly 70 m away, and none is closer
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(n) * 1e9
    np.testing.assert_allclose(d.min(axis=1), 70.0)
    assert np.all(np.abs(x[:, 1]) <= (cols - 1) / 2 * 70.0 + 1e-9)


def test_grid_neighbours_differ_in_height():
    sc = generate_mass_drop(16, layout="grid", spacing_m=70.0, height_step_m=5.0, levels=4)
    x = sc.initial_states()[:, :3]
    d = np.linalg.norm(x[:, None, :2] - x[None, :, :2], axis=2)
    i, j = np.nonzero(np.isclose(d, 70.0))
    assert len(i) and np.all(x[i, 2] != x[j, 2])


def test_cluster_is_seeded_and_sized_for_the_count():
    a, b = (generate_mass_drop(30, seed=s, layout="cluster", spacing_m=60.0, area_radius_m=400.0) for s in (5, 5))
    c = generate_mass_drop(30, seed=6, layout="cluster", spacing_m=60.0, area_radius_m=400.0)
    assert dumps_scenario(a) == dumps_scenario(b)
    assert not np.allclose(a.initial_states()[:, :2], c.initial_states()[:, :2])
    xy = a.initial_states()[:, :2] - [-800.0, 0.0]
    # a disc for the count (packing 0.35): radius (s / 2) (sqrt(n / 0.35) - 1), about 248 m here
    assert np.max(np.hypot(*xy.T)) <= 30.0 * (math.sqrt(30 / 0.35) - 1) * 1.1 ** 3
    assert _min_distance(a.initial_states()[:, :2]) >= 60.0


@pytest.mark.parametrize("kw", [{"n": 24, "seed": 2}, {"n": 7, "seed": 5, "per_stick": 3, "points": "grid"},
                                {"n": 40, "seed": 1, "area_radius_m": 400.0}])
def test_stick_is_the_default_layout(kw):
    assert dumps_scenario(generate_mass_drop(layout="stick", **kw)) == dumps_scenario(generate_mass_drop(**kw))


@pytest.mark.parametrize("n, per_stick", [(24, 8), (20, 16), (5, 16)])
def test_sticks_lie_along_the_track_spacing_apart_each_pass_upwind_and_higher(n, per_stick):
    sc = generate_mass_drop(n, seed=3, per_stick=per_stick, spacing_m=80.0, stick_offset_m=250.0,
                            stick_climb_m=150.0, altitude_m=1500.0, height_step_m=60.0, levels=4)
    x = sc.initial_states()[:, :3]
    for stick in range(math.ceil(n / per_stick)):
        s = x[stick * per_stick:(stick + 1) * per_stick]
        m = len(s)
        np.testing.assert_allclose(s[:, 0], -(800.0 + 250.0 * stick))  # one line across the wind, parallel
        np.testing.assert_allclose(np.diff(s[:, 1]), 80.0)  # along the track (+y), spacing apart, centred
        assert np.mean(s[:, 1]) == pytest.approx(0.0, abs=1e-9)
        lev = np.arange(m) % 4
        np.testing.assert_allclose(s[:, 2], 1500.0 + 150.0 * stick + (lev - 1.5) * 60.0)
    assert [p.label for p in sc.parafoils][:2] == ["stick 1 #1", "stick 1 #2"]


def test_stick_height_step_defaults_to_60_m():
    a = generate_mass_drop(8, seed=1)
    assert dumps_scenario(a) == dumps_scenario(generate_mass_drop(8, seed=1, height_step_m=60.0))
    assert np.ptp(a.initial_states()[:, 2]) == pytest.approx(180.0)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_a_spacing_below_the_safety_distance_names_the_option(layout):
    with pytest.raises(ScenarioError, match=r"--spacing 40 m is below the safety distance 50 m.*--safety-distance"):
        generate_mass_drop(6, layout=layout, spacing_m=40.0)
    assert generate_mass_drop(6, layout=layout, spacing_m=40.0, safety_distance_m=40.0).n == 6


def test_sticks_on_top_of_each_other_are_refused_naming_the_fix():
    with pytest.raises(ScenarioError, match=r"parafoils 1 \(stick 1 #1\) and 5 \(stick 2 #1\) would be released "
                                            r"0.0 m apart.*--stick-offset or --stick-climb"):
        generate_mass_drop(8, per_stick=4, stick_offset_m=0.0, stick_climb_m=0.0)
    assert _min_3d(generate_mass_drop(8, per_stick=4, stick_offset_m=0.0, stick_climb_m=60.0)) >= 50.0


@pytest.mark.parametrize("kw, option", [({"layout": "ring"}, "--layout"), ({"turbulence": "lite"}, "--turbulence"),
                                        ({"levels": 0}, "--levels"), ({"height_step_m": -1.0}, "--height-step"),
                                        ({"points": "grid", "rings": 2}, "--rings"), ({"rings": 9}, "--rings")])
def test_bad_generator_options_name_the_option(kw, option):
    with pytest.raises(ScenarioError, match=option):
        generate_mass_drop(6, **kw)


@pytest.mark.parametrize("n, rings", [(24, 2), (24, 3), (7, 1), (60, 3), (5, 5)])
def test_landing_points_on_a_given_number_of_rings(n, rings):
    pts = np.array(landing_points(n, 80.0, "rings", 1000.0, rings=rings))
    r = np.hypot(*pts.T)
    radii = np.unique(np.round(r, 6))
    assert len(pts) == n and len(radii) == rings
    np.testing.assert_allclose(np.diff(radii), 80.0)
    assert radii[0] >= 80.0 and _min_distance(pts) >= 80.0 - 1e-6


def test_landing_rings_beyond_the_area_name_the_fix():
    with pytest.raises(ScenarioError, match="--rings or raise --area-radius"):
        landing_points(60, 80.0, "rings", 300.0, rings=1)


@pytest.mark.parametrize("kw", [
    {"n": 12, "layout": "grid", "spacing_m": 70.0, "height_step_m": 5.0, "points": "grid"},
    {"n": 24, "per_stick": 8, "rings": 2},
    {"n": 30, "layout": "cluster", "spacing_m": 60.0, "wind_speed": 5.0, "turbulence": "moderate",
     "safety_distance_m": 40.0},
])
def test_generated_scenarios_round_trip_through_toml(kw):
    sc = generate_mass_drop(seed=3, **kw)
    back = loads_scenario(dumps_scenario(sc))
    for f in ("name", "seed", "wind", "landing", "vehicle", "rates", "parafoils"):
        assert getattr(back, f) == getattr(sc, f)

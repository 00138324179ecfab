"""The command line (paraswarm.cli): bad scenario files refused at the boundary with
one line, and the simulate, wind, trim, scenario and run commands."""

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.scenario import ScenarioError, load_scenario, loads_scenario, scenario_toml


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
    ("turbulence field", lambda t: _mutate(t, 'turbulence = "light"', 'turbulence = "light"\nturbulence_field = "one"'),
     r"wind.turbulence_field'?: expected one of per-vehicle, shared"),
    ("bad vector", lambda t: _mutate(t, "position = [-264.0, -818.96, 1201.99]", "position = [-264.0, 1201.99]"),
     r"parafoil\[1\].position"),
    ("point outside area", lambda t: _mutate(t, "[landing.points]\ncircle_radius = 100.0\nstart_deg = 0.0",
                                             "points = [[0, 0], [400, 0], [1, 1], [2, 2], [3, 3], [4, 4]]"),
     r"landing.points\[2\]"),
    ("fault kind", lambda t: t + '\n[[fault]]\nkind = "stuck"\nparafoil = 2\nt_start_s = 4.0\n', r"fault\[1\].kind"),
    ("fault id", lambda t: t + '\n[[fault]]\nkind = "agent-off"\nparafoil = 7\nt_start_s = 4.0\n',
     r"fault\[1\].parafoil'?: expected a parafoil id in 1..6"),
    ("fault time", lambda t: t + '\n[[fault]]\nkind = "agent-off"\nparafoil = 2\nt_start_s = -1.0\n',
     r"fault\[1\].t_start_s"),
    ("fault parameter", lambda t: t + '\n[[fault]]\nkind = "controls-stuck"\nparafoil = 2\nt_start_s = 4.0\n'
                                    'delta_l = 0.5\n', r"fault\[1\].delta_r'?: is required"),
    ("released within d_s", lambda t: _mutate(t, "safety_distance = 50.0", "safety_distance = 80.0"),
     (r"parafoil\[\d\].position'?: parafoil \d \('parafoil \d'\) and \d \('parafoil \d'\) are released [\d.]+ m "
      r"apart, within the safety distance 80 m.*lower landing.safety_distance")),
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


def test_scenario_command_prints_loadable_toml():
    res = CliRunner().invoke(main, ["scenario", "paper"])
    assert res.exit_code == 0
    assert loads_scenario(res.output).n == 6


GENERATE = [
    # the examples: 12 parafoils in a grid about 70 m apart at nearly one height, landing on a grid
    # of points; 24 in three parallel sticks of eight, landing on two rings; and a cluster
    ["--n", "12", "--layout", "grid", "--spacing", "70", "--height-step", "5", "--points", "grid"],
    ["--n", "24", "--per-stick", "8", "--rings", "2"],
    ["--n", "20", "--layout", "cluster", "--spacing", "60", "--safety-distance", "45", "--wind", "5",
     "--turbulence", "moderate", "--levels", "2", "--seed", "3"],
]


@pytest.mark.parametrize("args", GENERATE, ids=["grid", "sticks", "cluster"])
def test_scenario_generate_writes_a_file_the_commands_load(tmp_path, args):
    path = tmp_path / "drop.toml"
    res = CliRunner().invoke(main, ["scenario", "generate", *args, "--out", str(path)])
    assert res.exit_code == 0, res.output + res.stderr
    sc = load_scenario(path)
    n = int(args[1])
    assert sc.n == n and f"wrote {path} ({n} parafoils)" in res.stderr
    x = sc.initial_states()[:, :3]
    d = np.linalg.norm(x[:, None] - x[None], axis=2)[np.triu_indices(n, 1)]
    assert d.min() >= sc.landing.safety_distance
    res = CliRunner().invoke(main, ["settings", str(path), "--no-docs"])  # the commands load it
    assert res.exit_code == 0, res.output + res.stderr
    if "grid" in args:
        assert np.ptp(x[:, 2]) <= 15.0 and np.ptp(np.diff(np.unique(np.round(x[:, 0], 6)))) < 1e-6
    if "--per-stick" in args:
        assert len(np.unique(np.round(x[:, 0], 6))) == 3  # three parallel sticks
        assert len(np.unique(np.round(np.hypot(*sc.landing.points_array().T), 6))) == 2  # two rings
    if "cluster" in args:
        assert (sc.wind.speed, sc.wind.turbulence, sc.landing.safety_distance) == (5.0, "moderate", 45.0)


@pytest.mark.parametrize("args, named", [
    (["--layout", "ring"], r"--layout must be one of stick, grid, cluster; got 'ring'"),
    (["--turbulence", "lite"], r"--turbulence .*did you mean 'light'"),
    (["--spacing", "30"], r"--spacing 30 m is below the safety distance 50 m"),
    (["--per-stick", "2", "--stick-offset", "0", "--stick-climb", "0"], r"--stick-offset or --stick-climb"),
], ids=["layout", "turbulence", "spacing", "sticks"])
def test_scenario_generate_bad_options_exit_2_with_one_line(tmp_path, args, named):
    res = CliRunner().invoke(main, ["scenario", "generate", "--n", "6", *args, "--out", str(tmp_path / "d.toml")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and re.search(named, lines[0]), res.stderr
    assert "Traceback" not in res.output and not (tmp_path / "d.toml").exists()


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    res = CliRunner().invoke(main, ["simulate", "paper", "--out", str(out), "--brake", "0.6"])
    assert res.exit_code == 0, res.output + res.stderr
    return out


@pytest.mark.slow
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


def test_run_flies_the_comparisons_by_default_only_for_a_built_in_scenario(tmp_path):
    from paraswarm.cli import compares_by_default

    f = tmp_path / "drop.toml"
    f.write_text("name = 'x'\n")
    assert compares_by_default("paper") is True
    assert compares_by_default(str(f)) is False
    (tmp_path / "paper").write_text("")  # a file named like the built-in is a file
    assert compares_by_default(str(tmp_path / "paper")) is False


@pytest.mark.slow
def test_run_only_flies_one_parafoil_and_writes_the_summary(tmp_path):
    from click.testing import CliRunner

    from paraswarm.cli import main

    res = CliRunner().invoke(main, ["run", "paper", "--out", str(tmp_path), "--only", "4", "--seed", "2",
                                    "--no-compare", "--no-verify-pricing", "--no-nmpc-separation",
                                    "--no-wind-observer"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())
    from paraswarm.settings import Settings

    # the whole effective tree: the defaults with the options' short forms, nothing else
    assert Settings.from_dict(s["settings"]) == Settings().replace(
        run={"neighbour_radius_m": 0.0, "verify_pricing": False}, nmpc={"wind_observer_s": 0.0})
    assert s["only"] == 4
    for key in ("touchdown", "landing_error_m", "max_landing_error_m"):
        assert key in s
    assert set(s["timing_s"]) >= {"nmpc_median", "nmpc_max", "correction_max", "guidance_max"}
    assert s["flown"] == [4] and len(s["touchdown"]) == 1
    td = np.array(s["touchdown"][0])
    point = np.array(s["landing_points"][s["assignment"][3]])
    assert np.hypot(*(td - point)) == pytest.approx(s["landing_error_m"][0])
    assert s["corrections"]["4"] and s["complete"] is True
    rows = np.loadtxt(tmp_path / "trajectories.csv", delimiter=",", skiprows=1)
    assert rows[-1, 4] == pytest.approx(0.0, abs=1e-6) and np.all(rows[:, 1] == 4)
    res = CliRunner().invoke(main, ["run", "paper", "--out", str(tmp_path), "--only", "7"])
    assert res.exit_code == 2 and "--only 7" in res.output

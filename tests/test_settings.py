"""The settings tree (paraswarm.settings): documentation, the TOML/JSON round trip, the
boundary's validation, and the three places settings come from."""

import dataclasses
import json
import math
import tomllib
import typing

import click
import pytest
from click.testing import CliRunner

from paraswarm.cli import main
from paraswarm.scenario import ScenarioError, load_scenario, loads_scenario
from paraswarm.scenario.io import dumps_scenario
from paraswarm.settings import (SECTIONS, CorrectionSettings, GuidanceSettings, NMPCSettings, PhaseSchedule,
                                RunSettings, Settings, SettingsError, parse_assignment)

FIELDS = [(section, f) for section, cls in SECTIONS.items() for f in dataclasses.fields(cls)
          if not f.metadata.get("derived")]

#: Unit a field's name implies, by suffix.
SUFFIX_UNITS = {"_m": "m", "_s": "s", "_mps2": "m/s^2"}


@pytest.mark.parametrize("section, f", FIELDS, ids=[f"{s}.{f.name}" for s, f in FIELDS])
def test_every_setting_has_a_one_line_doc_and_its_unit(section, f):
    doc = f.metadata.get("doc", "")
    assert doc and "\n" not in doc and len(doc) <= 160, f"{section}.{f.name}: {doc!r}"
    for suffix, unit in SUFFIX_UNITS.items():
        if f.name.endswith(suffix):
            assert f.metadata.get("unit") == unit, f"{section}.{f.name} is in {unit}"
    assert f.name in SECTIONS[section].__doc__  # the numpydoc Attributes section built from the metadata


def test_every_section_is_in_the_tree_and_documented():
    tree_fields = {f.name: f for f in dataclasses.fields(Settings)}
    assert list(tree_fields) == list(SECTIONS)
    for name, cls in SECTIONS.items():
        assert typing.get_type_hints(Settings)[name] is cls
        assert cls.__doc__.split("Attributes")[0].strip()


def _non_default(cls, f):
    """A valid value of field ``f`` other than its default."""
    v = getattr(cls(), f.name)
    if f.metadata.get("choices"):
        return next(c for c in f.metadata["choices"] if c != v)
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return v + 1
    if isinstance(v, tuple):
        return (v[0] + 10.0, v[0] + 500.0)
    if isinstance(v, str):  # a free string (run.address)
        return "127.0.0.1:6379"
    if f.name in ("gain", "range_reserve"):
        return 0.3
    return v * 1.5 + 1.0 if math.isfinite(v) else 2.0


def test_toml_and_json_round_trips_give_the_same_tree():
    changed = {f"{s}.{f.name}": _non_default(SECTIONS[s], f) for s, f in FIELDS}
    tree = Settings().merged(changed, "test")
    for s, f in FIELDS:
        assert getattr(getattr(tree, s), f.name) == pytest.approx(changed[f"{s}.{f.name}"])
    assert Settings.from_dict(tomllib.loads(tree.to_toml()), "toml") == tree
    assert Settings.from_dict(json.loads(json.dumps(tree.to_dict())), "json") == tree
    # a summary writes infinities as JSON null (paraswarm.jsonutil.clean_json); they read back as infinities
    from paraswarm.jsonutil import clean_json

    wide = Settings().replace(correction={"lambda_bound": math.inf})
    assert Settings.from_dict(json.loads(json.dumps(clean_json(wide.to_dict()))), "json") == wide
    assert Settings.from_dict(tomllib.loads(Settings().to_toml(docs=False)), "toml") == Settings()


@pytest.mark.parametrize("values, message", [
    ({"nmpc.q_landng": 3.0}, "unknown setting 'nmpc.q_landng' (did you mean 'nmpc.q_landing'?)"),
    ({"nmcp": {"horizon": 3}}, "unknown setting 'nmcp.horizon' (did you mean 'nmpc.horizon'?)"),
    ({"guidance": 3}, "unknown setting 'guidance'"),
    ({"replan.d_s": 40.0}, "unknown setting 'replan.d_s'"),  # the scenario's, not a setting
    ({"nmpc.horizon": 2.5}, "setting 'nmpc.horizon': expected an integer, got 2.5"),
    ({"nmpc.horizon": True}, "setting 'nmpc.horizon': expected an integer"),
    ({"run.replanning": "no"}, "setting 'run.replanning': expected true or false"),
    ({"landing.beta": "ten"}, "setting 'landing.beta': expected a number in 1/m"),
    ({"landing.beta": float("nan")}, "setting 'landing.beta': expected a number"),
    ({"landing.beta": float("inf")}, "setting 'landing.beta': expected a finite number in 1/m"),
    ({"landing.beta": None}, "setting 'landing.beta': expected a number in 1/m, got None"),
    ({"run.method": "centralised"}, "expected one of sequential, centralized, centralized-aligned, got "
                                    "'centralised' (did you mean 'centralized'?)"),
    ({"run.turbulence_band_m": [1.0]}, "expected a list of 2 numbers in m"),
    ({"landing.elements": 1}, "landing.elements must be at least 2, got 1"),
    ({"phases.terminal_m": -1.0}, "phases.terminal_m must be >= 0"),
    ({"replan.relevance_radius_m": 60.0}, "relevance_radius_m (60.0 m) must exceed"),
])
def test_bad_values_are_refused_naming_source_and_key(values, message):
    with pytest.raises(SettingsError) as err:
        Settings().merged(values, "my.toml")
    assert str(err.value).startswith("my.toml: ") and message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("text, key, value", [
    ("nmpc.q_landing=40", "nmpc.q_landing", 40), ("run.replanning=false", "run.replanning", False),
    ("correction.lambda_bound=inf", "correction.lambda_bound", math.inf),
    ("run.turbulence_band_m=[0, 150]", "run.turbulence_band_m", [0, 150]),
    ("landing.avoidance_form=ball", "landing.avoidance_form", "ball"),
    (' landing.avoidance_form = "ball" ', "landing.avoidance_form", "ball"),
])
def test_parse_assignment(text, key, value):
    assert parse_assignment(text) == (key, value)


@pytest.mark.parametrize("text", ["nmpc.q_landing", "q_landing=3", "=3"])
def test_parse_assignment_rejects_malformed(text):
    with pytest.raises(SettingsError, match="expected SECTION.FIELD=VALUE"):
        parse_assignment(text)


def test_unbounded_fields_take_infinity_and_json_null():
    tree = Settings().merged({"phases.observer_ceiling_m": None, "correction.lambda_bound": math.inf}, "x")
    assert tree.phases.observer_ceiling_m == math.inf and tree.correction.lambda_bound == math.inf


def test_integers_are_taken_for_floats_and_the_later_value_wins():
    tree = Settings().with_assignments(["nmpc.q_landing=40", "nmpc.q_landing=50", "phases.terminal_m=250"])
    assert tree.nmpc.q_landing == 50.0 and isinstance(tree.nmpc.q_landing, float)
    assert tree.phases.terminal_m == 250.0 and tree.nmpc.horizon == Settings().nmpc.horizon


# ------------------------------------------------------------------ the scenario file
def _scenario_text(extra: str) -> str:
    return dumps_scenario(load_scenario("paper")) + "\n" + extra


def test_a_scenario_carries_its_settings_and_writes_them_back():
    sc = loads_scenario(_scenario_text("[settings.nmpc]\nq_landing = 40\n[settings.sim]\ndt = 0.025\n"), "s.toml")
    assert sc.settings.nmpc.q_landing == 40.0 and sc.settings.sim.dt == 0.025
    assert sc.settings.replan == Settings().replan
    back = loads_scenario(dumps_scenario(sc), "back.toml")
    assert back.settings == sc.settings


@pytest.mark.parametrize("extra, message", [
    ("[settings.nmpc]\nq_landng = 40\n", "s.toml: unknown field 'settings.nmpc.q_landng' (did you mean "
                                         "'nmpc.q_landing'?)"),
    ("[settings.run]\nreplanning = 1\n", "s.toml: field 'settings.run.replanning': expected true or false"),
    ("[settings.sim]\nwind_dt = 2.0\ndt = 0.05\n", "field 'settings.sim.wind_dt': must not exceed the control "
                                                   "period (1.0 s)"),
    ("[simulation]\ndt = 0.05\n", "field 'simulation': the truth simulator's integration is set in [settings.sim]"),
])
def test_scenario_settings_are_validated_naming_the_file_and_key(extra, message):
    with pytest.raises(ScenarioError) as err:
        loads_scenario(_scenario_text(extra), "s.toml")
    assert message in str(err.value)


# ------------------------------------------------------------------ the command line
def test_settings_command_prints_the_tree_with_docs():
    res = CliRunner().invoke(main, ["settings"])
    assert res.exit_code == 0
    assert Settings.from_dict(tomllib.loads(res.output)) == Settings()
    assert "# time constant of the wind observer's filter" in res.output


def test_scenario_then_settings_from_then_set(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(_scenario_text("[settings.nmpc]\nq_landing = 40\nq_cross = 2\n"))
    run = CliRunner()
    out = run.invoke(main, ["settings", str(path), "--no-docs"])
    assert tomllib.loads(out.output)["nmpc"]["q_landing"] == 40.0
    out = run.invoke(main, ["settings", str(path), "--no-docs", "--set", "nmpc.q_landing=50"])
    tree = Settings.from_dict(tomllib.loads(out.output))
    assert tree.nmpc.q_landing == 50.0 and tree.nmpc.q_cross == 2.0
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"seed": 3, "settings": Settings().replace(phases={"terminal_m": 220.0}).to_dict()}))
    out = run.invoke(main, ["settings", str(path), "--no-docs", "--settings-from", str(summary),
                            "--set", "nmpc.q_psi=90"])
    tree = Settings.from_dict(tomllib.loads(out.output))
    assert tree.phases.terminal_m == 220.0 and tree.nmpc.q_psi == 90.0
    assert tree.nmpc.q_landing == Settings().nmpc.q_landing  # the summary's tree replaces the scenario's


@pytest.mark.parametrize("args, message", [
    (["settings", "--set", "nmpc.q_landng=3"], "--set: unknown setting 'nmpc.q_landng' (did you mean "
                                                "'nmpc.q_landing'?)"),
    (["run", "--set", "landing.elements=1"], "--set: setting: landing.elements must be at least 2"),
    (["run", "--set", "sim.wind_dt=2", "--set", "sim.dt=0.1"], "sim.wind_dt (2.0 s) must not exceed the control"),
    (["plan", "--out", "x", "--set", "replan.order=sideways"], "setting 'replan.order': expected one of"),
    (["simulate", "--out", "x", "--set", "sim.dt=-1"], "sim.dt must be a positive number of seconds"),
    (["run", "--settings-from", "missing.json"], "--settings-from missing.json: cannot read the file"),
])
def test_bad_settings_on_the_command_line_exit_2_with_one_line(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


def test_settings_from_a_file_without_settings_exits_2(tmp_path):
    bad = tmp_path / "summary.json"
    bad.write_text('{"seed": 1}')
    res = CliRunner().invoke(main, ["settings", "--settings-from", str(bad)])
    assert res.exit_code == 2 and "no 'settings' table" in res.stderr


def _commands(group, prefix=""):
    for name, cmd in group.commands.items():
        yield f"{prefix}{name}", cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, f"{prefix}{name} ")


@pytest.mark.parametrize("name, cmd", list(_commands(main)), ids=[n for n, _ in _commands(main)])
def test_every_command_and_option_has_help(name, cmd):
    assert (cmd.help or "").strip(), name
    for p in cmd.params:
        if isinstance(p, click.Option) and p.name not in ("help", "version"):
            assert (p.help or "").strip(), f"{name} {p.opts[0]} has no help"


@pytest.mark.parametrize("cls, kw, msg", [
    (RunSettings, {"method": "telepathy"}, "method must be one of"),
    (RunSettings, {"jobs": -2}, "jobs must be >= 0"),
    (RunSettings, {"neighbour_radius_m": -1.0}, "RunSettings.neighbour_radius_m"),
    (RunSettings, {"proximity_cooldown_s": -1.0}, "RunSettings.proximity_cooldown_s"),
    (RunSettings, {"proximity_start_s": -1.0}, "RunSettings.proximity_start_s"),
    (RunSettings, {"proximity_distance_m": -1.0}, "RunSettings.proximity_distance_m"),
    (RunSettings, {"turbulence_band_m": (100.0, 50.0)}, "RunSettings.turbulence_band_m"),
    (RunSettings, {"proximity_rule": "hunch"}, "RunSettings.proximity_rule"),
    (RunSettings, {"proximity_floor_m": -1.0}, "proximity_floor_m must be >= 0"),
    (RunSettings, {"proximity_plan_margin_m": float("nan")}, "proximity_plan_margin_m must be >= 0"),
    (GuidanceSettings, {"range_reserve": 1.0}, "GuidanceSettings.range_reserve"),
    (GuidanceSettings, {"range_reserve": -0.1}, "GuidanceSettings.range_reserve"),
    (NMPCSettings, {"separation_margin_m": -5.0}, "NMPCSettings.separation_margin_m"),
    (PhaseSchedule, {"planning_wind_ceiling_m": -1.0}, "PhaseSchedule.planning_wind_ceiling_m"),
    (PhaseSchedule, {"replan_floor_m": float("nan")}, "PhaseSchedule.replan_floor_m"),
    (CorrectionSettings, {"gain": 0.0}, "CorrectionSettings.gain"),
    (CorrectionSettings, {"gain": 1.5}, "CorrectionSettings.gain"),
])
def test_run_settings_reject_bad_values(cls, kw, msg):
    with pytest.raises(ValueError, match=msg):
        cls(**kw)

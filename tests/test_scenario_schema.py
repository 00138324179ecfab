"""The scenario schema's declared fields (paraswarm.scenario.schema, .declared): every
field declared with a doc and a unit, documented in docs/scenario.md and the module
docstring, validated by its declaration (bounds, choices, types), and every shipped
scenario read to its file's values with the declared defaults filled in."""

import dataclasses
import importlib.util
import math
import re
import tomllib
from pathlib import Path

import pytest

from paraswarm.fields import absent_value, bounds_text, has_absent, within
from paraswarm.scenario import ScenarioError, dumps_scenario, load_scenario, loads_scenario
from paraswarm.scenario import schema
from paraswarm.scenario.builtin import builtin_raw
from paraswarm.scenario.declared import file_fields
from paraswarm.scenario.schema import TABLES, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
FIELDS = [(table, key, f) for table, cls in TABLES.items() for key, f in file_fields(cls).items()]
IDS = [f"{t or 'top'}.{k}" for t, k, _ in FIELDS]


def _generator():
    spec = importlib.util.spec_from_file_location("gen_cli_docs", ROOT / "scripts" / "gen_cli_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("table, key, f", FIELDS, ids=IDS)
def test_every_scenario_field_has_a_one_line_doc_and_a_declared_unit(table, key, f):
    doc = f.metadata.get("doc", "")
    assert doc and "\n" not in doc and len(doc) <= 240, doc
    assert f.metadata.get("unit") is not None, f"{table}.{key}: no unit declared (\"\" for unitless)"
    for suffix, unit in (("_m", "m"), ("_s", "s"), ("_deg", "deg"), ("_hz", "Hz"), ("_mps", "m/s")):
        if key.endswith(suffix):
            assert f.metadata["unit"].startswith(unit), f"{table}.{key} is in {unit}"  # deg, deg/s


def _doc_block(text, marker):
    start = text.index(f"<!-- fields: {marker} ")
    return text[start:text.index("<!-- /fields -->", start)]


@pytest.mark.parametrize("table, key, f", FIELDS, ids=IDS)
def test_every_scenario_field_is_in_docs_scenario_md_and_the_module_docstring(table, key, f):
    if table == "" and key not in ("name", "seed"):
        assert f"[{key}]" in (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")  # a table's own section
        return
    block = _doc_block((ROOT / "docs" / "scenario.md").read_text(encoding="utf-8"), table or "top")
    assert f"| `{key}` |" in block and f.metadata["doc"] in block
    assert f"``{key}``" in schema.__doc__ and f.metadata["doc"] in schema.__doc__


def test_docs_scenario_md_tables_are_current():
    text = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")
    assert _generator().render_scenario(text) == text, "docs/scenario.md is stale: run python scripts/gen_cli_docs.py"
    assert text.count("<!-- fields: ") == len(TABLES)


# ------------------------------------------------------------------ declared checks
def _raw_with(table, key, value):
    """The paper's scenario table with ``table.key`` set to ``value``."""
    raw = builtin_raw("paper")
    if table == "landing.points":
        raw["landing"]["points"] = {"circle_radius": 100.0, key: value} if key != "circle_radius" else {key: value}
    elif table == "wind.forecast_error":
        raw["wind"]["forecast_error"] = {key: value}
    elif table == "wind.sonde":
        raw["wind"]["sonde"] = {key: value}
    elif table == "parafoil":
        raw["parafoil"][0][key] = value
    elif table:
        raw.setdefault(table, {})[key] = value
        if key in ("shear_exponent", "reference_height_m"):  # the power law's own fields
            raw["wind"]["profile"] = "power"
    else:
        raw[key] = value
    return raw


BOUNDED = [(t, k, f) for t, k, f in FIELDS if bounds_text(f) and not f.metadata.get("custom")]


@pytest.mark.parametrize("table, key, f", BOUNDED, ids=[f"{t or 'top'}.{k}" for t, k, _ in BOUNDED])
def test_a_value_outside_the_declared_bounds_is_refused_naming_field_and_bounds(table, key, f):
    md = f.metadata
    path = f"{table + '.' if table else ''}{key}".replace("parafoil.", "parafoil[1].")
    for edge in (md["ge"], md["gt"], md["le"], md["lt"]):
        if edge is None:
            continue
        for value in (edge - 1, edge, edge + 1, edge - 0.5, edge + 0.5):
            if isinstance(absent_value(f) if has_absent(f) else 0.0, int) and value != int(value):
                continue
            if within(value, f):
                continue
            with pytest.raises(ScenarioError) as err:
                parse_scenario(_raw_with(table, key, value), "b.toml")
            msg = str(err.value)
            assert msg.startswith(f"b.toml: field '{path}': expected ") and "\n" not in msg
            assert bounds_text(f) in msg or "positive" in msg or "non-negative" in msg, msg


CHOICES = [(t, k, f) for t, k, f in FIELDS if f.metadata.get("choices")]


@pytest.mark.parametrize("table, key, f", CHOICES, ids=[f"{t}.{k}" for t, k, _ in CHOICES])
def test_a_choice_is_checked_against_the_declared_choices(table, key, f):
    choices = f.metadata["choices"]
    with pytest.raises(ScenarioError, match=rf"field '{table}.{key}': expected one of {', '.join(choices)}; "
                                            rf"got '{choices[-1]}x' \(did you mean '{choices[-1]}'\?\)"):
        parse_scenario(_raw_with(table, key, choices[-1] + "x"), "c.toml")


@pytest.mark.parametrize("table, key, f", [x for x in FIELDS if not x[2].metadata.get("custom")],
                         ids=[i for i, x in zip(IDS, FIELDS) if not x[2].metadata.get("custom")])
def test_a_wrong_type_is_refused_naming_the_field(table, key, f):
    path = f"{table + '.' if table else ''}{key}".replace("parafoil.", "parafoil[1].")
    value = "this" if has_absent(f) and dataclasses.is_dataclass(absent_value(f)) else {"not": "this"}
    with pytest.raises(ScenarioError, match=rf"^w.toml: field '{re.escape(path)}': expected "):
        parse_scenario(_raw_with(table, key, value), "w.toml")


# ------------------------------------------------------------------ shipped scenarios
def _shipped():
    files = sorted({p for pattern in ("campaigns/days/*.toml", "campaigns/drops/*.toml") for p in ROOT.glob(pattern)})
    return ["paper", *files]


def _same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


@pytest.mark.parametrize("name", _shipped(), ids=lambda p: getattr(p, "name", p))
def test_a_shipped_scenario_reads_to_its_files_values_with_the_declared_defaults(name):
    raw = builtin_raw(name) if name == "paper" else tomllib.loads(Path(name).read_text(encoding="utf-8"))
    sc = load_scenario(name)
    back = tomllib.loads(dumps_scenario(sc))
    for table in ("wind", "landing", "vehicle", "rates", "navigation"):
        if table == "wind" and raw.get("wind", {}).get("profile") == "file":
            continue  # a file's rows, held as a table: tests/test_wind_files.py
        cls = TABLES[table]
        for key, f in file_fields(cls).items():
            value = getattr(getattr(sc, table), f.name)
            if key in raw.get(table, {}):
                assert _same(back[table][key], raw[table][key]), (table, key)
            elif has_absent(f) and key != "heading_deg":
                want = absent_value(f)
                if dataclasses.is_dataclass(want):
                    assert value == want
                else:
                    assert _same(value, want), (table, key)
    for p, q in zip(sc.parafoils, raw["parafoil"]):
        for key, f in file_fields(TABLES["parafoil"]).items():
            if key == "position" and isinstance(q.get(key), dict):  # on the map: tests/test_geodetic.py
                assert p.position_geodetic == q[key]
                continue
            assert _same(getattr(p, key), q[key] if key in q else absent_value(f)), key
    assert sc.name == raw.get("name", absent_value(file_fields(TABLES[""])["name"]))
    again = loads_scenario(dumps_scenario(sc), "again.toml")
    assert dumps_scenario(again) == dumps_scenario(sc)
    for f in ("name", "seed", "wind", "landing", "vehicle", "rates", "parafoils", "faults", "navigation", "settings"):
        assert getattr(again, f) == getattr(sc, f), f


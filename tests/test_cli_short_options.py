"""The short options of paraswarm plan and run (paraswarm.cli.SHORT_OPTIONS): each one
gives the settings tree its --set gives, is typed and bounded as its setting is declared
(declared bounds agreeing with the section's own checks), and says in its help which
setting it stands for."""

import dataclasses

import click
import pytest
from click.testing import CliRunner

from paraswarm.cli import SHORT_OPTIONS, main
from paraswarm.fields import field_doc, meta
from paraswarm.settings import SECTIONS, Settings

#: (command, the short option's arguments, the assignment it stands for)
CASES = [
    ("plan", ["--elements", "12"], "landing.elements=12"),
    ("plan", ["--degree", "4"], "landing.degree=4"),
    ("plan", ["--beta", "20"], "landing.beta=20.0"),
    ("plan", ["--method", "centralized"], "run.method=centralized"),
    ("plan", ["--method", "none"], "run.replanning=false"),
    ("plan", ["--order", "random"], "replan.order=random"),
    ("plan", ["--max-passes", "2"], "replan.max_passes=2"),
    ("plan", ["--seed", "7"], "replan.seed=7"),
    ("plan", ["--centralized-max-time", "30"], "run.centralized_max_time_s=30.0"),
    ("plan", ["--verify-sensitivity"], "run.verify_pricing=true"),
    ("run", ["--no-correction"], "correction.enabled=false"),
    ("run", ["--no-replan"], "run.replanning=false"),
    ("run", ["--no-nmpc-separation"], "run.neighbour_radius_m=0.0"),
    ("run", ["--no-wind-observer"], "nmpc.wind_observer_s=0.0"),
    ("run", ["--method", "centralized-aligned"], "run.method=centralized-aligned"),
    ("run", ["--proximity-rule", "distance"], "run.proximity_rule=distance"),
    ("run", ["--compare-centralized"], "run.compare_centralized=true"),
    ("run", ["--centralized-max-time", "30"], "run.centralized_max_time_s=30.0"),
    ("run", ["--jobs", "2"], "run.jobs=2"),
    ("run", ["--address", "127.0.0.1:6379"], 'run.address="127.0.0.1:6379"'),
    ("run", ["--no-verify-pricing"], "run.verify_pricing=false"),
]


class _Flown(Exception):
    pass


def _tree(monkeypatch, tmp_path, command, args):
    """The settings tree ``paraswarm COMMAND paper ARGS`` would fly (the flight stopped)."""
    import paraswarm.loop.coordinated as coordinated

    seen = {}

    def stop(sc, *a, **k):
        seen["tree"] = next(x for x in (*a, *k.values()) if isinstance(x, Settings))
        raise _Flown

    monkeypatch.setattr(coordinated, "plan_initial" if command == "plan" else "fly", stop)
    res = CliRunner().invoke(main, [command, "paper", *args, "--out", str(tmp_path / "o")])
    assert isinstance(res.exception, _Flown), res.output
    return seen["tree"]


@pytest.mark.parametrize("command, args, assignment", CASES, ids=[" ".join([c, *a]) for c, a, _ in CASES])
def test_a_short_option_gives_the_tree_its_set_gives(monkeypatch, tmp_path, command, args, assignment):
    short = _tree(monkeypatch, tmp_path, command, args)
    assert short == _tree(monkeypatch, tmp_path, command, ["--set", assignment])
    assert short != _tree(monkeypatch, tmp_path, command, [])


def test_every_short_option_is_exercised():
    options = {(c, a[0] if a[0] != "--no-verify-pricing" else "--verify-pricing") for c, a, _ in CASES}
    for command in ("plan", "run"):
        for p in main.commands[command].params:
            if p.name in SHORT_OPTIONS:
                assert (command, p.opts[0]) in options, (command, p.opts[0])


def _field(key):
    section, _, name = key.partition(".")
    return SECTIONS[section], {f.name: f for f in dataclasses.fields(SECTIONS[section])}[name]


@pytest.mark.parametrize("name", list(SHORT_OPTIONS))
def test_a_short_option_names_its_setting_and_the_settings_doc(name):
    s = SHORT_OPTIONS[name]
    cls, f = _field(s.key)
    params = [p for c in ("plan", "run") for p in main.commands[c].params if p.name == name]
    assert params, name
    for p in params:
        assert f"--set {s.key}=" in p.help and field_doc(cls, f.name) in p.help
        if isinstance(p.type, click.Choice):
            assert set(p.type.choices) == {str(c) for c in (*meta(f)["choices"], *s.extra)}
            assert p.type.choices[0] == f.default  # the default first


BOUNDED = [(s, f.name, f) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)
           if any(meta(f)[b] is not None for b in ("ge", "gt", "le", "lt"))]


@pytest.mark.parametrize("section, name, f", BOUNDED, ids=[f"{s}.{n}" for s, n, _ in BOUNDED])
def test_declared_bounds_agree_with_the_sections_own_checks(section, name, f):
    cls = SECTIONS[section]
    md = meta(f)
    step = 1 if isinstance(f.default, int) else 1e-9
    for bound, closed, outward in (("ge", True, -step), ("gt", False, -step), ("le", True, step), ("lt", False, step)):
        edge = md[bound]
        if edge is None:
            continue
        if closed:
            cls(**{name: edge})  # the bound itself is allowed
        else:
            with pytest.raises(ValueError):
                cls(**{name: edge})
        with pytest.raises(ValueError):
            cls(**{name: edge + outward})
        cls(**{name: edge - outward})  # just inside


def _limited(name):
    md = meta(_field(SHORT_OPTIONS[name].key)[1])
    return md["ge"] is not None or md["gt"] is not None or bool(md["choices"])


@pytest.mark.parametrize("name", [n for n, s in SHORT_OPTIONS.items() if s.value is None and not s.switch
                                  and _limited(n)])
def test_a_value_outside_the_declared_bounds_exits_2_naming_the_option(tmp_path, name):
    s = SHORT_OPTIONS[name]
    md = meta(_field(s.key)[1])
    bad = md["ge"] - 1 if md["ge"] is not None else md["gt"] if md["gt"] is not None else "bogus"
    command = "plan" if any(p.name == name for p in main.commands["plan"].params) else "run"
    res = CliRunner().invoke(main, [command, "paper", s.option, str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and s.option in res.output, res.output
    assert not (tmp_path / "o").exists()

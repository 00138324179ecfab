"""Campaign specification: which scenarios, seeds and setting variants to fly.

A campaign file is TOML::

    name = "paper-100"
    scenarios = ["paper", "drops/stick-10.toml"]   # built-in names or paths (relative to the file)
    seeds = { first = 1, count = 100 }              # or a list: seeds = [1, 5, 9]
    only = 3                                         # optional: fly one parafoil (as run --only)

    [[variant]]
    name = "proposed"                                # the scenario's settings

    [[variant]]
    name = "no-replan"
    set = { "run.replanning" = false }               # dotted SECTION.FIELD keys, as --set

    [[variant]]
    name = "stuck-3"
    faults = [{ kind = "controls-stuck", parafoil = 3, t_start_s = 40.0, delta_l = 0.8, delta_r = 0.1 }]
                                                     # [[fault]] tables added to each scenario's own

    [[variant]]
    name = "shared-air"
    wind = { turbulence_field = "shared" }           # [wind] fields replaced in each scenario
    navigation = { position_std_m = 2.0 }            # and [navigation] fields

One run is a (scenario, variant, seed): the flight ``paraswarm run SCENARIO --seed N
--set ... --no-compare --no-verify-pricing`` makes. :func:`parse_campaign` validates the
whole file at the boundary and raises :class:`CampaignError` with one line naming the
file, the key and the fix.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..provenance import source_hash
from ..scenario import Scenario, ScenarioError, load_scenario
from ..scenario.schema import parse_scenario
from ..scenario.faults import FaultError, parse_faults
from ..scenario.io import dumps_scenario
from ..settings import Settings, SettingsError

__all__ = ["CampaignError", "CampaignSpec", "RunSpec", "Variant", "load_campaign", "parse_campaign"]

_TOP = ("name", "scenarios", "seeds", "only", "variant")
_VARIANT = ("name", "set", "faults", "wind", "navigation")
_TABLE_KEYS = ("wind", "navigation")  # scenario tables a variant replaces fields of
_SEEDS = ("first", "count")


class CampaignError(ValueError):
    """A campaign file that cannot be used; the message is one line naming file and key."""


@dataclass(frozen=True)
class Variant:
    """One set of setting changes, applied over each scenario's own settings.

    Attributes
    ----------
    name : str
    set : dict
        ``{"SECTION.FIELD": value}``, validated.
    faults : tuple of dict
        ``[[fault]]`` tables (:mod:`~paraswarm.scenario.faults`) added to each scenario's
        own faults, validated against each scenario.
    wind, navigation : dict
        ``[wind]`` and ``[navigation]`` fields that replace each scenario's own, validated
        against each scenario.
    """

    name: str
    set: dict = field(default_factory=dict)
    faults: tuple = ()
    wind: dict = field(default_factory=dict)
    navigation: dict = field(default_factory=dict)

    def scenario(self, sc: Scenario, source: str = "<memory>") -> Scenario:
        """``sc`` with this variant's scenario fields and faults applied (validated)."""
        for key in _TABLE_KEYS:
            changes = getattr(self, key)
            if changes:
                raw = tomllib.loads(dumps_scenario(sc))
                raw[key] = {**raw.get(key, {}), **changes}
                sc = parse_scenario(raw, f"{source}: variant '{self.name}'.{key}")
        if self.faults:
            sc = dataclasses.replace(sc, faults=sc.faults + parse_faults(list(self.faults), sc.n))
        return sc


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: everything a worker needs to fly it (picklable).

    Attributes
    ----------
    scenario : str
        The scenario's name as the campaign lists it.
    scenario_toml : str
        The scenario's content (:func:`~paraswarm.scenario.io.dumps_scenario`).
    variant : str
    settings : dict
        The effective settings tree (:meth:`Settings.to_dict`).
    seed : int
    only : int or None
        The one parafoil flown (1-based), or every one.
    code : str
        The program that flies it: :func:`~paraswarm.provenance.source_hash` of the
        package (default: the installed one).
    """

    scenario: str
    scenario_toml: str
    variant: str
    settings: dict
    seed: int
    only: int | None = None
    code: str = field(default_factory=source_hash)

    @property
    def run_id(self) -> str:
        """A hash of the scenario's content, the settings, the seed, ``only`` and the
        package's source (``code``): the same id is the same flight by the same program."""
        key = json.dumps({"scenario": self.scenario_toml, "settings": self.settings, "seed": self.seed,
                          "only": self.only, "code": self.code}, sort_keys=True, default=str)
        return hashlib.sha256(key.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign.

    Attributes
    ----------
    name : str
    scenarios : tuple of (str, Scenario)
        Each scenario as listed, loaded.
    seeds : tuple of int
    variants : tuple of Variant
        In file order; the first is the baseline of the paired comparisons.
    only : int or None
    source : str
    """

    name: str
    scenarios: tuple
    seeds: tuple
    variants: tuple
    only: int | None = None
    source: str = "<memory>"

    def runs(self) -> list[RunSpec]:
        """Every run, by scenario, then variant, then seed."""
        out = []
        for label, sc in self.scenarios:
            plain = dumps_scenario(sc)
            for v in self.variants:
                tree = sc.settings.merged(v.set, self.source) if v.set else sc.settings
                d = tree.to_dict()
                changed = v.faults or v.wind or v.navigation
                text = dumps_scenario(v.scenario(sc, self.source)) if changed else plain
                for seed in self.seeds:
                    out.append(RunSpec(scenario=label, scenario_toml=text, variant=v.name, settings=d,
                                       seed=int(seed), only=self.only))
        return out


def _fail(source: str, key: str, msg: str) -> CampaignError:
    return CampaignError(f"{source}: field '{key}': {msg}")


def _unknown(table: dict, allowed: tuple, prefix: str, source: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean '{prefix}{close[0]}'?)" if close else f"; allowed: {', '.join(allowed)}"
            raise CampaignError(f"{source}: unknown field '{prefix}{key}'{hint}")


def parse_campaign(raw: dict, source: str = "<memory>", base: Path | None = None) -> CampaignSpec:
    """Validate a campaign table (as read from TOML).

    Parameters
    ----------
    raw : dict
    source : str
        The file's name, for the messages.
    base : Path, optional
        The folder scenario paths are relative to (the campaign file's).

    Raises
    ------
    CampaignError
        On the first problem, naming ``source``, the key and what is expected.
    """
    if not isinstance(raw, dict):
        raise CampaignError(f"{source}: expected a TOML table at top level")
    _unknown(raw, _TOP, "", source)
    name = raw.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _fail(source, "name", f"expected a non-empty string (the campaign's name), got {name!r}")
    names = raw.get("scenarios")
    if not isinstance(names, list) or not names or not all(isinstance(s, str) for s in names):
        raise _fail(source, "scenarios", f"expected a list of built-in names or scenario files, got {names!r}")
    scenarios = []
    for k, label in enumerate(names):
        path = (base / label) if base is not None and not Path(label).is_absolute() else Path(label)
        target = str(path) if path.is_file() else label
        try:
            sc: Scenario = load_scenario(target)
        except ScenarioError as exc:
            raise _fail(source, f"scenarios[{k + 1}]", str(exc)) from None
        scenarios.append((label, sc))
    if len({label for label, _ in scenarios}) != len(scenarios):
        raise _fail(source, "scenarios", "a scenario is listed twice")
    seeds = _seeds(raw.get("seeds"), source)
    only = raw.get("only")
    if only is not None:
        if isinstance(only, bool) or not isinstance(only, int) or only < 1:
            raise _fail(source, "only", f"expected a parafoil number (1-based), got {only!r}")
        for label, sc in scenarios:
            if only > sc.n:
                raise _fail(source, "only", f"scenario {label!r} has parafoils 1..{sc.n}, got {only}")
    variants = _variants(raw.get("variant"), source)
    for v in variants:  # every variant's settings against every scenario's (the same keys; ranges may differ)
        for label, sc in scenarios:
            try:
                tree = sc.settings.merged(v.set, f"{source}: variant '{v.name}'") if v.set else sc.settings
                sc.check_settings(tree)
            except (SettingsError, ValueError) as exc:
                raise CampaignError(f"{exc} (scenario {label!r})") from None
            try:
                parse_faults(list(v.faults), sc.n, f"variant '{v.name}'.faults")
            except FaultError as exc:
                raise CampaignError(f"{source}: {exc} (scenario {label!r})") from None
            try:
                v.scenario(sc, source)
            except ScenarioError as exc:
                raise CampaignError(f"{exc} (scenario {label!r})") from None
    return CampaignSpec(name=name, scenarios=tuple(scenarios), seeds=tuple(seeds), variants=tuple(variants),
                        only=only, source=source)


def _seeds(spec, source: str) -> list[int]:
    if isinstance(spec, dict):
        _unknown(spec, _SEEDS, "seeds.", source)
        first, count = spec.get("first", 1), spec.get("count")
        for key, v in (("first", first), ("count", count)):
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "first" else 1):
                what = "a seed >= 0" if key == "first" else "a number of seeds >= 1"
                raise _fail(source, f"seeds.{key}", f"expected {what}, got {v!r}")
        return list(range(first, first + count))
    if isinstance(spec, list) and spec and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                               for s in spec):
        if len(set(spec)) != len(spec):
            raise _fail(source, "seeds", "a seed is listed twice")
        return list(spec)
    raise _fail(source, "seeds", f"expected {{ first = 1, count = 100 }} or a list of seeds >= 0, got {spec!r}")


def _variants(spec, source: str) -> list[Variant]:
    if spec is None:
        return [Variant("default")]
    if not isinstance(spec, list) or not spec or not all(isinstance(v, dict) for v in spec):
        raise _fail(source, "variant", "expected [[variant]] tables, each with a name and an optional set")
    out = []
    for k, v in enumerate(spec):
        _unknown(v, _VARIANT, f"variant[{k + 1}].", source)
        name = v.get("name")
        if not isinstance(name, str) or not name.strip():
            raise _fail(source, f"variant[{k + 1}].name", f"expected a non-empty string, got {name!r}")
        changes = v.get("set", {})
        if not isinstance(changes, dict):
            raise _fail(source, f"variant[{k + 1}].set", 'expected a table of "SECTION.FIELD" = value')
        try:
            Settings().merged(changes, f"{source}: variant '{name}'")
        except SettingsError as exc:
            raise CampaignError(str(exc)) from None
        faults = v.get("faults", [])
        if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
            raise _fail(source, f"variant[{k + 1}].faults", "expected a list of fault tables "
                        '[{ kind = "agent-off", parafoil = 3, t_start_s = 40.0 }, ...]')
        tables = {}
        for key, example in (("wind", '{ turbulence_field = "shared" }'), ("navigation", "{ position_std_m = 2.0 }")):
            tables[key] = v.get(key, {})
            if not isinstance(tables[key], dict):
                raise _fail(source, f"variant[{k + 1}].{key}", f"expected a table of [{key}] fields, e.g. {example}")
        out.append(Variant(name=name, set=dict(changes), faults=tuple(dict(f) for f in faults), **tables))
    if len({v.name for v in out}) != len(out):
        raise _fail(source, "variant", "two variants have the same name")
    return out


def load_campaign(path: "str | Path") -> CampaignSpec:
    """Read and validate a campaign file (scenario paths relative to it).

    Raises
    ------
    CampaignError
        Unreadable file, TOML syntax error or invalid content.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"{p}: cannot read the campaign file: {exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{p}: TOML syntax error: {exc}") from None
    return parse_campaign(raw, str(p), p.parent)

"""Scenarios: typed, validated descriptions of a mass drop (TOML files and built-ins)."""

from .builtin import BUILTIN_NAMES
from .io import dumps_scenario, load_scenario, loads_scenario, scenario_toml
from .schema import (
    LandingSpec,
    ParafoilSpec,
    RatesSpec,
    Scenario,
    ScenarioError,
    VehicleSpec,
    WindSpec,
    parse_scenario,
)

__all__ = [
    "BUILTIN_NAMES",
    "LandingSpec",
    "ParafoilSpec",
    "RatesSpec",
    "Scenario",
    "ScenarioError",
    "VehicleSpec",
    "WindSpec",
    "dumps_scenario",
    "load_scenario",
    "loads_scenario",
    "parse_scenario",
    "scenario_toml",
]

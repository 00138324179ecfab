"""Reading and writing scenario files (TOML)."""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path

import tomli_w

from .builtin import BUILTIN_NAMES, builtin_raw
from .faults import fault_table
from .retargets import retarget_table
from .schema import Scenario, ScenarioError, parse_scenario

__all__ = ["load_scenario", "loads_scenario", "dumps_scenario", "scenario_toml"]


def loads_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate TOML text; errors name ``source`` and the line or field."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: TOML syntax error: {exc}") from None
    return parse_scenario(raw, source)


def load_scenario(name_or_path: "str | Path") -> Scenario:
    """A built-in scenario by name, or a scenario file by path.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, TOML syntax error or invalid content.
    """
    s = str(name_or_path)
    p = Path(s)
    if p.is_file():
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{s}: cannot read the scenario file: {exc}") from None
        return loads_scenario(text, s)
    if s in BUILTIN_NAMES:
        return parse_scenario(builtin_raw(s), f"<built-in {s}>")
    if p.exists():
        raise ScenarioError(f"{s}: is not a file; give a scenario TOML file or a built-in name")
    raise ScenarioError(
        f"{s}: no such scenario file and no built-in scenario of that name (built-ins: {', '.join(BUILTIN_NAMES)})"
    )


def _profile_fields(wind) -> dict:
    """The ``[wind]`` profile fields that differ from the paper's constant wind along +x."""
    out = {}
    if wind.profile != "constant":
        out["profile"] = wind.profile
    if wind.direction_deg != 0.0:
        out["direction_deg"] = wind.direction_deg
    if wind.profile == "power":
        out.update(shear_exponent=wind.shear_exponent, reference_height_m=wind.reference_height_m)
    if wind.profile == "table":
        out["table"] = [list(r) for r in wind.table]
    return out


def _sonde_fields(wind) -> dict:
    """``[wind.sonde]`` with its profile as a table (the file read), when there is one."""
    sd = wind.sonde
    if not sd.given:
        return {}
    return {"sonde": {"table": [list(r) for r in sd.table], "time_s": sd.time_s, "speed_std": sd.speed_std,
                      "direction_std_deg": sd.direction_std_deg, "layer_m": sd.layer_m}}


def dumps_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text (its fields as written, defaults filled in).

    A scenario on the map keeps its geodetic form: the ``[origin]`` table, landing points
    and release positions given as ``{ lat, lon, ... }`` written as given, so the text
    reads back to the same positions.
    """
    sc = scenario
    raw = {
        "name": sc.name,
        "seed": sc.seed,
        **({"origin": dataclasses.asdict(sc.origin)} if sc.origin is not None else {}),
        "wind": {**({"speed": sc.wind.speed} if sc.wind.profile != "table" else {}), "turbulence": sc.wind.turbulence,
                 **({"turbulence_field": sc.wind.turbulence_field}
                    if sc.wind.turbulence_field != "per-vehicle" else {}),
                 **({"forecast_error": dataclasses.asdict(sc.wind.forecast_error)}
                    if not sc.wind.forecast_error.zero else {}),
                 **_profile_fields(sc.wind), **_sonde_fields(sc.wind)},
        "landing": {
            "center": list(sc.landing.center),
            "area_radius": sc.landing.area_radius,
            "safety_distance": sc.landing.safety_distance,
            "altitude": sc.landing.altitude,
            "heading_deg": sc.landing.heading_deg,
            "points": sc.landing.points_spec,
            **({"alternates": sc.landing.alternates_spec} if sc.landing.alternates_spec else {}),
        },
        "vehicle": {"aero_dispersion": sc.vehicle.aero_dispersion, "trim_brake": sc.vehicle.trim_brake,
                    "turn_fraction": sc.vehicle.turn_fraction,
                    **({"opening_s": sc.vehicle.opening_s} if sc.vehicle.opening_s else {})},
        "rates": {"guidance_hz": sc.rates.guidance_hz, "control_hz": sc.rates.control_hz},
        **({"settings": sc.settings_raw} if sc.settings_raw else {}),
        "parafoil": [
            {
                **({"label": p.label} if p.label else {}),
                "position": dict(p.position_geodetic) if p.position_geodetic is not None else list(p.position),
                "attitude_deg": list(p.attitude_deg),
                "velocity_body": list(p.velocity_body),
                "rates_deg": list(p.rates_deg),
                **({"release_s": p.release_s} if p.release_s else {}),
            }
            for p in sc.parafoils
        ],
        **({"navigation": dataclasses.asdict(sc.navigation)} if not sc.navigation.exact else {}),
        **({"fault": fault_table(sc.faults)} if sc.faults else {}),
        **({"retarget": retarget_table(sc.retargets)} if sc.retargets else {}),
    }
    header = (
        f"# paraswarm scenario '{sc.name}'. Units: m, m/s, deg, Hz, s. Ground frame: origin at the\n"
        "# landing-area centre, x along the known constant wind, h = altitude (up).\n"
    )
    if sc.origin is not None:
        header += "# On the map: x east, y north, h above [origin]'s ground (WGS-84 lat/lon).\n"
    return header + _inline_arrays(tomli_w.dumps(raw))


_ARRAY = re.compile(r"\[\n((?:[ ]+[^\[\]\n{}]+,\n)+)[ ]*\]")
_ARRAY_OF_ARRAYS = re.compile(r"\[\n((?:[ ]+\[[^\[\]\n{}]*\],\n)+)\]")


def _inline_arrays(text: str) -> str:
    """Put tomli-w's one-element-per-line arrays of scalars, and arrays of those, on one
    line (readability)."""
    def join(m):
        return "[" + ", ".join(e.strip().rstrip(",") for e in m.group(1).splitlines()) + "]"
    return _ARRAY_OF_ARRAYS.sub(join, _ARRAY.sub(join, text))


def scenario_toml(name: str) -> str:
    """A built-in scenario as TOML text (for ``paraswarm scenario NAME``)."""
    return dumps_scenario(load_scenario(name))

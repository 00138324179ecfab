"""Scenario: the typed description of one mass drop, validated at the boundary.

A scenario file is TOML; :func:`parse_scenario` turns its table into a
:class:`Scenario` or raises :class:`ScenarioError` with one line naming the file, the
field and what is expected. Inside the package only the typed, validated values are
used (plain floats and tuples, SI units, angles in the ``_deg`` fields converted once).

Fields (units in brackets; defaults are the seed paper's setup):

``name``, ``seed``
``[wind]`` ``speed`` [m/s, along +x], ``turbulence`` (none | light | moderate | severe),
``turbulence_field`` (per-vehicle, the seed's: every vehicle its own realisation | shared:
one frozen field every vehicle flies through, beyond the paper)
``profile`` (constant | power | table; beyond the paper: the forecast's wind by height,
:mod:`paraswarm.wind.profile`), ``direction_deg`` [deg, the direction the wind blows
toward, from +x], ``shear_exponent`` and ``reference_height_m`` [m] (power: ``speed`` is the
wind at the reference height), ``table`` (rows [height m, speed m/s, direction deg])
``[wind.forecast_error]`` ``speed_std`` [m/s], ``direction_std_deg`` [deg], ``layer_m`` [m]:
the truth's mean wind departs from the known one by errors that vary with height, drawn
per drop from the seed (beyond the paper; :mod:`paraswarm.wind.forecast`)
``[landing]`` ``center`` [[x, y] m], ``area_radius`` (d_f) [m], ``safety_distance``
(d_s) [m], ``altitude`` (z_f) [m], ``heading_deg`` (psi_f, default into the forecast's wind at
the ground: 180 for the paper's wind along +x),
``points``: a list of [x, y] [m, ground frame] or ``{ circle_radius = R, start_deg = 0,
count = N }`` for ``count`` (default: one per parafoil) evenly spaced points on a circle
about the centre
``[vehicle]`` ``aero_dispersion`` (3-sigma fraction of every aerodynamic coefficient),
``trim_brake`` (operating symmetric deflection of the planning model), ``turn_fraction``
(share of the largest steady turn rate the planner may use)
``[rates]`` ``guidance_hz``, ``control_hz``
``[settings.SECTION]`` values of the settings tree (:mod:`paraswarm.settings`) for this
scenario, e.g. ``[settings.sim]`` ``dt`` [s], ``wind_dt`` [s], ``max_time`` [s]
``[[parafoil]]`` ``position`` [[x, y, h] m], ``attitude_deg`` ([phi, theta, psi]),
``velocity_body`` ([u, v, w] m/s), ``rates_deg`` ([p, q, r] deg/s), optional ``label``;
no two release positions closer than d_s (3-D distance), or the scenario would start
in conflict (the message names the closest pair)
``[navigation]`` what the agents measure (beyond the paper; default exact):
``position_std_m`` [m], ``velocity_std_mps`` [m/s], ``attitude_std_deg`` [deg] (white
Gaussian per measurement and axis, seeded), ``latency_s`` [s, a multiple of
``settings.sim.wind_dt``]
``[[fault]]`` injected faults (beyond the paper; :mod:`.faults`): ``kind``, ``parafoil``
(1-based), ``t_start_s`` [s], ``duration_s`` [s, default inf] and the kind's parameters
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..models.params import ParafoilParams
from ..settings import Settings, SettingsError, SimSettings
from ..wind.dryden import Intensity
from ..wind.field import TURBULENCE_FIELDS
from ..wind.forecast import ForecastError
from ..wind.profile import PROFILES, WindProfile
from .faults import FaultError, FaultSpec, parse_faults

__all__ = [
    "ScenarioError",
    "Scenario",
    "WindSpec",
    "LandingSpec",
    "VehicleSpec",
    "RatesSpec",
    "ParafoilSpec",
    "parse_scenario",
    "release_conflicts",
    "MAX_BODY_SPEED",
    "MIN_BODY_SPEED",
]

#: Flight-envelope bounds on the initial body speed |(u, v, w)|, m/s.
MIN_BODY_SPEED = 5.0
MAX_BODY_SPEED = 40.0


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message is one line naming file and field."""


@dataclass(frozen=True)
class WindSpec:
    """The forecast's mean wind (by default constant along +x, m/s), the turbulence
    level and field, and the forecast's error."""

    speed: float = 3.0
    turbulence: str = "light"
    turbulence_field: str = "per-vehicle"
    forecast_error: ForecastError = ForecastError()
    profile: str = "constant"
    direction_deg: float = 0.0
    shear_exponent: float = 0.14
    reference_height_m: float = 10.0
    table: tuple = ()

    @property
    def forecast(self) -> WindProfile:
        """The forecast's wind by height (what the guidance knows)."""
        return WindProfile(kind=self.profile, speed=self.speed, direction_deg=self.direction_deg,
                           shear_exponent=self.shear_exponent, reference_height_m=self.reference_height_m,
                           table=self.table)


@dataclass(frozen=True)
class LandingSpec:
    """The landing area, its points and the safety requirement.

    Attributes
    ----------
    center : tuple of float
        Area centre (x_f, y_f), m.
    area_radius : float
        d_f, m.
    safety_distance : float
        d_s, m.
    altitude : float
        Landing altitude z_f, m.
    heading_deg : float
        Terminal heading psi_f, deg (180 = into the wind).
    points : tuple of (float, float)
        Landing points theta^k in ground coordinates, m.
    points_spec : Any
        The points field as written (list or circle table), for writing back.
    """

    center: tuple[float, float] = (0.0, 0.0)
    area_radius: float = 300.0
    safety_distance: float = 50.0
    altitude: float = 0.0
    heading_deg: float = 180.0
    points: tuple[tuple[float, float], ...] = ()
    points_spec: Any = None

    @property
    def heading(self) -> float:
        """Terminal heading psi_f, rad."""
        return math.radians(self.heading_deg)

    def points_array(self) -> np.ndarray:
        """Landing points as an (M, 2) array, m."""
        return np.array(self.points, dtype=float).reshape(-1, 2)


@dataclass(frozen=True)
class VehicleSpec:
    """Vehicle-level settings: dispersion of the aerodynamics and the planning trim."""

    aero_dispersion: float = 0.05
    trim_brake: float = 0.25
    turn_fraction: float = 0.8


@dataclass(frozen=True)
class RatesSpec:
    """Guidance and control update rates, Hz."""

    guidance_hz: float = 0.1
    control_hz: float = 1.0


@dataclass(frozen=True)
class ParafoilSpec:
    """Initial condition of one parafoil (the seed's Table 1 row)."""

    position: tuple[float, float, float]
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_body: tuple[float, float, float] = (15.65, 0.0, 8.27)
    rates_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    label: str = ""

    def state(self) -> np.ndarray:
        """The 12-state initial condition (SI, rad)."""
        return np.array(
            [*self.position, *np.radians(self.attitude_deg), *self.velocity_body, *np.radians(self.rates_deg)],
            dtype=float,
        )


@dataclass(frozen=True)
class NavigationSpec:
    """What the agents measure of their vehicle's state (``[navigation]``; beyond the
    paper, whose agents know their state exactly). The truth simulator is unchanged.

    Attributes
    ----------
    position_std_m : float
        Standard deviation of each position component's error, m.
    velocity_std_mps : float
        Of each velocity component's, m/s.
    attitude_std_deg : float
        Of each Euler angle's, deg.
    latency_s : float
        Age of a measurement when it is used, s.
    """

    position_std_m: float = 0.0
    velocity_std_mps: float = 0.0
    attitude_std_deg: float = 0.0
    latency_s: float = 0.0

    @property
    def exact(self) -> bool:
        """The agents know their state exactly (the paper's)."""
        return not (self.position_std_m or self.velocity_std_mps or self.attitude_std_deg or self.latency_s)

    def latency_steps(self, wind_dt: float) -> int:
        """``latency_s`` in samples of the simulator's log (period ``wind_dt``, s).

        Raises
        ------
        ValueError
            ``latency_s`` is not a multiple of ``wind_dt``.
        """
        lag = self.latency_s / wind_dt
        if abs(lag - round(lag)) > 1e-6:
            raise ValueError(f"navigation.latency_s ({self.latency_s} s) must be a multiple of sim.wind_dt "
                             f"({wind_dt} s); change either")
        return int(round(lag))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Use :meth:`vehicle_params`, :meth:`initial_states` and :meth:`wind_field` to build
    the simulated world; all draws are reproducible from :attr:`seed`.
    """

    name: str
    seed: int
    wind: WindSpec
    landing: LandingSpec
    vehicle: VehicleSpec
    rates: RatesSpec
    parafoils: tuple[ParafoilSpec, ...]
    settings: Settings = field(default_factory=Settings)
    settings_raw: dict = field(default_factory=dict, compare=False, repr=False)
    source: str = "<memory>"
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    faults: tuple[FaultSpec, ...] = ()
    navigation: NavigationSpec = NavigationSpec()

    @property
    def n(self) -> int:
        """Number of parafoils."""
        return len(self.parafoils)

    def initial_states(self) -> np.ndarray:
        """(N, 12) initial states."""
        return np.array([p.state() for p in self.parafoils])

    def vehicle_params(self, seed: int | None = None) -> list[ParafoilParams]:
        """Each parafoil's dispersed parameters (stream ``(seed, 1, i)`` for vehicle i)."""
        s = self.seed if seed is None else int(seed)
        nominal = ParafoilParams()
        return [
            nominal.dispersed(np.random.default_rng(np.random.SeedSequence([s, 1, i])), self.vehicle.aero_dispersion)
            for i in range(self.n)
        ]

    def wind_field(self, seed: int | None = None):
        """The wind: constant along +x plus Dryden turbulence (per parafoil or shared)."""
        from ..wind.field import WindField

        s = self.seed if seed is None else int(seed)
        return WindField(self.wind.speed, self.wind.turbulence, self.n, seed=s, field=self.wind.turbulence_field,
                         forecast_error=self.wind.forecast_error, profile=self.wind.forecast)

    def sim_config(self, sim: SimSettings | None = None):
        """The truth simulator's configuration: the integration settings ``sim``
        (default: this scenario's ``settings.sim``) with the landing altitude.

        Raises
        ------
        ValueError
            ``sim.wind_dt`` longer than the scenario's control period, or not a divisor
            of ``navigation.latency_s``.
        """
        from ..sim.simulator import SimConfig

        sim = sim or self.settings.sim
        period = 1.0 / self.rates.control_hz
        if sim.wind_dt > period + 1e-12:
            raise ValueError(f"sim.wind_dt ({sim.wind_dt} s) must not exceed the control period of scenario "
                             f"{self.name!r} ({period} s)")
        self.navigation.latency_steps(sim.wind_dt)
        return SimConfig(dt=sim.dt, wind_dt=sim.wind_dt, landing_altitude=self.landing.altitude,
                         max_time=sim.max_time)


# ---------------------------------------------------------------------------- parsing
_TOP = {"name", "seed", "wind", "landing", "vehicle", "rates", "settings", "parafoil", "fault", "navigation"}
_TABLES = {
    "wind": {"speed", "turbulence", "turbulence_field", "forecast_error", "profile", "direction_deg",
             "shear_exponent", "reference_height_m", "table"},
    "landing": {"center", "area_radius", "safety_distance", "altitude", "heading_deg", "points"},
    "vehicle": {"aero_dispersion", "trim_brake", "turn_fraction"},
    "rates": {"guidance_hz", "control_hz"},
    "navigation": {"position_std_m", "velocity_std_mps", "attitude_std_deg", "latency_s"},
}
_PARAFOIL_KEYS = {"position", "attitude_deg", "velocity_body", "rates_deg", "label"}
_CIRCLE_KEYS = {"circle_radius", "start_deg", "count"}
_FORECAST_KEYS = {"speed_std", "direction_std_deg", "layer_m"}


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: field '{path}': {msg}")

    def unknown(self, table: dict, allowed: set[str], prefix: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f" (did you mean '{prefix}{close[0]}'?)" if close else f"; allowed: {', '.join(sorted(allowed))}"
                raise ScenarioError(f"{self.source}: unknown field '{prefix}{key}'{hint}")

    def number(self, table: dict, key: str, path: str, default=None, *, positive=False, nonneg=False,
               integer=False, unit: str = "") -> float:
        if key not in table:
            if default is None:
                raise self.fail(path, f"is required ({'an integer' if integer else 'a number'}{unit})")
            return default
        v = table[key]
        what = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise self.fail(path, f"expected {what}{unit}, got {type(v).__name__} {v!r}")
        if not math.isfinite(v):
            raise self.fail(path, f"expected a finite number{unit}, got {v!r}")
        if positive and not v > 0:
            raise self.fail(path, f"expected a positive number{unit}, got {v!r}")
        if nonneg and v < 0:
            raise self.fail(path, f"expected a non-negative number{unit}, got {v!r}")
        return int(v) if integer else float(v)

    def vector(self, table: dict, key: str, path: str, n: int, default=None, unit: str = "") -> tuple:
        if key not in table:
            if default is None:
                raise self.fail(path, f"is required (a list of {n} numbers{unit})")
            return tuple(default)
        v = table[key]
        if not isinstance(v, list) or len(v) != n:
            raise self.fail(path, f"expected a list of {n} numbers{unit}, got {v!r}")
        out = []
        for i, e in enumerate(v):
            if isinstance(e, bool) or not isinstance(e, (int, float)):
                raise self.fail(f"{path}[{i}]", f"expected a number{unit}, got {type(e).__name__} {e!r}")
            if not math.isfinite(e):
                raise self.fail(f"{path}[{i}]", f"expected a finite number{unit}, got {e!r}")
            out.append(float(e))
        return tuple(out)

    def table(self, raw: dict, key: str) -> dict:
        t = raw.get(key, {})
        if not isinstance(t, dict):
            raise ScenarioError(f"{self.source}: field '{key}': expected a table [{key}], got {type(t).__name__}")
        self.unknown(t, _TABLES[key], f"{key}.")
        return t


def parse_scenario(raw: dict, source: str = "<memory>") -> Scenario:
    """Validate a scenario table (as read from TOML) and build a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        On the first problem found, with a one-line message naming ``source``, the
        field and what is expected.
    """
    c = _Ctx(source)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a TOML table at top level")
    if "simulation" in raw:
        raise ScenarioError(f"{source}: field 'simulation': the truth simulator's integration is set in "
                            "[settings.sim] (dt, wind_dt, max_time); rename the table")
    c.unknown(raw, _TOP, "")

    name = raw.get("name", "scenario")
    if not isinstance(name, str) or not name.strip():
        raise c.fail("name", f"expected a non-empty string, got {name!r}")
    seed = c.number(raw, "seed", "seed", 0, integer=True, nonneg=True)

    tw = c.table(raw, "wind")
    speed = c.number(tw, "speed", "wind.speed", 3.0, nonneg=True, unit=" (m/s along +x)")
    turb = tw.get("turbulence", "light")
    if not isinstance(turb, str):
        raise c.fail("wind.turbulence", f"expected one of none, light, moderate, severe; got {turb!r}")
    try:
        turb = Intensity.parse(turb).value
    except ValueError:
        close = difflib.get_close_matches(turb.lower(), [i.value for i in Intensity], n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise c.fail("wind.turbulence", f"expected one of none, light, moderate, severe; got {turb!r}{hint}") from None
    field = tw.get("turbulence_field", "per-vehicle")
    if field not in TURBULENCE_FIELDS:
        raise c.fail("wind.turbulence_field", f"expected one of {', '.join(TURBULENCE_FIELDS)}; got {field!r}")
    fe = tw.get("forecast_error", {})
    if not isinstance(fe, dict):
        raise c.fail("wind.forecast_error", "expected a table { speed_std = 1.5, direction_std_deg = 20.0, "
                     "layer_m = 300.0 }")
    c.unknown(fe, _FORECAST_KEYS, "wind.forecast_error.")
    error = ForecastError(
        speed_std=c.number(fe, "speed_std", "wind.forecast_error.speed_std", 0.0, nonneg=True, unit=" (m/s)"),
        direction_std_deg=c.number(fe, "direction_std_deg", "wind.forecast_error.direction_std_deg", 0.0,
                                   nonneg=True, unit=" (deg)"),
        layer_m=c.number(fe, "layer_m", "wind.forecast_error.layer_m", 300.0, positive=True, unit=" (m)"))
    kind = tw.get("profile", "constant")
    if kind not in PROFILES:
        raise c.fail("wind.profile", f"expected one of {', '.join(PROFILES)}; got {kind!r}")
    for key in ("shear_exponent", "reference_height_m"):
        if key in tw and kind != "power":
            raise c.fail(f"wind.{key}", f"is used with profile = \"power\" only (profile is {kind!r}); remove it")
    direction = c.number(tw, "direction_deg", "wind.direction_deg", 0.0, unit=" (deg from +x)")
    shear = c.number(tw, "shear_exponent", "wind.shear_exponent", 0.14, nonneg=True)
    ref_h = c.number(tw, "reference_height_m", "wind.reference_height_m", 10.0, positive=True, unit=" (m)")
    rows = ()
    if kind == "table":
        table = tw.get("table")
        if not isinstance(table, list) or not table:
            raise c.fail("wind.table", "is required with profile = \"table\": rows [height m, speed m/s, "
                         "direction deg], e.g. [[0.0, 2.0, 0.0], [1500.0, 8.0, 30.0]]")
        for i, row in enumerate(table):
            if not isinstance(row, list) or len(row) != 3 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row):
                raise c.fail(f"wind.table[{i}]", f"expected [height m, speed m/s, direction deg], got {row!r}")
            if row[1] < 0 or row[0] < 0:
                raise c.fail(f"wind.table[{i}]", f"height and speed must be >= 0, got {row!r}")
            if i and row[0] <= table[i - 1][0]:
                raise c.fail(f"wind.table[{i}]", f"heights must increase, got {row[0]!r} after {table[i - 1][0]!r}")
        rows = tuple(tuple(float(v) for v in row) for row in table)
        if "direction_deg" in tw:
            raise c.fail("wind.direction_deg", "the table's rows give the directions with profile = \"table\"; "
                         "remove direction_deg")
        if "speed" in tw:
            raise c.fail("wind.speed", "the table's rows give the speeds with profile = \"table\"; remove speed")
        speed = rows[0][1]  # the table's wind at its lowest row stands for the scenario's speed
    elif "table" in tw:
        raise c.fail("wind.table", f"is used with profile = \"table\" only (profile is {kind!r})")
    wind = WindSpec(speed=speed, turbulence=turb, turbulence_field=field, forecast_error=error, profile=kind,
                    direction_deg=direction, shear_exponent=shear, reference_height_m=ref_h, table=rows)

    tv = c.table(raw, "vehicle")
    disp = c.number(tv, "aero_dispersion", "vehicle.aero_dispersion", 0.05, nonneg=True,
                    unit=" (3-sigma fraction, e.g. 0.05)")
    if disp >= 1:
        raise c.fail("vehicle.aero_dispersion", f"expected a 3-sigma fraction below 1 (0.05 = 5 %), got {disp!r}")
    brake = c.number(tv, "trim_brake", "vehicle.trim_brake", 0.25, nonneg=True, unit=" (symmetric deflection)")
    if brake >= 1:
        raise c.fail("vehicle.trim_brake", f"expected a symmetric deflection in [0, 1), got {brake!r}")
    frac = c.number(tv, "turn_fraction", "vehicle.turn_fraction", 0.8, positive=True, unit=" (fraction in (0, 1])")
    if frac > 1:
        raise c.fail("vehicle.turn_fraction", f"expected a fraction in (0, 1] of the largest turn rate, got {frac!r}")
    vehicle = VehicleSpec(aero_dispersion=disp, trim_brake=brake, turn_fraction=frac)

    tr = c.table(raw, "rates")
    g_hz = c.number(tr, "guidance_hz", "rates.guidance_hz", 0.1, positive=True, unit=" (Hz)")
    c_hz = c.number(tr, "control_hz", "rates.control_hz", 1.0, positive=True, unit=" (Hz)")
    if c_hz < g_hz:
        raise c.fail("rates.control_hz", f"must be at least guidance_hz ({g_hz} Hz), got {c_hz}")
    ratio = c_hz / g_hz
    if abs(ratio - round(ratio)) > 1e-9:
        raise c.fail("rates.control_hz", f"must be a whole multiple of guidance_hz ({g_hz} Hz), got {c_hz}")
    rates = RatesSpec(guidance_hz=g_hz, control_hz=c_hz)

    settings_raw = raw.get("settings", {})
    if not isinstance(settings_raw, dict):
        raise ScenarioError(f"{source}: field 'settings': expected tables [settings.SECTION], got "
                            f"{type(settings_raw).__name__}")
    try:
        settings = Settings().merged(settings_raw, source)
    except SettingsError as exc:
        raise ScenarioError(str(exc).replace("setting '", "field 'settings.")) from None
    if settings.sim.wind_dt > 1.0 / c_hz:
        raise c.fail("settings.sim.wind_dt", f"must not exceed the control period ({1.0 / c_hz} s), "
                     f"got {settings.sim.wind_dt}")

    # Parafoils.
    plist = raw.get("parafoil")
    if plist is None or (isinstance(plist, list) and len(plist) == 0):
        raise ScenarioError(f"{source}: field 'parafoil': no parafoil given; add at least one [[parafoil]] table")
    if not isinstance(plist, list) or not all(isinstance(p, dict) for p in plist):
        raise c.fail("parafoil", "expected one [[parafoil]] table per vehicle")
    tl = c.table(raw, "landing")
    z_f = c.number(tl, "altitude", "landing.altitude", 0.0, unit=" (m)")
    parafoils = []
    for i, p in enumerate(plist):
        pre = f"parafoil[{i + 1}]"
        c.unknown(p, _PARAFOIL_KEYS, f"{pre}.")
        pos = c.vector(p, "position", f"{pre}.position", 3, unit=" ([x, y, h] in m)")
        att = c.vector(p, "attitude_deg", f"{pre}.attitude_deg", 3, (0.0, 0.0, 0.0), " ([phi, theta, psi] in deg)")
        vel = c.vector(p, "velocity_body", f"{pre}.velocity_body", 3, (15.65, 0.0, 8.27), " ([u, v, w] in m/s)")
        rat = c.vector(p, "rates_deg", f"{pre}.rates_deg", 3, (0.0, 0.0, 0.0), " ([p, q, r] in deg/s)")
        label = p.get("label", "")
        if not isinstance(label, str):
            raise c.fail(f"{pre}.label", f"expected a string, got {label!r}")
        if pos[2] <= z_f:
            raise c.fail(f"{pre}.position", f"altitude h = {pos[2]} m must be above landing.altitude = {z_f} m")
        if abs(att[0]) >= 90 or abs(att[1]) >= 90:
            raise c.fail(f"{pre}.attitude_deg", f"roll and pitch must lie within (-90, 90) deg, got {list(att)}")
        speed_b = math.sqrt(sum(v * v for v in vel))
        if not (MIN_BODY_SPEED <= speed_b <= MAX_BODY_SPEED):
            raise c.fail(
                f"{pre}.velocity_body",
                f"body speed {speed_b:.1f} m/s is outside the flight envelope "
                f"[{MIN_BODY_SPEED:g}, {MAX_BODY_SPEED:g}] m/s (trim is about 17.7 m/s)",
            )
        parafoils.append(ParafoilSpec(position=pos, attitude_deg=att, velocity_body=vel, rates_deg=rat, label=label))

    # Landing area and points.
    center = c.vector(tl, "center", "landing.center", 2, (0.0, 0.0), " ([x, y] in m)")
    d_f = c.number(tl, "area_radius", "landing.area_radius", 300.0, positive=True, unit=" (m)")
    d_s = c.number(tl, "safety_distance", "landing.safety_distance", 50.0, positive=True, unit=" (m)")
    into_wind = 180.0 + math.degrees(float(wind.forecast.direction(0.0)[0]))  # the forecast's, at the ground
    heading = c.number(tl, "heading_deg", "landing.heading_deg", into_wind, unit=" (deg)")
    _check_release(c, parafoils, d_s)
    spec = tl.get("points", {"circle_radius": 100.0})
    points = _points(c, spec, center, d_f, len(parafoils))
    if len(points) < len(parafoils):
        raise c.fail(
            "landing.points",
            f"{len(points)} landing points for {len(parafoils)} parafoils; give at least one point per parafoil",
        )
    landing = LandingSpec(
        center=center, area_radius=d_f, safety_distance=d_s, altitude=z_f, heading_deg=heading,
        points=tuple(points), points_spec=spec,
    )
    try:
        faults = parse_faults(raw.get("fault"), len(parafoils))
    except FaultError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    tn = c.table(raw, "navigation")
    nav = NavigationSpec(**{k: c.number(tn, k, f"navigation.{k}", 0.0, nonneg=True, unit=u) for k, u in (
        ("position_std_m", " (m)"), ("velocity_std_mps", " (m/s)"), ("attitude_std_deg", " (deg)"),
        ("latency_s", " (s)"))})
    try:
        nav.latency_steps(settings.sim.wind_dt)
    except ValueError:
        raise c.fail("navigation.latency_s", f"must be a multiple of settings.sim.wind_dt ({settings.sim.wind_dt} s), "
                     f"got {nav.latency_s}") from None
    if nav.latency_s > 1.0 / rates.control_hz + 1e-9:
        raise c.fail("navigation.latency_s", f"must not exceed the control period ({1.0 / rates.control_hz} s), "
                     f"got {nav.latency_s}")
    return Scenario(
        name=name, seed=seed, wind=wind, landing=landing, vehicle=vehicle, rates=rates,
        parafoils=tuple(parafoils), settings=settings, settings_raw=settings_raw, source=source, raw=raw,
        faults=faults, navigation=nav,
    )


def release_conflicts(positions, d_s: float) -> np.ndarray:
    """The pairs released within the safety distance, closest first.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Release positions [x, y, h], m.
    d_s : float
        Safety distance, m.

    Returns
    -------
    numpy.ndarray, shape (K, 3)
        One row ``(i, j, distance)`` per pair ``i < j`` (0-based) whose 3-D distance is
        below ``d_s``, sorted by distance, then ``i``, then ``j``; empty if none. A k-d
        tree finds the candidate pairs, so the cost is about N log N for spread-out
        releases.
    """
    from scipy.spatial import cKDTree

    x = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(x) < 2:
        return np.empty((0, 3))
    pairs = cKDTree(x).query_pairs(r=d_s, output_type="ndarray")
    if len(pairs) == 0:
        return np.empty((0, 3))
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    keep = d < d_s
    pairs, d = pairs[keep], d[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0], d))
    return np.column_stack([pairs[order], d[order]])


def _check_release(c: _Ctx, parafoils: list[ParafoilSpec], d_s: float) -> None:
    """Refuse a release that starts two parafoils within ``d_s`` of each other."""
    bad = release_conflicts([p.position for p in parafoils], d_s)
    if len(bad) == 0:
        return
    i, j, d = int(bad[0, 0]), int(bad[0, 1]), float(bad[0, 2])

    def name(k: int) -> str:
        label = parafoils[k].label
        return f"{k + 1} ({label!r})" if label else f"{k + 1}"

    more = f" ({len(bad)} pairs in all)" if len(bad) > 1 else ""
    raise c.fail(f"parafoil[{j + 1}].position",
                 f"parafoil {name(i)} and {name(j)} are released {d:.1f} m apart, within the safety distance "
                 f"{d_s:g} m{more}: move one or lower landing.safety_distance")


def _points(c: _Ctx, spec, center, d_f: float, n: int) -> list[tuple[float, float]]:
    if isinstance(spec, dict):
        c.unknown(spec, _CIRCLE_KEYS, "landing.points.")
        r = c.number(spec, "circle_radius", "landing.points.circle_radius", None, positive=True, unit=" (m)")
        start = c.number(spec, "start_deg", "landing.points.start_deg", 0.0, unit=" (deg)")
        count = c.number(spec, "count", "landing.points.count", n, integer=True, positive=True)
        if r > d_f:
            raise c.fail("landing.points.circle_radius", f"circle radius {r} m lies outside area_radius = {d_f} m")
        ang = np.radians(start) + 2 * np.pi * np.arange(count) / count
        return [(center[0] + r * math.cos(a), center[1] + r * math.sin(a)) for a in ang]
    if isinstance(spec, list):
        pts = []
        for k, pt in enumerate(spec):
            path = f"landing.points[{k + 1}]"
            if not isinstance(pt, list) or len(pt) != 2:
                raise c.fail(path, f"expected [x, y] in m, got {pt!r}")
            xy = c.vector({"p": pt}, "p", path, 2, unit=" ([x, y] in m)")
            if math.hypot(xy[0] - center[0], xy[1] - center[1]) > d_f + 1e-9:
                raise c.fail(path, f"point {list(xy)} lies outside the landing area (radius {d_f} m about {list(center)})")
            pts.append(xy)
        return pts
    raise c.fail("landing.points", f"expected a list of [x, y] or a table {{ circle_radius = R }}, got {spec!r}")

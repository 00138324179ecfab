"""Scenario: the typed description of one mass drop, validated at the boundary.

A scenario file is TOML; :func:`parse_scenario` turns its table into a
:class:`Scenario` or raises :class:`ScenarioError` with one line naming the file, the
field and what is expected. Inside the package only the typed, validated values are
used (plain floats and tuples, SI units, angles in the ``_deg`` fields converted once).

Every field of a file is declared once, on the frozen dataclass of its table
(:func:`paraswarm.fields.declare`: type, unit, default, bounds or choices, one-line
doc); the generic checks of :class:`~.declared.TableReader` and the field list below,
the numpydoc ``Attributes`` of each class and the tables of docs/scenario.md are read
from the declarations. :func:`parse_scenario` adds the checks across fields: the wind
profile's own fields, the update rates, no two release positions closer than d_s (3-D
distance: the scenario would start in conflict; the message names the closest pair),
enough landing points inside the area, ``navigation.latency_s`` a multiple of
``settings.sim.wind_dt``. ``[settings.SECTION]`` tables are the settings tree's
(:mod:`paraswarm.settings`) and ``[[fault]]`` tables are :mod:`.faults`'.

Fields (units in brackets; defaults are the seed paper's setup; fields marked beyond
the paper are this implementation's):

"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..fields import declare, document
from ..models.params import ParafoilParams
from ..settings import Settings, SettingsError, SimSettings
from ..wind.dryden import Intensity
from ..wind.field import TURBULENCE_FIELDS
from ..wind.forecast import ForecastError
from ..wind.files import FORMATS as FILE_FORMATS
from ..wind.files import WindFileError, above, read_wind_file
from ..wind.profile import PROFILES, WindProfile
from .declared import ScenarioError, TableReader, field_list, file_fields
from .faults import FaultError, FaultSpec, parse_faults
from .geodetic import GeoPoint, OriginSpec
from .retargets import RetargetSpec, parse_alternates, parse_retargets

__all__ = [
    "ScenarioError",
    "Scenario",
    "WindSpec",
    "LandingSpec",
    "PointsCircle",
    "VehicleSpec",
    "RatesSpec",
    "ParafoilSpec",
    "NavigationSpec",
    "OriginSpec",
    "GeoPoint",
    "RetargetSpec",
    "TABLES",
    "parse_scenario",
    "release_conflicts",
    "MAX_BODY_SPEED",
    "MIN_BODY_SPEED",
]

#: Two release times closer than this are the same time (the release check), s.
RELEASE_SAME_TIME_S = 1e-9

#: Flight-envelope bounds on the initial body speed |(u, v, w)|, m/s.
MIN_BODY_SPEED = 5.0
MAX_BODY_SPEED = 40.0


@document
@dataclass(frozen=True)
class SondeSpec:
    """A dropsonde's measured profile, read during the mission (``[wind.sonde]``; beyond the
    paper). The truth's mean wind is drawn about it (its own error, not the forecast's),
    and from ``time_s`` the guidance flies it in place of the forecast."""

    file: str = declare("", "a CSV, sounding or GRIB2 profile reaching the highest release, relative to the "
                            "scenario file; read into table (then file and format empty)", "", nonempty=True)
    format: str = declare("", "the file's format", "", choices=FILE_FORMATS, default_doc="from the suffix")
    table: tuple = declare((), "the profile's rows [height m, speed m/s, direction deg] (or the file's), heights "
                               "increasing, linear between rows and held beyond", "m, m/s, deg", custom=True,
                           shape="list of [h, speed, direction]")
    time_s: float = declare(0.0, "mission time its profile reaches the coordinator (0: before the drop, so the "
                                 "plan at t0 and paraswarm release fly it)", "s", ge=0.0)
    speed_std: float = declare(0.5, "standard deviation of the truth's speed departure from the profile (the "
                                    "sonde's own error, minutes old and off the track)", "m/s", ge=0.0)
    direction_std_deg: float = declare(5.0, "standard deviation of the truth's direction departure from the "
                                            "profile", "deg", ge=0.0)
    layer_m: float = declare(300.0, "correlation height of both departures", "m", gt=0.0)

    @property
    def given(self) -> bool:
        """Whether the scenario has a dropsonde profile."""
        return bool(self.table)

    @property
    def profile(self) -> WindProfile:
        """The profile as a wind by height."""
        return WindProfile(kind="table", speed=self.table[0][1], table=self.table)

    @property
    def error(self) -> ForecastError:
        """The truth's departure from the profile, as a forecast error."""
        return ForecastError(speed_std=self.speed_std, direction_std_deg=self.direction_std_deg,
                             layer_m=self.layer_m)


@document
@dataclass(frozen=True)
class WindSpec:
    """The forecast's mean wind (by default constant along +x), the turbulence level and
    field, and the forecast's error (``[wind]``)."""

    speed: float = declare(3.0, "the forecast's wind, along +x unless direction_deg turns it (profile = power: "
                                "at reference_height_m)", "m/s", ge=0.0)
    turbulence: str = declare("light", "Dryden turbulence level (MIL-F-8785C)", "",
                              choices=tuple(i.value for i in Intensity), ignore_case=True)
    turbulence_field: str = declare("per-vehicle", "per-vehicle: every vehicle its own Dryden realisation (the "
                                                   "paper's); shared: one frozen field carried by the mean wind, "
                                                   "flown through by every vehicle (beyond the paper)", "",
                                    choices=TURBULENCE_FIELDS)
    forecast_error: ForecastError = declare(doc="the truth's mean wind departs from the forecast by errors that "
                                                "vary with height, drawn per drop from the seed ([wind.forecast_error]; "
                                                "with [wind.sonde] the forecast's error the planning knows; beyond the "
                                                "paper)", unit="",
                                            factory=ForecastError)
    profile: str = declare("constant", "the forecast by height: constant, power (speed (h / reference_height_m) "
                                       "** shear_exponent), table or file (the rows of wind.file, then held as a "
                                       "table) (beyond the paper)", "", choices=PROFILES + ("file",))
    direction_deg: float = declare(0.0, "the direction the wind blows toward, counter-clockwise from +x "
                                        "(constant, power)", "deg")
    shear_exponent: float = declare(0.14, "the power law's exponent (profile = power only)", "", ge=0.0)
    reference_height_m: float = declare(10.0, "the power law's reference height (profile = power only)", "m",
                                        gt=0.0)
    table: tuple = declare((), "profile = table: rows [height m, speed m/s, direction deg], heights increasing, "
                               "linear between rows and held beyond; gives the speeds and directions (speed and "
                               "direction_deg are not set with it)", "m, m/s, deg", custom=True,
                   shape="list of [h, speed, direction]")
    file: str = declare("", "profile = file: a CSV, sounding or GRIB2 forecast reaching the highest release, "
                            "relative to the scenario file (docs/air.md); read into table (then profile = table, "
                            "file and format empty: the scenario's TOML stands alone)", "", nonempty=True)
    format: str = declare("", "profile = file: the file's format", "", choices=FILE_FORMATS,
                          default_doc="from the suffix")
    sonde: SondeSpec = declare(doc="a dropsonde's profile read during the mission: the truth is drawn about it "
                                   "and the guidance flies it from its time ([wind.sonde]; beyond the paper)",
                               unit="", factory=SondeSpec, custom=True)

    @property
    def forecast(self) -> WindProfile:
        """The forecast's wind by height (what the guidance knows before a dropsonde's
        profile arrives)."""
        return WindProfile(kind=self.profile, speed=self.speed, direction_deg=self.direction_deg,
                           shear_exponent=self.shear_exponent, reference_height_m=self.reference_height_m,
                           table=self.table)

    @property
    def truth_mean(self) -> tuple[WindProfile, ForecastError]:
        """The profile the truth's mean wind is drawn about, and its error: the dropsonde's
        with its error when there is one (``forecast_error`` is then the forecast's error
        as the planner knows it, :attr:`at_release`), else the forecast with
        ``forecast_error``."""
        if self.sonde.given:
            return self.sonde.profile, self.sonde.error
        return self.forecast, self.forecast_error

    @property
    def at_release(self) -> tuple[WindProfile, ForecastError]:
        """What is known of the wind when the stick is released, and its error: the
        dropsonde's profile with its error when it arrives before the drop (``time_s =
        0``), else the forecast with ``forecast_error`` (release planning, the failure
        footprints)."""
        if self.sonde.given and self.sonde.time_s == 0.0:
            return self.sonde.profile, self.sonde.error
        return self.forecast, self.forecast_error


@document
@dataclass(frozen=True)
class PointsCircle:
    """``landing.points`` as a circle table: ``count`` points evenly spaced on a circle
    about the area centre (``{ circle_radius = R, start_deg = 0, count = N }``)."""

    circle_radius: float = declare(doc="radius of the circle, at most landing.area_radius", unit="m", gt=0.0)
    start_deg: float = declare(0.0, "angle of the first point from +x toward +y", "deg")
    count: int = declare(None, "number of points", "", gt=0, default_doc="one per parafoil")


@document
@dataclass(frozen=True)
class LandingSpec:
    """The landing area, its points and the safety requirement (``[landing]``)."""

    center: tuple[float, float] = declare((0.0, 0.0), "area centre (x_f, y_f); the pricing's reference solve aims "
                                                      "here", "m", axes=("x", "y"))
    area_radius: float = declare(300.0, "d_f; every landing point lies within it", "m", gt=0.0)
    safety_distance: float = declare(50.0, "d_s: the distance every pair must keep (replanning, detection, the "
                                           "NMPC's separation sphere)", "m", gt=0.0)
    altitude: float = declare(0.0, "landing altitude z_f; every height in phases.* is measured from it", "m")
    heading_deg: float = declare(180.0, "terminal heading psi_f; by default into the wind known at release at the "
                                        "ground (the forecast's, or [wind.sonde]'s at time_s = 0; 180 for the paper's)", "deg",
                                 default_doc="into the wind")
    points: tuple[tuple[float, float], ...] = declare((), "landing points theta^k in ground coordinates", "m",
                                                      derived="landing.points")
    points_spec: Any = declare(None, "the landing points: a list [[x, y], ...] (ground frame) inside the area, or a "
                                     "circle table; at least one per parafoil; with an [origin] a point may be "
                                     "{ lat, lon } (deg)", "m", key="points", custom=True,
                               shape="list of [x, y] or { lat, lon }, or a circle table",
                               absent={"circle_radius": 100.0}, default_doc="`{ circle_radius = 100.0 }`")
    alternates: tuple[tuple[float, float], ...] = declare((), "alternate points in ground coordinates",
                                                          "m", derived="landing.alternates")
    alternates_spec: Any = declare((), "safe points anywhere in the ground frame, used in flight only by a vehicle "
                                       "left without an open landing point in reach ([[retarget]]; beyond the "
                                       "paper); with an [origin] a point may be { lat, lon } (deg)", "m",
                                   key="alternates", custom=True, shape="list of [x, y] or { lat, lon }")

    @property
    def heading(self) -> float:
        """Terminal heading psi_f, rad."""
        return math.radians(self.heading_deg)

    def points_array(self) -> np.ndarray:
        """Landing points as an (M, 2) array, m."""
        return np.array(self.points, dtype=float).reshape(-1, 2)


@document
@dataclass(frozen=True)
class VehicleSpec:
    """Vehicle-level settings: dispersion of the aerodynamics and the planning trim (``[vehicle]``)."""

    aero_dispersion: float = declare(0.05, "three standard deviations of each vehicle's Gaussian perturbation of "
                                           "every aerodynamic coefficient, as a fraction of nominal", "",
                                     ge=0.0, lt=1.0)
    trim_brake: float = declare(0.25, "symmetric deflection of the planning model's operating point (v_h, v_d, "
                                      "psi_dot_max are the 6-DOF trim there) and of the NMPC's reference in "
                                      "straight flight", "", ge=0.0, lt=1.0)
    turn_fraction: float = declare(0.8, "share of the steady turn rate at trim_brake with the largest admissible "
                                        "delta_a that the planner may use (psi_dot_max)", "", gt=0.0, le=1.0)
    opening_s: float = declare(0.0, "the opening phase: from a vehicle's release until its canopy flies and its "
                                    "agent starts; meanwhile it glides uncontrolled at trim_brake (beyond the "
                                    "paper)", "s", ge=0.0)


@document
@dataclass(frozen=True)
class RatesSpec:
    """Guidance and control update rates (``[rates]``)."""

    guidance_hz: float = declare(0.1, "guidance re-plan rate (the guidance period is its inverse)", "Hz", gt=0.0)
    control_hz: float = declare(1.0, "NMPC rate (the control period T is its inverse); at least guidance_hz and a "
                                     "whole multiple of it", "Hz", gt=0.0)


@document
@dataclass(frozen=True)
class ParafoilSpec:
    """Initial condition of one parafoil (the seed's Table 1 row; ``[[parafoil]]``)."""

    position: tuple[float, float, float] = declare(doc="release position; h above landing.altitude; with an [origin] "
                                                       "also { lat, lon, height_agl_m or altitude_msl_m }",
                                                   unit="m", axes=("x", "y", "h"),
                                                   shape="[x, y, h] or { lat, lon, height_agl_m }")
    attitude_deg: tuple[float, float, float] = declare((0.0, 0.0, 0.0), "Euler angles; roll and pitch within "
                                                                        "(-90, 90)", "deg",
                                                       axes=("phi", "theta", "psi"))
    velocity_body: tuple[float, float, float] = declare((15.65, 0.0, 8.27), "velocity in body axes; speed within "
                                                                            f"[{MIN_BODY_SPEED:g}, "
                                                                            f"{MAX_BODY_SPEED:g}] m/s", "m/s",
                                                        axes=("u", "v", "w"))
    rates_deg: tuple[float, float, float] = declare((0.0, 0.0, 0.0), "body rates", "deg/s", axes=("p", "q", "r"))
    release_s: float = declare(0.0, "when the vehicle leaves the aircraft, at its release state; not in the air "
                                    "before (a stick's exits one after another; beyond the paper)", "s", ge=0.0)
    label: str = declare("", "a name for the vehicle", "")
    position_geodetic: Any = declare(None, "the release position as given on the map ({ lat, lon, height_agl_m or "
                                           "altitude_msl_m }), None for [x, y, h]", "",
                                     derived="parafoil.position given as a table")

    def state(self) -> np.ndarray:
        """The 12-state initial condition (SI, rad)."""
        return np.array(
            [*self.position, *np.radians(self.attitude_deg), *self.velocity_body, *np.radians(self.rates_deg)],
            dtype=float,
        )


@document
@dataclass(frozen=True)
class NavigationSpec:
    """What the agents measure of their vehicle's state (``[navigation]``; beyond the
    paper, whose agents know their state exactly). The truth simulator is unchanged."""

    position_std_m: float = declare(0.0, "standard deviation of each position component's error", "m", ge=0.0)
    velocity_std_mps: float = declare(0.0, "of each velocity component's", "m/s", ge=0.0)
    attitude_std_deg: float = declare(0.0, "of each Euler angle's", "deg", ge=0.0)
    latency_s: float = declare(0.0, "age of a measurement when it is used; a multiple of settings.sim.wind_dt, at "
                                    "most the control period", "s", ge=0.0)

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


@document
@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Use :meth:`vehicle_params`, :meth:`initial_states` and :meth:`wind_field` to build
    the simulated world; all draws are reproducible from :attr:`seed`.
    """

    name: str = declare(doc="a non-empty name, used in outputs and titles", unit="", absent="scenario",
                        nonempty=True)
    seed: int = declare(doc="the run's seed: each vehicle's aerodynamic dispersion and Dryden realisation "
                            "(--seed overrides it)", unit="", absent=0, ge=0)
    wind: WindSpec = declare(doc="the forecast's wind and the turbulence", unit="", custom=True)
    landing: LandingSpec = declare(doc="the landing area, its points and the safety distance", unit="", custom=True)
    vehicle: VehicleSpec = declare(doc="the vehicles' dispersion and planning trim", unit="", custom=True)
    rates: RatesSpec = declare(doc="the guidance and control rates", unit="", custom=True)
    parafoils: tuple[ParafoilSpec, ...] = declare(doc="one table per vehicle, its release state", unit="",
                                                  key="parafoil", custom=True)
    settings: Settings = declare(doc="settings of the tree for this scenario ([settings.SECTION] tables)", unit="",
                                 factory=Settings, custom=True)
    settings_raw: dict = declare(doc="the settings tables as written", unit="", factory=dict,
                                 derived="the file's settings tables")
    source: str = declare("<memory>", "where the scenario was read from", "", derived="the file's name")
    raw: dict = declare(doc="the file's table", unit="", factory=dict, derived="the file")
    faults: tuple[FaultSpec, ...] = declare((), "injected faults (beyond the paper; scenario.faults)", "",
                                            key="fault", custom=True)
    navigation: NavigationSpec = declare(NavigationSpec(), "what the agents measure (beyond the paper)", "",
                                         custom=True)
    origin: "OriginSpec | None" = declare(None, "the local frame's origin on the map: x east, y north, h up "
                                                "(beyond the paper; scenario.geodetic)", "", custom=True,
                                          shape="table")
    retargets: tuple[RetargetSpec, ...] = declare((), "landing points closed or moved in flight (beyond the paper; "
                                                      "scenario.retargets)", "", key="retarget", custom=True)

    @property
    def n(self) -> int:
        """Number of parafoils."""
        return len(self.parafoils)

    def initial_states(self) -> np.ndarray:
        """(N, 12) initial states (each vehicle's release state)."""
        return np.array([p.state() for p in self.parafoils])

    def release_times(self) -> np.ndarray:
        """(N,) release times ``release_s``, s (beyond the paper, which releases all at ``t = 0``)."""
        return np.array([p.release_s for p in self.parafoils], dtype=float)

    def start_times(self) -> np.ndarray:
        """(N,) when each vehicle's agent starts: its release plus ``vehicle.opening_s``, s
        (beyond the paper)."""
        return self.release_times() + self.vehicle.opening_s

    def vehicle_params(self, seed: int | None = None) -> list[ParafoilParams]:
        """Each parafoil's dispersed parameters (stream ``(seed, 1, i)`` for vehicle i)."""
        s = self.seed if seed is None else int(seed)
        nominal = ParafoilParams()
        return [
            nominal.dispersed(np.random.default_rng(np.random.SeedSequence([s, 1, i])), self.vehicle.aero_dispersion)
            for i in range(self.n)
        ]

    def wind_field(self, seed: int | None = None, ids=None, turbulence_band_m: tuple[float, float] = (0.0, np.inf)):
        """The truth wind of a run of ``seed`` (default the scenario's): the forecast's mean
        wind with its error (a dropsonde's profile with its own, :attr:`WindSpec.truth_mean`)
        and Dryden turbulence (per parafoil or shared), for the vehicles
        ``ids`` (0-based; default every one), turbulence blowing only within
        ``turbulence_band_m`` (``run.turbulence_band_m``)."""
        from ..wind.field import WindField

        s = self.seed if seed is None else int(seed)
        ids = list(range(self.n)) if ids is None else [int(i) for i in ids]
        profile, error = self.wind.truth_mean
        return WindField(self.wind.speed, self.wind.turbulence, len(ids), seed=s, ids=ids,
                         turbulence_band_m=turbulence_band_m, field=self.wind.turbulence_field,
                         forecast_error=error, profile=profile)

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

    def check_settings(self, tree: Settings) -> None:
        """A settings tree against this scenario: the simulator's (:meth:`sim_config`) and
        the estimation's (a simulated dropsonde, ``estimation.dropsonde``, beside the
        scenario's own ``[wind.sonde]``).

        Raises
        ------
        ValueError
            The first conflict, naming the setting and the fix.
        """
        self.sim_config(tree.sim)
        if tree.estimation.dropsonde and self.wind.sonde.given:
            raise ValueError(f"estimation.dropsonde: scenario {self.name!r} has its dropsonde's profile in "
                             "[wind.sonde]; set estimation.dropsonde = false (a simulated sonde) or remove [wind.sonde]")


#: The tables of a scenario file and the class declaring each one's fields, in the
#: order the documentation lists them (``""``: the top level).
TABLES: dict[str, type] = {
    "": Scenario, "wind": WindSpec, "wind.forecast_error": ForecastError, "wind.sonde": SondeSpec,
    "landing": LandingSpec,
    "landing.points": PointsCircle, "vehicle": VehicleSpec, "rates": RatesSpec, "parafoil": ParafoilSpec,
    "navigation": NavigationSpec, "origin": OriginSpec, "retarget": RetargetSpec,
}


# ---------------------------------------------------------------------------- parsing
def parse_scenario(raw: dict, source: str = "<memory>", base: "str | Path | None" = None) -> Scenario:
    """Validate a scenario table (as read from TOML) and build a :class:`Scenario`.

    Every field is checked against its declaration (:class:`~.declared.TableReader`),
    then across fields. ``wind.file`` is relative to ``base``: by default the folder of
    ``source`` where ``source`` names a file, else the working directory.

    Raises
    ------
    ScenarioError
        On the first problem found, with a one-line message naming ``source``, the
        field and what is expected.
    """
    r = TableReader(source)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a TOML table at top level")
    if "simulation" in raw:
        raise ScenarioError(f"{source}: field 'simulation': the truth simulator's integration is set in "
                            "[settings.sim] (dt, wind_dt, max_time); rename the table")
    r.unknown(raw, file_fields(Scenario), "")
    origin = _origin(r, raw)
    name = r.read(Scenario, "name", raw, "")
    seed = r.read(Scenario, "seed", raw, "")

    tl = r.table(raw, "landing", LandingSpec)
    z_f = r.read(LandingSpec, "altitude", tl, "landing.")
    tw = r.table(raw, "wind", WindSpec)
    wind = _wind(r, tw, origin, z_f, _base(source) if base is None else Path(base))
    vehicle = VehicleSpec(**r.read_all(VehicleSpec, r.table(raw, "vehicle", VehicleSpec), "vehicle."))
    tr = r.table(raw, "rates", RatesSpec)
    g_hz = r.read(RatesSpec, "guidance_hz", tr, "rates.")
    c_hz = r.read(RatesSpec, "control_hz", tr, "rates.")
    if c_hz < g_hz:
        raise r.fail("rates.control_hz", f"must be at least guidance_hz ({g_hz} Hz), got {c_hz}")
    ratio = c_hz / g_hz
    if abs(ratio - round(ratio)) > 1e-9:
        raise r.fail("rates.control_hz", f"must be a whole multiple of guidance_hz ({g_hz} Hz), got {c_hz}")
    rates = RatesSpec(guidance_hz=g_hz, control_hz=c_hz)

    settings_raw = raw.get("settings", {})
    if not isinstance(settings_raw, dict):
        raise ScenarioError(f"{source}: field 'settings': expected tables [settings.SECTION], got "
                            f"{type(settings_raw).__name__}")
    try:
        settings = Settings().merged(settings_raw, source)
    except SettingsError as exc:
        raise ScenarioError(str(exc).replace("setting '", "field 'settings.")) from None
    if settings.estimation.dropsonde and wind.sonde.given:
        raise r.fail("settings.estimation.dropsonde", "the scenario's dropsonde is its [wind.sonde] profile; "
                     "remove dropsonde = true (a simulated sonde) or [wind.sonde]")
    if settings.sim.wind_dt > 1.0 / c_hz:
        raise r.fail("settings.sim.wind_dt", f"must not exceed the control period ({1.0 / c_hz} s), "
                     f"got {settings.sim.wind_dt}")

    plist = raw.get("parafoil")
    if plist is None or (isinstance(plist, list) and len(plist) == 0):
        raise ScenarioError(f"{source}: field 'parafoil': no parafoil given; add at least one [[parafoil]] table")
    if not isinstance(plist, list) or not all(isinstance(p, dict) for p in plist):
        raise r.fail("parafoil", "expected one [[parafoil]] table per vehicle")
    parafoils = [_parafoil(r, p, f"parafoil[{i + 1}].", z_f, origin) for i, p in enumerate(plist)]
    if "file" in tw:
        _check_wind_top(r, wind.table, parafoils, z_f, tw["file"], "wind.file", "forecast")
    if isinstance(tw.get("sonde"), dict) and "file" in tw["sonde"]:
        _check_wind_top(r, wind.sonde.table, parafoils, z_f, tw["sonde"]["file"], "wind.sonde.file", "sonde")

    center = r.read(LandingSpec, "center", tl, "landing.")
    d_f = r.read(LandingSpec, "area_radius", tl, "landing.")
    d_s = r.read(LandingSpec, "safety_distance", tl, "landing.")
    into_wind = 180.0 + math.degrees(float(wind.at_release[0].direction(0.0)[0]))  # the known wind's, at the ground
    heading = r.read(LandingSpec, "heading_deg", tl, "landing.", absent=into_wind)
    _check_release(r, parafoils, d_s)
    spec = r.read(LandingSpec, "points_spec", tl, "landing.")
    points = _points(r, spec, center, d_f, len(parafoils), origin)
    if len(points) < len(parafoils):
        raise r.fail(
            "landing.points",
            f"{len(points)} landing points for {len(parafoils)} parafoils; give at least one point per parafoil",
        )
    geo = lambda v, path: _geo_point(r, v, path, origin, height=False)  # noqa: E731  a point { lat, lon }
    alt_spec = tl.get("alternates", ())
    landing = LandingSpec(
        center=center, area_radius=d_f, safety_distance=d_s, altitude=z_f, heading_deg=heading,
        points=tuple(points), points_spec=spec, alternates=parse_alternates(r, alt_spec, geo),
        alternates_spec=alt_spec,
    )
    retargets = parse_retargets(r, raw.get("retarget"), points, center, d_f, landing.alternates, len(parafoils), geo)
    try:
        faults = parse_faults(raw.get("fault"), len(parafoils))
    except FaultError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    nav = NavigationSpec(**r.read_all(NavigationSpec, r.table(raw, "navigation", NavigationSpec), "navigation."))
    try:
        nav.latency_steps(settings.sim.wind_dt)
    except ValueError:
        raise r.fail("navigation.latency_s", f"must be a multiple of settings.sim.wind_dt ({settings.sim.wind_dt} s), "
                     f"got {nav.latency_s}") from None
    if nav.latency_s > 1.0 / rates.control_hz + 1e-9:
        raise r.fail("navigation.latency_s", f"must not exceed the control period ({1.0 / rates.control_hz} s), "
                     f"got {nav.latency_s}")
    return Scenario(
        name=name, seed=seed, wind=wind, landing=landing, vehicle=vehicle, rates=rates,
        parafoils=tuple(parafoils), settings=settings, settings_raw=settings_raw, source=source, raw=raw,
        faults=faults, navigation=nav, origin=origin, retargets=retargets,
    )


def _base(source: str) -> "Path | None":
    """The folder of the scenario file ``source`` (None if it names none: the working directory)."""
    p = Path(source)
    return p.parent if p.is_file() else None


def _origin(r: TableReader, raw: dict) -> "OriginSpec | None":
    """``[origin]``: every given field checked, then the required ones (None without the table)."""
    if "origin" not in raw:
        return None
    to = r.table(raw, "origin", OriginSpec)
    for key in file_fields(OriginSpec):
        if key in to:
            r.read(OriginSpec, key, to, "origin.")
    return OriginSpec(**r.read_all(OriginSpec, to, "origin."))


def _geo_point(r: TableReader, v: dict, path: str, origin: "OriginSpec | None", height: bool) -> tuple:
    """A point given on the map (:class:`GeoPoint`) in the local frame: ``(x, y)``, or
    ``(x, y, h)`` with ``height`` (one of ``height_agl_m``, ``altitude_msl_m``)."""
    keys = file_fields(GeoPoint)
    if not {"lat", "lon"} & set(v):
        shape = "[x, y, h] in m or { lat, lon, height_agl_m or altitude_msl_m }" if height else \
            "[x, y] in m or { lat, lon } in deg"
        raise r.fail(path, f"expected {shape}, got {v!r}")
    if not height:
        keys = {k: f for k, f in keys.items() if k in ("lat", "lon")}
    r.unknown(v, keys, f"{path}.")
    lat = r.read(GeoPoint, "lat", v, f"{path}.")
    lon = r.read(GeoPoint, "lon", v, f"{path}.")
    agl = r.read(GeoPoint, "height_agl_m", v, f"{path}.") if height else None
    msl = r.read(GeoPoint, "altitude_msl_m", v, f"{path}.") if height else None
    if origin is None:
        raise r.fail(path, "is given in latitude/longitude, which needs the map's origin: add an [origin] table "
                     "(latitude_deg, longitude_deg, ground_msl_m) or give metres of the local frame")
    x, y, _ = origin.to_local(lat, lon)
    if not height:
        return (x, y)
    if (agl is None) == (msl is None):
        raise r.fail(path, "give its height as exactly one of height_agl_m (above the origin's ground) and "
                     "altitude_msl_m (above mean sea level)")
    return (x, y, agl if agl is not None else msl - origin.ground_msl_m)


def _wind(r: TableReader, tw: dict, origin: "OriginSpec | None" = None, z_f: float = 0.0,
          base: "Path | None" = None) -> WindSpec:
    """``[wind]``: the declared fields, the profile's own fields, the table's rows (or a
    file's, :func:`_wind_file`, heights above the landing area at ``z_f``)."""
    p = "wind."
    speed = r.read(WindSpec, "speed", tw, p)
    turb = r.read(WindSpec, "turbulence", tw, p)
    field = r.read(WindSpec, "turbulence_field", tw, p)
    error = r.read(WindSpec, "forecast_error", tw, p)
    kind = r.read(WindSpec, "profile", tw, p)
    for key in ("shear_exponent", "reference_height_m"):
        if key in tw and kind != "power":
            raise r.fail(f"wind.{key}", f"is used with profile = \"power\" only (profile is {kind!r}); remove it")
    direction = r.read(WindSpec, "direction_deg", tw, p)
    shear = r.read(WindSpec, "shear_exponent", tw, p)
    ref_h = r.read(WindSpec, "reference_height_m", tw, p)
    for key in ("file", "format"):
        if key in tw:
            r.read(WindSpec, key, tw, p)  # its type and choices first
            if kind != "file":
                raise r.fail(f"wind.{key}", f"is used with profile = \"file\" only (profile is {kind!r}); remove it")
    rows = ()
    if kind == "file":
        for key, what in (("direction_deg", "directions"), ("speed", "speeds"), ("table", "rows")):
            if key in tw:
                raise r.fail(f"wind.{key}", f"the file gives the {what} with profile = \"file\"; remove {key}")
        rows = _wind_file(r, tw, origin, z_f, base)
        kind, speed = "table", rows[0][1]  # the file's rows are held as a table
    elif kind == "table":
        rows = _table_rows(r, tw.get("table"), "wind.table", "profile = \"table\"")
        if "direction_deg" in tw:
            raise r.fail("wind.direction_deg", "the table's rows give the directions with profile = \"table\"; "
                         "remove direction_deg")
        if "speed" in tw:
            raise r.fail("wind.speed", "the table's rows give the speeds with profile = \"table\"; remove speed")
        speed = rows[0][1]  # the table's wind at its lowest row stands for the scenario's speed
    elif "table" in tw:
        raise r.fail("wind.table", f"is used with profile = \"table\" only (profile is {kind!r})")
    sonde = _sonde(r, tw, origin, z_f, base)
    return WindSpec(speed=speed, turbulence=turb, turbulence_field=field, forecast_error=error, profile=kind,
                    direction_deg=direction, shear_exponent=shear, reference_height_m=ref_h, table=rows,
                    sonde=sonde)


def _table_rows(r: TableReader, table, path: str, used: str) -> tuple:
    """Rows ``[height m, speed m/s, direction deg]`` of the table at ``path``, validated."""
    if not isinstance(table, list) or not table:
        raise r.fail(path, f"is required with {used}: rows [height m, speed m/s, direction deg], e.g. "
                     "[[0.0, 2.0, 0.0], [1500.0, 8.0, 30.0]]")
    for i, row in enumerate(table):
        if not isinstance(row, list) or len(row) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row):
            raise r.fail(f"{path}[{i}]", f"expected [height m, speed m/s, direction deg], got {row!r}")
        if row[1] < 0 or row[0] < 0:
            raise r.fail(f"{path}[{i}]", f"height and speed must be >= 0, got {row!r}")
        if i and row[0] <= table[i - 1][0]:
            raise r.fail(f"{path}[{i}]", f"heights must increase, got {row[0]!r} after {table[i - 1][0]!r}")
    return tuple(tuple(float(v) for v in row) for row in table)


def _sonde(r: TableReader, tw: dict, origin: "OriginSpec | None", z_f: float, base: "Path | None") -> SondeSpec:
    """``[wind.sonde]``: its declared fields, then its profile from ``file`` or ``table``."""
    if "sonde" not in tw:
        return SondeSpec()
    ts, p = tw["sonde"], "wind.sonde."
    if not isinstance(ts, dict):
        raise r.fail("wind.sonde", f"expected a table [wind.sonde] {{ file = \"sonde.csv\" }}, got "
                     f"{type(ts).__name__}")
    r.unknown(ts, file_fields(SondeSpec), p)
    values = r.read_all(SondeSpec, ts, p)
    if ("file" in ts) == ("table" in ts):
        raise r.fail("wind.sonde", "give its profile as exactly one of file (a CSV, sounding or GRIB2 file, "
                     "relative to the scenario file) and table (rows [height m, speed m/s, direction deg])")
    if "format" in ts and "file" not in ts:
        raise r.fail("wind.sonde.format", "is used with wind.sonde.file only; remove it")
    if "file" in ts:
        rows = _wind_file(r, ts, origin, z_f, base, SondeSpec, p)
    else:
        rows = _table_rows(r, ts["table"], "wind.sonde.table", "[wind.sonde]")
    return SondeSpec(**{**values, "file": "", "format": "", "table": rows})


def _wind_file(r: TableReader, tw: dict, origin: "OriginSpec | None", z_f: float, base: "Path | None",
               cls: type = WindSpec, p: str = "wind.") -> tuple:
    """The rows of the file ``tw['file']`` names (``wind.file``, ``wind.sonde.file``;
    :mod:`paraswarm.wind.files`), heights above the landing area."""
    if "file" not in tw:
        raise r.fail(f"{p}file", "is required with profile = \"file\": a CSV, sounding or GRIB2 file, e.g. "
                     "file = \"forecast.csv\" (relative to the scenario file)")
    name = r.read(cls, "file", tw, p)
    fmt = r.read(cls, "format", tw, p) or None
    path = Path(name).expanduser()
    if not path.is_absolute() and base is not None:
        path = base / path
    geo = {} if origin is None else {"latitude_deg": origin.latitude_deg, "longitude_deg": origin.longitude_deg,
                                     "ground_msl_m": origin.ground_msl_m}
    try:
        rows = above(read_wind_file(path, fmt, **geo), z_f)
    except WindFileError as exc:
        raise r.fail(f"{p}file", str(exc)) from None
    if len(rows) == 0:
        raise r.fail(f"{p}file", f"{path.name}: no level above the landing area (landing.altitude = {z_f:g} m "
                     "above the drop zone's ground); give a file reaching above it")
    return tuple(tuple(float(v) for v in row) for row in rows)


def _check_wind_top(r: TableReader, rows: tuple, parafoils: list, z_f: float, name: str, path: str,
                    what: str) -> None:
    """The profile of file ``name`` (``rows``, at ``path``) must reach the highest release
    (above it the table would hold its top row as far as the releases go)."""
    top = rows[-1][0]
    k = max(range(len(parafoils)), key=lambda i: parafoils[i].position[2])
    h = parafoils[k].position[2] - z_f
    if h > top + 1e-6:
        raise r.fail(path, f"{name} reaches {top:.0f} m above the landing area, below parafoil "
                     f"{k + 1}'s release at {h:.0f} m; give a {what} up to the release heights")


def _parafoil(r: TableReader, p: dict, pre: str, z_f: float, origin: "OriginSpec | None" = None) -> ParafoilSpec:
    """One ``[[parafoil]]`` table: the declared fields (a position on the map in the local
    frame), above the landing altitude, in the envelope."""
    r.unknown(p, file_fields(ParafoilSpec), pre)
    given = p.get("position")
    if isinstance(given, dict):
        p = {**p, "position": list(_geo_point(r, given, f"{pre}position", origin, height=True))}
    spec = ParafoilSpec(**r.read_all(ParafoilSpec, p, pre))
    if isinstance(given, dict):
        spec = dataclasses.replace(spec, position_geodetic=dict(given))
    pos, att, vel = spec.position, spec.attitude_deg, spec.velocity_body
    if pos[2] <= z_f:
        raise r.fail(f"{pre}position", f"altitude h = {pos[2]} m must be above landing.altitude = {z_f} m")
    if abs(att[0]) >= 90 or abs(att[1]) >= 90:
        raise r.fail(f"{pre}attitude_deg", f"roll and pitch must lie within (-90, 90) deg, got {list(att)}")
    speed_b = math.sqrt(sum(v * v for v in vel))
    if not (MIN_BODY_SPEED <= speed_b <= MAX_BODY_SPEED):
        raise r.fail(
            f"{pre}velocity_body",
            f"body speed {speed_b:.1f} m/s is outside the flight envelope "
            f"[{MIN_BODY_SPEED:g}, {MAX_BODY_SPEED:g}] m/s (trim is about 17.7 m/s)",
        )
    return spec


def release_conflicts(positions, d_s: float, times=None) -> np.ndarray:
    """The pairs released within the safety distance at the same time, closest first.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Release positions [x, y, h], m.
    d_s : float
        Safety distance, m.
    times : array_like, shape (N,), optional
        Release times, s (beyond the paper); only pairs released at the same time are
        compared (a stick's exits leave one after another from the same aircraft track:
        a later exit's closeness to those before it is the plan's conflict detection's,
        on absolute time). Default: all released together.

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
    if times is not None:
        tr = np.asarray(times, dtype=float).reshape(-1)
        keep &= np.abs(tr[pairs[:, 0]] - tr[pairs[:, 1]]) <= RELEASE_SAME_TIME_S
    pairs, d = pairs[keep], d[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0], d))
    return np.column_stack([pairs[order], d[order]])


def _check_release(c: TableReader, parafoils: list[ParafoilSpec], d_s: float) -> None:
    """Refuse a release that starts two parafoils within ``d_s`` of each other at the
    same time (``release_s``; :func:`release_conflicts`)."""
    bad = release_conflicts([p.position for p in parafoils], d_s, [p.release_s for p in parafoils])
    if len(bad) == 0:
        return
    i, j, d = int(bad[0, 0]), int(bad[0, 1]), float(bad[0, 2])

    def name(k: int) -> str:
        label = parafoils[k].label
        return f"{k + 1} ({label!r})" if label else f"{k + 1}"

    more = f" ({len(bad)} pairs in all)" if len(bad) > 1 else ""
    raise c.fail(f"parafoil[{j + 1}].position",
                 f"parafoil {name(i)} and {name(j)} are released {d:.1f} m apart, within the safety distance "
                 f"{d_s:g} m{more}, at the same time: move one, release it later (release_s) or lower "
                 "landing.safety_distance")


def _points(c: TableReader, spec, center, d_f: float, n: int,
            origin: "OriginSpec | None" = None) -> list[tuple[float, float]]:
    """``landing.points``: a circle table (:class:`PointsCircle`) or a list of [x, y] (or
    ``{ lat, lon }`` with an origin) inside the area."""
    if isinstance(spec, dict):
        c.unknown(spec, file_fields(PointsCircle), "landing.points.")
        p = "landing.points."
        r = c.read(PointsCircle, "circle_radius", spec, p)
        start = c.read(PointsCircle, "start_deg", spec, p)
        count = c.read(PointsCircle, "count", spec, p, absent=n)
        if r > d_f:
            raise c.fail("landing.points.circle_radius", f"circle radius {r} m lies outside area_radius = {d_f} m")
        ang = np.radians(start) + 2 * np.pi * np.arange(count) / count
        return [(center[0] + r * math.cos(a), center[1] + r * math.sin(a)) for a in ang]
    if isinstance(spec, list):
        xy_field = file_fields(LandingSpec)["center"]  # [x, y] in m
        pts = []
        for k, pt in enumerate(spec):
            path = f"landing.points[{k + 1}]"
            if isinstance(pt, dict):
                xy = _geo_point(c, pt, path, origin, height=False)
            elif not isinstance(pt, list) or len(pt) != 2:
                raise c.fail(path, f"expected [x, y] in m or {{ lat, lon }} in deg, got {pt!r}")
            else:
                xy = c.vector(pt, path, 2, xy_field)
            if math.hypot(xy[0] - center[0], xy[1] - center[1]) > d_f + 1e-9:
                raise c.fail(path, f"point {list(xy)} lies outside the landing area (radius {d_f} m about {list(center)})")
            pts.append(xy)
        return pts
    raise c.fail("landing.points", f"expected a list of [x, y] or a table {{ circle_radius = R }}, got {spec!r}")


__doc__ = __doc__ + field_list({
    "``name``, ``seed``": (Scenario, ("name", "seed")), "``[wind]``": WindSpec, "``[wind.forecast_error]``": ForecastError,
    "``[wind.sonde]`` (beyond the paper)": SondeSpec,
    "``[landing]``": LandingSpec, "``[landing.points]`` (a circle table)": PointsCircle,
    "``[vehicle]``": VehicleSpec, "``[rates]``": RatesSpec, "``[[parafoil]]``": ParafoilSpec,
    "``[navigation]``": NavigationSpec, "``[origin]`` (beyond the paper; :mod:`.geodetic`)": OriginSpec,
    "a point on the map (``{ lat, lon }``; beyond the paper)": GeoPoint,
    "``[[retarget]]`` (beyond the paper; :mod:`.retargets`)": RetargetSpec,
}) + """

``[settings.SECTION]``
    values of the settings tree (:mod:`paraswarm.settings`) for this scenario, e.g.
    ``[settings.sim]`` ``dt`` [s], ``wind_dt`` [s], ``max_time`` [s]
``[[fault]]``
    injected faults (beyond the paper; :mod:`.faults`): ``kind``, ``parafoil`` (1-based),
    ``t_start_s`` [s], ``duration_s`` [s, default inf] and the kind's parameters
"""

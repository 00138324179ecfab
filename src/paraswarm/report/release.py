"""``paraswarm release`` on a scenario (beyond the paper): the release plan of its stick
from a run-in (:mod:`paraswarm.planning.release`), its table, the scenario of those
releases, the map features of the regions and the run-in.

The vehicles are the scenario's (exit order = its ``[[parafoil]]`` order), the planning
model that of the loop's plan at ``t_0`` (the trim glide at ``vehicle.trim_brake`` with
``vehicle.turn_fraction`` of the turn rate; :class:`~paraswarm.models.kinematic.KinematicModel`),
the wind the known profile's mean over the descent (the forecast, or a dropsonde's profile
that arrives before the drop: :attr:`~paraswarm.scenario.schema.WindSpec.at_release`),
the terminal heading ``landing.heading_deg``.

The forecast-error margin at a release height ``H`` above the landing altitude is

    M(H) = k [ integral_{200 m}^{H} sigma_u dh / v_d  +  T hypot(sigma_s, |wbar| sigma_dir) ]

with ``k`` ``guidance.reach_margin_sigma``: the first term is the guidance's reach margin
(:func:`~paraswarm.coordination.guidance.reach_margin`: the along-wind distance of a
one-sigma Dryden gust held over the descent), the second the drift of a one-sigma
forecast error of the mean wind (``[wind.forecast_error]`` ``speed_std`` and
``direction_std_deg``; a dropsonde's own, ``[wind.sonde]``, when its profile is the one known) held over the whole descent ``T`` (the errors taken as fully
correlated in height: an upper bound; zero for an exact forecast).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..coordination.guidance import reach_margin
from ..models.kinematic import KinematicModel
from ..models.trim import glide
from ..planning.landing import LandingOCP, LandingProblem
from ..planning.release import GlideReach, NoWindow, ReachShape, ReleasePlan, plan_release, what_opens
from ..scenario.schema import parse_scenario

__all__ = ["DropRelease", "NoReleaseWindow", "forecast_margin", "plan_drop", "release_scenario", "release_table"]


class NoReleaseWindow(NoWindow):
    """No window, with what would open one in the message."""

    def __init__(self, shortfall_m: float, best: ReleasePlan, message: str):
        super().__init__(shortfall_m, best)
        self.args = (message,)


@dataclass
class DropRelease:
    """A scenario's release plan.

    Attributes
    ----------
    plan : ReleasePlan
    altitude_m : float
        Release altitude ``h`` in the scenario's frame, m.
    ground_speed : float
        m/s.
    interval_s : float
        Time between exits, s.
    margin_m : float
        The forecast-error margin ``M``, m.
    verified : list of bool
        Eq. 11 solved from each vehicle's release to its landing point (terminal
        conditions met).
    """

    plan: ReleasePlan
    altitude_m: float
    ground_speed: float
    interval_s: float
    margin_m: float
    verified: list

    def regions(self) -> list:
        """``(parafoil id, landing point id, polygon, h)`` of each vehicle's LAR (1-based ids)."""
        p = self.plan
        return [(i + 1, j + 1, p.region(j), self.altitude_m) for i, j in enumerate(p.assignment)]

    def run_in(self) -> tuple:
        """``(points (2, 2), h)`` of the run-in."""
        return self.plan.run_in_line(), self.altitude_m


def planning_model(sc) -> KinematicModel:
    """The planning model of the loop's plan at ``t_0`` (still air; the drift is the
    reach's)."""
    return KinematicModel.from_trim(None, 0.0, sc.vehicle.trim_brake, sc.vehicle.turn_fraction)


def forecast_margin(sc, tree, height_m: float, model: KinematicModel) -> float:
    """``M(H)`` of the module's docstring, m."""
    k = tree.guidance.reach_margin_sigma
    gust = float(reach_margin([height_m], model.v_d, sc.wind.turbulence, tree)[0])
    known, fe = sc.wind.at_release
    wbar = float(np.hypot(*known.mean_between(0.0, height_m)))
    T = height_m / model.v_d
    return gust + k * T * math.hypot(fe.speed_std, wbar * math.radians(fe.direction_std_deg))


def plan_drop(sc, tree, heading: float, ground_speed: float, altitude_m: float, interval_s: float
              ) -> DropRelease:
    """The release plan of the scenario's stick (:func:`~paraswarm.planning.release.plan_release`),
    each release verified by eq. 11.

    Raises
    ------
    NoReleaseWindow
        No window: the message gives the worst vehicle's shortfall and what would open
        one (:func:`~paraswarm.planning.release.what_opens`).
    """
    z_f = sc.landing.altitude
    H = altitude_m - z_f
    model = planning_model(sc)
    known = sc.wind.at_release[0]
    wind_at = lambda h: known.mean_between(0.0, h)  # noqa: E731
    margin_at = lambda h: forecast_margin(sc, tree, h, model)  # noqa: E731
    reach = GlideReach(model, H, tuple(float(v) for v in wind_at(H)), float(heading), sc.landing.heading,
                       opening_s=float(sc.vehicle.opening_s))
    M = margin_at(H)
    shape = ReachShape(reach, M)
    spacing = ground_speed * interval_s
    points = sc.landing.points_array()
    try:
        plan = plan_release(shape, points, sc.n, heading, spacing)
    except NoWindow as exc:
        o = what_opens(reach, margin_at, wind_at, points, sc.n, spacing)
        ideas = []
        ideas.append(f"release higher: from about {o.height_m + z_f:.0f} m" if o.height_m is not None else
                     f"no release up to {o.ceiling_m + z_f:.0f} m opens one on this heading")
        hd = math.degrees(o.heading) % 360.0
        ideas.append(f"heading {hd:.0f} deg opens one (worst margin {o.heading_margin_m:.0f} m)"
                     if o.heading_margin_m >= 0 else
                     f"no other heading of eight opens one (best {hd:.0f} deg, {-o.heading_margin_m:.0f} m short)")
        ideas.append(f"{o.per_pass} vehicles per pass open one" if o.per_pass > 0 else
                     "not even one vehicle per pass fits: the margin exceeds the region")
        msg = (f"the run-in at {math.degrees(heading):g} deg, {ground_speed:g} m/s, {interval_s:g} s between exits "
               f"from {altitude_m:g} m opens no window: the worst of {sc.n} vehicles is {exc.shortfall_m:.1f} m "
               f"short of its region (margin M = {M:.0f} m) at the best release; to open one: "
               + "; ".join(ideas))
        raise NoReleaseWindow(exc.shortfall_m, exc.best, msg) from None
    verified = _verify(sc, tree, plan, reach)
    return DropRelease(plan=plan, altitude_m=float(altitude_m), ground_speed=float(ground_speed),
                       interval_s=float(interval_s), margin_m=M, verified=verified)


def _verify(sc, tree, plan: ReleasePlan, reach: GlideReach) -> list:
    """Eq. 11 (``tree.landing``'s discretisation and tolerances) from each release to its
    point in the model of the region (the forecast's layers about their mean below the
    release where the forecast varies with height), posed where the vehicle's opening
    phase ends (``vehicle.opening_s``: the straight glide at the run-in heading, drifted
    by the forecast's mean over its heights)."""
    ocp = LandingOCP(tree.landing)
    model = dataclasses.replace(reach.model, w_x=reach.wind[0], w_y=reach.wind[1])
    z_f = sc.landing.altitude
    out = []
    fc = sc.wind.at_release[0]
    w_open = reach.wind if fc.uniform or reach.opening_s == 0 else fc.mean_between(reach.opened_height_m,
                                                                                   reach.height_m)
    for P, j in zip(plan.releases, plan.assignment):
        P, h = reach.after_opening(P, w_open)
        prob = LandingProblem(x0=(float(P[0]), float(P[1]), z_f + h, reach.psi0), model=model,
                              target=tuple(float(v) for v in plan.targets[j]), z_f=z_f, psi_f=reach.psi_f)
        if not fc.uniform:
            prob = prob.with_profile(fc.at)
        out.append(bool(ocp.solve_best_branch(prob).success))
    return out


def _latlon(sc, xy) -> tuple[float, float] | None:
    if sc.origin is None:
        return None
    lat, lon, _ = sc.origin.to_geodetic(np.array([xy[0]]), np.array([xy[1]]), np.array([0.0]))
    return float(np.ravel(lat)[0]), float(np.ravel(lon)[0])


def _on_map(sc, xy) -> str:
    """`` = lat, lon`` of a point (deg) on the map; empty without an ``[origin]``."""
    ll = _latlon(sc, xy)
    return "" if ll is None else f" = {ll[0]:.7f}, {ll[1]:.7f}"


def release_table(sc, drop: DropRelease) -> str:
    """The release plan as text: per vehicle its release point, landing point, margin and
    eq. 11's verdict; the window and the CARP."""
    p, r = drop.plan, drop.plan.shape.reach
    geo = sc.origin is not None
    lines = [f"release {sc.name}: {sc.n} vehicles, run-in {math.degrees(p.heading):g} deg at {drop.ground_speed:g} "
             f"m/s, exits {drop.interval_s:g} s ({p.spacing_m:.1f} m) apart, from h = {drop.altitude_m:g} m",
             f"glide: T = {r.duration:.1f} s, L = {r.path_length:.0f} m, turn radius {r.radius:.0f} m, drift "
             f"({r.drift[0]:.0f}, {r.drift[1]:.0f}) m; forecast-error margin M = {drop.margin_m:.1f} m",
             ""]
    head = f"{'vehicle':>7} {'label':<16} {'point':>5} {'x_m':>9} {'y_m':>9}"
    if geo:
        head += f" {'lat_deg':>11} {'lon_deg':>12}"
    lines.append(head + f" {'margin_m':>9} {'eq. 11':>6}")
    for i, (P, j) in enumerate(zip(p.releases, p.assignment)):
        row = f"{i + 1:>7} {sc.parafoils[i].label[:16]:<16} {j + 1:>5} {P[0]:9.1f} {P[1]:9.1f}"
        if geo:
            lat, lon = _latlon(sc, P)
            row += f" {lat:11.7f} {lon:12.7f}"
        lines.append(row + f" {p.margins[i]:9.1f} {'met' if drop.verified[i] else 'MISSED':>6}")
    s, e = p.window
    w0, w1 = p.window_points
    lines += ["",
              f"CARP (first exit): ({p.carp[0]:.1f}, {p.carp[1]:.1f}) m" + _on_map(sc, p.carp)
              + f"; worst margin {p.worst_margin_m:.1f} m; run-in offset {p.offset_m:.1f} m left of the reach centre",
              f"window: first exit from {s:.1f} m to {e:.1f} m along the run-in from the CARP, {p.window_length_m:.1f} "
              f"m = {p.window_length_m / drop.ground_speed:.1f} s long",
              f"window start ({w0[0]:.1f}, {w0[1]:.1f}) m" + _on_map(sc, w0)
              + f"; end ({w1[0]:.1f}, {w1[1]:.1f}) m" + _on_map(sc, w1)]
    return "\n".join(lines)


def release_scenario(sc, drop: DropRelease, name: str | None = None, folder: "str | Path | None" = None):
    """The scenario with the plan's releases: vehicle ``k`` (``k = 0`` the first exit) at
    its release point along the run-in and the release altitude, released at ``k``
    times the interval between exits (``release_s``: the stick leaves one after another),
    heading the run-in's, in the trim glide at ``vehicle.trim_brake`` (its body velocity
    and pitch; no roll, no rates); on the map (an ``[origin]``) the positions as ``{ lat,
    lon, height_agl_m }``.

    ``folder`` is where the scenario will be written (default: the working directory):
    a wind file of the source (``wind.file``, ``wind.sonde.file``, relative to the source's
    folder) is named relative to it, so that the written scenario reads the same file."""
    p = drop.plan
    g = glide(None, sc.vehicle.trim_brake)
    raw = copy.deepcopy(sc.raw)
    raw["name"] = name or f"{sc.name}-release"
    folder = Path(folder) if folder is not None else Path.cwd()
    wind = raw.get("wind")
    for table in (wind, wind.get("sonde") if isinstance(wind, dict) else None):
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            source = Path(sc.source)
            path = Path(table["file"])
            if not path.is_absolute():
                path = (source.parent if source.is_file() else Path.cwd()) / path
            table["file"] = Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()
    foils = []
    for i, P in enumerate(p.releases):
        if sc.origin is not None:
            lat, lon = _latlon(sc, P)
            pos = {"lat": lat, "lon": lon, "height_agl_m": float(drop.altitude_m)}
        else:
            pos = [float(P[0]), float(P[1]), float(drop.altitude_m)]
        label = sc.parafoils[i].label or f"vehicle {i + 1}"
        foils.append({"label": f"{label} exit {i + 1}", "position": pos,
                      "attitude_deg": [0.0, g.theta_deg, math.degrees(p.heading)],
                      "velocity_body": [float(v) for v in g.state[6:9]], "rates_deg": [0.0, 0.0, 0.0],
                      "release_s": float(i * drop.interval_s)})
    raw["parafoil"] = foils
    return parse_scenario(raw, source=f"{sc.source} released", base=folder)

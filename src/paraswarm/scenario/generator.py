"""A generator of realistic mass-drop scenarios.

Parafoils leave the aircraft along its track ("sticks"): release points ``spacing_m``
apart on a line crossing the approach at ``release_distance_m`` upwind of the area
centre; more than ``per_stick`` parafoils use further passes, each
``stick_offset_m`` farther upwind and ``stick_climb_m`` higher. Along a stick the
release altitudes cycle over ``levels`` heights ``altitude_stagger_m`` apart (centred on
``altitude_m``), so that neighbours differ in height and not all land at once (with one
sink rate, equal release heights mean equal landing times). Each starts in the
vehicle's steady glide at the scenario's ``trim_brake`` with a heading near the track's
(small seeded scatter), in still-air trim. Landing points fill rings about the centre
(``ring``: radii ``point_spacing_m``, 2x, ..., points at least ``point_spacing_m``
apart on each) or a square grid of that pitch, inside the landing area.
"""

from __future__ import annotations

import math

import numpy as np

from .schema import Scenario, ScenarioError, parse_scenario

__all__ = ["generate_mass_drop", "landing_points"]


def landing_points(n: int, spacing_m: float, layout: str = "rings", area_radius_m: float = 300.0) -> list[list[float]]:
    """``n`` landing points about the origin, at least ``spacing_m`` apart."""
    if layout not in ("rings", "grid"):
        raise ScenarioError(f"points layout must be 'rings' or 'grid', got {layout!r}")
    pts: list[list[float]] = []
    if layout == "rings":
        ring = 1
        while len(pts) < n:
            r = ring * spacing_m
            k = min(int(math.floor(2 * math.pi * r / spacing_m)), n - len(pts))
            off = 0.5 * (ring % 2) * 2 * math.pi / k
            pts.extend([[r * math.cos(off + 2 * math.pi * m / k), r * math.sin(off + 2 * math.pi * m / k)]
                        for m in range(k)])
            ring += 1
    else:
        side = 1
        while True:
            c = (np.arange(side) - (side - 1) / 2) * spacing_m
            grid = [[float(x), float(y)] for x in c for y in c]
            grid.sort(key=lambda p: (p[0] ** 2 + p[1] ** 2, p[0], p[1]))
            if len(grid) >= n:
                pts = grid[:n]
                break
            side += 1
    far = max(math.hypot(*p) for p in pts)
    if far > area_radius_m:
        raise ScenarioError(f"{n} landing points {spacing_m} m apart need a radius of {far:.0f} m, beyond the "
                            f"landing area's {area_radius_m} m: lower --point-spacing or raise --area-radius")
    return pts[:n]


def generate_mass_drop(n: int, seed: int = 0, *, spacing_m: float = 80.0, altitude_m: float = 1500.0,
                       altitude_stagger_m: float = 60.0, release_distance_m: float = 800.0,
                       track_heading_deg: float = 90.0, per_stick: int = 16, stick_offset_m: float = 250.0,
                       stick_climb_m: float = 150.0, points: str = "rings", point_spacing_m: float = 80.0,
                       wind_speed: float = 3.0, turbulence: str = "light", safety_distance_m: float = 50.0,
                       area_radius_m: float = 300.0, heading_scatter_deg: float = 5.0,
                       trim_brake: float = 0.25, levels: int = 4) -> Scenario:
    """A validated :class:`Scenario` of ``n`` parafoils dropped in sticks (see module doc).

    Distances in m, angles in degrees; the wind blows along +x, so upwind is -x.
    """
    from ..models.params import ParafoilParams
    from ..models.trim import trim

    if n < 1:
        raise ScenarioError(f"generate: --n must be at least 1, got {n}")
    if spacing_m < safety_distance_m:
        raise ScenarioError(f"generate: release spacing {spacing_m} m is below the safety distance "
                            f"{safety_distance_m} m; parafoils would start in conflict")
    if levels < 1:
        raise ScenarioError(f"generate: levels must be at least 1, got {levels}")
    if per_stick < 1:
        raise ScenarioError(f"generate: per_stick must be at least 1, got {per_stick}")
    rng = np.random.default_rng(seed)
    tp = trim(ParafoilParams(), trim_brake, 0.0)
    u, v, w = (float(c) for c in tp.state[6:9])  # state: position, Euler angles, body velocity, rates
    theta_deg = math.degrees(float(tp.state[4]))
    track = math.radians(track_heading_deg)
    along = np.array([math.cos(track), math.sin(track)])
    parafoils = []
    for k in range(n):
        stick, slot = divmod(k, per_stick)
        m = min(per_stick, n - stick * per_stick)
        s = (slot - (m - 1) / 2) * spacing_m
        base = np.array([-(release_distance_m + stick * stick_offset_m), 0.0])
        xy = base + s * along
        h = altitude_m + stick * stick_climb_m + (slot % levels - (levels - 1) / 2) * altitude_stagger_m
        psi = track_heading_deg + float(rng.normal(0.0, heading_scatter_deg))
        parafoils.append({"label": f"stick {stick + 1} #{slot + 1}", "position": [float(xy[0]), float(xy[1]), h],
                          "attitude_deg": [0.0, theta_deg, psi], "velocity_body": [u, v, w],
                          "rates_deg": [0.0, 0.0, 0.0]})
    raw = {
        "name": f"massdrop-{n}-s{seed}",
        "seed": int(seed),
        "wind": {"speed": wind_speed, "turbulence": turbulence},
        "landing": {"center": [0.0, 0.0], "area_radius": area_radius_m, "safety_distance": safety_distance_m,
                    "altitude": 0.0, "heading_deg": 180.0,
                    "points": landing_points(n, point_spacing_m, points, area_radius_m)},
        "vehicle": {"aero_dispersion": 0.05, "trim_brake": trim_brake, "turn_fraction": 0.8},
        "rates": {"guidance_hz": 0.1, "control_hz": 1.0},
        "parafoil": parafoils,
    }
    return parse_scenario(raw, source=f"generate --n {n} --seed {seed}")

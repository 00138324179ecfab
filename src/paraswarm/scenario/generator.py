"""A generator of realistic mass-drop scenarios.

The aircraft flies along ``track_heading_deg`` (default +y, across the wind) and the
formation is centred ``release_distance_m`` upwind (-x) of the area centre. Three
release formations (``layout``):

``stick`` (default)
    Parafoils leave the aircraft along its track: release points ``spacing_m`` apart on
    a line crossing the approach; more than ``per_stick`` parafoils use further passes,
    parallel sticks each ``stick_offset_m`` farther upwind and ``stick_climb_m`` higher.
    Along a stick the release heights cycle over ``levels`` heights ``height_step_m``
    apart (default 60 m), centred on ``altitude_m`` plus the stick's climb.
``grid``
    A compact near-square grid, ``spacing_m`` between neighbours: ``ceil(sqrt(n))``
    columns along the track, as many rows across it as needed, the last row (if short)
    centred. The heights cycle over ``levels`` heights ``height_step_m`` apart (default
    5 m: nearly one height) centred on ``altitude_m``, level ``(column + row * m) mod
    levels`` with ``m = max(1, levels // 2)``, so that grid neighbours differ in height.
``cluster``
    A random cluster: points drawn uniformly (seeded) in a disc and kept if at least
    ``spacing_m`` from every point kept so far (random sequential addition, a
    Poisson-disc sample). The disc's radius fits ``n`` discs of diameter ``spacing_m``
    at a packing fraction of 0.35; should the draws not fill it (after ``200 n + 1000``
    candidates), it grows by 10 % and the drawing starts again. Parafoil ``k``'s height
    is level ``k mod levels``, the levels as for the grid.

Within a stick, a grid or a cluster, neighbours differ in height so that not all land
at once (with one sink rate, equal release heights mean equal landing times). Every
generated pair is released at least ``safety_distance_m`` apart in 3-D; a formation
that is not raises :class:`ScenarioError` naming the options to change. Each parafoil
starts in the vehicle's steady glide at the scenario's ``trim_brake`` with a heading
near the track's (seeded Gaussian scatter of ``heading_scatter_deg``), in still-air
trim.

Landing points (``points``) fill rings about the centre (``rings``: radii
``point_spacing_m``, 2x, ..., points at least ``point_spacing_m`` apart on each; or, with
``rings = K``, exactly K rings ``point_spacing_m`` apart, the inner one the smallest
that holds the points) or a square grid of that pitch, nearest the centre first,
inside the landing area.
"""

from __future__ import annotations

import difflib
import math

import numpy as np

from ..wind.field import TURBULENCE_FIELDS
from .schema import Scenario, ScenarioError, parse_scenario, release_conflicts

__all__ = ["LAYOUTS", "POINT_LAYOUTS", "TURBULENCE", "generate_mass_drop", "landing_points"]

#: Release formations of :func:`generate_mass_drop`.
LAYOUTS: tuple[str, ...] = ("stick", "grid", "cluster")
#: Landing-point layouts of :func:`landing_points`.
POINT_LAYOUTS: tuple[str, ...] = ("rings", "grid")
#: Turbulence levels a generated scenario may ask for.
TURBULENCE: tuple[str, ...] = ("none", "light", "moderate", "severe")

#: Default height step between release levels, m, by layout.
_HEIGHT_STEP = {"stick": 60.0, "grid": 5.0, "cluster": 5.0}
#: Packing fraction the cluster's disc is sized for (random sequential addition jams near 0.547).
_CLUSTER_PACKING = 0.35


def _choice(value: str, choices: tuple[str, ...], option: str) -> str:
    if value in choices:
        return value
    close = difflib.get_close_matches(str(value), choices, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ScenarioError(f"generate: {option} must be one of {', '.join(choices)}; got {value!r}{hint}")


def _ring_counts(n: int, spacing_m: float, k_rings: int) -> tuple[float, list[int]]:
    """The inner radius and the point counts of ``n`` points on ``k_rings`` rings.

    The rings are ``spacing_m`` apart; the inner radius is the smallest, at least
    ``spacing_m``, at which the rings hold ``n`` points at least ``spacing_m`` apart
    (chord), and the points are shared in proportion to each ring's capacity.
    """
    s = spacing_m

    def capacity(r: float) -> int:
        return 1 if 2 * r < s else math.floor(math.pi / math.asin(min(1.0, s / (2 * r))) + 1e-9)

    def caps(r0: float) -> list[int]:
        return [capacity(r0 + j * s) for j in range(k_rings)]

    # the capacities change where a ring's radius is s / (2 sin(pi / m)) for some count m
    cands = {s}
    for j in range(k_rings):
        for m in range(2, n + 1):
            r0 = s / (2 * math.sin(math.pi / m)) - j * s
            if r0 > s:
                cands.add(r0)
    r0 = next(r for r in sorted(cands) if sum(caps(r)) >= n)
    c = caps(r0)
    r0 *= 1.0 + 1e-9  # the chords at least spacing_m after rounding
    counts = [1] * k_rings  # every ring gets one, the rest in proportion to the room left
    rest, room = n - k_rings, [ci - 1 for ci in c]
    if rest > 0:
        share = [rest * ri / sum(room) for ri in room]
        add = [math.floor(x) for x in share]
        for j in sorted(range(k_rings), key=lambda j: (-(share[j] - add[j]), j))[: rest - sum(add)]:
            add[j] += 1
        counts = [a + b for a, b in zip(counts, add)]
    return r0, counts


def landing_points(n: int, spacing_m: float, layout: str = "rings", area_radius_m: float = 300.0,
                   rings: int | None = None) -> list[list[float]]:
    """``n`` landing points about the origin, at least ``spacing_m`` apart.

    Parameters
    ----------
    n : int
        Number of points.
    spacing_m : float
        Least distance between points (the rings' and the grid's pitch), m.
    layout : {"rings", "grid"}
        Concentric rings or a square grid, nearest the centre first.
    area_radius_m : float
        Landing-area radius; a point beyond it is an error, m.
    rings : int, optional
        With ``layout="rings"``: exactly this many rings, ``spacing_m`` apart, the inner
        one as small as holds the points (at least ``spacing_m``). By default ring ``j``
        has radius ``j * spacing_m`` and as many points as fit, filling outwards.

    Returns
    -------
    list of [float, float]
        The points [x, y], m.

    Raises
    ------
    ScenarioError
        An unknown layout, ``rings`` with the grid, ``rings`` above ``n``, or a point
        outside the area.
    """
    _choice(layout, POINT_LAYOUTS, "--points")
    pts: list[list[float]] = []
    if rings is not None:
        if layout != "rings":
            raise ScenarioError(f"generate: --rings applies to --points rings, not --points {layout}")
        if not 1 <= rings <= n:
            raise ScenarioError(f"generate: --rings must lie between 1 and the number of points {n}, got {rings}")
        r0, counts = _ring_counts(n, spacing_m, rings)
        for j, k in enumerate(counts):
            r = r0 + j * spacing_m
            off = math.pi / k * ((j + 1) % 2)
            pts.extend([[r * math.cos(off + 2 * math.pi * m / k), r * math.sin(off + 2 * math.pi * m / k)]
                        for m in range(k)])
    elif layout == "rings":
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
        fewer = ", use more --rings" if rings is not None else ""
        raise ScenarioError(f"{n} landing points {spacing_m} m apart need a radius of {far:.0f} m, beyond the "
                            f"landing area's {area_radius_m} m: lower --point-spacing{fewer} or raise --area-radius")
    return pts[:n]


def _grid(n: int, spacing_m: float, levels: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Along- and across-track offsets, height levels and labels of the grid."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    m = max(1, levels // 2)
    off, lev, labels = [], [], []
    for k in range(n):
        row, col = divmod(k, cols)
        in_row = min(cols, n - row * cols)
        off.append(((col - (in_row - 1) / 2) * spacing_m, (row - (rows - 1) / 2) * spacing_m))
        lev.append((col + row * m) % levels)
        labels.append(f"grid row {row + 1} #{col + 1}")
    return np.array(off, dtype=float), np.array(lev), labels


def _cluster(n: int, spacing_m: float, levels: int, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Offsets (random sequential addition in a disc), height levels and labels."""
    radius = max(0.5 * spacing_m * (math.sqrt(n / _CLUSTER_PACKING) - 1.0), 0.0)
    budget = 200 * n + 1000
    while True:
        kept = np.empty((n, 2))
        count = tries = 0
        while count < n and tries < budget:
            batch = 256
            r = radius * np.sqrt(rng.random(batch))
            a = 2 * math.pi * rng.random(batch)
            for p in np.column_stack([r * np.cos(a), r * np.sin(a)]):
                tries += 1
                if count == 0 or np.min(np.hypot(*(kept[:count] - p).T)) >= spacing_m:
                    kept[count] = p
                    count += 1
                    if count == n:
                        break
                if tries >= budget:
                    break
        if count == n:
            break
        radius *= 1.1
    return kept, np.arange(n) % levels, [f"cluster #{k + 1}" for k in range(n)]


def generate_mass_drop(n: int, seed: int = 0, *, layout: str = "stick", spacing_m: float = 80.0,
                       altitude_m: float = 1500.0, height_step_m: float | None = None, levels: int = 4,
                       release_distance_m: float = 800.0, track_heading_deg: float = 90.0,
                       per_stick: int = 16, stick_offset_m: float = 250.0, stick_climb_m: float = 150.0,
                       points: str = "rings", point_spacing_m: float = 80.0, rings: int | None = None,
                       wind_speed: float = 3.0, turbulence: str = "light", safety_distance_m: float = 50.0,
                       area_radius_m: float = 300.0, heading_scatter_deg: float = 5.0,
                       trim_brake: float = 0.25, turbulence_field: str = "shared") -> Scenario:
    """A validated :class:`Scenario` of ``n`` parafoils dropped in a formation (module doc).

    Distances in m, angles in degrees; the wind blows along +x, so upwind is -x.

    Parameters
    ----------
    n : int
        Number of parafoils, >= 1.
    seed : int
        Seed of the heading scatter and of the cluster's draws; the scenario's ``seed``.
    layout : {"stick", "grid", "cluster"}
        Release formation.
    spacing_m : float
        Release spacing: along a stick, between grid neighbours, the least in a
        cluster; at least ``safety_distance_m``.
    altitude_m : float
        Centre of the release heights (of the first stick).
    height_step_m : float, optional
        Height between release levels; default 60 m for ``stick``, 5 m for ``grid`` and
        ``cluster``.
    levels : int
        Number of release heights.
    release_distance_m, track_heading_deg : float
        The formation's centre upwind of the area centre, and the aircraft's track.
    per_stick : int
        Parafoils per stick (``stick`` only).
    stick_offset_m, stick_climb_m : float
        Each further stick this much farther upwind and higher (``stick`` only).
    points, point_spacing_m, rings, area_radius_m
        The landing points (:func:`landing_points`) and the area radius d_f.
    wind_speed : float
        Known constant wind along +x, m/s.
    turbulence : {"none", "light", "moderate", "severe"}
        Dryden level.
    turbulence_field : {"shared", "per-vehicle"}
        The turbulence world: one field every vehicle flies through (the default: nearby
        vehicles meet nearly the same gust), or every vehicle its own realisation (the
        seed paper's).
    safety_distance_m : float
        d_s.
    heading_scatter_deg : float
        Standard deviation of the release headings about the track.
    trim_brake : float
        The vehicle's planning trim, and the glide each parafoil starts in.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        A bad option (the message names it and the fix) or a formation that starts two
        parafoils within ``safety_distance_m``.
    """
    from ..models.params import ParafoilParams
    from ..models.trim import trim

    layout = _choice(layout, LAYOUTS, "--layout")
    turbulence = _choice(turbulence, TURBULENCE, "--turbulence")
    turbulence_field = _choice(turbulence_field, TURBULENCE_FIELDS, "--turbulence-field")
    if n < 1:
        raise ScenarioError(f"generate: --n must be at least 1, got {n}")
    if seed < 0:
        raise ScenarioError(f"generate: --seed must be at least 0, got {seed}")
    if spacing_m < safety_distance_m:
        raise ScenarioError(f"generate: --spacing {spacing_m:g} m is below the safety distance "
                            f"{safety_distance_m:g} m (--safety-distance); parafoils would start in conflict: "
                            f"raise --spacing or lower --safety-distance")
    if levels < 1:
        raise ScenarioError(f"generate: --levels must be at least 1, got {levels}")
    if per_stick < 1:
        raise ScenarioError(f"generate: --per-stick must be at least 1, got {per_stick}")
    step = _HEIGHT_STEP[layout] if height_step_m is None else float(height_step_m)
    if not step >= 0:
        raise ScenarioError(f"generate: --height-step must be at least 0, got {height_step_m}")
    rng = np.random.default_rng(seed)
    tp = trim(ParafoilParams(), trim_brake, 0.0)
    u, v, w = (float(c) for c in tp.state[6:9])  # state: position, Euler angles, body velocity, rates
    theta_deg = math.degrees(float(tp.state[4]))
    track = math.radians(track_heading_deg)
    along = np.array([math.cos(track), math.sin(track)])
    across = np.array([-along[1], along[0]])  # left of the track: upwind (-x) for the default heading
    centre = np.array([-release_distance_m, 0.0])
    if layout == "stick":
        xy, heights, labels = [], [], []
        for k in range(n):
            stick, slot = divmod(k, per_stick)
            m = min(per_stick, n - stick * per_stick)
            s = (slot - (m - 1) / 2) * spacing_m
            base = np.array([-(release_distance_m + stick * stick_offset_m), 0.0])
            xy.append(base + s * along)
            heights.append(altitude_m + stick * stick_climb_m + (slot % levels - (levels - 1) / 2) * step)
            labels.append(f"stick {stick + 1} #{slot + 1}")
    else:
        if layout == "grid":
            off, lev, labels = _grid(n, spacing_m, levels)
        else:
            off, lev, labels = _cluster(n, spacing_m, levels, np.random.default_rng(np.random.SeedSequence([seed, 1])))
        xy = [centre + a * along + b * across for a, b in off]
        heights = [altitude_m + (int(lv) - (levels - 1) / 2) * step for lv in lev]
    positions = [[float(p[0]), float(p[1]), float(h)] for p, h in zip(xy, heights)]
    bad = release_conflicts(positions, safety_distance_m)
    if len(bad):
        i, j, d = int(bad[0, 0]), int(bad[0, 1]), float(bad[0, 2])
        fix = "raise --stick-offset or --stick-climb" if layout == "stick" else "raise --spacing"
        raise ScenarioError(f"generate: parafoils {i + 1} ({labels[i]}) and {j + 1} ({labels[j]}) would be released "
                            f"{d:.1f} m apart, within the safety distance {safety_distance_m:g} m: {fix} or "
                            f"lower --safety-distance")
    parafoils = []
    for pos, label in zip(positions, labels):
        psi = track_heading_deg + float(rng.normal(0.0, heading_scatter_deg))
        parafoils.append({"label": label, "position": pos, "attitude_deg": [0.0, theta_deg, psi],
                          "velocity_body": [u, v, w], "rates_deg": [0.0, 0.0, 0.0]})
    tag = "" if layout == "stick" else f"{layout}-"
    raw = {
        "name": f"massdrop-{tag}{n}-s{seed}",
        "seed": int(seed),
        "wind": {"speed": wind_speed, "turbulence": turbulence, "turbulence_field": turbulence_field},
        "landing": {"center": [0.0, 0.0], "area_radius": area_radius_m, "safety_distance": safety_distance_m,
                    "altitude": 0.0, "heading_deg": 180.0,
                    "points": landing_points(n, point_spacing_m, points, area_radius_m, rings)},
        "vehicle": {"aero_dispersion": 0.05, "trim_brake": trim_brake, "turn_fraction": 0.8},
        "rates": {"guidance_hz": 0.1, "control_hz": 1.0},
        "parafoil": parafoils,
    }
    source = f"generate --n {n} --seed {seed}" + ("" if layout == "stick" else f" --layout {layout}")
    return parse_scenario(raw, source=source)

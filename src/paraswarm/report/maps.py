"""Maps of a drop on the map (beyond the paper): ``drop.kml`` for Google Earth and
``drop.geojson`` (RFC 7946), written by ``paraswarm plan`` and ``paraswarm run`` for a
scenario with an ``[origin]``.

Both files hold the same features, every coordinate WGS-84 longitude, latitude and
altitude above mean sea level (absolute altitude in KML; 3-D positions in GeoJSON, in
RFC 7946's longitude-latitude order), converted from the local frame by
:meth:`~paraswarm.scenario.geodetic.OriginSpec.to_geodetic`:

* ``landing_point``: each landing point, on the landing altitude;
* ``release``: each parafoil's release position;
* ``planned_track``: each parafoil's planned trajectory at ``t_0`` (a 3-D line);
* ``flown_track``: each flown vehicle's trajectory, every logged sample (a 3-D line);
* ``touchdown``: where each flown vehicle touched down;
* ``release_region``: a vehicle's launch acceptability region at its release altitude
  (a polygon; ``paraswarm release``);
* ``run_in``: the aircraft's run-in at the release altitude (a line; ``paraswarm release``);
* ``footprint``: each flown vehicle's failure footprint, a line through the touchdowns
  of its open-loop glides along the flight, on the landing altitude
  (:mod:`~paraswarm.report.footprint`).

A GeoJSON feature's ``properties`` name its ``kind``, the ``parafoil`` (1-based) or the
landing ``point`` (1-based) and a ``name``; a KML placemark has the same ``name``, in a
folder per kind.
"""

from __future__ import annotations

import os
from pathlib import Path

import geojson
import numpy as np
import simplekml

__all__ = ["MAP_FILES", "map_features", "write_maps"]

#: The files :func:`write_maps` writes.
MAP_FILES = ("drop.kml", "drop.geojson")
#: Decimal places of the GeoJSON coordinates (1e-9 deg: 0.1 mm).
PRECISION = 9

_FOLDERS = {"landing_point": "landing points", "release": "releases", "planned_track": "planned tracks",
            "flown_track": "flown tracks", "touchdown": "touchdowns", "release_region": "release regions",
            "run_in": "run-in", "footprint": "failure footprints"}
_COLORS = {"landing_point": simplekml.Color.green, "release": simplekml.Color.yellow,
           "planned_track": simplekml.Color.cyan, "flown_track": simplekml.Color.red,
           "touchdown": simplekml.Color.red, "release_region": simplekml.Color.orange,
           "run_in": simplekml.Color.white, "footprint": simplekml.Color.magenta}
#: The kinds drawn as lines and as polygons (the others are points).
_LINES = ("planned_track", "flown_track", "run_in", "footprint")
_POLYGONS = ("release_region",)


def map_features(sc, planned=None, flown=None, touchdowns=None, regions=None, run_in=None,
                 footprints=None) -> list[dict]:
    """The features of a drop as plain data: ``{"kind", "name", "parafoil" or "point",
    "coordinates"}``, coordinates ``[(lon_deg, lat_deg, alt_msl_m), ...]``.

    Parameters
    ----------
    sc : Scenario
        A scenario with an ``origin``.
    planned : list of (int, array_like, array_like, array_like), optional
        ``(parafoil id, x, y, h)`` of each planned trajectory, m.
    flown : ndarray, optional
        Trajectory rows (``t, id, x, y, h, ...``; :data:`~.outputs.TRAJECTORY_COLUMNS`).
    touchdowns : list of (int, float, float), optional
        ``(parafoil id, x, y)`` of each touchdown, m (a NaN position is left out).
    regions : list of (int, int, array_like, float), optional
        ``(parafoil id, landing point id, polygon (k, 2), h)`` of each launch
        acceptability region, m (the polygon closed on writing).
    run_in : (array_like, float), optional
        ``(points (k, 2), h)`` of the run-in, m.
    footprints : list of (int, array_like, array_like), optional
        ``(parafoil id, x, y)`` of each vehicle's failure footprint points in time
        order, m (NaN points left out; a vehicle with fewer than two points has no line).
    """
    o = sc.origin
    z_f = sc.landing.altitude

    def geo(x, y, h) -> list[tuple[float, float, float]]:
        lat, lon, alt = o.to_geodetic(np.atleast_1d(np.asarray(x, dtype=float)),
                                      np.atleast_1d(np.asarray(y, dtype=float)),
                                      np.atleast_1d(np.asarray(h, dtype=float)))
        return [(float(a), float(b), float(c)) for a, b, c in zip(lon, lat, alt)]

    out = []
    for k, (x, y) in enumerate(sc.landing.points):
        out.append({"kind": "landing_point", "point": k + 1, "name": f"landing point {k + 1}",
                    "coordinates": geo(x, y, z_f)})
    for i, p in enumerate(sc.parafoils):
        name = f"release {i + 1}" + (f" ({p.label})" if p.label else "")
        out.append({"kind": "release", "parafoil": i + 1, "name": name, "coordinates": geo(*p.position)})
    for pid, x, y, h in planned or ():
        out.append({"kind": "planned_track", "parafoil": int(pid), "name": f"planned {int(pid)}",
                    "coordinates": geo(x, y, h)})
    if flown is not None and len(flown):
        for pid in np.unique(flown[:, 1]).astype(int):
            r = flown[flown[:, 1] == pid]
            out.append({"kind": "flown_track", "parafoil": int(pid), "name": f"flown {pid}",
                        "coordinates": geo(r[:, 2], r[:, 3], r[:, 4])})
    for pid, x, y in touchdowns or ():
        if np.isfinite(x) and np.isfinite(y):
            out.append({"kind": "touchdown", "parafoil": int(pid), "name": f"touchdown {int(pid)}",
                        "coordinates": geo(x, y, z_f)})
    for pid, point, poly, h in regions or ():
        xy = np.asarray(poly, dtype=float).reshape(-1, 2)
        if len(xy) < 3:
            continue
        if not np.allclose(xy[0], xy[-1]):
            xy = np.vstack([xy, xy[:1]])
        out.append({"kind": "release_region", "parafoil": int(pid), "point": int(point),
                    "name": f"release region {int(pid)} (landing point {int(point)})",
                    "coordinates": geo(xy[:, 0], xy[:, 1], np.full(len(xy), h))})
    if run_in is not None:
        xy = np.asarray(run_in[0], dtype=float).reshape(-1, 2)
        out.append({"kind": "run_in", "name": "run-in", "coordinates": geo(xy[:, 0], xy[:, 1],
                                                                             np.full(len(xy), run_in[1]))})
    for pid, x, y in footprints or ():
        x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() >= 2:
            out.append({"kind": "footprint", "parafoil": int(pid), "name": f"footprint {int(pid)}",
                        "coordinates": geo(x[ok], y[ok], np.full(int(ok.sum()), z_f))})
    return out


def _kml(sc, features) -> str:
    kml = simplekml.Kml(name=f"{sc.name}: a paraswarm drop")
    folders, styles = {}, {}
    for f in features:
        kind = f["kind"]
        if kind not in folders:
            folders[kind] = kml.newfolder(name=_FOLDERS[kind])
            styles[kind] = simplekml.Style()
            if kind in _LINES or kind in _POLYGONS:
                styles[kind].linestyle.color = _COLORS[kind]
                styles[kind].linestyle.width = 2
                if kind in _POLYGONS:
                    styles[kind].polystyle.fill = 0
            else:
                styles[kind].iconstyle.color = _COLORS[kind]
        if kind in _LINES:
            g = folders[kind].newlinestring(name=f["name"], coords=f["coordinates"])
        elif kind in _POLYGONS:
            g = folders[kind].newpolygon(name=f["name"], outerboundaryis=f["coordinates"])
        else:
            g = folders[kind].newpoint(name=f["name"], coords=f["coordinates"])
        g.style = styles[kind]
        g.altitudemode = simplekml.AltitudeMode.absolute
        g.description = f"{kind}; altitude above mean sea level"
    return kml.kml()


def _geojson(sc, features) -> str:
    feats = []
    for f in features:
        props = {k: v for k, v in f.items() if k != "coordinates"}
        if f["kind"] in _LINES:
            geom = geojson.LineString(f["coordinates"], precision=PRECISION)
        elif f["kind"] in _POLYGONS:
            geom = geojson.Polygon([f["coordinates"]], precision=PRECISION)
        else:
            geom = geojson.Point(f["coordinates"][0], precision=PRECISION)
        feats.append(geojson.Feature(geometry=geom, properties=props))
    fc = geojson.FeatureCollection(feats, name=sc.name)
    return geojson.dumps(fc)


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_maps(out: "str | Path", sc, planned=None, flown=None, touchdowns=None, regions=None, run_in=None,
               stem: str = "drop", footprints=None) -> list[str]:
    """Write ``drop.kml`` and ``drop.geojson`` (``stem`` for ``drop``) into ``out``
    (arguments as :func:`map_features`'); returns the file names, none for a scenario
    without origin."""
    if getattr(sc, "origin", None) is None:
        return []
    out = Path(out)
    features = map_features(sc, planned, flown, touchdowns, regions, run_in, footprints)
    names = [f"{stem}.kml", f"{stem}.geojson"]
    _write(out / names[0], _kml(sc, features))
    _write(out / names[1], _geojson(sc, features) + "\n")
    return names

"""The forecast's wind by height read from a file (``[wind] profile = "file"``; beyond the
seed paper, whose wind is constant and known).

Three formats, each read into rows ``(height m above the drop zone's ground, speed m/s,
direction deg)`` with increasing heights, the direction in the project's convention: the
direction the wind blows **toward**, counter-clockwise from ``+x`` = east (the scenario's
``direction_deg``; :mod:`.profile`). The scenario turns the rows into a ``table``
profile (:class:`.profile.WindProfile`), so the guidance, the truth and the forecast
error use them as an inline table.

``csv`` (:func:`read_csv`)
    A header row naming three columns, then one row per height. The header states the
    height's reference, the speed's unit and the direction's convention:

    * height: ``height_agl_m`` (above the drop zone's ground: the origin's ground, the
      local frame's ``h = 0``) or ``altitude_msl_m`` (above mean sea level: needs
      ``[origin] ground_msl_m``);
    * speed: ``speed_mps`` (m/s) or ``speed_kt`` (knots, 1 kt = 1852/3600 m/s);
    * direction: ``direction_deg`` (toward, counter-clockwise from ``+x``, the project's)
      or ``direction_from_deg`` (meteorological: the direction the wind blows FROM,
      clockwise from true north; needs ``[origin]`` to know where north is).

    Blank lines and lines starting with ``#`` are skipped; heights must increase.

``sounding`` (:func:`read_sounding`)
    A radiosonde or dropsonde sounding as the University of Wyoming's sounding archive
    lists it (``TEXT:LIST``): a header line with the columns ``PRES HGHT TEMP DWPT ...
    DRCT SKNT ...``, a units line, a dashed line, then one fixed-width row per level
    (blank where a value is missing). ``HGHT`` is geopotential height above mean sea
    level (gpm), ``DRCT`` the meteorological direction (FROM, clockwise from true
    north), ``SKNT`` the speed in knots. Levels without ``HGHT``, ``DRCT`` or ``SKNT``
    are skipped, and a level at a height already given is dropped. One sounding per
    file; the ``Station information`` block after it is ignored. Needs ``[origin]``.

``grib2`` (:func:`read_grib2`)
    A gridded forecast (GRIB edition 2, read with ecCodes through cfgrib and xarray) on a
    regular latitude/longitude grid: the wind components ``u`` (eastward) and ``v``
    (northward), earth-relative, on pressure levels (``isobaricInhPa``) with the
    geopotential ``z`` (m^2/s^2) or geopotential height ``gh`` (gpm) on the same levels,
    and/or on heights above ground (``heightAboveGround``: ``u``/``v``, ``10u``/``10v``,
    ``100u``/``100v``). Every level's ``u``, ``v`` and height are interpolated bilinearly
    in latitude and longitude to the drop zone (the ``[origin]``), which must lie inside
    the grid; one valid time per file. A height-above-ground level is taken as above
    the drop zone's ground (the model's terrain is not the drop zone's).

Conversions (every reader):

* knots to m/s: ``speed_mps = speed_kt * 1852 / 3600``;
* FROM, clockwise from north to TOWARD, counter-clockwise from east:
  ``direction_deg = (270 - from_deg) mod 360`` (a wind from the north, 0, blows toward
  the south, 270; from the west, 270, toward the east, 0);
* components to speed and direction: ``speed = hypot(u, v)``,
  ``direction_deg = atan2(v, u)`` in deg, mod 360;
* geopotential to geopotential height: ``Z = z / g0`` with ``g0 = 9.80665 m/s^2``;
  geopotential height to geometric height above mean sea level:
  ``H = R Z / (R - Z)``, ``R = 6 371 008.8 m`` (the mean Earth radius; the two differ by
  0.6 m at 2 km);
* above mean sea level to above the drop zone's ground: ``h = H - ground_msl_m``.

The local frame has no meridian convergence: ``+y`` is taken as true north over the
whole drop (the origin's), as :mod:`paraswarm.scenario.geodetic` does.
"""

from __future__ import annotations

import csv
import logging
import math
import warnings
from pathlib import Path

import numpy as np

__all__ = [
    "FORMATS",
    "SUFFIXES",
    "WindFileError",
    "KNOT_MPS",
    "toward_from_meteorological",
    "geometric_from_geopotential",
    "format_of",
    "read_csv",
    "read_sounding",
    "read_grib2",
    "read_wind_file",
    "above",
]

FORMATS = ("csv", "sounding", "grib2")  #: the file formats
#: The format a file's suffix stands for, where ``format`` is not given.
SUFFIXES = {".csv": "csv", ".txt": "sounding", ".grib2": "grib2", ".grb2": "grib2", ".grib": "grib2",
            ".grb": "grib2"}
KNOT_MPS = 1852.0 / 3600.0  #: one knot, m/s
G0 = 9.80665  #: standard gravity, m/s^2 (geopotential to geopotential height)
EARTH_RADIUS_M = 6_371_008.8  #: mean Earth radius, m (geopotential height to geometric)

_HEIGHT_COLUMNS = ("height_agl_m", "altitude_msl_m")
_SPEED_COLUMNS = ("speed_mps", "speed_kt")
_DIRECTION_COLUMNS = ("direction_deg", "direction_from_deg")
_U_NAMES = ("u", "10u", "100u")
_V_NAMES = ("v", "10v", "100v")


class WindFileError(ValueError):
    """A wind file that cannot be used; the message is one line naming the file, what is
    wrong and how to fix it."""


def toward_from_meteorological(from_deg):
    """The project's direction (toward, counter-clockwise from east, deg in [0, 360)) of a
    meteorological direction ``from_deg`` (FROM, clockwise from true north):
    ``(270 - from_deg) mod 360``."""
    return np.mod(270.0 - np.asarray(from_deg, dtype=float), 360.0)


def geometric_from_geopotential(z_gpm):
    """Geometric height above mean sea level, m, of geopotential height ``z_gpm`` (gpm):
    ``R Z / (R - Z)`` with the mean Earth radius ``R``."""
    z = np.asarray(z_gpm, dtype=float)
    return EARTH_RADIUS_M * z / (EARTH_RADIUS_M - z)


def format_of(path: "str | Path", fmt: "str | None" = None) -> str:
    """The format of the file ``path``: ``fmt`` if given, else its suffix's (:data:`SUFFIXES`).

    Raises
    ------
    WindFileError
        ``fmt`` not one of :data:`FORMATS`, or no ``fmt`` and a suffix that names none.
    """
    if fmt is not None:
        if fmt not in FORMATS:
            raise WindFileError(f"unknown wind file format {fmt!r}; use one of {', '.join(FORMATS)}")
        return fmt
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise WindFileError(f"{Path(path).name}: cannot tell the format from the suffix {suffix!r} (known: "
                            f"{', '.join(SUFFIXES)}); give wind.format = one of {', '.join(FORMATS)}")
    return SUFFIXES[suffix]


def _off_the_map(name: str, what: str) -> WindFileError:
    """The error about ``what`` of file ``name``, which needs the drop zone on the map."""
    return WindFileError(f"{name}: {what} needs the drop zone on the map; add an [origin] table (latitude_deg, "
                         "longitude_deg, ground_msl_m)")


def _rows(heights, speeds, directions) -> np.ndarray:
    """Rows ``(m, 3)`` sorted by height, the first of equal heights kept."""
    rows = np.column_stack([np.asarray(heights, float), np.asarray(speeds, float), np.asarray(directions, float)])
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    keep = np.concatenate([[True], np.diff(rows[:, 0]) > 0]) if len(rows) else np.zeros(0, bool)
    return rows[keep]


def read_csv(path: "str | Path", ground_msl_m: "float | None" = None, on_map: bool = False) -> np.ndarray:
    """The rows of a CSV wind file (the module's ``csv`` format).

    Parameters
    ----------
    path : str or Path
    ground_msl_m : float, optional
        The drop zone's ground above mean sea level, m (needed by ``altitude_msl_m``).
    on_map : bool
        The local frame is on the map (``+y`` north; needed by ``direction_from_deg``).

    Returns
    -------
    numpy.ndarray, shape (m, 3)
        ``(height above the drop zone's ground m, speed m/s, direction deg)``, the
        direction toward, counter-clockwise from ``+x``.

    Raises
    ------
    WindFileError
        Unreadable file, a header without one column of each kind, a row that is not
        three finite numbers, a negative speed, heights that do not increase, no rows.
    """
    p = Path(path)
    name = p.name
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise WindFileError(f"{name}: cannot read the wind file: {exc}") from None
    lines = [(k + 1, line) for k, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise WindFileError(f"{name}: no header row; start with e.g. height_agl_m,speed_mps,direction_deg")
    line_no, header_line = lines[0]
    header = [c.strip() for c in next(csv.reader([header_line]))]
    kinds = (("height", _HEIGHT_COLUMNS), ("speed", _SPEED_COLUMNS), ("direction", _DIRECTION_COLUMNS))
    cols = {}
    for kind, names in kinds:
        found = [c for c in header if c in names]
        if len(found) != 1:
            raise WindFileError(f"{name} line {line_no}: the header {','.join(header)!r} needs exactly one {kind} "
                                f"column, one of {', '.join(names)} (e.g. height_agl_m,speed_mps,direction_deg)")
        cols[kind] = found[0]
    if len(header) != 3:
        raise WindFileError(f"{name} line {line_no}: expected three columns (height, speed, direction), got "
                            f"{len(header)}: {','.join(header)!r}")
    if cols["height"] == "altitude_msl_m" and ground_msl_m is None:
        raise _off_the_map(name, "altitude_msl_m (heights above mean sea level)")
    if cols["direction"] == "direction_from_deg" and not on_map:
        raise _off_the_map(name, "direction_from_deg (a compass direction)")
    idx = {kind: header.index(c) for kind, c in cols.items()}
    out = []
    for line_no, line in lines[1:]:
        cells = [c.strip() for c in next(csv.reader([line]))]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise WindFileError(f"{name} line {line_no}: expected three numbers ({','.join(header)}), got {line!r}")
        h, s, d = values[idx["height"]], values[idx["speed"]], values[idx["direction"]]
        if s < 0:
            raise WindFileError(f"{name} line {line_no}: the speed must be >= 0, got {s!r}")
        if out and h <= out[-1][0]:
            raise WindFileError(f"{name} line {line_no}: heights must increase, got {h!r} after {out[-1][0]!r}")
        out.append((h, s, d))
    if not out:
        raise WindFileError(f"{name}: no rows after the header; add one row per height")
    rows = np.asarray(out, dtype=float)
    if cols["height"] == "altitude_msl_m":
        rows[:, 0] -= ground_msl_m
    if cols["speed"] == "speed_kt":
        rows[:, 1] *= KNOT_MPS
    if cols["direction"] == "direction_from_deg":
        rows[:, 2] = toward_from_meteorological(rows[:, 2])
    return rows


def _column_spans(header: str) -> dict[str, tuple[int, int]]:
    """``{name: (start, end)}`` of a right-aligned fixed-width header: each column ends
    where its name ends and starts where the previous one ended."""
    spans, start, pos = {}, 0, 0
    for word in header.split():
        i = header.index(word, pos)
        end = i + len(word)
        spans[word] = (start, end)
        start = pos = end
    return spans


def read_sounding(path: "str | Path", ground_msl_m: float) -> np.ndarray:
    """The rows of a sounding in the University of Wyoming's ``TEXT:LIST`` listing (the
    module's ``sounding`` format).

    Parameters
    ----------
    path : str or Path
    ground_msl_m : float
        The drop zone's ground above mean sea level, m.

    Returns
    -------
    numpy.ndarray, shape (m, 3)
        ``(height above the drop zone's ground m, speed m/s, direction deg)``: ``HGHT``
        converted to geometric height above mean sea level, less ``ground_msl_m``;
        ``SKNT`` times 1852/3600; ``DRCT`` turned to the direction toward,
        counter-clockwise from east.

    Raises
    ------
    WindFileError
        Unreadable file, no header with ``HGHT``, ``DRCT`` and ``SKNT``, more than one
        sounding, a level that cannot be read, fewer than one level with a wind.
    """
    p = Path(path)
    name = p.name
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise WindFileError(f"{name}: cannot read the sounding: {exc}") from None
    headers = [k for k, line in enumerate(lines) if {"PRES", "HGHT", "DRCT", "SKNT"} <= set(line.split())]
    if not headers:
        raise WindFileError(f"{name}: no sounding header (a line with PRES HGHT ... DRCT SKNT columns, the "
                            "University of Wyoming TEXT:LIST listing); give the listing or use wind.format = \"csv\"")
    if len(headers) > 1:
        raise WindFileError(f"{name}: holds {len(headers)} soundings; keep the one of the drop")
    k = headers[0]
    spans = _column_spans(lines[k])
    dashes = [j for j in range(k + 1, min(k + 4, len(lines))) if set(lines[j].strip()) == {"-"}]
    if not dashes:
        raise WindFileError(f"{name} line {k + 1}: expected a units line and a dashed line under the header")
    heights, speeds, froms = [], [], []
    for j in range(dashes[0] + 1, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        if not (line.strip()[0].isdigit() or line.strip()[0] in "-."):
            break  # the end of the listing (Station information, </PRE>)
        if set(line.strip()) == {"-"}:
            break

        def cell(col: str) -> "float | None":
            a, b = spans[col]
            text = line[a:b].strip()
            if not text:
                return None
            try:
                v = float(text)
            except ValueError:
                raise WindFileError(f"{name} line {j + 1}: {col} is not a number: {text!r}") from None
            if not math.isfinite(v):
                raise WindFileError(f"{name} line {j + 1}: {col} is not finite: {text!r}")
            return v

        h, d, s = cell("HGHT"), cell("DRCT"), cell("SKNT")
        if h is None or d is None or s is None:
            continue
        if s < 0:
            raise WindFileError(f"{name} line {j + 1}: SKNT must be >= 0, got {s!r}")
        heights.append(h)
        speeds.append(s)
        froms.append(d)
    if not heights:
        raise WindFileError(f"{name}: no level with HGHT, DRCT and SKNT under the header")
    return _rows(geometric_from_geopotential(heights) - ground_msl_m, np.asarray(speeds) * KNOT_MPS,
                 toward_from_meteorological(froms))


def _interp_point(da, lat: float, lon: float, name: str):
    """``da`` (dims ``latitude``, ``longitude`` and others) bilinearly at ``(lat, lon)``."""
    la = np.asarray(da["latitude"], dtype=float)
    lo = np.asarray(da["longitude"], dtype=float)
    if la.size < 2 or lo.size < 2:
        raise WindFileError(f"{name}: the grid needs at least 2 x 2 points about the drop zone, got "
                            f"{la.size} x {lo.size}")
    if lo.max() > 180.0:
        lon = lon % 360.0
    if not (la.min() <= lat <= la.max() and lo.min() <= lon <= lo.max()):
        raise WindFileError(f"{name}: the grid (latitude {la.min():g}..{la.max():g}, longitude {lo.min():g}.."
                            f"{lo.max():g}) does not contain the drop zone ({lat:g}, {lon:g}); download a grid "
                            "about [origin]")
    out = da.astype("float64").interp(latitude=lat, longitude=lon, method="linear")
    return np.asarray(out, dtype=float)


def read_grib2(path: "str | Path", latitude_deg: float, longitude_deg: float, ground_msl_m: float) -> np.ndarray:
    """The rows of a gridded forecast in GRIB2 at the drop zone (the module's ``grib2`` format).

    Parameters
    ----------
    path : str or Path
    latitude_deg, longitude_deg : float
        The drop zone (the scenario's ``[origin]``), deg.
    ground_msl_m : float
        The drop zone's ground above mean sea level, m.

    Returns
    -------
    numpy.ndarray, shape (m, 3)
        ``(height above the drop zone's ground m, speed m/s, direction deg)``: every
        level's ``u``, ``v`` and geopotential interpolated to the drop zone, the height
        converted to geometric above mean sea level less ``ground_msl_m`` (a pressure
        level) or taken as it is (a height above ground).

    Raises
    ------
    WindFileError
        Unreadable file, no ``u``/``v`` on pressure levels or heights above ground,
        pressure levels without geopotential, a grid that is not regular
        latitude/longitude or does not contain the drop zone, more than one valid time,
        missing values at the drop zone.
    """
    p = Path(path)
    name = p.name
    if not p.is_file():
        raise WindFileError(f"{name}: no such file")
    try:
        import cfgrib
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise WindFileError(f"{name}: reading GRIB2 needs cfgrib and eccodes ({exc}); pip install cfgrib eccodes") \
            from None
    log = logging.getLogger("cfgrib")  # its reports of skipped messages: the error below says it in one line
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            datasets = cfgrib.open_datasets(str(p), backend_kwargs={"indexpath": ""})
    except Exception as exc:  # ecCodes' and cfgrib's errors have no common base
        raise WindFileError(f"{name}: cannot read it as GRIB2 ({type(exc).__name__}: {exc}); give a GRIB2 file "
                            "or the right wind.format") from None
    finally:
        log.setLevel(level)
    heights, us, vs = [], [], []
    for ds in datasets:
        names = {str(ds[k].attrs.get("GRIB_shortName", k)): k for k in ds.data_vars}
        u_key = next((names[n] for n in _U_NAMES if n in names), None)
        v_key = next((names[n] for n in _V_NAMES if n in names), None)
        if u_key is None or v_key is None:
            continue
        level = "isobaricInhPa" if "isobaricInhPa" in ds.coords else (
            "heightAboveGround" if "heightAboveGround" in ds.coords else None)
        if level is None:
            continue
        grid = ds[u_key].attrs.get("GRIB_gridType")
        if grid != "regular_ll":
            raise WindFileError(f"{name}: the wind is on a {grid!r} grid; only regular latitude/longitude grids "
                                "(regular_ll) are read: regrid it (e.g. cdo remapbil) or give a sounding or CSV")
        extra = [d for d in ds[u_key].dims if d not in (level, "latitude", "longitude")]
        if extra:
            sizes = ", ".join(f"{d} ({ds.sizes[d]})" for d in extra)
            raise WindFileError(f"{name}: holds several {sizes}; keep one valid time of one forecast (e.g. "
                                "grib_copy -w step=N)")
        u = _interp_point(ds[u_key], latitude_deg, longitude_deg, name)
        v = _interp_point(ds[v_key], latitude_deg, longitude_deg, name)
        lv = np.atleast_1d(np.asarray(ds[level], dtype=float))
        if level == "isobaricInhPa":
            if "gh" in names:
                z_gpm = _interp_point(ds[names["gh"]], latitude_deg, longitude_deg, name)
            elif "z" in names:
                z_gpm = _interp_point(ds[names["z"]], latitude_deg, longitude_deg, name) / G0
            else:
                raise WindFileError(f"{name}: u and v on pressure levels need the geopotential (z) or geopotential "
                                    "height (gh) on the same levels; add it to the download")
            h = geometric_from_geopotential(np.atleast_1d(z_gpm)) - ground_msl_m
        else:
            h = lv
        u, v = np.atleast_1d(u), np.atleast_1d(v)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and np.all(np.isfinite(h))):
            raise WindFileError(f"{name}: missing values at the drop zone; give a grid with values there")
        heights.extend(h)
        us.extend(u)
        vs.extend(v)
    if not heights:
        raise WindFileError(f"{name}: no wind components (u and v) on pressure levels or heights above ground; "
                            "download u, v and the geopotential z on pressure levels")
    us, vs = np.asarray(us), np.asarray(vs)
    return _rows(heights, np.hypot(us, vs), np.mod(np.degrees(np.arctan2(vs, us)), 360.0))


def read_wind_file(path: "str | Path", fmt: "str | None" = None, latitude_deg: "float | None" = None,
                   longitude_deg: "float | None" = None, ground_msl_m: "float | None" = None) -> np.ndarray:
    """The rows of a wind file of any format (:func:`read_csv`, :func:`read_sounding`,
    :func:`read_grib2`).

    Parameters
    ----------
    path : str or Path
    fmt : str, optional
        One of :data:`FORMATS`; default the suffix's (:func:`format_of`).
    latitude_deg, longitude_deg, ground_msl_m : float, optional
        The drop zone on the map (the scenario's ``[origin]``); ``None`` when the scenario
        has no origin (a CSV of heights above ground and directions toward only).

    Returns
    -------
    numpy.ndarray, shape (m, 3)
        ``(height above the drop zone's ground m, speed m/s, direction deg)``, heights
        increasing, the direction toward, counter-clockwise from ``+x``.

    Raises
    ------
    WindFileError
        A missing or unusable file, or a format that needs the map without it.
    """
    p = Path(path)
    fmt = format_of(p, fmt)
    if not p.is_file():
        raise WindFileError(f"{p}: no such file; give the wind file's path, relative to the scenario file")
    on_map = latitude_deg is not None and longitude_deg is not None
    if fmt == "csv":
        return read_csv(p, ground_msl_m if on_map else None, on_map)
    if not on_map:
        raise _off_the_map(p.name, f"a {fmt} file")
    if fmt == "sounding":
        return read_sounding(p, ground_msl_m)
    return read_grib2(p, latitude_deg, longitude_deg, ground_msl_m)


def above(rows, floor_m: float) -> np.ndarray:
    """The rows above ``floor_m`` with heights measured from it: rows below are dropped
    and, where the rows cross ``floor_m``, a row at height 0 is added with the speed and
    direction interpolated there as the table profile does (direction the shorter way
    round).

    Parameters
    ----------
    rows : array_like, shape (m, 3)
        ``(height m, speed m/s, direction deg)``, heights increasing.
    floor_m : float
        The new zero of height, m (the landing area's height above the drop zone's
        ground, ``landing.altitude``).

    Returns
    -------
    numpy.ndarray, shape (k, 3)
        Empty if no row lies above ``floor_m``.
    """
    r = np.asarray(rows, dtype=float).reshape(-1, 3)
    up = r[:, 0] > floor_m
    out = r[up].copy()
    if up.any() and not up.all():
        a = np.unwrap(np.deg2rad(r[:, 2]))
        s0 = np.interp(floor_m, r[:, 0], r[:, 1])
        d0 = np.mod(np.degrees(np.interp(floor_m, r[:, 0], a)), 360.0)
        out = np.vstack([[floor_m, s0, d0], out])
    out[:, 0] -= floor_m
    return out

"""A drop on the map: the scenario's local frame tied to WGS-84 latitude and longitude
(beyond the paper, whose frame is local only).

A scenario with an ``[origin]`` table (:class:`OriginSpec`) places its local frame at
a point of the map: ``x`` points east, ``y`` north and ``h`` up, with ``(x, y, h) =
(0, 0, 0)`` at the origin's latitude, longitude and ground elevation ``ground_msl_m``
(the wind's ``direction_deg``, counter-clockwise from ``+x``, is then counter-clockwise
from east: 90 blows toward the north). Landing points and release positions may then be
given as tables ``{ lat = .., lon = .. }`` (:class:`GeoPoint`; a release adds
``height_agl_m`` or ``altitude_msl_m``), or still as metres of the local frame.

Conversions (:meth:`OriginSpec.to_local`, :meth:`OriginSpec.to_geodetic`):

* horizontal: ``x, y`` are the east and north components of the point's east-north-up
  (ENU) vector at the origin (:func:`pymap3d.geodetic2enu`, WGS-84 ellipsoid), the point
  taken at the origin's height, i.e. the map position of its vertical projection;
* vertical: ``h = altitude_msl - ground_msl_m`` (``height_agl_m`` is ``h`` itself: the
  height above the origin's ground, the level where ``landing.altitude = 0``). The
  local frame is flat: ``h`` is not the ENU up component, which would fall by
  ``d ** 2 / (2 R)`` (7.8 cm at 1 km) along the curved ground.

There is no geoid model: the origin's ellipsoidal height is taken as ``ground_msl_m``.
The geoid's undulation (within about +-100 m of the ellipsoid worldwide) shifts the
origin and every point by the same height, which scales the horizontal positions by
``1 + undulation / R``: 0.8 cm at 1 km for a 50 m undulation (tests/test_geodetic.py
measures it), well below the planner's and the flight's metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from ..fields import declare, document

__all__ = ["OriginSpec", "GeoPoint", "WGS84", "meridian_radius", "normal_radius"]

#: The WGS-84 ellipsoid of every conversion.
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")


def meridian_radius(lat_deg: float) -> float:
    """M(phi), the WGS-84 meridian radius of curvature at latitude ``lat_deg``, m:
    ``a (1 - e^2) / (1 - e^2 sin^2 phi) ** 1.5``."""
    a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
    e2 = 1.0 - (b / a) ** 2
    s = math.sin(math.radians(lat_deg))
    return a * (1.0 - e2) / (1.0 - e2 * s * s) ** 1.5


def normal_radius(lat_deg: float) -> float:
    """N(phi), the WGS-84 prime-vertical radius of curvature at ``lat_deg``, m:
    ``a / sqrt(1 - e^2 sin^2 phi)``."""
    a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
    e2 = 1.0 - (b / a) ** 2
    s = math.sin(math.radians(lat_deg))
    return a / math.sqrt(1.0 - e2 * s * s)


@document
@dataclass(frozen=True)
class OriginSpec:
    """The local frame's origin on the map (``[origin]``; beyond the paper): ``x`` east,
    ``y`` north, ``h`` up from the ground there."""

    latitude_deg: float = declare(doc="WGS-84 latitude of the origin (x = y = 0)", unit="deg", ge=-90.0, le=90.0)
    longitude_deg: float = declare(doc="WGS-84 longitude of the origin, east positive", unit="deg",
                                   ge=-180.0, le=180.0)
    ground_msl_m: float = declare(0.0, "the ground's elevation above mean sea level at the origin, where h = 0 "
                                       "(taken as its ellipsoidal height: no geoid model)", "m")

    def to_local(self, lat_deg, lon_deg, alt_msl_m=None):
        """Local ``(x, y, h)`` of geodetic points (arrays broadcast).

        Parameters
        ----------
        lat_deg, lon_deg : float or array_like
            WGS-84 latitude and longitude, deg.
        alt_msl_m : float or array_like, optional
            Altitude above mean sea level, m (default: the origin's ground).

        Returns
        -------
        x, y, h : float or ndarray
            East and north of the point's vertical projection (ENU at the origin, the
            point at the origin's height), m; ``h = alt_msl_m - ground_msl_m``, m.
        """
        h0 = self.ground_msl_m
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, h0, self.latitude_deg, self.longitude_deg, h0, ell=WGS84)
        h = np.asarray(h0 if alt_msl_m is None else alt_msl_m, dtype=float) - h0
        if np.ndim(e) == 0 and h.ndim == 0:
            return float(e), float(n), float(h)
        return np.asarray(e, dtype=float), np.asarray(n, dtype=float), h

    def to_geodetic(self, x, y, h=0.0):
        """Geodetic ``(lat_deg, lon_deg, alt_msl_m)`` of local points (the inverse of
        :meth:`to_local`; arrays broadcast).

        The point at east ``x``, north ``y`` and the origin's height is found by
        :func:`pymap3d.enu2geodetic` with the ENU up component solved for (Newton's
        iteration on the ellipsoidal height, to 1e-9 m).
        """
        h0 = self.ground_msl_m
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        up = np.zeros(np.broadcast(x, y).shape)
        for _ in range(8):
            lat, lon, hh = pymap3d.enu2geodetic(x, y, up, self.latitude_deg, self.longitude_deg, h0, ell=WGS84)
            miss = np.asarray(hh, dtype=float) - h0
            up = up - miss
            if np.all(np.abs(miss) < 1e-9):
                break
        lat, lon, _ = pymap3d.enu2geodetic(x, y, up, self.latitude_deg, self.longitude_deg, h0, ell=WGS84)
        alt = np.asarray(h, dtype=float) + h0
        if np.ndim(lat) == 0 and alt.ndim == 0:
            return float(lat), float(lon), float(alt)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), alt


@document
@dataclass(frozen=True)
class GeoPoint:
    """A point given on the map: ``{ lat = .., lon = .. }`` for a landing point, with
    ``height_agl_m`` or ``altitude_msl_m`` for a release position (beyond the paper)."""

    lat: float = declare(doc="WGS-84 latitude", unit="deg", ge=-90.0, le=90.0)
    lon: float = declare(doc="WGS-84 longitude, east positive", unit="deg", ge=-180.0, le=180.0)
    height_agl_m: float = declare(None, "height above the origin's ground: h itself", "m")
    altitude_msl_m: float = declare(None, "altitude above mean sea level: h = altitude_msl_m - origin.ground_msl_m",
                                    "m")

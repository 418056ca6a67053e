"""The local tangent plane: project frame ``(x, y)`` [m] <-> geodetic latitude / longitude.

The project's frame (:mod:`musv.geometry`) is "as in NED": x forward along the
initial course, y to starboard, heading from +x toward +y. On the water it is
mapped with **x to north and y to east** about a shared origin, so a heading
in the project frame is a true heading (yaw in NED) and the project frame *is*
MAVLink's ``LOCAL_POSITION_NED`` (without its down axis).

Projection: equirectangular (flat earth) about the origin, as ArduPilot's own
``Location::offset`` / ``get_distance_NE`` do::

    lat = lat0 + north / R                    [rad]
    lon = lon0 + east / (R cos lat0)          [rad]

with ArduPilot's earth radius R = 6 378 100 m, so that a vessel's
``LOCAL_POSITION_NED`` and its ``GLOBAL_POSITION_INT`` agree as they do on an
ArduPilot vehicle. The round trip is exact to rounding; against a geodesic
the error grows as d^2 / R (under 1 m at 2.5 km, the scale of a formation
run). The scale is fixed at the origin's latitude, so the mapping is linear
and invertible everywhere; it is meant for a few kilometres around the origin
and refuses origins near the poles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Earth radius of ArduPilot's location maths [m] (``RADIUS_OF_EARTH`` in AP_Math).
EARTH_RADIUS_M = 6_378_100.0


@dataclass(frozen=True)
class GeoOrigin:
    """The point of the project frame's origin ``(0, 0)``, shared by every vessel.

    Attributes:
        lat_deg: latitude [deg], in [-85, 85] (the projection degenerates at the poles).
        lon_deg: longitude [deg], in [-180, 180].
        alt_m: altitude of the water surface above mean sea level [m].
    """

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        """Check the origin: latitude in [-85, 85] [deg], longitude in [-180, 180] [deg], altitude finite."""
        if not (math.isfinite(self.lat_deg) and -85.0 <= self.lat_deg <= 85.0):
            raise ValueError(f"origin latitude: expected a value in [-85, 85] deg, got {self.lat_deg}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin longitude: expected a value in [-180, 180] deg, got {self.lon_deg}")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"origin altitude: expected a finite value [m], got {self.alt_m}")

    @classmethod
    def parse(cls, text: str) -> GeoOrigin:
        """``"LAT,LON"`` or ``"LAT,LON,ALT"`` [deg, deg, m], as given to ``--origin``.

        Raises:
            ValueError: not two or three numbers, or out of range.
        """
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (2, 3):
            raise ValueError(f"origin: expected LAT,LON or LAT,LON,ALT, got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"origin: expected numbers LAT,LON[,ALT], got {text!r}") from None
        return cls(*values)

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """Latitude and longitude [deg] of the point ``north_m``, ``east_m`` [m] from the origin.

        In the project frame, ``north_m`` is x and ``east_m`` is y.
        """
        lat = self.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * self._cos_lat))
        # Keep the longitude in [-180, 180) when a run crosses the antimeridian.
        lon = (lon + 180.0) % 360.0 - 180.0
        return lat, lon

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """North and east offsets [m] (project x, y) of ``lat_deg``, ``lon_deg`` [deg] from the origin."""
        d_lon = (lon_deg - self.lon_deg + 180.0) % 360.0 - 180.0
        north = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        east = math.radians(d_lon) * EARTH_RADIUS_M * self._cos_lat
        return north, east

    @property
    def _cos_lat(self) -> float:
        return math.cos(math.radians(self.lat_deg))

"""World ENU metres <-> geodetic (lat, lon in degrees, alt in m AMSL).

Local tangent plane on a sphere of PX4's earth radius (equirectangular); exact enough for
the few-kilometre worlds the emulator flies in, and its own inverse.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0


def enu_to_geodetic(origin: tuple[float, float, float], e: float, n: float,
                    u: float) -> tuple[float, float, float]:
    lat0, lon0, alt0 = origin
    lat = lat0 + math.degrees(n / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon, alt0 + u


def geodetic_to_enu(origin: tuple[float, float, float], lat: float, lon: float,
                    alt: float) -> tuple[float, float, float]:
    lat0, lon0, alt0 = origin
    n = math.radians(lat - lat0) * EARTH_RADIUS_M
    e = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return e, n, alt - alt0
